//! What an `md.run` job hangs on the engine's run loop ([`md::run`]): the series table and the
//! trajectory frames on their step intervals, the checkpoint on the job's wall-clock interval,
//! and the control that reports progress in ns/day and stops at a cancel.

use std::cell::RefCell;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::barostat::{BOX_COLUMNS, BoxMeasures};
use super::observed::OnTheFly;
use super::segments::{SegmentRun, SegmentState};
use crate::jobs::checkpoint;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::jobs::series::{SeriesFile, SeriesMark};
use crate::jobs::trajectory::TrajectoryFiles;
use md::barostat::BarostatState;
use md::integrator::{Dynamics, DynamicsState, ThermodynamicState};
use md::restraints::SelectionState;
use md::run::{Reporter, RunControl, Schedule};
use md::vector::Vec3;

/// The series table's name and columns: the energies and pressures ([`series_row`]), then
/// the box ([`BOX_COLUMNS`]).
pub const SERIES: &str = "series.csv";
pub const SERIES_COLUMNS: [&str; 15] = [
    "time_ps",
    "potential_kJ_mol",
    "kinetic_kJ_mol",
    "total_kJ_mol",
    "temperature_K",
    "pressure_bar",
    "pressure_xx_bar",
    "pressure_yy_bar",
    "pressure_zz_bar",
    BOX_COLUMNS[0],
    BOX_COLUMNS[1],
    BOX_COLUMNS[2],
    BOX_COLUMNS[3],
    BOX_COLUMNS[4],
    BOX_COLUMNS[5],
];

/// What the series holds after [`SERIES_COLUMNS`]: for each constant force with a dynamic
/// selection (force `i` of the spec's `forces`, or of segment `k`'s) `forces[i]_atoms` (or
/// `segments[k].forces[i]_atoms`), the atoms it pushes at the row's step, and
/// `forces[i]_entered`, the distinct atoms it has pushed since the run (or its segment)
/// started (see [`md::restraints::Reselection`]; NaN in the rows of another segment); then,
/// in a run with segments, `segment`, the index of the segment whose terms act at the row's
/// step (a segment's first step is its own).
pub struct SeriesLayout {
    /// The (segment, force) of each dynamic selection, in column order.
    pub dynamic: Vec<(usize, usize)>,
    /// The step each segment begins at, in a run with segments.
    pub segment_first_steps: Option<Vec<u64>>,
}

impl SeriesLayout {
    pub fn columns(&self) -> Vec<String> {
        let mut columns: Vec<String> = SERIES_COLUMNS.iter().map(|c| c.to_string()).collect();
        let segmented = self.segment_first_steps.is_some();
        for &(k, i) in &self.dynamic {
            let force = match segmented {
                true => format!("segments[{k}].forces[{i}]"),
                false => format!("forces[{i}]"),
            };
            columns.push(format!("{force}_atoms"));
            columns.push(format!("{force}_entered"));
        }
        if segmented {
            columns.push("segment".into());
        }
        columns
    }

    /// The segment whose terms act at `step` (0 without segments).
    fn segment(&self, step: u64) -> usize {
        let first_steps = self.segment_first_steps.as_deref().unwrap_or(&[]);
        first_steps.partition_point(|&first| first <= step).max(1) - 1
    }

    /// The row's values after [`SERIES_COLUMNS`].
    fn values(&self, dynamics: &Dynamics) -> Vec<f64> {
        let segment = self.segment(dynamics.state.step);
        let evaluator = &dynamics.evaluator;
        let mut values = Vec::new();
        for &(k, i) in &self.dynamic {
            let now = (evaluator.reselections().iter()).find(|r| k == segment && r.force == i);
            match now {
                Some(r) => {
                    values.push(evaluator.constant_forces()[i].atoms.len() as f64);
                    values.push(r.entered() as f64);
                }
                None => values.extend([f64::NAN; 2]),
            }
        }
        if self.segment_first_steps.is_some() {
            values.push(segment as f64);
        }
        values
    }
}

/// The column of `box_x_nm` in the series.
pub const BOX_COLUMN: usize = 9;

/// One row of the series: time, energies, temperature, the pressure and its diagonal (the
/// virial of every term, PME and constraints included), then the box's columns.
pub fn series_row(o: &ThermodynamicState, box_measures: &BoxMeasures) -> [f64; 15] {
    let p = o.pressure_bar;
    let [x, y, z, volume, density, area_per_lipid] = box_measures.columns(o);
    [
        o.time_ps,
        o.potential_kj,
        o.kinetic_kj,
        o.potential_kj + o.kinetic_kj,
        o.temperature_k,
        (p[0][0] + p[1][1] + p[2][2]) / 3.0,
        p[0][0],
        p[1][1],
        p[2][2],
        x,
        y,
        z,
        volume,
        density,
        area_per_lipid,
    ]
}

/// The files a run streams: its series table and, when it stores frames, its trajectory of
/// the selected atoms.
pub struct StreamedOutputs {
    pub series: SeriesFile,
    pub trajectory: Option<TrajectoryFiles>,
    pub stored_atoms: Vec<usize>,
    /// The local pressure profiles, when the run takes them.
    pub pressure_profile: Option<SeriesFile>,
    /// The on-the-fly membrane observables, when the run computes them.
    pub observables: Option<OnTheFly>,
    /// What the series' box columns are computed with.
    pub box_measures: BoxMeasures,
    /// The series' columns after [`SERIES_COLUMNS`].
    pub layout: SeriesLayout,
}

impl StreamedOutputs {
    pub fn append_row(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        let mut row = series_row(&dynamics.thermodynamic_state(), &self.box_measures).to_vec();
        row.extend(self.layout.values(dynamics));
        self.series.append(&row)
    }

    pub fn append_frame(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        let Some(files) = &mut self.trajectory else {
            return Ok(());
        };
        let positions = &dynamics.state.positions_nm;
        files.set_unit_cell(dynamics.box_nm());
        files.append(&traj::Frame {
            time: dynamics.state.step as f64 * dynamics.settings.dt_ps,
            step: dynamics.state.step,
            positions: self
                .stored_atoms
                .iter()
                .flat_map(|&i| positions[i].map(|x| x as f32))
                .collect(),
        })
    }

    /// Feeds the current positions to the on-the-fly observables, when the run has them.
    pub fn observe(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        match &mut self.observables {
            Some(o) => o.observe(dynamics),
            None => Ok(()),
        }
    }

    pub fn frames(&self) -> usize {
        self.trajectory.as_ref().map_or(0, TrajectoryFiles::frames)
    }
}

/// Everything a resumed `md.run` needs beyond its spec.
#[derive(Serialize, Deserialize)]
pub struct RunCheckpoint {
    pub state: DynamicsState,
    pub series: SeriesMark,
    /// Trajectory frames in the files at this checkpoint.
    pub frames: usize,
    /// The step the run started from (0, or the final step of the job it continues).
    pub first_step: u64,
    pub minimisation: Option<Value>,
    /// Positions of the last pair-list build: the mixed-precision sum depends on the list's
    /// tiles, so a resume rebuilds the list from them to continue bitwise.
    pub pair_list_reference: Option<Vec<Vec3>>,
    /// A scheduled pair list's steps and prune positions (runs with a Verlet-buffer tolerance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair_list_schedule: Option<md::evaluator::PairListSchedule>,
    /// The clock the DCD's header was started with, when it is not this checkpoint's spec's
    /// (a run continued across a smaller time step). Absent: the spec's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dcd_clock: Option<DcdClock>,
    /// The pressure-profile table at this checkpoint, when the run takes profiles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_profile: Option<SeriesMark>,
    /// The on-the-fly observables' accumulators, when the run computes them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observables: Option<Value>,
    /// The box at this checkpoint, nm (a barostat changes it; absent in checkpoints from before
    /// the barostat: the structure's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_nm: Option<Vec3>,
    /// The barostat's steps and counters, when the run has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub barostat: Option<BarostatState>,
    /// The atoms each dynamic selection pushes and has pushed, when the run has some.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub reselections: Vec<SelectionState>,
    /// The segment acting and what its terms were selected at, in a run with segments.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<SegmentState>,
}

/// The clock a DCD header states: the time step, the steps between frames and the step of
/// frame 0; readers time frame k as (first_step + k · frame_steps) · timestep_ps. A run
/// continued with a time step r times smaller keeps the header of its file (r times the steps
/// of r times shorter steps: the frames' times are the same), and `DcdWriter::resume` accepts
/// the file only with the values its header was written with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DcdClock {
    pub timestep_ps: f64,
    pub frame_steps: u64,
    pub first_step: u64,
}

/// A row of the series every `every_steps`.
pub struct SeriesRows<'a> {
    pub every_steps: u64,
    pub outputs: &'a RefCell<StreamedOutputs>,
}

impl Reporter<JobError> for SeriesRows<'_> {
    fn schedule(&self) -> Schedule {
        Schedule::EverySteps(self.every_steps)
    }
    fn report(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        self.outputs.borrow_mut().append_row(dynamics)
    }
}

/// A trajectory frame every `every_steps` (0: none).
pub struct Frames<'a> {
    pub every_steps: u64,
    pub outputs: &'a RefCell<StreamedOutputs>,
}

impl Reporter<JobError> for Frames<'_> {
    fn schedule(&self) -> Schedule {
        Schedule::EverySteps(self.every_steps)
    }
    fn report(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        self.outputs.borrow_mut().append_frame(dynamics)
    }
}

/// A frame of the on-the-fly observables every `every_steps` (0: none).
pub struct Observed<'a> {
    pub every_steps: u64,
    pub outputs: &'a RefCell<StreamedOutputs>,
}

impl Reporter<JobError> for Observed<'_> {
    fn schedule(&self) -> Schedule {
        Schedule::EverySteps(self.every_steps)
    }
    fn report(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        self.outputs.borrow_mut().observe(dynamics)
    }
}

/// The job's checkpoint every `every` of wall time: the files are made durable first, so that
/// they hold at least what the checkpoint counts.
pub struct Checkpoints<'a> {
    pub every: Duration,
    pub ctx: &'a JobContext,
    pub spec: &'a Value,
    pub first_step: u64,
    pub minimisation: &'a Option<Value>,
    /// Carried into every checkpoint ([`RunCheckpoint::dcd_clock`]).
    pub dcd_clock: Option<DcdClock>,
    pub outputs: &'a RefCell<StreamedOutputs>,
    /// The run's segments, when it has some.
    pub segments: Option<&'a RefCell<SegmentRun>>,
}

impl Reporter<JobError> for Checkpoints<'_> {
    fn schedule(&self) -> Schedule {
        Schedule::EveryWallTime(self.every)
    }
    fn report(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        let mut outputs = self.outputs.borrow_mut();
        let series = outputs.series.sync()?;
        if let Some(files) = &mut outputs.trajectory {
            files.sync()?;
        }
        let pressure_profile = outputs
            .pressure_profile
            .as_mut()
            .map(SeriesFile::sync)
            .transpose()?;
        let observables = outputs
            .observables
            .as_ref()
            .map(OnTheFly::checkpoint)
            .transpose()?;
        let state = RunCheckpoint {
            state: dynamics.state.clone(),
            series,
            frames: outputs.frames(),
            first_step: self.first_step,
            minimisation: self.minimisation.clone(),
            pair_list_reference: dynamics.evaluator.pair_list_reference().map(<[_]>::to_vec),
            pair_list_schedule: dynamics.evaluator.pair_list_schedule_state(),
            dcd_clock: self.dcd_clock,
            pressure_profile,
            observables,
            box_nm: Some(dynamics.box_nm()),
            barostat: dynamics.barostat().map(|b| b.state.clone()),
            reselections: dynamics.evaluator.reselection_states(),
            segments: self.segments.map(|s| s.borrow().state.clone()),
        };
        checkpoint::save(self.ctx, self.spec, "run", &state)
    }
}

/// Progress of the job's whole run in ns/day (since this run started or resumed, checkpoint
/// writes included), its cancel and the start of each of its segments.
pub struct JobControl<'a> {
    pub ctx: &'a JobContext,
    pub first_step: u64,
    pub total_steps: u64,
    pub started: Instant,
    pub start_step: u64,
    pub segments: Option<&'a RefCell<SegmentRun>>,
    /// When and at which step this run passed the middle of its remaining steps.
    pub halfway: Option<(Instant, u64)>,
}

impl JobControl<'_> {
    pub fn new<'a>(
        ctx: &'a JobContext,
        first_step: u64,
        total_steps: u64,
        start_step: u64,
        segments: Option<&'a RefCell<SegmentRun>>,
    ) -> JobControl<'a> {
        JobControl {
            ctx,
            first_step,
            total_steps,
            started: Instant::now(),
            start_step,
            segments,
            halfway: None,
        }
    }

    /// Simulated ns per wall day since the run started or resumed.
    pub fn ns_per_day(&self, dynamics: &Dynamics) -> f64 {
        rate_ns_per_day(self.started, self.start_step, dynamics)
    }

    /// Simulated ns per wall day over the second half of this run's steps (None before it
    /// began): the steady rate, without the first evaluation and the first pair list, as
    /// GROMACS's `mdrun -resethway` reports it.
    pub fn ns_per_day_second_half(&self, dynamics: &Dynamics) -> Option<f64> {
        let (at, step) = self.halfway?;
        (dynamics.state.step > step).then(|| rate_ns_per_day(at, step, dynamics))
    }
}

fn rate_ns_per_day(since: Instant, since_step: u64, dynamics: &Dynamics) -> f64 {
    let wall_s = since.elapsed().as_secs_f64();
    let steps = dynamics.state.step - since_step;
    if wall_s > 0.0 {
        steps as f64 * dynamics.settings.dt_ps * 1e-3 / wall_s * 86_400.0
    } else {
        0.0
    }
}

impl RunControl<JobError> for JobControl<'_> {
    fn poll(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        if self.ctx.is_cancelled() {
            return Err(JobError::Cancelled);
        }
        let done = dynamics.state.step - self.first_step;
        let fraction = done as f64 / self.total_steps as f64;
        if dynamics.state.step > self.start_step {
            self.ctx
                .progress_with_rate(fraction, self.ns_per_day(dynamics), "ns/day");
        } else {
            self.ctx.progress(fraction);
        }
        Ok(())
    }

    fn after_step(&mut self, dynamics: &mut Dynamics) -> Result<(), JobError> {
        let end_step = self.first_step + self.total_steps;
        let step = dynamics.state.step;
        if self.halfway.is_none() && 2 * step >= self.start_step + end_step {
            self.halfway = Some((Instant::now(), step));
        }
        match self.segments {
            Some(segments) => segments.borrow_mut().after_step(dynamics),
            None => Ok(()),
        }
    }
}
