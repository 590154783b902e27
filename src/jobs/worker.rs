//! The worker pool: N worker threads take queued jobs from the store and run them, each on its
//! own rayon compute pool; a flusher thread writes progress to the store at most every 250 ms.
//!
//! Nothing here runs on the async executor. Queued jobs live in the database, so a restart
//! runs them too; jobs left `running` by a killed server are requeued at start.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use crate::jobs::context::{CHECKPOINT_FILE, JobContext, RunState};
use crate::jobs::kind::{JobError, Limits};
use crate::jobs::registry::Registry;
use crate::store::{JobRecord, Progress, Status, Store};

/// How often progress is written to the database.
pub const PROGRESS_FLUSH: Duration = Duration::from_millis(250);

/// Text of a panic payload.
pub fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Outcome of a cancel request for a job that is believed to be running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelOutcome {
    /// The running job was told to stop.
    Signalled,
    /// The job is not running in this process (it finished or was never claimed).
    NotRunning,
}

/// The queue shared by the API and the workers.
pub struct Queue {
    store: Arc<Store>,
    registry: Arc<Registry>,
    data_dir: PathBuf,
    /// The server's limits, handed to every running job.
    limits: Limits,
    /// Jobs running now. Claiming a job and registering it here happen under this lock, so a
    /// job that the database calls running is always found here.
    running: Mutex<HashMap<String, Arc<RunState>>>,
    wake: (Mutex<u64>, Condvar),
    shutdown: AtomicBool,
    /// The last failed write to the store, while writes fail (a full disk): the workers claim
    /// no job until a write succeeds again, and `/api/health` shows it.
    store_problem: Mutex<Option<String>>,
}

/// The wait before retrying a failed store write: 0.25 s, doubling up to 8 s.
struct Backoff(Duration);

impl Backoff {
    const FIRST: Duration = Duration::from_millis(250);
    const MAX: Duration = Duration::from_secs(8);

    fn new() -> Self {
        Backoff(Self::FIRST)
    }

    /// The wait now, doubling the next.
    fn next(&mut self) -> Duration {
        let wait = self.0;
        self.0 = (self.0 * 2).min(Self::MAX);
        wait
    }
}

impl Queue {
    pub fn new(
        store: Arc<Store>,
        registry: Arc<Registry>,
        data_dir: PathBuf,
        limits: Limits,
    ) -> Arc<Queue> {
        Arc::new(Queue {
            store,
            registry,
            data_dir,
            limits,
            running: Mutex::new(HashMap::new()),
            wake: (Mutex::new(0), Condvar::new()),
            shutdown: AtomicBool::new(false),
            store_problem: Mutex::new(None),
        })
    }

    /// `<data>/jobs/<id>`.
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.data_dir.join("jobs").join(id)
    }

    /// Wakes the idle workers (after a submit).
    pub fn notify(&self) {
        let (lock, cvar) = &self.wake;
        *lock.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        cvar.notify_all();
    }

    /// Tells a running job to stop. The job sees `ctx.is_cancelled()` and returns.
    pub fn cancel_running(&self, id: &str) -> CancelOutcome {
        let running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        match running.get(id) {
            Some(state) => {
                state.cancel();
                let _ = self.store.mark_cancel_requested(id);
                CancelOutcome::Signalled
            }
            None => CancelOutcome::NotRunning,
        }
    }

    /// Live progress, ETA and rate of a running job (fresher than the database).
    pub fn live_progress(&self, id: &str) -> Option<Progress> {
        let running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        running.get(id).map(|s| s.snapshot())
    }

    /// Why the store cannot be written now (the last write error), or None when it can.
    pub fn store_problem(&self) -> Option<String> {
        self.store_problem
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Remembers the outcome of a write to the store.
    fn note_store_write<T>(&self, result: &rusqlite::Result<T>) {
        let mut problem = self.store_problem.lock().unwrap_or_else(|e| e.into_inner());
        match result {
            Ok(_) => *problem = None,
            Err(e) => *problem = Some(format!("the job store cannot be written: {e}")),
        }
    }

    /// Stops claiming new jobs (running ones are left to finish or to be requeued at restart).
    pub fn shutdown(&self) {
        self.shutdown.store(true, Ordering::SeqCst);
        self.notify();
    }

    /// Starts `workers` worker threads, each with its own rayon pool of `threads` threads, and
    /// the progress flusher.
    ///
    /// One pool per worker, not one shared pool: in a shared pool a thread waiting for its own
    /// job's parallel loop steals the other job's tasks, so one job's progress (and its reaction
    /// to a cancel) gets tied to the other's. Separate pools oversubscribe the cores a little
    /// when all workers are busy and leave the scheduling to the OS.
    pub fn start(self: &Arc<Self>, workers: usize, threads: usize) -> anyhow::Result<()> {
        for i in 0..workers.max(1) {
            let compute = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.max(1))
                .thread_name(move |t| format!("cpdmd-compute-{i}-{t}"))
                .build()?;
            let queue = self.clone();
            std::thread::Builder::new()
                .name(format!("cpdmd-worker-{i}"))
                .spawn(move || queue.worker_loop(&compute))?;
        }
        let queue = self.clone();
        std::thread::Builder::new()
            .name("cpdmd-progress".into())
            .spawn(move || queue.flush_loop())?;
        Ok(())
    }

    fn claim(&self) -> rusqlite::Result<Option<(JobRecord, Arc<RunState>)>> {
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        let Some(job) = self.store.claim_next()? else {
            return Ok(None);
        };
        let state = Arc::new(RunState::default());
        if job.cancel_requested {
            state.cancel();
        }
        running.insert(job.id.clone(), state.clone());
        Ok(Some((job, state)))
    }

    fn worker_loop(&self, compute: &rayon::ThreadPool) {
        let mut retry = Backoff::new();
        while !self.shutdown.load(Ordering::SeqCst) {
            let generation = *self.wake.0.lock().unwrap_or_else(|e| e.into_inner());
            let claimed = self.claim();
            // An empty queue writes nothing, so only a claim or its failure tells whether the
            // store can be written.
            if !matches!(claimed, Ok(None)) {
                self.note_store_write(&claimed);
            }
            match claimed {
                Ok(Some((job, state))) => {
                    retry = Backoff::new();
                    self.run_job(job, state, compute)
                }
                Ok(None) => {
                    retry = Backoff::new();
                    let (lock, cvar) = &self.wake;
                    let guard = lock.lock().unwrap_or_else(|e| e.into_inner());
                    if *guard == generation {
                        let _ = cvar.wait_timeout(guard, Duration::from_secs(1));
                    }
                }
                Err(e) => {
                    // The queue pauses while the store cannot be written (a full disk): the
                    // claim was rolled back, so no job runs unrecorded.
                    let wait = retry.next();
                    tracing::error!("claiming a job failed, retrying in {wait:?}: {e}");
                    std::thread::sleep(wait);
                }
            }
        }
    }

    fn run_job(&self, job: JobRecord, state: Arc<RunState>, compute: &rayon::ThreadPool) {
        let id = job.id.clone();
        let dir = self.job_dir(&id);
        tracing::info!(job = %id, kind = %job.kind, "job started");
        let mut ctx = JobContext::for_store(&id, dir.clone(), state.clone(), self.store.clone())
            .with_limits(self.limits);
        let outcome: Result<serde_json::Value, JobError> = match self.registry.kind(&job.kind) {
            None => Err(JobError::Failed(format!(
                "job kind {} is not available in this build",
                job.kind
            ))),
            Some(kind) => match std::fs::create_dir_all(&dir) {
                Err(e) => Err(JobError::Failed(format!("creating {}: {e}", dir.display()))),
                Ok(()) if state.is_cancelled() => Err(JobError::Cancelled),
                Ok(()) => {
                    let run = kind.run;
                    match catch_unwind(AssertUnwindSafe(|| {
                        compute.install(|| run(&job.spec, &mut ctx))
                    })) {
                        Ok(result) => result,
                        Err(panic) => Err(JobError::Failed(format!(
                            "job panicked: {}",
                            panic_message(&panic)
                        ))),
                    }
                }
            },
        };
        let progress = state.progress();
        let (status, summary, error) = match outcome {
            Ok(summary) => (Status::Succeeded, Some(summary), None),
            Err(e) => {
                let (status, message) = match e {
                    JobError::Cancelled => (Status::Cancelled, None),
                    JobError::Failed(msg) => (Status::Failed, Some(msg)),
                };
                let checkpoint = dir.join(CHECKPOINT_FILE).is_file();
                let summary = stopped_summary(
                    ctx.take_partial_summary(),
                    status,
                    progress,
                    checkpoint,
                    message.as_deref(),
                );
                (status, Some(summary), message)
            }
        };
        let rate = state.rate();
        // The end is recorded before the checkpoint goes: a server killed in between resumes
        // the job from its checkpoint instead of losing it. A failed or cancelled job keeps its
        // checkpoint, so that `POST /api/jobs/{id}/resume` continues it.
        let mut retry = Backoff::new();
        loop {
            let recorded = self.store.finish_job(
                &id,
                status,
                summary.as_ref(),
                error.as_deref(),
                rate.as_ref(),
            );
            self.note_store_write(&recorded);
            match recorded {
                Ok(_) => break,
                Err(e) if !self.shutdown.load(Ordering::SeqCst) => {
                    let wait = retry.next();
                    tracing::warn!(
                        job = %id,
                        "recording the end of the job failed, retrying in {wait:?}: {e}"
                    );
                    std::thread::sleep(wait);
                }
                Err(e) => {
                    tracing::error!(
                        job = %id,
                        "recording the end of the job failed at shutdown; it resumes at the next start: {e}"
                    );
                    return;
                }
            }
        }
        if status == Status::Succeeded {
            let _ = std::fs::remove_file(dir.join(CHECKPOINT_FILE));
        }
        self.running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&id);
        tracing::info!(job = %id, status = status.as_str(), "job finished");
    }

    fn flush_loop(&self) {
        loop {
            std::thread::sleep(PROGRESS_FLUSH);
            let updates: Vec<(String, Progress)> = {
                let running = self.running.lock().unwrap_or_else(|e| e.into_inner());
                running
                    .iter()
                    .filter(|(_, s)| s.take_dirty())
                    .map(|(id, s)| (id.clone(), s.snapshot()))
                    .collect()
            };
            if updates.is_empty() {
                continue;
            }
            let written = self.store.update_progress(&updates);
            self.note_store_write(&written);
            if let Err(e) = written {
                tracing::warn!("writing progress failed: {e}");
            }
        }
    }
}

/// The summary of a job that stopped before its end: what it had computed (when the kind
/// reported it), under `stopped` why, how far it got, and whether it can be resumed from a
/// checkpoint (`POST /api/jobs/{id}/resume`). The artifacts it wrote stay.
fn stopped_summary(
    partial: Option<serde_json::Value>,
    status: Status,
    progress: f64,
    checkpoint: bool,
    message: Option<&str>,
) -> serde_json::Value {
    let mut summary = match partial {
        Some(serde_json::Value::Object(map)) => map,
        _ => serde_json::Map::new(),
    };
    summary.insert(
        "stopped".into(),
        serde_json::json!({
            "reason": status.as_str(),
            "message": message,
            "progress": progress,
            "resumable_from_checkpoint": checkpoint,
        }),
    );
    serde_json::Value::Object(summary)
}
