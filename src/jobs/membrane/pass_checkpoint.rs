//! membrane.analyze's checkpoint: every observable set of the sources done and of the one in
//! progress with the last frame it read, saved on a wall-clock interval. A resumed analysis
//! takes the finished sets as they are and goes on with the current one after its last frame
//! (the frames before it are read again, not analysed), so it ends with the results of an
//! uninterrupted pass, to the bit.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::observables::ObservableSet;
use crate::jobs::checkpoint;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;

const STAGE: &str = "analysis";

/// The source in progress.
#[derive(Serialize, Deserialize)]
pub struct Partial {
    /// The index of the last frame of the trajectory its set has read.
    pub last_frame: usize,
    pub set: Value,
}

#[derive(Serialize, Deserialize, Default)]
struct Saved {
    /// The sets of the sources done, in order.
    finished: Vec<Value>,
    current: Option<Partial>,
}

#[derive(Serialize)]
struct Written<'a> {
    finished: &'a [Value],
    current: Option<Partial>,
}

/// Where a source's pass starts.
pub enum Start {
    Fresh,
    /// Its whole pass, from the checkpoint.
    Finished(ObservableSet),
    /// Its pass up to a frame.
    After(usize, ObservableSet),
}

fn unreadable(e: serde_json::Error) -> JobError {
    JobError::Failed(format!(
        "the checkpoint's observable sets cannot be read ({e}); delete the job and submit it again"
    ))
}

/// The checkpoints of one analysis.
pub struct PassCheckpoints<'a> {
    ctx: &'a JobContext,
    spec: &'a Value,
    every: Duration,
    last: Instant,
    finished: Vec<Value>,
    current: Option<Partial>,
    /// Where the analysis resumed: (source, frame), for the summary.
    pub resumed_at: Option<(usize, Option<usize>)>,
}

impl<'a> PassCheckpoints<'a> {
    /// The job's checkpoint of this spec, if any.
    pub fn load(ctx: &'a JobContext, spec: &'a Value, every_s: f64) -> Result<Self, JobError> {
        let saved: Saved = checkpoint::load(ctx, spec, STAGE)?.unwrap_or_default();
        let resumed_at = (!saved.finished.is_empty() || saved.current.is_some()).then(|| {
            (
                saved.finished.len(),
                saved.current.as_ref().map(|c| c.last_frame),
            )
        });
        Ok(Self {
            ctx,
            spec,
            every: Duration::from_secs_f64(every_s),
            last: Instant::now(),
            finished: saved.finished,
            current: saved.current,
            resumed_at,
        })
    }

    /// Where source `index` starts.
    pub fn start(&mut self, index: usize) -> Result<Start, JobError> {
        if let Some(set) = self.finished.get(index) {
            return Ok(Start::Finished(
                serde_json::from_value(set.clone()).map_err(unreadable)?,
            ));
        }
        match self.current.take() {
            Some(p) if index == self.finished.len() => Ok(Start::After(
                p.last_frame,
                serde_json::from_value(p.set).map_err(unreadable)?,
            )),
            _ => Ok(Start::Fresh),
        }
    }

    /// After frame `last_frame` of the source in progress: a checkpoint when the interval has
    /// passed.
    pub fn after_frame(&mut self, set: &ObservableSet, last_frame: usize) -> Result<(), JobError> {
        if self.last.elapsed() < self.every {
            return Ok(());
        }
        let current = Partial {
            last_frame,
            set: serde_json::to_value(set).map_err(|e| JobError::Failed(e.to_string()))?,
        };
        checkpoint::save(
            self.ctx,
            self.spec,
            STAGE,
            &Written {
                finished: &self.finished,
                current: Some(current),
            },
        )?;
        self.last = Instant::now();
        Ok(())
    }

    /// The source in progress is done: its set goes into every later checkpoint.
    pub fn finish_source(&mut self, index: usize, set: &ObservableSet) -> Result<(), JobError> {
        if index == self.finished.len() {
            self.finished
                .push(serde_json::to_value(set).map_err(|e| JobError::Failed(e.to_string()))?);
        }
        Ok(())
    }
}
