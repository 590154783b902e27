//! The JSON shapes of the API (documented in openapi.json).

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::store::{ArtifactRecord, JobRecord, Rate, Status, now_ms};

#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl From<Status> for JobStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::Queued => JobStatus::Queued,
            Status::Running => JobStatus::Running,
            Status::Succeeded => JobStatus::Succeeded,
            Status::Failed => JobStatus::Failed,
            Status::Cancelled => JobStatus::Cancelled,
        }
    }
}

/// A job spec: an object with a `kind` and the fields of that kind (see the `spec.*` schemas
/// and `GET /api/kinds`).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"kind": "fusion.curve", "model": {"geometry": "spheres", "b": 1.0}, "tau": 1.0, "t_end": 3.0, "points": 50}))]
pub struct JobSpec {
    /// The job kind, e.g. `fusion.sweep`.
    pub kind: String,
}

/// A job as the API shows it.
#[derive(Debug, Serialize, ToSchema)]
pub struct JobView {
    pub id: String,
    pub kind: String,
    /// The spec as submitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub spec: Option<serde_json::Value>,
    pub status: JobStatus,
    /// Fraction done, 0..1.
    pub progress: f64,
    /// Estimated seconds left while running.
    pub eta_s: Option<f64>,
    /// The job's throughput as it last reported it, in a unit the kind names (md.run:
    /// simulated ns per wall-clock day since the run started or resumed); kept when the job
    /// ends, null for kinds that report none.
    pub rate: Option<RateView>,
    /// RFC 3339 UTC.
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// Seconds between start and end (or now, while running).
    pub elapsed_s: Option<f64>,
    /// What the job kind returned (succeeded jobs only).
    #[schema(value_type = Option<Object>)]
    pub summary: Option<serde_json::Value>,
    pub error: Option<String>,
    /// A cancel was requested and the job has not stopped yet.
    pub cancel_requested: bool,
    pub url: String,
    pub artifacts_url: String,
}

impl JobView {
    pub fn from_record(job: JobRecord) -> JobView {
        let elapsed_s = job.started_at.map(|s| {
            let end = job.finished_at.unwrap_or_else(now_ms);
            (end - s).max(0) as f64 / 1000.0
        });
        JobView {
            url: format!("/api/jobs/{}", job.id),
            artifacts_url: format!("/api/jobs/{}/artifacts", job.id),
            id: job.id,
            kind: job.kind,
            spec: Some(job.spec),
            status: job.status.into(),
            progress: job.progress,
            eta_s: job.eta_s,
            rate: job.rate.map(RateView::from),
            created_at: rfc3339(job.created_at),
            started_at: job.started_at.map(rfc3339),
            finished_at: job.finished_at.map(rfc3339),
            elapsed_s,
            summary: job.summary,
            error: job.error,
            cancel_requested: job.cancel_requested && !job.status.is_finished(),
        }
    }
}

/// A throughput: `value` in `unit`.
#[derive(Debug, Serialize, ToSchema, PartialEq)]
#[schema(example = json!({"value": 1.84, "unit": "ns/day"}))]
pub struct RateView {
    pub value: f64,
    /// E.g. `ns/day` (md.run).
    pub unit: String,
}

impl From<Rate> for RateView {
    fn from(r: Rate) -> Self {
        RateView {
            value: r.value,
            unit: r.unit,
        }
    }
}

/// A page of jobs, newest first.
#[derive(Debug, Serialize, ToSchema)]
pub struct JobPage {
    /// The jobs of this page (without `spec` and `summary`; fetch a job for those).
    pub items: Vec<JobView>,
    /// Number of jobs matching the filter.
    pub total: u64,
    pub limit: u32,
    pub offset: u64,
    /// Offset of the next page, if there is one.
    pub next_offset: Option<u64>,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobListParams {
    /// Page size, 1..=500 (default 50).
    pub limit: Option<u32>,
    /// Jobs to skip (default 0).
    pub offset: Option<u64>,
    /// Only jobs of this kind.
    pub kind: Option<String>,
    /// Only jobs in this status: queued, running, succeeded, failed or cancelled.
    pub status: Option<String>,
}

/// A file a job wrote.
#[derive(Debug, Serialize, ToSchema)]
pub struct ArtifactView {
    pub name: String,
    pub content_type: String,
    pub bytes: u64,
    pub url: String,
}

impl ArtifactView {
    pub fn from_record(a: ArtifactRecord) -> ArtifactView {
        ArtifactView {
            url: format!("/api/jobs/{}/artifacts/{}", a.job_id, a.name),
            name: a.name,
            content_type: a.content_type,
            bytes: a.bytes,
        }
    }
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ArtifactList {
    pub items: Vec<ArtifactView>,
}

/// A job kind and the JSON schema of its spec.
#[derive(Debug, Serialize, ToSchema)]
pub struct KindView {
    pub name: String,
    pub description: String,
    #[schema(value_type = Object)]
    pub schema: serde_json::Value,
    /// The artifacts a job of this kind writes.
    pub artifacts: Vec<ArtifactDocView>,
}

/// An artifact a kind writes, and when (null: every successful run; a job that stops early
/// writes those it got to).
#[derive(Debug, Serialize, ToSchema)]
pub struct ArtifactDocView {
    pub name: String,
    pub when: Option<String>,
}

/// A named spec, ready to POST to /api/jobs.
#[derive(Debug, Serialize, ToSchema)]
pub struct PresetView {
    pub name: String,
    pub kind: String,
    pub description: String,
    #[schema(value_type = Object)]
    pub spec: serde_json::Value,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok`, or `degraded` while the job store cannot be written (a full disk): the queue is
    /// paused until a write succeeds again.
    pub status: String,
    /// Whether the last write to the job store succeeded.
    pub store_writable: bool,
    /// Why the store cannot be written, while it cannot.
    pub store_error: Option<String>,
    pub version: String,
    pub workers: usize,
    pub queued: u64,
    pub running: u64,
    pub kinds: Vec<String>,
}

/// Formats Unix milliseconds as RFC 3339 UTC with milliseconds.
pub fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_dates() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(951_782_400_123), "2000-02-29T00:00:00.123Z");
        assert_eq!(rfc3339(1_767_225_599_999), "2025-12-31T23:59:59.999Z");
    }
}
