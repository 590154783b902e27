//! Jobs: the kind contract, the registry of kinds and presets, the run context and the worker pool.

pub mod artifacts;
pub mod checkpoint;
pub mod context;
pub mod cpd;
pub mod external;
pub mod fusion;
pub mod kind;
pub mod md;
pub mod membrane;
pub mod registry;
pub mod series;
pub mod spec;
pub mod trajectory;
pub mod worker;

use std::path::Path;
use std::sync::Arc;

use anyhow::Context as _;

use context::{JobContext, RunState};
use kind::{JobError, Limits};
use registry::{Registry, SpecError};

/// Cancels the job of `state` at the first SIGINT or SIGTERM (a thread of its own waits for
/// them; without signal support nothing cancels).
fn cancel_on_signal(state: Arc<RunState>) {
    std::thread::spawn(move || {
        let Ok(runtime) = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
        else {
            return;
        };
        let signalled = runtime.block_on(async {
            let Ok(mut terminate) =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            else {
                return false;
            };
            tokio::select! {
                r = tokio::signal::ctrl_c() => r.is_ok(),
                _ = terminate.recv() => true,
            }
        });
        if signalled {
            eprintln!(
                "cancelling: the job stops at its next check, writes what it has and keeps its \
                 checkpoint (run again into the same --out to resume)"
            );
            state.cancel();
        }
    });
}

/// Runs one job without a server (`cpdmd run`): validates `spec`, runs it on `pool` and writes
/// its artifacts into `out`. Progress goes to stderr. Returns the summary. Uploaded structures
/// the spec names (`{"upload": "<id>"}`) are looked up in `<data>/structures/`.
///
/// Running again with the same `out` resumes from the checkpoint the kind saved there. SIGINT
/// (Ctrl-C) or SIGTERM cancels the job as a server's cancel does: it stops at its next poll,
/// writes what it has (a run's series, trajectory and summary so far) and keeps its checkpoint.
pub fn run_local(
    registry: &Registry,
    limits: &Limits,
    spec: &serde_json::Value,
    out: &Path,
    data: &Path,
    pool: &rayon::ThreadPool,
) -> anyhow::Result<serde_json::Value> {
    for (path, id) in crate::store::structures::referenced_structures(spec) {
        if crate::store::structures::find_structure_file(data, &id).is_none() {
            anyhow::bail!(
                "invalid job spec: field `{path}`: no uploaded structure with id {id:?} in {} \
                 (set --data or CPDMD_DATA to the data directory it was uploaded to)",
                crate::store::structures::structures_dir(data).display()
            );
        }
    }
    let kind = match registry.validate(spec, limits) {
        Ok(kind) => kind,
        Err(SpecError::Invalid(e)) => {
            anyhow::bail!("invalid job spec: field `{}`: {}", e.path, e.reason)
        }
        Err(SpecError::Internal(msg)) => anyhow::bail!("{msg}"),
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let state = Arc::new(RunState::default());
    cancel_on_signal(state.clone());
    let mut ctx = JobContext::for_terminal("run", out.to_path_buf(), state)
        .with_data_dir(data.to_path_buf())
        .with_limits(*limits);
    eprintln!("running {} into {}", kind.name, out.display());
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        pool.install(|| (kind.run)(spec, &mut ctx))
    }));
    ctx.finish_terminal(matches!(result, Ok(Ok(_))));
    match result {
        Ok(Ok(summary)) => {
            let _ = std::fs::remove_file(out.join(context::CHECKPOINT_FILE));
            for name in ctx.artifacts() {
                eprintln!("  wrote {}", out.join(name).display());
            }
            Ok(summary)
        }
        Ok(Err(e)) => {
            // What the job computed before it stopped, and its artifacts, stay; running again
            // into the same directory resumes from its checkpoint.
            if let Some(partial) = ctx.take_partial_summary() {
                println!("{}", serde_json::to_string_pretty(&partial)?);
            }
            match e {
                JobError::Cancelled => anyhow::bail!("job cancelled"),
                JobError::Failed(msg) => anyhow::bail!("job failed: {msg}"),
            }
        }
        Err(panic) => anyhow::bail!("job panicked: {}", worker::panic_message(&panic)),
    }
}
