//! The SQLite job store.
//!
//! One writer connection behind a mutex and a small pool of read connections, all in WAL mode,
//! so readers (the API) never wait for writers (the worker pool) and the other way round.
//! Every method blocks: call them from worker threads or `tokio::task::spawn_blocking`, never on
//! the async executor directly.

pub mod files;
pub mod lock;
pub mod structures;
pub mod trajectories;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::Context;
use rusqlite::{Connection, OptionalExtension, Row, TransactionBehavior, params};
use rusqlite_migration::{M, Migrations};

/// The numbered migrations, applied in order at start.
fn migrations() -> Migrations<'static> {
    Migrations::new(vec![
        M::up(include_str!("../../migrations/0001_jobs.sql")),
        M::up(include_str!("../../migrations/0002_structures.sql")),
        M::up(include_str!("../../migrations/0003_job_rate.sql")),
        M::up(include_str!("../../migrations/0004_trajectories.sql")),
        M::up(include_str!("../../migrations/0005_cell_trajectories.sql")),
    ])
}

/// Whether a database error means the disk (or the database's quota) is full.
pub fn is_storage_full(err: &rusqlite::Error) -> bool {
    err.sqlite_error_code() == Some(rusqlite::ErrorCode::DiskFull)
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl Status {
    pub const ALL: [Status; 5] = [
        Status::Queued,
        Status::Running,
        Status::Succeeded,
        Status::Failed,
        Status::Cancelled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Status::Queued => "queued",
            Status::Running => "running",
            Status::Succeeded => "succeeded",
            Status::Failed => "failed",
            Status::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<Status> {
        Status::ALL.into_iter().find(|st| st.as_str() == s)
    }

    pub fn is_finished(self) -> bool {
        matches!(self, Status::Succeeded | Status::Failed | Status::Cancelled)
    }
}

/// One row of `jobs`.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    pub id: String,
    pub kind: String,
    pub spec: serde_json::Value,
    pub status: Status,
    pub progress: f64,
    pub eta_s: Option<f64>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<String>,
    pub summary: Option<serde_json::Value>,
    pub cancel_requested: bool,
    /// The throughput last reported (kept when the job ends).
    pub rate: Option<Rate>,
}

/// A throughput a job reports beside its progress, `value` in `unit`, a unit the kind names
/// (md.run: `ns/day`, simulated nanoseconds per wall-clock day).
#[derive(Debug, Clone, PartialEq)]
pub struct Rate {
    pub value: f64,
    pub unit: String,
}

/// What a running job last reported: the fraction done (0..1), the estimated seconds left and
/// its throughput.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Progress {
    pub fraction: f64,
    pub eta_s: Option<f64>,
    pub rate: Option<Rate>,
}

/// One row of `artifacts`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArtifactRecord {
    pub job_id: String,
    pub name: String,
    pub content_type: String,
    pub bytes: u64,
    /// File name relative to the job directory.
    pub file: String,
}

/// Filter and page of a job listing.
#[derive(Debug, Clone, Default)]
pub struct JobQuery {
    pub kind: Option<String>,
    pub status: Option<Status>,
    pub limit: u32,
    pub offset: u64,
}

/// What happened to jobs left behind by a previous server process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recovery {
    pub requeued: usize,
    pub cancelled: usize,
}

pub struct Store {
    path: PathBuf,
    writer: Mutex<Connection>,
    readers: Mutex<Vec<Connection>>,
}

const JOB_COLUMNS: &str = "id, kind, spec, status, progress, eta_s, created_at, started_at, \
                           finished_at, error, summary, cancel_requested, rate, rate_unit";

fn job_from_row(row: &Row<'_>) -> rusqlite::Result<JobRecord> {
    let spec: String = row.get(2)?;
    let status: String = row.get(3)?;
    let summary: Option<String> = row.get(10)?;
    Ok(JobRecord {
        id: row.get(0)?,
        kind: row.get(1)?,
        spec: serde_json::from_str(&spec).unwrap_or(serde_json::Value::Null),
        status: Status::parse(&status).unwrap_or(Status::Failed),
        progress: row.get(4)?,
        eta_s: row.get(5)?,
        created_at: row.get(6)?,
        started_at: row.get(7)?,
        finished_at: row.get(8)?,
        error: row.get(9)?,
        summary: summary.and_then(|s| serde_json::from_str(&s).ok()),
        cancel_requested: row.get::<_, i64>(11)? != 0,
        rate: match (row.get(12)?, row.get(13)?) {
            (Some(value), Some(unit)) => Some(Rate { value, unit }),
            _ => None,
        },
    })
}

/// The `rate` and `rate_unit` columns of a rate.
fn rate_columns(rate: Option<&Rate>) -> (Option<f64>, Option<&str>) {
    (rate.map(|r| r.value), rate.map(|r| r.unit.as_str()))
}

fn artifact_from_row(row: &Row<'_>) -> rusqlite::Result<ArtifactRecord> {
    Ok(ArtifactRecord {
        job_id: row.get(0)?,
        name: row.get(1)?,
        content_type: row.get(2)?,
        bytes: row.get::<_, i64>(3)? as u64,
        file: row.get(4)?,
    })
}

fn configure(conn: &Connection) -> rusqlite::Result<()> {
    conn.busy_timeout(std::time::Duration::from_secs(10))?;
    conn.pragma_update(None, "journal_mode", "WAL")?;
    conn.pragma_update(None, "synchronous", "NORMAL")?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    Ok(())
}

impl Store {
    /// Opens (creating if needed) `<data>/cpdmd.sqlite` and applies the migrations.
    pub fn open(data_dir: &Path) -> anyhow::Result<Store> {
        std::fs::create_dir_all(data_dir)
            .with_context(|| format!("creating data directory {}", data_dir.display()))?;
        let path = data_dir.join("cpdmd.sqlite");
        let mut conn = Connection::open(&path)
            .with_context(|| format!("opening database {}", path.display()))?;
        configure(&conn)?;
        migrations()
            .to_latest(&mut conn)
            .context("applying database migrations")?;
        Ok(Store {
            path,
            writer: Mutex::new(conn),
            readers: Mutex::new(Vec::new()),
        })
    }

    fn write<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> rusqlite::Result<T> {
        let mut conn = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut conn)
    }

    fn read<T>(&self, f: impl FnOnce(&Connection) -> rusqlite::Result<T>) -> rusqlite::Result<T> {
        let pooled = self.readers.lock().unwrap_or_else(|e| e.into_inner()).pop();
        let conn = match pooled {
            Some(c) => c,
            None => {
                let c = Connection::open(&self.path)?;
                configure(&c)?;
                c.pragma_update(None, "query_only", "ON")?;
                c
            }
        };
        let result = f(&conn);
        let mut pool = self.readers.lock().unwrap_or_else(|e| e.into_inner());
        if pool.len() < 8 {
            pool.push(conn);
        }
        result
    }

    pub fn insert_job(
        &self,
        id: &str,
        kind: &str,
        spec: &serde_json::Value,
    ) -> rusqlite::Result<JobRecord> {
        let now = now_ms();
        let spec_text = spec.to_string();
        self.write(|c| {
            c.execute(
                "INSERT INTO jobs (id, kind, spec, status, created_at) VALUES (?1, ?2, ?3, 'queued', ?4)",
                params![id, kind, spec_text, now],
            )
        })?;
        Ok(JobRecord {
            id: id.to_string(),
            kind: kind.to_string(),
            spec: spec.clone(),
            status: Status::Queued,
            progress: 0.0,
            eta_s: None,
            created_at: now,
            started_at: None,
            finished_at: None,
            error: None,
            summary: None,
            cancel_requested: false,
            rate: None,
        })
    }

    pub fn get_job(&self, id: &str) -> rusqlite::Result<Option<JobRecord>> {
        self.read(|c| {
            c.query_row(
                &format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"),
                [id],
                job_from_row,
            )
            .optional()
        })
    }

    /// Jobs matching the filter, newest first, and the total number matching.
    pub fn list_jobs(&self, q: &JobQuery) -> rusqlite::Result<(Vec<JobRecord>, u64)> {
        let status = q.status.map(Status::as_str);
        self.read(|c| {
            let filter = "(?1 IS NULL OR kind = ?1) AND (?2 IS NULL OR status = ?2)";
            let total: i64 = c.query_row(
                &format!("SELECT COUNT(*) FROM jobs WHERE {filter}"),
                params![q.kind, status],
                |r| r.get(0),
            )?;
            let mut stmt = c.prepare_cached(&format!(
                "SELECT {JOB_COLUMNS} FROM jobs WHERE {filter} ORDER BY seq DESC LIMIT ?3 OFFSET ?4"
            ))?;
            let items = stmt
                .query_map(
                    params![q.kind, status, q.limit, q.offset as i64],
                    job_from_row,
                )?
                .collect::<rusqlite::Result<Vec<_>>>()?;
            Ok((items, total as u64))
        })
    }

    /// Number of queued and running jobs.
    pub fn counts(&self) -> rusqlite::Result<(u64, u64)> {
        self.read(|c| {
            c.query_row(
                "SELECT COALESCE(SUM(status = 'queued'), 0), COALESCE(SUM(status = 'running'), 0) FROM jobs",
                [],
                |r| Ok((r.get::<_, i64>(0)? as u64, r.get::<_, i64>(1)? as u64)),
            )
        })
    }

    /// Takes the oldest queued job and marks it running, in one immediate transaction: the job
    /// is claimed exactly when the commit succeeds. (An autocommit `UPDATE ... RETURNING` hands
    /// out its row before its commit, so on a full disk the same job was handed out again and
    /// again while the database kept it queued.)
    pub fn claim_next(&self) -> rusqlite::Result<Option<JobRecord>> {
        let now = now_ms();
        self.write(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let job = tx
                .query_row(
                    &format!(
                        "UPDATE jobs SET status = 'running', started_at = ?1, eta_s = NULL, \
                         rate = NULL, rate_unit = NULL \
                         WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1) \
                         RETURNING {JOB_COLUMNS}"
                    ),
                    [now],
                    job_from_row,
                )
                .optional()?;
            tx.commit()?;
            Ok(job)
        })
    }

    /// Puts a cancelled or failed job back in the queue to continue from its checkpoint, with
    /// `spec` as its new spec (the caller has validated it). False when the job is not
    /// cancelled or failed (any more).
    pub fn requeue_stopped(&self, id: &str, spec: &serde_json::Value) -> rusqlite::Result<bool> {
        let spec_text = spec.to_string();
        self.write(|c| {
            let n = c.execute(
                "UPDATE jobs SET status = 'queued', spec = ?2, error = NULL, summary = NULL, \
                 finished_at = NULL, eta_s = NULL, rate = NULL, rate_unit = NULL, \
                 cancel_requested = 0 \
                 WHERE id = ?1 AND status IN ('cancelled', 'failed')",
                params![id, spec_text],
            )?;
            Ok(n == 1)
        })
    }

    /// Writes the progress of running jobs in one transaction.
    pub fn update_progress(&self, updates: &[(String, Progress)]) -> rusqlite::Result<()> {
        if updates.is_empty() {
            return Ok(());
        }
        self.write(|c| {
            let tx = c.transaction()?;
            {
                let mut stmt = tx.prepare_cached(
                    "UPDATE jobs SET progress = ?2, eta_s = ?3, rate = ?4, rate_unit = ?5 \
                     WHERE id = ?1 AND status = 'running'",
                )?;
                for (id, p) in updates {
                    let (rate, unit) = rate_columns(p.rate.as_ref());
                    stmt.execute(params![id, p.fraction, p.eta_s, rate, unit])?;
                }
            }
            tx.commit()
        })
    }

    /// Records the end of a running job with the throughput it last reported (kept in the
    /// record; `None` when it reported none).
    pub fn finish_job(
        &self,
        id: &str,
        status: Status,
        summary: Option<&serde_json::Value>,
        error: Option<&str>,
        rate: Option<&Rate>,
    ) -> rusqlite::Result<bool> {
        let now = now_ms();
        let summary = summary.map(|s| s.to_string());
        let progress_done = status == Status::Succeeded;
        let (rate, unit) = rate_columns(rate);
        self.write(|c| {
            let n = c.execute(
                "UPDATE jobs SET status = ?2, summary = ?3, error = ?4, finished_at = ?5, eta_s = NULL, \
                 progress = CASE WHEN ?6 THEN 1.0 ELSE progress END, rate = ?7, rate_unit = ?8 \
                 WHERE id = ?1 AND status = 'running'",
                params![id, status.as_str(), summary, error, now, progress_done, rate, unit],
            )?;
            Ok(n == 1)
        })
    }

    /// Cancels a queued job; false when it was not queued (any more).
    pub fn cancel_queued(&self, id: &str) -> rusqlite::Result<bool> {
        let now = now_ms();
        self.write(|c| {
            let n = c.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ?2, cancel_requested = 1 \
                 WHERE id = ?1 AND status = 'queued'",
                params![id, now],
            )?;
            Ok(n == 1)
        })
    }

    /// Remembers that a running job should stop (survives a restart).
    pub fn mark_cancel_requested(&self, id: &str) -> rusqlite::Result<bool> {
        self.write(|c| {
            let n = c.execute(
                "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1 AND status = 'running'",
                [id],
            )?;
            Ok(n == 1)
        })
    }

    /// Deletes a finished job and its artifact rows; false when it is not finished or absent.
    pub fn delete_finished(&self, id: &str) -> rusqlite::Result<bool> {
        self.write(|c| {
            let n = c.execute(
                "DELETE FROM jobs WHERE id = ?1 AND status IN ('succeeded', 'failed', 'cancelled')",
                [id],
            )?;
            Ok(n == 1)
        })
    }

    /// At start: jobs left running by a killed server go back to the queue (or to cancelled when
    /// a cancel had been requested).
    pub fn recover_interrupted(&self) -> rusqlite::Result<Recovery> {
        let now = now_ms();
        self.write(|c| {
            let tx = c.transaction()?;
            let cancelled = tx.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ?1, eta_s = NULL \
                 WHERE status = 'running' AND cancel_requested = 1",
                [now],
            )?;
            let requeued = tx.execute(
                "UPDATE jobs SET status = 'queued', eta_s = NULL, rate = NULL, rate_unit = NULL \
                 WHERE status = 'running'",
                [],
            )?;
            tx.commit()?;
            Ok(Recovery {
                requeued,
                cancelled,
            })
        })
    }

    pub fn put_artifact(
        &self,
        job_id: &str,
        name: &str,
        content_type: &str,
        bytes: u64,
        file: &str,
    ) -> rusqlite::Result<()> {
        let now = now_ms();
        self.write(|c| {
            c.execute(
                "INSERT INTO artifacts (job_id, name, content_type, bytes, file, created_at) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6) \
                 ON CONFLICT (job_id, name) DO UPDATE SET content_type = excluded.content_type, \
                 bytes = excluded.bytes, file = excluded.file, created_at = excluded.created_at",
                params![job_id, name, content_type, bytes as i64, file, now],
            )?;
            Ok(())
        })
    }

    pub fn list_artifacts(&self, job_id: &str) -> rusqlite::Result<Vec<ArtifactRecord>> {
        self.read(|c| {
            let mut stmt = c.prepare_cached(
                "SELECT job_id, name, content_type, bytes, file FROM artifacts WHERE job_id = ?1 ORDER BY name",
            )?;
            stmt.query_map([job_id], artifact_from_row)?.collect()
        })
    }

    pub fn get_artifact(
        &self,
        job_id: &str,
        name: &str,
    ) -> rusqlite::Result<Option<ArtifactRecord>> {
        self.read(|c| {
            c.query_row(
                "SELECT job_id, name, content_type, bytes, file FROM artifacts WHERE job_id = ?1 AND name = ?2",
                [job_id, name],
                artifact_from_row,
            )
            .optional()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn store() -> (tempfile::TempDir, Store) {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        (dir, store)
    }

    #[test]
    fn migrations_are_valid() {
        migrations().validate().unwrap();
    }

    #[test]
    fn lifecycle() {
        let (_dir, s) = store();
        let spec = json!({"kind": "k", "x": 1});
        s.insert_job("a", "k", &spec).unwrap();
        s.insert_job("b", "k", &spec).unwrap();
        assert_eq!(s.counts().unwrap(), (2, 0));
        let a = s.claim_next().unwrap().unwrap();
        assert_eq!((a.id.as_str(), a.status), ("a", Status::Running));
        assert!(a.started_at.is_some());
        let rate = Rate {
            value: 1.84,
            unit: "ns/day".into(),
        };
        let progress = Progress {
            fraction: 0.5,
            eta_s: Some(3.0),
            rate: Some(rate.clone()),
        };
        s.update_progress(&[("a".into(), progress)]).unwrap();
        let a = s.get_job("a").unwrap().unwrap();
        assert_eq!((a.progress, a.eta_s), (0.5, Some(3.0)));
        assert_eq!(a.rate.as_ref(), Some(&rate));
        assert!(
            !s.delete_finished("a").unwrap(),
            "running jobs are not deleted"
        );
        s.put_artifact("a", "x.svg", "image/svg+xml", 10, "x.svg")
            .unwrap();
        s.put_artifact("a", "x.svg", "image/svg+xml", 12, "x.svg")
            .unwrap();
        assert_eq!(s.list_artifacts("a").unwrap().len(), 1);
        assert_eq!(s.get_artifact("a", "x.svg").unwrap().unwrap().bytes, 12);
        assert!(s.get_artifact("a", "../x.svg").unwrap().is_none());
        let final_rate = Rate { value: 1.9, ..rate };
        assert!(
            s.finish_job(
                "a",
                Status::Succeeded,
                Some(&json!({"t": 1})),
                None,
                Some(&final_rate)
            )
            .unwrap()
        );
        let a = s.get_job("a").unwrap().unwrap();
        assert_eq!(a.status, Status::Succeeded);
        assert_eq!(a.progress, 1.0);
        assert_eq!(a.summary, Some(json!({"t": 1})));
        assert_eq!(a.rate, Some(final_rate), "the last rate is kept");
        assert!(s.cancel_queued("b").unwrap());
        assert!(!s.cancel_queued("b").unwrap());
        assert!(s.delete_finished("a").unwrap());
        assert!(
            s.list_artifacts("a").unwrap().is_empty(),
            "artifacts cascade"
        );
        assert!(s.get_job("a").unwrap().is_none());
    }

    #[test]
    fn listing_filters_and_pages() {
        let (_dir, s) = store();
        for i in 0..5 {
            let kind = if i % 2 == 0 { "even" } else { "odd" };
            s.insert_job(&format!("j{i}"), kind, &json!({})).unwrap();
        }
        let q = JobQuery {
            limit: 2,
            ..Default::default()
        };
        let (items, total) = s.list_jobs(&q).unwrap();
        assert_eq!(total, 5);
        assert_eq!(
            items.iter().map(|j| j.id.as_str()).collect::<Vec<_>>(),
            ["j4", "j3"]
        );
        let q = JobQuery {
            kind: Some("even".into()),
            limit: 10,
            offset: 1,
            ..Default::default()
        };
        let (items, total) = s.list_jobs(&q).unwrap();
        assert_eq!(total, 3);
        assert_eq!(
            items.iter().map(|j| j.id.as_str()).collect::<Vec<_>>(),
            ["j2", "j0"]
        );
        let q = JobQuery {
            status: Some(Status::Running),
            limit: 10,
            ..Default::default()
        };
        assert_eq!(s.list_jobs(&q).unwrap().1, 0);
    }

    #[test]
    fn recovery_requeues_running_jobs() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            s.insert_job("a", "k", &json!({})).unwrap();
            s.insert_job("b", "k", &json!({})).unwrap();
            s.claim_next().unwrap();
            s.claim_next().unwrap();
            s.mark_cancel_requested("b").unwrap();
        }
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(
            s.recover_interrupted().unwrap(),
            Recovery {
                requeued: 1,
                cancelled: 1
            }
        );
        assert_eq!(s.get_job("a").unwrap().unwrap().status, Status::Queued);
        assert_eq!(s.get_job("b").unwrap().unwrap().status, Status::Cancelled);
    }
}
