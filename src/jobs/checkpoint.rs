//! One typed checkpoint for every kind: a kind's restartable state, saved with the spec it
//! belongs to and the stage of the run it was taken in (`"run"`, or an equilibration before
//! it), in the job's `.checkpoint` (atomically, `JobContext::save_checkpoint`).
//!
//! Loading gives the state only for the same spec and stage: a job resumed with a changed spec
//! (a failed job's `POST /resume`) starts that spec from the beginning, and a checkpoint of
//! another stage is left to the code of that stage. A checkpoint of this spec and stage that
//! cannot be read fails the job with a clear error instead of silently starting over.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;

/// Bumped when the envelope changes.
const FORMAT: u32 = 1;

#[derive(Serialize)]
struct Written<'a, T> {
    format: u32,
    stage: &'a str,
    spec: &'a Value,
    state: &'a T,
}

#[derive(Deserialize)]
struct Read {
    format: u32,
    stage: String,
    spec: Value,
    state: Value,
}

fn unreadable(e: impl std::fmt::Display) -> JobError {
    JobError::Failed(format!(
        "the job's checkpoint cannot be read ({e}); delete the job and submit it again"
    ))
}

/// The bytes of a checkpoint of `state` taken in `stage` of a run of `spec`.
pub fn encode<T: Serialize>(spec: &Value, stage: &str, state: &T) -> Result<Vec<u8>, JobError> {
    serde_json::to_vec(&Written {
        format: FORMAT,
        stage,
        spec,
        state,
    })
    .map_err(|e| JobError::Failed(format!("checkpoint: {e}")))
}

/// Saves a checkpoint of `state` taken in `stage` of a run of `spec`.
pub fn save<T: Serialize>(
    ctx: &JobContext,
    spec: &Value,
    stage: &str,
    state: &T,
) -> Result<(), JobError> {
    Ok(ctx.save_checkpoint(&encode(spec, stage, state)?)?)
}

/// The state of the job's checkpoint when it was taken in `stage` of a run of `spec`.
pub fn load<T: DeserializeOwned>(
    ctx: &JobContext,
    spec: &Value,
    stage: &str,
) -> Result<Option<T>, JobError> {
    let Some(bytes) = ctx.load_checkpoint() else {
        return Ok(None);
    };
    let read: Read = serde_json::from_slice(&bytes).map_err(unreadable)?;
    if read.format != FORMAT {
        return Err(unreadable(format!(
            "format {} of another version; this one reads {FORMAT}",
            read.format
        )));
    }
    if read.spec != *spec || read.stage != stage {
        return Ok(None);
    }
    serde_json::from_value(read.state)
        .map(Some)
        .map_err(unreadable)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::context::RunState;
    use serde_json::json;
    use std::sync::Arc;

    #[test]
    fn a_checkpoint_is_read_back_only_for_its_spec_and_stage() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = JobContext::for_terminal("run", dir.path().into(), Arc::new(RunState::default()));
        let spec = json!({"kind": "k", "x": 1});
        assert_eq!(load::<Vec<u32>>(&ctx, &spec, "run").unwrap(), None);
        save(&ctx, &spec, "run", &vec![1u32, 2, 3]).unwrap();
        assert_eq!(
            load::<Vec<u32>>(&ctx, &spec, "run").unwrap(),
            Some(vec![1, 2, 3])
        );
        assert_eq!(
            load::<Vec<u32>>(&ctx, &spec, "equilibration").unwrap(),
            None
        );
        let changed = json!({"kind": "k", "x": 2});
        assert_eq!(load::<Vec<u32>>(&ctx, &changed, "run").unwrap(), None);
        let wrong = load::<String>(&ctx, &spec, "run").unwrap_err();
        assert!(wrong.to_string().contains("cannot be read"), "{wrong}");
        ctx.save_checkpoint(b"not json").unwrap();
        assert!(load::<Vec<u32>>(&ctx, &spec, "run").is_err());
    }
}
