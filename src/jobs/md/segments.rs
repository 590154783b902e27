//! md.run's `segments`: one continuous run whose external terms (restraints, constant forces)
//! change between its parts, as a NAMD config changes its restraints between `run` commands.
//! This is the thesis's history of the supported bilayer with a pore as one job (sections
//! 3.3.2 and 3.3.3): a run with the silica restrained, SP14 with the pore's waters restrained
//! too, the steered drain of those waters, SP9. The dynamics are one run (the integrator, the
//! noise of each step, the series, the trajectory and the checkpoints go on across the
//! boundaries); at the first step of each segment its terms replace the previous segment's
//! ([`md::integrator::Dynamics::replace_external`]), selected and referred to at the positions
//! of that step.

use std::collections::HashSet;
use std::sync::Arc;

use md::integrator::Dynamics;
use md::pdb::PdbStructure;
use md::vector::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::load::Loaded;
use super::run::{
    ExternalTerms, ForceSpec, RestraintSpec, RunSpec, SelectedAt, check_external, steps, terms,
};
use crate::jobs::kind::{FieldError, JobError};
use crate::jobs::spec::{check, check_count};

/// Most segments a run takes.
const MAX_SEGMENTS: usize = 16;

/// One part of a segmented run: its duration and the external terms that act during it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    /// A name for the summary, unique in the run (e.g. "SP14").
    pub label: String,
    /// Simulated time, ps: a whole number of steps and of the PME interval (`long_range_every`).
    pub duration_ps: f64,
    /// Harmonic position restraints, as md.run's own, referring to the positions at the
    /// segment's first step (default none).
    #[serde(default)]
    pub restraints: Vec<RestraintSpec>,
    /// Constant forces, as md.run's own, selected at the segment's first step (default none).
    #[serde(default)]
    pub forces: Vec<ForceSpec>,
}

/// The run's duration, ps, and the steps of each segment (none without segments): the
/// segments' checks and the sum of their durations, which a top-level `duration_ps` must
/// equal when both are given.
pub(super) fn planned(
    s: &RunSpec,
    dt_ps: f64,
    long_range_every: u64,
) -> Result<(f64, Vec<u64>), FieldError> {
    let Some(segments) = &s.segments else {
        let duration_ps = s.duration_ps.ok_or_else(|| {
            FieldError::new("duration_ps", "missing: give the duration or `segments`")
        })?;
        return Ok((duration_ps, Vec::new()));
    };
    check_count("segments", segments.len(), 1, MAX_SEGMENTS)?;
    for (field, given) in [
        ("restraints", !s.restraints.is_empty()),
        ("forces", !s.forces.is_empty()),
    ] {
        if given {
            return Err(FieldError::new(
                field,
                format!("with `segments` each segment has its own {field}"),
            ));
        }
    }
    let mut labels = HashSet::new();
    let mut segment_steps = Vec::new();
    for (i, segment) in segments.iter().enumerate() {
        let path = format!("segments[{i}]");
        if segment.label.trim().is_empty() {
            return Err(FieldError::new(
                format!("{path}.label"),
                "must not be empty",
            ));
        }
        if !labels.insert(segment.label.as_str()) {
            return Err(FieldError::new(
                format!("{path}.label"),
                format!("{:?} names an earlier segment too", segment.label),
            ));
        }
        segment_steps.push(segment_steps_of(&path, segment, dt_ps, long_range_every)?);
        check_external(
            &format!("{path}."),
            &segment.restraints,
            &segment.forces,
            dt_ps,
        )?;
    }
    let total_ps: f64 = segments.iter().map(|g| g.duration_ps).sum();
    if let Some(duration_ps) = s.duration_ps
        && (duration_ps - total_ps).abs() > 1e-9 * total_ps
    {
        return Err(FieldError::new(
            "duration_ps",
            format!(
                "{duration_ps} ps is not the sum of the segments' durations, {total_ps} ps: \
                 leave it out or make it that"
            ),
        ));
    }
    Ok((total_ps, segment_steps))
}

/// A segment's steps: a whole number of steps and of PME intervals, so that every segment
/// starts where each force group is evaluated.
fn segment_steps_of(
    path: &str,
    segment: &SegmentSpec,
    dt_ps: f64,
    long_range_every: u64,
) -> Result<u64, FieldError> {
    let field = format!("{path}.duration_ps");
    check(&field, segment.duration_ps, dt_ps, 1e6)?;
    let n = steps(&field, segment.duration_ps, dt_ps)?;
    if !n.is_multiple_of(long_range_every) {
        return Err(FieldError::new(
            field,
            format!(
                "{n} steps are not a whole number of PME intervals of {long_range_every} steps \
                 (integrator.long_range_every)"
            ),
        ));
    }
    Ok(n)
}

/// What a segment's terms act on when it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentAtoms {
    /// Restrained atoms, summed over its restraints.
    pub restrained: usize,
    /// Atoms pushed at its first step, summed over its forces.
    pub pushed: usize,
}

/// Where a segmented run is, for its checkpoints: the segment, the positions and box of its
/// first step (its restraints' references and where its selections were evaluated: rebuilding
/// its terms from them gives the same terms bit for bit) and the atoms of each segment begun.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentState {
    pub index: usize,
    pub start_positions_nm: Vec<Vec3>,
    pub start_box_nm: Vec3,
    pub begun: Vec<SegmentAtoms>,
}

/// A segmented run in progress: which segment's terms act, and when the next one begins.
pub struct SegmentRun {
    segments: Vec<SegmentSpec>,
    structure: Arc<PdbStructure>,
    dt_ps: f64,
    /// The step each segment begins at (the run's first step, then the ends of the others).
    first_steps: Vec<u64>,
    pub state: SegmentState,
}

impl SegmentRun {
    /// The run of `segments` (of `steps` each) from `first_step`: at its first segment, whose
    /// terms refer to the structure's positions (as a run without segments does), or where
    /// a checkpoint's `state` left it.
    pub(super) fn new(
        segments: &[SegmentSpec],
        steps: &[u64],
        dt_ps: f64,
        loaded: &Loaded,
        first_step: u64,
        state: Option<SegmentState>,
    ) -> Self {
        let first_steps = (steps.iter())
            .scan(first_step, |next, &n| {
                let start = *next;
                *next += n;
                Some(start)
            })
            .collect();
        let state = state.unwrap_or_else(|| SegmentState {
            index: 0,
            start_positions_nm: loaded.positions.clone(),
            start_box_nm: loaded.system.box_nm,
            begun: Vec::new(),
        });
        SegmentRun {
            segments: segments.to_vec(),
            structure: Arc::new(loaded.pdb.clone()),
            dt_ps,
            first_steps,
            state,
        }
    }

    /// The step each segment begins at.
    pub fn first_steps(&self) -> &[u64] {
        &self.first_steps
    }

    /// The segment acting now.
    pub fn current(&self) -> &SegmentSpec {
        &self.segments[self.state.index]
    }

    /// The current segment's terms at its first step's positions: the first segment's
    /// selections on the structure's positions as stored (as a run without segments), a later
    /// one's on the positions wrapped into the box (the engine keeps unwrapped positions), as
    /// a dynamic selection's are. Recorded as begun when it is the first time.
    pub(super) fn terms(&mut self) -> Result<ExternalTerms, JobError> {
        let (index, state) = (self.state.index, &self.state);
        let segment = &self.segments[index];
        let external = terms(
            &format!("segments[{index}]."),
            &segment.restraints,
            &segment.forces,
            &self.structure,
            &SelectedAt {
                positions_nm: &state.start_positions_nm,
                box_nm: state.start_box_nm,
                wrapped: index > 0,
            },
            self.dt_ps,
        )
        .map_err(|why| {
            JobError::Failed(format!(
                "segment {index} ({:?}) at its first step {} ({} ps): {why}",
                segment.label,
                self.first_steps[index],
                self.first_steps[index] as f64 * self.dt_ps
            ))
        })?;
        if self.state.begun.len() == index {
            self.state.begun.push(SegmentAtoms {
                restrained: external.0.iter().map(|r| r.atoms.len()).sum(),
                pushed: external.1.iter().map(|f| f.atoms.len()).sum(),
            });
        }
        Ok(external)
    }

    /// At the first step of the next segment, its terms replace the current ones.
    pub(super) fn after_step(&mut self, dynamics: &mut Dynamics) -> Result<(), JobError> {
        let next = self.state.index + 1;
        if self.first_steps.get(next) != Some(&dynamics.state.step) {
            return Ok(());
        }
        self.state.index = next;
        self.state.start_positions_nm = dynamics.state.positions_nm.clone();
        self.state.start_box_nm = dynamics.box_nm();
        let (restraints, forces, reselections) = self.terms()?;
        dynamics
            .replace_external(restraints, forces, reselections)
            .map_err(|why| JobError::Failed(format!("segment {next}: {why}")))
    }

    /// Each segment's label, steps and times, and the atoms its terms act on at its start
    /// (null for a segment the run has not reached).
    pub fn summary(&self, end_step: u64) -> Value {
        let ends = self.first_steps.iter().skip(1).copied().chain([end_step]);
        let rows = (self.segments.iter().zip(&self.first_steps).zip(ends)).enumerate();
        rows.map(|(i, ((segment, &first), end))| {
            let atoms = self.state.begun.get(i);
            json!({
                "label": segment.label,
                "first_step": first,
                "last_step": end - 1,
                "start_ps": first as f64 * self.dt_ps,
                "end_ps": end as f64 * self.dt_ps,
                "restrained_atoms": atoms.map(|a| a.restrained),
                "pushed_atoms": atoms.map(|a| a.pushed),
            })
        })
        .collect()
    }
}

/// Whether `s` runs in segments; refused on `engine` (they run on this one only).
pub(super) fn refused(s: &RunSpec, engine: &str) -> Result<(), FieldError> {
    match s.segments {
        Some(_) => Err(FieldError::new(
            "segments",
            format!(
                "segments run on this engine only, not on {engine}: run each as its own job, \
                 chained ({{\"structure\": {{\"job\": id}}}})"
            ),
        )),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::run::checked_plan;
    use super::*;
    use crate::jobs::spec::parse;

    #[test]
    fn the_thesis_history_plans_as_one_run() {
        // The segments of the md-sp-history preset at the thesis's lengths.
        let segments =
            crate::jobs::md::sp_history_segments([100_000.0, 150_000.0, 2_000.0, 150_000.0]);
        let spec = json!({"kind": "md.run", "structure": {"preset": "water-box"},
                          "segments": segments});
        let s: RunSpec = parse(&spec).unwrap();
        let plan = checked_plan(&s).unwrap();
        // 1 fs steps, PME every 4: 402 ns.
        assert_eq!(
            plan.segment_steps,
            [100_000_000, 150_000_000, 2_000_000, 150_000_000]
        );
        assert_eq!(plan.total_steps, 402_000_000);
        let mut with_sum = spec.clone();
        with_sum["duration_ps"] = json!(402_000.0);
        checked_plan(&parse(&with_sum).unwrap()).unwrap();
        with_sum["duration_ps"] = json!(400_000.0);
        let e = checked_plan(&parse(&with_sum).unwrap()).err().unwrap();
        assert_eq!(e.path, "duration_ps");
    }
}
