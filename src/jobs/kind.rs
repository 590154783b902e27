//! The contract between the service and the job kinds.
//!
//! A job kind is a thin adapter that validates a spec, runs an engine and returns a summary.
//! The service knows nothing about physics; the kinds know nothing about HTTP or SQL.

use crate::jobs::context::JobContext;

/// Server-wide limits handed to every `validate`, so that kinds can refuse specs that are too big.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest number of points in any input or output series.
    pub max_series_points: usize,
    /// Largest job size (kind-defined: grid cells, steps x particles, ...).
    pub max_job_size: usize,
    /// Largest size a gzip-compressed upload may unpack to when a job reads it, bytes.
    pub max_unpacked_bytes: u64,
    /// The other engines this server may hand runs to, as its operator configured them (set
    /// once at start-up, for the life of the process).
    pub engines: &'static crate::jobs::external::EngineCommands,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_series_points: 100_000,
            max_job_size: 1_000_000,
            max_unpacked_bytes: 8 * 64 * 1024 * 1024,
            engines: &crate::jobs::external::EngineCommands::NONE,
        }
    }
}

/// A validation failure: the offending field and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// Path as `serde_path_to_error` prints it, e.g. `series[0].t`, `model.b` or `kind`.
    pub path: String,
    /// What is wrong, naming the allowed range or values.
    pub reason: String,
}

impl FieldError {
    pub fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        FieldError {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// The same error for a spec nested at `prefix` (`structure.assemble`).
    pub fn prefixed(self, prefix: &str) -> Self {
        FieldError {
            path: format!("{prefix}.{}", self.path),
            reason: self.reason,
        }
    }

    /// Converts a `serde_path_to_error` failure into a field error.
    pub fn from_serde(err: serde_path_to_error::Error<serde_json::Error>) -> Self {
        FieldError {
            path: err.path().to_string(),
            reason: err.inner().to_string(),
        }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.reason)
    }
}

impl std::error::Error for FieldError {}

/// How a job run ends when it does not succeed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JobError {
    /// The job saw `ctx.is_cancelled()` and stopped.
    Cancelled,
    /// The job failed; the message is shown to the user.
    Failed(String),
}

impl std::fmt::Display for JobError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JobError::Cancelled => f.write_str("cancelled"),
            JobError::Failed(msg) => f.write_str(msg),
        }
    }
}

impl std::error::Error for JobError {}

impl From<std::io::Error> for JobError {
    fn from(err: std::io::Error) -> Self {
        JobError::Failed(format!("I/O error: {err}"))
    }
}

/// An artifact a kind writes: its file name and when it is written (`None`: by every run that
/// succeeds; a run that stops early writes those it got to).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArtifactDoc {
    pub name: &'static str,
    pub when: Option<&'static str>,
}

/// An artifact every run writes.
pub const fn always(name: &'static str) -> ArtifactDoc {
    ArtifactDoc { name, when: None }
}

/// An artifact written only `when`.
pub const fn only(name: &'static str, when: &'static str) -> ArtifactDoc {
    ArtifactDoc {
        name,
        when: Some(when),
    }
}

/// One job kind, as registered in the [`crate::jobs::registry::Registry`].
#[derive(Clone, Copy)]
pub struct JobKind {
    /// The `"kind"` tag of the spec, e.g. `fusion.sweep`.
    pub name: &'static str,
    pub description: &'static str,
    /// Full validation of the whole spec object (including "kind"): serde with
    /// serde_path_to_error + range checks.
    pub validate: fn(&serde_json::Value, &Limits) -> Result<(), FieldError>,
    /// Runs the job on the calling (non-async) thread; may use rayon inside. Returns the summary JSON.
    pub run: fn(&serde_json::Value, &mut JobContext) -> Result<serde_json::Value, JobError>,
    /// JSON schema of the spec (for /api/kinds and openapi.json).
    pub schema: fn() -> serde_json::Value,
    /// What it writes (for /api/kinds and the README's table, checked by the tests against
    /// what runs write).
    pub artifacts: &'static [ArtifactDoc],
}

impl std::fmt::Debug for JobKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JobKind")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// A named, ready-to-POST spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: String,
    pub kind: String,
    pub description: String,
    pub spec: serde_json::Value,
}

impl Preset {
    /// A preset whose kind is read from the spec's `"kind"`.
    pub fn new(name: &str, description: &str, spec: serde_json::Value) -> Preset {
        Preset {
            name: name.into(),
            kind: spec["kind"].as_str().unwrap_or_default().into(),
            description: description.into(),
            spec,
        }
    }
}
