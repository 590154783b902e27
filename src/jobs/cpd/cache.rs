//! Equilibrated aggregates cached by (scene, cells or size, seed, equilibration time,
//! parameters), so that fusion jobs of the same aggregates do not equilibrate them again.
//! Server jobs share `<data>/cache/aggregates/`; `cpdmd run` keeps no cache.

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use cpd::integrator::IntegratorSettings;
use cpd::params::ModelParameters;
use cpd::scene::equilibrate;
use cpd::system::ParticleState;
use std::path::PathBuf;

/// Bumped whenever the builders or the integrator change what an equilibrated aggregate is.
const CACHE_VERSION: u32 = 1;

/// FNV-1a, stable across Rust versions (unlike `DefaultHasher`).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

fn cache_dir(ctx: &JobContext) -> Option<PathBuf> {
    (ctx.job_id() != "run").then(|| {
        ctx.dir()
            .parent()?
            .parent()
            .map(|data| data.join("cache").join("aggregates"))
    })?
}

/// What identifies an equilibrated aggregate.
pub struct AggregateKey<'a> {
    /// "sphere:<cells>" or "cylinder:<radius>x<length>".
    pub scene: String,
    pub seed: u64,
    pub time: f64,
    pub params: &'a ModelParameters,
    pub settings: &'a IntegratorSettings,
}

impl AggregateKey<'_> {
    fn file_name(&self) -> String {
        let text = format!(
            "v{CACHE_VERSION}|{}|{}|{:e}|{:?}|{:?}",
            self.scene, self.seed, self.time, self.params, self.settings
        );
        format!("{:016x}.json", fnv1a(text.as_bytes()))
    }
}

/// The equilibrated aggregate for `key`: from the cache, or built and equilibrated now.
pub fn equilibrated(
    ctx: &JobContext,
    key: AggregateKey,
    build: impl FnOnce() -> ParticleState,
) -> Result<ParticleState, JobError> {
    let path = cache_dir(ctx).map(|d| d.join(key.file_name()));
    if let Some(state) = path
        .as_ref()
        .and_then(|p| std::fs::read(p).ok())
        .and_then(|b| serde_json::from_slice(&b).ok())
    {
        return Ok(state);
    }
    let cancelled = || ctx.is_cancelled();
    let state = equilibrate(
        build(),
        *key.params,
        *key.settings,
        key.seed,
        key.time,
        &cancelled,
    )?;
    if let Some(path) = path {
        // A cache failure costs only time: the job goes on.
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        let temp = path.with_extension("tmp");
        if let Ok(bytes) = serde_json::to_vec(&state)
            && std::fs::write(&temp, bytes).is_ok()
        {
            let _ = std::fs::rename(&temp, &path);
        }
    }
    Ok(state)
}
