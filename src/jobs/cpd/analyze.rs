//! `cpd.analyze`: the shape analysis and τ, t0 fit of cpd.fusion on the frames of an uploaded
//! trajectory of CPD particles with cell labels — a LAMMPS text dump (the cpd.export deck's
//! `lammps_trajectory.dump`, run on a cluster) or an extended XYZ file — instead of a run here.
//!
//! Every frame goes through cpd.fusion's own analysis ([`fit_shape`], [`shape_frame`]): the
//! two-cap contour (θ1, θ2, R1, R2, neck r), its volume, the mixing of the two aggregates and
//! the intercellular energy of the spec's model; then the same fit and figures
//! ([`fit_and_plot`]) and frames.csv ([`write_frames_csv`]). Particles are ordered by cell and
//! id, ten to a cell as in this engine. Which aggregate a cell belongs to comes from the
//! particles' type column (the lower type is the first aggregate), or from `cells` (the first
//! cells[0] cells by id, then cells[1]). For cylinders the cylinder axis is the box's one
//! periodic axis. R10 and R20 (b, and R/R0 in radius.svg) are the first frame's: for spheres
//! the radius of each aggregate's particles alone (cpd.fusion takes them from the two
//! equilibrated aggregates, which the first frame of its run holds), for cylinders the fitted
//! radii.

use super::fusion::{Frame, fit_and_plot, fit_shape, shape_frame, snapshot, write_frames_csv};
use super::spec::ParametersSpec;
use super::trajectory::{particle_topology, write_trajectory};
use crate::jobs::artifacts::{self as output, check_cancel};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{GeometrySpec, check, parse};
use crate::jobs::trajectory::TrajectoryFiles;
use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::{ModelParameters, PARTICLES_PER_CELL};
use cpd::shape::{MIN_PARTICLES_PER_AGGREGATE, ShapeGeometry, single_aggregate_radius};
use cpd::system::{ParticleState, SimulationBox};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use traj::read::cells::{self as cell_frames, BoxBounds, CellFrame, check_same_particles};

/// Fewest cells of an aggregate the shape fit can take.
const MIN_CELLS_PER_AGGREGATE: usize = MIN_PARTICLES_PER_AGGREGATE.div_ceil(PARTICLES_PER_CELL);

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AnalyzeSpec {
    /// An uploaded trajectory of CPD particles with cell labels (POST
    /// /api/trajectories?format=lammps-dump or format=xyz).
    pub trajectory: String,
    pub geometry: GeometrySpec,
    /// Time per step of the file's step numbers (LAMMPS `ITEM: TIMESTEP`, XYZ `step=`):
    /// t = step × time_step. Default: the times the frames record (LAMMPS `ITEM: TIME`, XYZ
    /// `Time=`), else parameters.time_step (the deck cpd.export writes runs with it).
    #[serde(default)]
    pub time_step: Option<f64>,
    /// Cells of the two aggregates [first, second], in the order of the cell (molecule) ids;
    /// cpd.export's summary gives them, and its dump has no type column. Default: the
    /// particles' two types, the lower one the first aggregate.
    #[serde(default)]
    pub cells: Option<[usize; 2]>,
    /// The model whose intercellular energy frames.csv reports (Table 2.1 by default).
    #[serde(default)]
    pub parameters: ParametersSpec,
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    let s: AnalyzeSpec = parse(spec)?;
    if let Some(dt) = s.time_step {
        check("time_step", dt, 1e-9, 1e6)?;
    }
    if let Some(cells) = s.cells {
        for (k, n) in cells.iter().enumerate() {
            if *n < MIN_CELLS_PER_AGGREGATE {
                return Err(FieldError::new(
                    format!("cells[{k}]"),
                    format!(
                        "the shape fit needs at least {MIN_CELLS_PER_AGGREGATE} cells per \
                         aggregate (got {n})"
                    ),
                ));
            }
        }
    }
    s.parameters.validate("parameters")
}

/// How the particles of the file become this engine's: the file's particle index of each, in
/// cell order, and the aggregate of each cell.
struct Labelling {
    /// order[i]: the index in the file's (id-sorted) frame of this engine's particle i.
    order: Vec<usize>,
    /// Aggregate (0, 1) of each cell, in cell order.
    cell_aggregate: Vec<u8>,
    /// Where the aggregates came from, for the summary.
    source: &'static str,
}

impl Labelling {
    /// Orders the first frame's particles by cell and id, checks ten particles per cell, and
    /// labels the cells from `cells` or from the particles' types.
    fn of(first: &CellFrame, cells: Option<[usize; 2]>) -> Result<Labelling, JobError> {
        let mut order: Vec<usize> = (0..first.ids.len()).collect();
        order.sort_by_key(|&i| (first.cells[i], first.ids[i]));
        let cell_ids: Vec<u64> = order.iter().map(|&i| first.cells[i]).collect();
        let groups: Vec<&[u64]> = cell_ids.chunk_by(|a, b| a == b).collect();
        if let Some(group) = groups.iter().find(|g| g.len() != PARTICLES_PER_CELL) {
            return Err(JobError::Failed(format!(
                "trajectory: cell (molecule) {} has {} particles; CPD cells have \
                 {PARTICLES_PER_CELL}",
                group[0],
                group.len()
            )));
        }
        let n_cells = groups.len();
        let (cell_aggregate, source) = match cells {
            Some([a, b]) => {
                if a + b != n_cells {
                    return Err(JobError::Failed(format!(
                        "cells: [{a}, {b}] makes {} cells, the trajectory has {n_cells}",
                        a + b
                    )));
                }
                let labels = (0..n_cells).map(|c| u8::from(c >= a)).collect();
                (labels, "cells")
            }
            None => (Self::by_type(first, &order)?, "type"),
        };
        Ok(Labelling {
            order,
            cell_aggregate,
            source,
        })
    }

    /// The aggregate of each cell from its particles' type: exactly two types, the same for
    /// the ten particles of a cell.
    fn by_type(first: &CellFrame, order: &[usize]) -> Result<Vec<u8>, JobError> {
        let types = first.types.as_ref().ok_or_else(|| {
            JobError::Failed(
                "cells: the trajectory has no type column to tell the two aggregates apart; \
                 give cells [first, second] (cpd.export's summary has them)"
                    .into(),
            )
        })?;
        let mut distinct: Vec<u64> = types.clone();
        distinct.sort_unstable();
        distinct.dedup();
        if distinct.len() != 2 {
            return Err(JobError::Failed(format!(
                "cells: the particles have {} types ({distinct:?}) where two aggregates need \
                 two; give cells [first, second] instead",
                distinct.len()
            )));
        }
        order
            .chunks(PARTICLES_PER_CELL)
            .map(|cell| {
                let kind = types[cell[0]];
                match cell.iter().find(|&&i| types[i] != kind) {
                    Some(&i) => Err(JobError::Failed(format!(
                        "cells: cell (molecule) {} holds particles of types {kind} and {}; \
                         give cells [first, second] instead",
                        first.cells[i], types[i]
                    ))),
                    None => Ok(u8::from(kind == distinct[1])),
                }
            })
            .collect()
    }

    /// Aggregate label of each particle, in this engine's order.
    fn particle_labels(&self) -> Vec<u8> {
        self.cell_aggregate
            .iter()
            .flat_map(|&a| [a; PARTICLES_PER_CELL])
            .collect()
    }

    /// Particles of each aggregate [0, 1].
    fn particles(&self) -> [usize; 2] {
        let second = self.cell_aggregate.iter().filter(|&&a| a == 1).count();
        [
            (self.cell_aggregate.len() - second) * PARTICLES_PER_CELL,
            second * PARTICLES_PER_CELL,
        ]
    }
}

/// The shape geometry of the trajectory: for cylinders, along the box's one periodic axis.
fn shape_geometry(
    geometry: GeometrySpec,
    bounds: Option<BoxBounds>,
) -> Result<ShapeGeometry, JobError> {
    match geometry {
        GeometrySpec::Spheres => Ok(ShapeGeometry::Spheres),
        GeometrySpec::Cylinders => {
            let periodic = bounds.map_or([false; 3], |b| b.periodic);
            let axes: Vec<usize> = (0..3).filter(|&a| periodic[a]).collect();
            match axes.as_slice() {
                [axis] => Ok(ShapeGeometry::Cylinders { axis: *axis }),
                _ => Err(JobError::Failed(format!(
                    "geometry: cylinders lie along the box's periodic axis, and the \
                     trajectory's box has {} periodic axes (LAMMPS boundary p on the cylinder \
                     axis only, XYZ pbc=\"F F T\")",
                    axes.len()
                ))),
            }
        }
    }
}

/// This engine's simulation box for a frame's box.
fn simulation_box(bounds: Option<BoxBounds>) -> SimulationBox {
    bounds.map_or(SimulationBox::OPEN, |b| SimulationBox {
        lengths: b.lengths(),
        periodic: b.periodic,
    })
}

/// Where the frames' times come from.
#[derive(Clone, Copy, PartialEq)]
enum Clock {
    /// t = step × Δt.
    Steps(f64),
    /// The times the file records.
    File,
}

impl Clock {
    fn time(self, k: usize, frame: &CellFrame) -> Result<f64, JobError> {
        match self {
            Clock::Steps(dt) => Ok(frame.step as f64 * dt),
            Clock::File => frame.time.ok_or_else(|| {
                JobError::Failed(format!(
                    "trajectory: frame {k} records no time where frame 0 does; give time_step"
                ))
            }),
        }
    }

    fn describe(self) -> String {
        match self {
            Clock::Steps(dt) => format!("step x {dt}"),
            Clock::File => "the times the file records".into(),
        }
    }
}

/// What the analysis needs of the spec and the first frame.
struct Analysis {
    labelling: Labelling,
    labels: Vec<u8>,
    geometry: ShapeGeometry,
    clock: Clock,
    params: ModelParameters,
    settings: IntegratorSettings,
}

impl Analysis {
    /// This engine's positions of frame `frame` (cell order).
    fn positions(&self, frame: &CellFrame) -> Vec<[f64; 3]> {
        self.labelling
            .order
            .iter()
            .map(|&i| frame.positions[i])
            .collect()
    }

    /// Frame k analysed as cpd.fusion analyses its frames.
    fn frame(&self, k: usize, frame: &CellFrame) -> Result<Frame, JobError> {
        let t = self.clock.time(k, frame)?;
        let positions = self.positions(frame);
        let shape = fit_shape(t, &positions, &self.labels, self.geometry)?;
        let state = ParticleState::new(
            &positions,
            self.labelling.cell_aggregate.clone(),
            simulation_box(frame.bounds),
        );
        let energy = Simulation::new(state, self.params, self.settings, 0, 0)
            .energies()
            .intercellular;
        Ok(shape_frame(t, &positions, &self.labels, &shape, energy))
    }

    /// R10, R20 of the first frame, [larger, smaller aggregate] as the shape fit numbers them:
    /// each aggregate's radius alone (spheres) or the fitted radii (cylinders).
    fn initial_radii(&self, first: &CellFrame, fitted: &Frame) -> [f64; 2] {
        if let ShapeGeometry::Cylinders { .. } = self.geometry {
            return [fitted.radius1, fitted.radius2];
        }
        let positions = self.positions(first);
        let radius = |label: u8| {
            let own: Vec<[f64; 3]> = positions
                .iter()
                .zip(&self.labels)
                .filter(|(_, l)| **l == label)
                .map(|(p, _)| *p)
                .collect();
            single_aggregate_radius(&own).0
        };
        let [a, b] = self.labelling.particles();
        // The shape fit's larger aggregate: more particles, aggregate 0 on a tie.
        if b > a {
            [radius(1), radius(0)]
        } else {
            [radius(0), radius(1)]
        }
    }
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AnalyzeSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let (path, record) = ctx.uploaded_trajectory("trajectory", &s.trajectory)?;
    if !record.format.holds_cells() {
        return Err(JobError::Failed(format!(
            "trajectory: {} is a {} trajectory of MD atoms; cpd.analyze reads CPD particles \
             with cell labels (uploads with format=lammps-dump or format=xyz)",
            record.id,
            record.format.name()
        )));
    }
    let max_frames = ctx.limits().max_series_points as u64;
    if record.frames > max_frames {
        return Err(JobError::Failed(format!(
            "trajectory: {} frames, more than the {max_frames} points a series may hold",
            record.frames
        )));
    }
    let file = CellFile {
        path: &path,
        format: record.format,
        name: &record.id,
        frames: record.frames,
    };
    let options = AnalysisOptions {
        geometry: s.geometry,
        time_step: s.time_step,
        cells: s.cells,
        parameters: &s.parameters,
        trajectory_every: 0,
    };
    analyse_file(ctx, spec, "cpd.analyze", &file, &options)
}

/// A file of CPD frames with cell labels.
pub(super) struct CellFile<'a> {
    pub path: &'a std::path::Path,
    pub format: traj::read::Format,
    /// How the summary and errors name it (an upload's id, an engine's dump).
    pub name: &'a str,
    /// Its frames, for progress (0: unknown).
    pub frames: u64,
}

/// How to read the frames: see [`AnalyzeSpec`].
pub(super) struct AnalysisOptions<'a> {
    pub geometry: GeometrySpec,
    pub time_step: Option<f64>,
    pub cells: Option<[usize; 2]>,
    pub parameters: &'a ParametersSpec,
    /// Every n-th analysed frame (and the first) into `trajectory.mcap` (0: none).
    pub trajectory_every: usize,
}

/// cpd.fusion's analysis of every frame of `file`, its fit and plots, as job `kind`'s results.
/// A frame whose step is not after the previous frame's is skipped: a LAMMPS run continued from
/// a restart file writes its first frame again.
pub(super) fn analyse_file(
    ctx: &mut JobContext,
    spec: &Value,
    kind: &str,
    file: &CellFile,
    options: &AnalysisOptions,
) -> Result<Value, JobError> {
    let (path, name) = (file.path, file.name);
    let failed =
        |e: traj::read::ReadError| JobError::Failed(format!("trajectory: reading {name}: {e}"));
    let mut reader = cell_frames::open(path, file.format).map_err(failed)?;
    let mut first = CellFrame::default();
    if !reader.read_next(&mut first).map_err(failed)? {
        return Err(JobError::Failed(format!(
            "trajectory: {name} holds no frame"
        )));
    }
    let labelling = Labelling::of(&first, options.cells)?;
    let clock = match (options.time_step, first.time) {
        (Some(dt), _) => Clock::Steps(dt),
        (None, Some(_)) => Clock::File,
        (None, None) => Clock::Steps(options.parameters.time_step),
    };
    let analysis = Analysis {
        labels: labelling.particle_labels(),
        labelling,
        geometry: shape_geometry(options.geometry, first.bounds)?,
        clock,
        params: options.parameters.model(),
        settings: options.parameters.integrator(),
    };
    let first_frame = analysis.frame(0, &first)?;
    let mut trajectory = match options.trajectory_every {
        0 => None,
        _ => Some(TrajectoryFiles::create(
            ctx.dir(),
            &particle_topology(&analysis.labels),
            None,
        )?),
    };
    let keep = |trajectory: &mut Option<TrajectoryFiles>,
                k: usize,
                at: &CellFrame,
                t: f64|
     -> Result<(), JobError> {
        match trajectory {
            Some(files) if k.is_multiple_of(options.trajectory_every) => {
                files.append(&traj::Frame {
                    time: t,
                    step: at.step.max(0) as u64,
                    positions: analysis
                        .positions(at)
                        .iter()
                        .flat_map(|r| r.map(|x| x as f32))
                        .collect(),
                })
            }
            _ => Ok(()),
        }
    };
    keep(&mut trajectory, 0, &first, first_frame.t)?;
    let initial_radii = analysis.initial_radii(&first, &first_frame);
    let mut frames = vec![first_frame];
    // A cancel or a frame that cannot be analysed ends the loop with the frames so far: they
    // are fitted and written as a complete trajectory's, and the job then ends with the error.
    let mut stopped = None;
    let mut frame = CellFrame::default();
    let total = file.frames.max(1) as f64;
    let mut last_step = first.step;
    let mut last_analysed: Option<CellFrame> = None;
    loop {
        let k = frames.len();
        let next = check_cancel(ctx)
            .and_then(|()| reader.read_next(&mut frame).map_err(failed))
            .and_then(|more| {
                if !more {
                    return Ok(None);
                }
                if frame.step <= last_step {
                    return Ok(Some(None));
                }
                check_same_particles(k, &first, &frame).map_err(failed)?;
                analysis.frame(k, &frame).map(|f| Some(Some(f)))
            });
        match next {
            Ok(Some(None)) => continue,
            Ok(Some(Some(f))) => {
                last_step = frame.step;
                if let Err(why) = keep(&mut trajectory, frames.len(), &frame, f.t) {
                    stopped = Some(why);
                    break;
                }
                frames.push(f);
                last_analysed = Some(frame.clone());
            }
            Ok(None) => break,
            Err(why) => {
                stopped = Some(why);
                break;
            }
        }
        ctx.progress(0.95 * frames.len() as f64 / total);
    }
    // Slabs through the axis at the first and the last analysed frame, as cpd.fusion draws them.
    let mut draw = |name: &str, at: &CellFrame, frame: &Frame, title: String| {
        let positions = analysis.positions(at);
        let shape = fit_shape(frame.t, &positions, &analysis.labels, analysis.geometry)?;
        output::svg(
            ctx,
            name,
            snapshot(&positions, &analysis.labels, &shape, title),
        )
    };
    draw(
        "snapshot_start.svg",
        &first,
        &first_frame,
        "start: slab through the axis, fitted contour".into(),
    )?;
    if let Some(last) = last_analysed.as_ref().filter(|_| frames.len() > 1) {
        let frame = frames[frames.len() - 1];
        draw(
            "snapshot_end.svg",
            last,
            &frame,
            format!("t = {:.1}: slab through the axis, fitted contour", frame.t),
        )?;
    }
    let trajectory_frames = write_trajectory(ctx, trajectory)?;
    let fitted = fit_and_plot(
        ctx,
        options.geometry,
        &frames,
        initial_radii,
        first_frame.volume,
    )?;
    write_frames_csv(ctx, &frames)?;
    let last = frames[frames.len() - 1];
    let cylinder_axis = match analysis.geometry {
        ShapeGeometry::Cylinders { axis } => Some(["x", "y", "z"][axis]),
        ShapeGeometry::Spheres => None,
    };
    let mut summary = json!({
        "geometry": options.geometry,
        "trajectory": name,
        "format": file.format.name(),
        "particles": first.ids.len(),
        "aggregate_particles": analysis.labelling.particles(),
        "aggregates_from": analysis.labelling.source,
        "cylinder_axis": cylinder_axis,
        "frames": frames.len(),
        "trajectory_frames": trajectory_frames,
        "first_step": first.step,
        "time": analysis.clock.describe(),
        "t_first": first_frame.t,
        "t_last": last.t,
        "r10": initial_radii[0],
        "r20": initial_radii[1],
        "b": fitted.b,
        "final_theta1_deg": last.theta1.to_degrees(),
        "final_theta2_deg": last.theta2.to_degrees(),
        "final_mixing_index": last.mixing,
        "volume_ratio_final": last.volume / first_frame.volume,
    });
    fitted.annotate(&mut summary);
    let fit = &fitted.fit;
    let summary = output::conclude(
        ctx,
        summary,
        stopped,
        None,
        |summary| json!({"kind": kind, "spec": spec, "summary": summary, "frames": frames, "fit": fit}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cells` particles of ten per cell, cell c holding ids 10c+1..10c+10 with molecule c+1,
    /// written in reverse order; types 1 for the first `first_cells` cells, else 2.
    fn frame(cells: usize, first_cells: usize) -> CellFrame {
        let n = cells * PARTICLES_PER_CELL;
        let mut f = CellFrame::default();
        for i in (0..n).rev() {
            let cell = i / PARTICLES_PER_CELL;
            f.ids.push(i as u64 + 1);
            f.cells.push(cell as u64 + 1);
            f.positions.push([i as f64, 0.0, 0.0]);
        }
        f.types = Some(
            f.cells
                .iter()
                .map(|&c| if (c as usize) <= first_cells { 1 } else { 2 })
                .collect(),
        );
        f
    }

    #[test]
    fn cells_are_ordered_and_labelled_from_types_or_counts() {
        let f = frame(7, 4);
        let by_type = Labelling::of(&f, None).unwrap();
        assert_eq!(by_type.cell_aggregate, [0, 0, 0, 0, 1, 1, 1]);
        assert_eq!(by_type.particles(), [40, 30]);
        assert_eq!(by_type.source, "type");
        // Particle i of this engine is the file's particle with id i + 1.
        assert_eq!(by_type.order[0], f.ids.len() - 1);
        let by_count = Labelling::of(&f, Some([3, 4])).unwrap();
        assert_eq!(by_count.cell_aggregate, [0, 0, 0, 1, 1, 1, 1]);
        let e = Labelling::of(&f, Some([3, 3])).err().unwrap();
        assert!(
            e.to_string().starts_with("cells: [3, 3] makes 6 cells"),
            "{e}"
        );
    }

    #[test]
    fn bad_labels_and_cells_are_named() {
        let mut f = frame(7, 4);
        f.types.as_mut().unwrap()[0] = 3;
        let e = Labelling::of(&f, None).err().unwrap().to_string();
        assert!(e.contains("3 types"), "{e}");
        f.types = None;
        let e = Labelling::of(&f, None).err().unwrap().to_string();
        assert!(
            e.starts_with("cells: the trajectory has no type column"),
            "{e}"
        );
        let mut f = frame(7, 4);
        f.cells[0] = 6;
        let e = Labelling::of(&f, None).err().unwrap().to_string();
        assert!(e.contains("cell (molecule) 6 has 11 particles"), "{e}");
    }

    #[test]
    fn cylinders_lie_along_the_one_periodic_axis() {
        let bounds = |periodic| BoxBounds {
            lo: [0.0; 3],
            hi: [8.0; 3],
            periodic,
        };
        assert_eq!(
            shape_geometry(GeometrySpec::Cylinders, Some(bounds([false, true, false]))).unwrap(),
            ShapeGeometry::Cylinders { axis: 1 }
        );
        assert!(shape_geometry(GeometrySpec::Cylinders, Some(bounds([true; 3]))).is_err());
        assert!(shape_geometry(GeometrySpec::Cylinders, None).is_err());
        assert_eq!(
            shape_geometry(GeometrySpec::Spheres, None).unwrap(),
            ShapeGeometry::Spheres
        );
    }
}
