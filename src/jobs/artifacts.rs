//! Writing the artifacts of every job kind: JSON, CSV tables, SVG plots and binary files,
//! each atomically through the job context.

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::plots::PlotError;
use fusion::FusionError;

impl From<PlotError> for JobError {
    fn from(err: PlotError) -> Self {
        JobError::Failed(err.to_string())
    }
}

impl From<FusionError> for JobError {
    fn from(err: FusionError) -> Self {
        match err {
            FusionError::Cancelled => JobError::Cancelled,
            other => JobError::Failed(other.to_string()),
        }
    }
}

pub fn json(ctx: &mut JobContext, name: &str, value: &serde_json::Value) -> Result<(), JobError> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| JobError::Failed(e.to_string()))?;
    ctx.write_artifact(name, "application/json", &bytes)?;
    Ok(())
}

pub fn svg(
    ctx: &mut JobContext,
    name: &str,
    document: Result<String, PlotError>,
) -> Result<(), JobError> {
    ctx.write_artifact(name, "image/svg+xml", document?.as_bytes())?;
    Ok(())
}

/// A numeric CSV table: a header row and rows of numbers (full precision, `{}` formatting).
pub fn csv(
    ctx: &mut JobContext,
    name: &str,
    header: &[&str],
    rows: impl IntoIterator<Item = Vec<f64>>,
) -> Result<(), JobError> {
    let mut text = header.join(",");
    text.push('\n');
    for row in rows {
        let cells: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
        text.push_str(&cells.join(","));
        text.push('\n');
    }
    ctx.write_artifact(name, "text/csv", text.as_bytes())?;
    Ok(())
}

/// Fails with `JobError::Cancelled` once the user has cancelled.
pub fn check_cancel(ctx: &JobContext) -> Result<(), JobError> {
    if ctx.is_cancelled() {
        Err(JobError::Cancelled)
    } else {
        Ok(())
    }
}

/// `n` equally spaced values on [a, b].
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![a];
    }
    (0..n)
        .map(|k| a + (b - a) * k as f64 / (n - 1) as f64)
        .collect()
}
