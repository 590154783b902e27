//! md.run's on-the-fly membrane observables (`observables`): every `interval_ps` the run's
//! positions, every atom whatever the trajectory stores, feed membrane.analyze's observable
//! set ([`ObservableSet`]); its accumulators go into each checkpoint, so a resumed run goes on
//! with them, and at the end the run writes the plots, CSVs and thesis comparison that
//! membrane.analyze writes for a source, and `observables.json` with every result.

use md::integrator::Dynamics;
use membrane::{AnalysisError, BilayerSystem, FrameInput};
use serde_json::{Value, json};

use super::load::Loaded;
use super::run::OnTheFlySpec;
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::jobs::membrane::analyze::{SourceResults, substrate_summary};
use crate::jobs::membrane::observables::{ObservableSet, Topology};
use crate::jobs::membrane::plots;

/// The file with every observable's full result.
pub const OBSERVABLES: &str = "observables.json";

fn failed(e: AnalysisError) -> JobError {
    JobError::Failed(format!("observables: {e}"))
}

/// The observable set of a run and the system it was resolved against.
pub struct OnTheFly {
    system: BilayerSystem,
    set: ObservableSet,
}

impl OnTheFly {
    /// The set of `spec` for the run's structure, with the engine's own masses and charges;
    /// `checkpointed` is the set a checkpoint saved (None: a fresh set).
    pub fn new(
        loaded: &Loaded,
        spec: &OnTheFlySpec,
        checkpointed: Option<Value>,
    ) -> Result<Self, JobError> {
        let topology = Topology {
            pdb: &loaded.pdb,
            masses_amu: Some(loaded.system.masses_amu.clone()),
            charges_e: Some(loaded.system.charges_e.clone()),
            every_atom: true,
        };
        let (system, fresh) =
            ObservableSet::new(topology, &spec.parameters, false).map_err(failed)?;
        let (system, set) = match checkpointed {
            Some(saved) => serde_json::from_value::<ObservableSet>(saved)
                .map_err(|e| {
                    JobError::Failed(format!(
                        "observables: the checkpoint's accumulators cannot be read ({e})"
                    ))
                })?
                .restored(system),
            None => (system, fresh),
        };
        Ok(Self { system, set })
    }

    /// Feeds the run's current positions in its current box (a barostat changes it).
    pub fn observe(&mut self, dynamics: &Dynamics) -> Result<(), JobError> {
        let time_ps = dynamics.state.step as f64 * dynamics.settings.dt_ps;
        let frame = FrameInput::new(time_ps, &dynamics.state.positions_nm, dynamics.box_nm());
        self.set.add_frame(&self.system, &frame).map_err(failed)
    }

    /// Every accumulator, for the checkpoint.
    pub fn checkpoint(&self) -> Result<Value, JobError> {
        serde_json::to_value(&self.set)
            .map_err(|e| JobError::Failed(format!("observables: checkpoint: {e}")))
    }

    /// Concludes every observable, writes its artifacts and returns the summary's entry.
    pub fn conclude(self, ctx: &mut JobContext, structure: &str) -> Result<Value, JobError> {
        let observed = self.set.conclude().map_err(failed)?;
        let results = [SourceResults {
            label: "this run".into(),
            origin: format!("job {} (on the fly)", ctx.job_id()),
            structure: structure.into(),
            stored_atoms: None,
            observed,
            pressure: None,
            skipped: self.set.skipped,
        }];
        plots::write_all(ctx, &results)?;
        let comparison = plots::thesis_comparison(ctx, &results)?;
        let r = &results[0];
        output::json(ctx, OBSERVABLES, &json!({"results": r}))?;
        Ok(json!({
            "file": OBSERVABLES,
            "frames": r.observed.frames,
            "span_ps": r.observed.span_ps,
            "thickness_nm": r.observed.thickness.as_ref().map(|t| &t.thickness_nm),
            "area_per_lipid_nm2": r.observed.thickness.as_ref().map(|t| t.area_per_lipid_nm2),
            "profile_frame": r.observed.profile_frame,
            "substrate": r.observed.substrate.as_ref().map(|s| substrate_summary(s, &r.observed.profile_frame)),
            "skipped": r.skipped,
            "thesis_comparison": comparison,
        }))
    }
}
