//! Every membrane observable in one streaming pass over a DCD trajectory, timed, for the peer
//! comparison with MDAnalysis and LiPyphilic (`bench/membrane/compare_mdanalysis.py`, issue 15
//! item 7).
//!
//! ```sh
//! cargo bench -p membrane --bench peer_frames -- TOPOLOGY.pdb TRAJECTORY.dcd OUT.json \
//!     [--frames N] [--per-observable] [--repeat R] [--no-frame-log]
//! ```
//!
//! The topology is parsed, the groups resolved and the CHARMM36 masses and charges assigned as
//! the service's `membrane.analyze` does (untimed: `setup_s`). The timed pass reads every frame
//! (`read_s`: the DCD reader, f32 Å to f32 nm), hands it to one `Pass` that feeds all
//! observables (`accumulate_s`: the frame conventions once, then the observables in parallel)
//! and concludes them (`conclude_s`); `frames_per_s` is frames over the sum. `--repeat R` runs
//! the pass R times and reports the run of median total time (all runs under `timing_runs`).
//! `--frames N` stops after N frames (the memory check of `bench/membrane/run.sh`, which adds
//! `--no-frame-log`: without the per-frame log of centre, box and leaflets that the peer
//! comparison reads, so that the peak RSS is the pass's own);
//! `--per-observable` then times each observable alone in its own pass (frame conventions
//! included in each), to show where the time goes. The JSON holds the concluded results, the per-frame bilayer centre and leaflets,
//! and the masses and charges used, so the peer can use the same ones.

use std::path::Path;
use std::time::Instant;

use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;
use membrane::analysis::{Conclude, Observable, Pass};
use membrane::density::DensityProfile;
use membrane::dipole::WaterDipoleProfile;
use membrane::error::AnalysisError;
use membrane::fluctuations::OutOfPlaneFluctuations;
use membrane::frame::{BilayerFrame, FrameInput, PositionsNm};
use membrane::groups::{Groups, dmpc_tip3p_groups};
use membrane::msd::LateralMsd;
use membrane::order::OrderParameter;
use membrane::pn_angle::PnOrientation;
use membrane::rdf::RadialDistribution;
use membrane::system::{BilayerSystem, Leaflet};
use membrane::thickness::BilayerThickness;
use membrane::water_diffusion::{WaterSelfDiffusion, YehHummer};
use membrane::water_layers::{WaterLayerDynamics, fs_layers_i};
use serde_json::{Value, json};
use traj::read::{Format, InputFrame, open};

/// Parameters of the pass (the service's defaults where it has them; fit windows and the
/// water-layer lags sized for a run of a fraction of a picosecond).
const PROFILE_BIN_NM: f64 = 0.1;
const HEIGHT_BIN_NM: f64 = 0.05;
const RDF_BIN_NM: f64 = 0.01;
const RDF_MAX_NM: f64 = 1.2;
const PN_BIN_NM: f64 = 0.025;
const MSD_WINDOW_PS: (f64, f64) = (0.1, 0.4);
const LAYER_MAX_LAG_FRAMES: usize = 10;
const LAYER_ORIGIN_STRIDE: usize = 1;
const LAYER_WINDOW_PS: (f64, f64) = (0.02, 0.2);
const TEMPERATURE_K: f64 = 303.0;
const DENSITY_GROUPS: [&str; 7] = ["all", "lipid", "water", "P", "N", "headgroup", "tails"];
const MSD_GROUPS: [&str; 3] = ["P", "terminal_sn1", "terminal_sn2"];

type BenchResult<T> = Result<T, String>;

fn failed(what: &str) -> impl Fn(AnalysisError) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// The per-frame bilayer centre and leaflets as the observables saw them.
#[derive(Default)]
struct FrameLog {
    time_ps: Vec<f64>,
    centre_z_nm: Vec<f64>,
    box_nm: Vec<[f64; 3]>,
    /// Per frame, per lipid: +1 upper, −1 lower.
    leaflets: Vec<Vec<i8>>,
}

impl Observable for FrameLog {
    fn prepare(&mut self, _system: &BilayerSystem) -> Result<(), AnalysisError> {
        *self = Self::default();
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        self.time_ps.push(frame.time_ps);
        self.centre_z_nm.push(frame.centre_z_nm);
        self.box_nm.push(frame.box_nm);
        self.leaflets.push(
            frame
                .leaflets
                .iter()
                .map(|l| match l {
                    Leaflet::Upper => 1,
                    Leaflet::Lower => -1,
                })
                .collect(),
        );
        Ok(())
    }
}

/// Every observable of the comparison, built from the groups.
struct Observables {
    density: DensityProfile,
    thickness: BilayerThickness,
    order: OrderParameter,
    fluctuations: OutOfPlaneFluctuations,
    rdf: RadialDistribution,
    msd: Vec<LateralMsd>,
    dipole: WaterDipoleProfile,
    pn_angle: PnOrientation,
    water_layers: WaterLayerDynamics,
    water_diffusion: WaterSelfDiffusion,
    /// `None` without the per-frame log (`--no-frame-log`).
    log: Option<FrameLog>,
}

const NAMES: [&str; 10] = [
    "density",
    "thickness",
    "order",
    "fluctuations",
    "rdf",
    "msd",
    "dipole",
    "pn_angle",
    "water_layers",
    "water_diffusion",
];

impl Observables {
    fn new(groups: &Groups, frame_log: bool) -> BenchResult<Self> {
        let group = |name: &str| -> BenchResult<Vec<usize>> {
            groups
                .get(name)
                .map(<[usize]>::to_vec)
                .map_err(|e| e.to_string())
        };
        let density_groups = DENSITY_GROUPS
            .iter()
            .map(|&name| Ok((name.to_string(), group(name)?)))
            .collect::<BenchResult<Vec<_>>>()?;
        Ok(Self {
            density: DensityProfile::new(density_groups, PROFILE_BIN_NM)
                .map_err(failed("density"))?,
            thickness: BilayerThickness::phosphorus(),
            order: OrderParameter::dmpc(),
            fluctuations: OutOfPlaneFluctuations::new(HEIGHT_BIN_NM)
                .map_err(failed("fluctuations"))?,
            rdf: RadialDistribution::new(
                ("P", group("P")?),
                ("water_oxygen", group("water_oxygen")?),
                RDF_BIN_NM,
                RDF_MAX_NM,
            )
            .map_err(failed("rdf"))?,
            msd: MSD_GROUPS
                .iter()
                .map(|&name| Ok(LateralMsd::new(name, group(name)?, vec![MSD_WINDOW_PS])))
                .collect::<BenchResult<_>>()?,
            dipole: WaterDipoleProfile::new("water", group("water")?, PROFILE_BIN_NM)
                .map_err(failed("dipole"))?,
            pn_angle: PnOrientation::new(PN_BIN_NM).map_err(failed("pn_angle"))?,
            water_layers: WaterLayerDynamics::new(
                "water_oxygen",
                group("water_oxygen")?,
                fs_layers_i(),
                LAYER_MAX_LAG_FRAMES,
                LAYER_ORIGIN_STRIDE,
                vec![LAYER_WINDOW_PS],
            )
            .map_err(failed("water_layers"))?,
            water_diffusion: WaterSelfDiffusion::new(
                "water_oxygen",
                group("water_oxygen")?,
                vec![MSD_WINDOW_PS],
                Some(YehHummer::tip3p(TEMPERATURE_K).map_err(failed("water_diffusion"))?),
            )
            .map_err(failed("water_diffusion"))?,
            log: frame_log.then(FrameLog::default),
        })
    }

    /// Every observable, the frame log last.
    fn all(&mut self) -> Vec<&mut dyn Observable> {
        self.set(true)
    }

    /// Every observable but the RDF: how the set does without its slowest member.
    fn all_but_rdf(&mut self) -> Vec<&mut dyn Observable> {
        self.set(false)
    }

    fn set(&mut self, with_rdf: bool) -> Vec<&mut dyn Observable> {
        let mut all: Vec<&mut dyn Observable> = vec![
            &mut self.density,
            &mut self.thickness,
            &mut self.order,
            &mut self.fluctuations,
        ];
        if with_rdf {
            all.push(&mut self.rdf);
        }
        for msd in &mut self.msd {
            all.push(msd);
        }
        all.push(&mut self.dipole);
        all.push(&mut self.pn_angle);
        all.push(&mut self.water_layers);
        all.push(&mut self.water_diffusion);
        if let Some(log) = self.log.as_mut() {
            all.push(log);
        }
        all
    }

    /// The observables called `name` in [`NAMES`] (the MSD is three).
    fn named(&mut self, name: &str) -> Vec<&mut dyn Observable> {
        match name {
            "density" => vec![&mut self.density],
            "thickness" => vec![&mut self.thickness],
            "order" => vec![&mut self.order],
            "fluctuations" => vec![&mut self.fluctuations],
            "rdf" => vec![&mut self.rdf],
            "msd" => self
                .msd
                .iter_mut()
                .map(|m| m as &mut dyn Observable)
                .collect(),
            "dipole" => vec![&mut self.dipole],
            "pn_angle" => vec![&mut self.pn_angle],
            "water_layers" => vec![&mut self.water_layers],
            "water_diffusion" => vec![&mut self.water_diffusion],
            _ => unreachable!("a name of NAMES"),
        }
    }

    fn conclude(&self) -> BenchResult<Value> {
        let to_json = |v: Result<Value, serde_json::Error>| v.map_err(|e| e.to_string());
        let msd = self
            .msd
            .iter()
            .map(|m| m.conclude().map_err(failed("msd")))
            .collect::<BenchResult<Vec<_>>>()?;
        let frames = self.log.as_ref().map(|log| {
            json!({
                "time_ps": log.time_ps,
                "centre_z_nm": log.centre_z_nm,
                "box_nm": log.box_nm,
                "leaflets": log.leaflets,
            })
        });
        Ok(json!({
            "density": to_json(serde_json::to_value(self.density.conclude().map_err(failed("density"))?))?,
            "thickness": to_json(serde_json::to_value(self.thickness.conclude().map_err(failed("thickness"))?))?,
            "order": to_json(serde_json::to_value(self.order.conclude().map_err(failed("order"))?))?,
            "fluctuations": to_json(serde_json::to_value(self.fluctuations.conclude().map_err(failed("fluctuations"))?))?,
            "rdf": to_json(serde_json::to_value(self.rdf.conclude().map_err(failed("rdf"))?))?,
            "msd": to_json(serde_json::to_value(msd))?,
            "dipole": to_json(serde_json::to_value(self.dipole.conclude().map_err(failed("dipole"))?))?,
            "pn_angle": to_json(serde_json::to_value(self.pn_angle.conclude().map_err(failed("pn_angle"))?))?,
            "water_layers": to_json(serde_json::to_value(self.water_layers.conclude().map_err(failed("water_layers"))?))?,
            "water_diffusion": to_json(serde_json::to_value(self.water_diffusion.conclude().map_err(failed("water_diffusion"))?))?,
            "frames": frames,
        }))
    }

    /// Concludes the observables called `name`, for the per-observable timing.
    fn conclude_named(&self, name: &str) -> BenchResult<()> {
        let done = match name {
            "density" => self.density.conclude().map(drop),
            "thickness" => self.thickness.conclude().map(drop),
            "order" => self.order.conclude().map(drop),
            "fluctuations" => self.fluctuations.conclude().map(drop),
            "rdf" => self.rdf.conclude().map(drop),
            "msd" => self.msd.iter().try_for_each(|m| m.conclude().map(drop)),
            "dipole" => self.dipole.conclude().map(drop),
            "pn_angle" => self.pn_angle.conclude().map(drop),
            "water_layers" => self.water_layers.conclude().map(drop),
            "water_diffusion" => self.water_diffusion.conclude().map(drop),
            _ => unreachable!("a name of NAMES"),
        };
        done.map_err(failed(name))
    }
}

/// CPU seconds of this process so far, all threads (user + system, from `/proc/self/stat` in
/// clock ticks of 10 ms: Linux's USER_HZ on x86-64); `None` elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Seconds spent reading, accumulating and concluding one pass, and the CPU time of the pass
/// (all threads; under a loaded machine it moves less than the wall time).
#[derive(Clone, Copy, Default)]
struct Timing {
    frames: usize,
    read_s: f64,
    accumulate_s: f64,
    conclude_s: f64,
    cpu_s: Option<f64>,
}

impl Timing {
    fn total_s(&self) -> f64 {
        self.read_s + self.accumulate_s + self.conclude_s
    }

    fn to_json(self) -> Value {
        let total = self.total_s();
        json!({
            "frames": self.frames,
            "read_s": self.read_s,
            "accumulate_s": self.accumulate_s,
            "conclude_s": self.conclude_s,
            "total_s": total,
            "frames_per_s": self.frames as f64 / total,
            "frames_per_s_without_reading": self.frames as f64 / (self.accumulate_s + self.conclude_s),
            "cpu_s": self.cpu_s,
        })
    }
}

/// One pass over the first `max_frames` frames of `dcd` into `observables`; the time of the
/// conclusion is added by the caller.
fn stream<'a>(
    system: &'a BilayerSystem,
    dcd: &Path,
    max_frames: usize,
    observables: Vec<&'a mut dyn Observable>,
) -> BenchResult<Timing> {
    let mut timing = Timing::default();
    let started = Instant::now();
    let mut reader = open(dcd, Format::Dcd).map_err(|e| format!("{}: {e}", dcd.display()))?;
    let mut frame = InputFrame::default();
    let box_fallback = system.structure().box_nm;
    let mut pass = Pass::new(system, observables).map_err(failed("prepare"))?;
    timing.read_s += started.elapsed().as_secs_f64();
    while timing.frames < max_frames {
        let started = Instant::now();
        let more = reader
            .read_next(&mut frame)
            .map_err(|e| format!("{}: {e}", dcd.display()))?;
        timing.read_s += started.elapsed().as_secs_f64();
        if !more {
            break;
        }
        let started = Instant::now();
        let box_nm = frame
            .box_nm
            .or(box_fallback)
            .ok_or("a frame without a box and a topology without CRYST1")?;
        pass.add_frame(&FrameInput {
            time_ps: frame.time_ps,
            positions_nm: PositionsNm::Flat(&frame.positions_nm),
            box_nm,
        })
        .map_err(failed("frame"))?;
        timing.accumulate_s += started.elapsed().as_secs_f64();
        timing.frames += 1;
    }
    Ok(timing)
}

fn run() -> BenchResult<()> {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut positional = Vec::new();
    let mut max_frames = usize::MAX;
    let mut per_observable = false;
    let mut repeat = 1usize;
    let mut frame_log = true;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--frames" => {
                max_frames = it
                    .next()
                    .and_then(|n| n.parse().ok())
                    .ok_or("--frames takes a number")?
            }
            "--per-observable" => per_observable = true,
            "--no-frame-log" => frame_log = false,
            "--repeat" => {
                repeat = it
                    .next()
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or("--repeat takes a positive number")?
            }
            _ => positional.push(arg.clone()),
        }
    }
    let [pdb_path, dcd_path, out_path] = positional.as_slice() else {
        return Err(
            "usage: peer_frames TOPOLOGY.pdb TRAJECTORY.dcd OUT.json [--frames N] \
             [--per-observable] [--repeat R] [--no-frame-log]"
                .into(),
        );
    };
    let dcd = Path::new(dcd_path);

    let started = Instant::now();
    let text = std::fs::read_to_string(pdb_path).map_err(|e| format!("{pdb_path}: {e}"))?;
    let pdb = PdbStructure::parse(&text).map_err(|e| format!("{pdb_path}: {e}"))?;
    let groups = Groups::resolve(&pdb, &dmpc_tip3p_groups()).map_err(failed("groups"))?;
    let ff = ForceField::charmm36_dmpc_tip3p();
    let md_system = build_system(&pdb, &ff, &BuildOptions::default())
        .map_err(|e| format!("CHARMM36 masses and charges: {e}"))?;
    let masses_amu = md_system.masses_amu.clone();
    let charges_e = md_system.charges_e.clone();
    drop(md_system);
    let lipid = groups.get("lipid").map_err(failed("groups"))?.to_vec();
    let system = BilayerSystem::new(pdb, &lipid, "P")
        .and_then(|s| s.with_masses(masses_amu.clone()))
        .and_then(|s| s.with_charges(charges_e.clone()))
        .map_err(failed("system"))?;
    let setup_s = started.elapsed().as_secs_f64();

    let mut runs = Vec::with_capacity(repeat);
    let mut results = Value::Null;
    for _ in 0..repeat {
        let mut observables = Observables::new(&groups, frame_log)?;
        let cpu_before = cpu_seconds();
        let mut timing = stream(&system, dcd, max_frames, observables.all())?;
        let started = Instant::now();
        results = observables.conclude()?;
        timing.conclude_s = started.elapsed().as_secs_f64();
        timing.cpu_s = cpu_seconds()
            .zip(cpu_before)
            .map(|(after, before)| after - before);
        eprintln!(
            "peer_frames: {} frames, {} atoms, {} threads: read {:.3} s, accumulate {:.3} s, \
             conclude {:.3} s: {:.2} frames/s",
            timing.frames,
            system.n_atoms(),
            rayon::current_num_threads(),
            timing.read_s,
            timing.accumulate_s,
            timing.conclude_s,
            timing.frames as f64 / timing.total_s()
        );
        runs.push(timing);
    }
    // The run of median total time stands for the pass.
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&a, &b| runs[a].total_s().total_cmp(&runs[b].total_s()));
    let timing = runs[order[runs.len() / 2]];

    let mut alone = serde_json::Map::new();
    let mut without_rdf = Value::Null;
    if per_observable {
        let mut runs = Vec::with_capacity(repeat);
        for _ in 0..repeat {
            let mut fresh = Observables::new(&groups, frame_log)?;
            let cpu_before = cpu_seconds();
            let mut t = stream(&system, dcd, max_frames, fresh.all_but_rdf())?;
            t.cpu_s = cpu_seconds()
                .zip(cpu_before)
                .map(|(after, before)| after - before);
            runs.push(t);
        }
        runs.sort_by(|a, b| a.total_s().total_cmp(&b.total_s()));
        let t = runs[runs.len() / 2];
        eprintln!(
            "  every observable but the RDF: {:.2} frames/s",
            t.frames as f64 / t.total_s()
        );
        without_rdf = t.to_json();
        for name in NAMES {
            let mut fresh = Observables::new(&groups, frame_log)?;
            let mut t = stream(&system, dcd, max_frames, fresh.named(name))?;
            let started = Instant::now();
            fresh.conclude_named(name)?;
            t.conclude_s = started.elapsed().as_secs_f64();
            eprintln!(
                "  {name:>15}: accumulate {:.3} s, conclude {:.3} s (read {:.3} s)",
                t.accumulate_s, t.conclude_s, t.read_s
            );
            alone.insert(name.to_string(), t.to_json());
        }
    }

    let lipids = system.lipids();
    let out = json!({
        "bench": "peer_frames",
        "topology": pdb_path,
        "trajectory": dcd_path,
        "atoms": system.n_atoms(),
        "lipids": lipids.len(),
        "threads": rayon::current_num_threads(),
        "parameters": {
            "profile_bin_nm": PROFILE_BIN_NM,
            "height_bin_nm": HEIGHT_BIN_NM,
            "rdf_bin_nm": RDF_BIN_NM,
            "rdf_max_nm": RDF_MAX_NM,
            "pn_bin_nm": PN_BIN_NM,
            "msd_window_ps": [MSD_WINDOW_PS.0, MSD_WINDOW_PS.1],
            "layer_max_lag_frames": LAYER_MAX_LAG_FRAMES,
            "layer_origin_stride_frames": LAYER_ORIGIN_STRIDE,
            "layer_window_ps": [LAYER_WINDOW_PS.0, LAYER_WINDOW_PS.1],
            "temperature_k": TEMPERATURE_K,
            "density_groups": DENSITY_GROUPS,
            "msd_groups": MSD_GROUPS,
        },
        "setup_s": setup_s,
        "timing": timing.to_json(),
        "timing_runs": runs.iter().map(|t| t.to_json()).collect::<Vec<_>>(),
        "per_observable": alone,
        "timing_without_rdf": without_rdf,
        "lipid_headgroup_atoms": lipids.iter().map(|l| l.headgroup_atom).collect::<Vec<_>>(),
        "groups": groups.iter().map(|g| (g.name.clone(), json!(g.atoms))).collect::<serde_json::Map<_, _>>(),
        "masses_amu": masses_amu,
        "charges_e": charges_e,
        "atomic_numbers": system.atomic_numbers(),
        "results": results,
    });
    let text = serde_json::to_string(&out).map_err(|e| e.to_string())?;
    std::fs::write(out_path, text).map_err(|e| format!("{out_path}: {e}"))?;
    eprintln!("peer_frames: wrote {out_path}");
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("peer_frames: {e}");
        std::process::exit(1);
    }
}
