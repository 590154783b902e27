//! /api/jobs: submit, list, show, cancel, delete, artifacts.

use std::time::Duration;

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::error::{ApiError, Problem};
use super::views::{ArtifactList, ArtifactView, JobListParams, JobPage, JobSpec, JobView};
use super::{AppState, blocking};
use crate::store::files::is_valid_artifact_name;
use crate::store::{JobQuery, JobRecord, Status};

fn job_not_found(id: &str) -> ApiError {
    ApiError::NotFound(format!("no job with id {id}"))
}

fn with_live_progress(state: &AppState, mut job: JobRecord) -> JobRecord {
    if job.status == Status::Running
        && let Some(live) = state.queue.live_progress(&job.id)
    {
        job.progress = live.fraction;
        job.eta_s = live.eta_s;
        job.rate = live.rate;
    }
    job
}

async fn load_job(state: &AppState, id: &str) -> Result<JobRecord, ApiError> {
    let st = state.clone();
    let key = id.to_string();
    let job =
        blocking(move || Ok(st.store.get_job(&key)?.map(|j| with_live_progress(&st, j)))).await?;
    job.ok_or_else(|| job_not_found(id))
}

/// The request body, or the problem of its rejection: 413 over `--max-body-bytes`, else 400.
fn body_or_problem(
    state: &AppState,
    body: Result<Bytes, BytesRejection>,
) -> Result<Bytes, ApiError> {
    body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge {
                limit: state.max_body_bytes,
            }
        } else {
            ApiError::MalformedJson(e.body_text())
        }
    })
}

/// The kinds a spec's `{"job": "<id>"}` at `field` may name, each with the artifact the
/// reference reads: an md.run's final state or trajectory (a `frame`, or an analysis), an
/// md.assemble's structure, a silica.anneal's slab, a cpd.aggregate's final particles.
fn chain_sources(
    spec_kind: &str,
    field: &str,
    frame: bool,
) -> &'static [(&'static str, &'static str)] {
    use crate::jobs::artifacts::FINAL_STATE;
    use crate::jobs::trajectory::MCAP;
    if spec_kind.starts_with("cpd.") {
        &[("cpd.aggregate", FINAL_STATE)]
    } else if spec_kind.starts_with("membrane.") || spec_kind == "silica.hydration" || frame {
        &[("md.run", MCAP)]
    } else if field.ends_with("slab.job") {
        &[("silica.anneal", "slab.pdb")]
    } else if field.ends_with("bilayer.job") {
        &[("md.run", FINAL_STATE)]
    } else {
        &[
            ("md.run", FINAL_STATE),
            ("md.assemble", crate::jobs::md::assemble::ASSEMBLED_PDB),
        ]
    }
}

/// Every `{"job": "<id>"}` (with an optional `"frame"`) in a spec names a finished job
/// (succeeded or cancelled) of a kind [`chain_sources`] accepts there, which left what the
/// reference reads. 422 naming the `job` key's path otherwise.
fn check_job_references(state: &AppState, spec: &serde_json::Value) -> Result<(), ApiError> {
    let spec_kind = spec["kind"].as_str().unwrap_or_default();
    for (field, id, reference) in crate::jobs::spec::string_fields(spec, "job") {
        let job = state.store.get_job(id)?.ok_or_else(|| {
            ApiError::invalid(
                &field,
                format!("no job with id {id:?} (GET /api/jobs lists them)"),
            )
        })?;
        let frame = reference.get("frame").is_some_and(|f| !f.is_null());
        let sources = chain_sources(spec_kind, &field, frame);
        let finished = matches!(job.status, Status::Succeeded | Status::Cancelled);
        let needed = sources
            .iter()
            .find(|(kind, _)| *kind == job.kind)
            .map(|(_, a)| *a);
        let Some(needed) = needed.filter(|_| finished) else {
            let kinds: Vec<&str> = sources.iter().map(|(kind, _)| *kind).collect();
            return Err(ApiError::invalid(
                &field,
                format!(
                    "job {id} is a {} that is {}; this starts from a succeeded or cancelled {}",
                    job.kind,
                    job.status.as_str(),
                    kinds.join(" or ")
                ),
            ));
        };
        if state.store.get_artifact(id, needed)?.is_none() {
            return Err(ApiError::invalid(
                &field,
                format!("job {id} has no {needed} to start from"),
            ));
        }
    }
    Ok(())
}

/// Submit a job.
#[utoipa::path(
    post, path = "/api/jobs", tag = "jobs",
    request_body(content = JobSpec, description = "A job spec: `kind` and that kind's fields (schemas `spec.<kind>`)"),
    responses(
        (status = 202, description = "Queued", body = JobView,
         headers(("Location" = String, description = "URL of the job"))),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 403, description = "Sent by another site's page", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "The body is not `application/json`", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid spec; `field` names the offending path", body = Problem, content_type = "application/problem+json"),
        (status = 507, description = "The data directory is full", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn submit_job(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    super::require_json(&headers)?;
    let body = body_or_problem(&state, body)?;
    let st = state.clone();
    let job = blocking(move || {
        let spec: serde_json::Value =
            serde_json::from_slice(&body).map_err(|e| ApiError::MalformedJson(e.to_string()))?;
        // Before the kind's validation, so that a missing upload is named for every kind.
        super::structures::check_references(&st.store, &spec)?;
        super::trajectories::check_references(&st.store, &spec)?;
        check_job_references(&st, &spec)?;
        let kind = st.registry.validate(&spec, &st.limits)?;
        let id = uuid::Uuid::new_v4().to_string();
        Ok(st.store.insert_job(&id, kind.name, &spec)?)
    })
    .await?;
    state.queue.notify();
    let location = HeaderValue::from_str(&format!("/api/jobs/{}", job.id))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let mut response = (StatusCode::ACCEPTED, Json(JobView::from_record(job))).into_response();
    response.headers_mut().insert(header::LOCATION, location);
    Ok(response)
}

/// List jobs, newest first.
#[utoipa::path(
    get, path = "/api/jobs", tag = "jobs", params(JobListParams),
    responses(
        (status = 200, description = "A page of jobs", body = JobPage),
        (status = 422, description = "Invalid query parameter", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn list_jobs(
    State(state): State<AppState>,
    params: Result<Query<JobListParams>, QueryRejection>,
) -> Result<Json<JobPage>, ApiError> {
    let Query(params) = params.map_err(|e| ApiError::invalid("query", e.body_text()))?;
    let limit = super::page_limit(params.limit)?;
    let status = match params.status.as_deref() {
        None | Some("") => None,
        Some(s) => Some(Status::parse(s).ok_or_else(|| {
            ApiError::invalid(
                "status",
                format!("unknown status {s:?}; expected one of: queued, running, succeeded, failed, cancelled"),
            )
        })?),
    };
    let query = JobQuery {
        kind: params.kind.filter(|k| !k.is_empty()),
        status,
        limit,
        offset: super::page_offset(params.offset)?,
    };
    let st = state.clone();
    let q = query.clone();
    let (items, total) = blocking(move || {
        let (items, total) = st.store.list_jobs(&q)?;
        let items: Vec<JobRecord> = items
            .into_iter()
            .map(|j| with_live_progress(&st, j))
            .collect();
        Ok((items, total))
    })
    .await?;
    let n = items.len() as u64;
    let items = items
        .into_iter()
        .map(|j| {
            let mut view = JobView::from_record(j);
            view.spec = None;
            view.summary = None;
            view
        })
        .collect();
    let next = query.offset + n;
    Ok(Json(JobPage {
        items,
        total,
        limit,
        offset: query.offset,
        next_offset: (next < total).then_some(next),
    }))
}

/// Show a job.
#[utoipa::path(
    get, path = "/api/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = JobView),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(JobView::from_record(load_job(&state, &id).await?)))
}

enum Stop {
    /// The job is cancelled, or told to stop (202 with the job).
    Cancelling(JobRecord),
    /// The job had already finished.
    Finished(JobRecord),
}

/// Cancels a queued or running job; waits up to about a second for a running job to stop.
async fn stop_job(state: &AppState, id: &str) -> Result<Stop, ApiError> {
    for _ in 0..5 {
        let job = load_job(state, id).await?;
        match job.status {
            Status::Queued => {
                let store = state.store.clone();
                let key = id.to_string();
                if blocking(move || Ok(store.cancel_queued(&key)?)).await? {
                    return Ok(Stop::Cancelling(load_job(state, id).await?));
                }
            }
            Status::Running => {
                let queue = state.queue.clone();
                let key = id.to_string();
                blocking(move || Ok(queue.cancel_running(&key))).await?;
                let mut job = job;
                for _ in 0..24 {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    job = load_job(state, id).await?;
                    if job.status != Status::Running {
                        break;
                    }
                }
                return Ok(Stop::Cancelling(job));
            }
            _ => return Ok(Stop::Finished(job)),
        }
    }
    Err(ApiError::Conflict(format!(
        "job {id} keeps changing state; try again"
    )))
}

/// Cancel a job (queued or running) or delete a finished one.
///
/// A queued or running job is cancelled (202 with the job; a running job stops within about a
/// second). A finished job (succeeded, failed or cancelled) is deleted with its artifacts (204).
#[utoipa::path(
    delete, path = "/api/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 202, description = "Cancelled or cancelling", body = JobView),
        (status = 204, description = "Deleted"),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job keeps changing state", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn delete_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    match stop_job(&state, &id).await? {
        Stop::Cancelling(job) => {
            Ok((StatusCode::ACCEPTED, Json(JobView::from_record(job))).into_response())
        }
        Stop::Finished(_) => {
            let store = state.store.clone();
            let dir = state.queue.job_dir(&id);
            let key = id.clone();
            blocking(move || {
                // The files go first: on a full disk they free the space the database needs
                // to delete the row.
                match store.get_job(&key)? {
                    Some(job) if job.status.is_finished() => {}
                    _ => {
                        return Err(ApiError::Conflict(format!(
                            "job {key} changed state; try again"
                        )));
                    }
                }
                match std::fs::remove_dir_all(&dir) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => tracing::warn!("removing {}: {e}", dir.display()),
                }
                if store.delete_finished(&key)? {
                    Ok(())
                } else {
                    Err(ApiError::Conflict(format!(
                        "job {key} changed state; try again"
                    )))
                }
            })
            .await?;
            Ok(StatusCode::NO_CONTENT.into_response())
        }
    }
}

/// Cancel a queued or running job, keeping its record.
#[utoipa::path(
    post, path = "/api/jobs/{id}/cancel", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 202, description = "Cancelled or cancelling", body = JobView),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has already finished", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn cancel_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    match stop_job(&state, &id).await? {
        Stop::Cancelling(job) => {
            Ok((StatusCode::ACCEPTED, Json(JobView::from_record(job))).into_response())
        }
        Stop::Finished(job) => Err(ApiError::Conflict(format!(
            "job {id} has already finished ({}); DELETE it to remove it",
            job.status.as_str()
        ))),
    }
}

/// Continue a cancelled or failed job from its checkpoint.
///
/// A cancelled job resumes with its spec (no body) and continues bit for bit where it
/// stopped. A failed job resumes only with a changed spec (the body: the whole spec, of the
/// same kind, validated as a new one), changed where the failure demands (a smaller time
/// step, ...); a kind whose checkpoint does not fit the new spec starts that spec from the
/// beginning. The artifacts written so far stay until the job rewrites them.
#[utoipa::path(
    post, path = "/api/jobs/{id}/resume", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    request_body(content = Option<JobSpec>, description = "Optional: the changed spec (needed for a failed job)"),
    responses(
        (status = 202, description = "Queued again", body = JobView),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job is not cancelled or failed, or failed and no changed spec was given", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "A body that is not `application/json`", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid spec, another kind, or the spec that failed", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn resume_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = body_or_problem(&state, body)?;
    if !body.is_empty() {
        super::require_json(&headers)?;
    }
    let st = state.clone();
    let key = id.clone();
    blocking(move || {
        let job = st.store.get_job(&key)?.ok_or_else(|| job_not_found(&key))?;
        if !matches!(job.status, Status::Cancelled | Status::Failed) {
            return Err(ApiError::Conflict(format!(
                "job {key} is {}; only cancelled or failed jobs resume",
                job.status.as_str()
            )));
        }
        let spec = if body.is_empty() {
            if job.status == Status::Failed {
                return Err(ApiError::Conflict(format!(
                    "job {key} failed ({}); it resumes only with a spec changed where the \
                     failure demands: POST the changed spec as the body",
                    job.error.as_deref().unwrap_or("no message")
                )));
            }
            job.spec
        } else {
            let spec: serde_json::Value = serde_json::from_slice(&body)
                .map_err(|e| ApiError::MalformedJson(e.to_string()))?;
            super::structures::check_references(&st.store, &spec)?;
            super::trajectories::check_references(&st.store, &spec)?;
            check_job_references(&st, &spec)?;
            let kind = st.registry.validate(&spec, &st.limits)?;
            if kind.name != job.kind {
                return Err(ApiError::invalid(
                    "kind",
                    format!("the job is a {}; a resumed job keeps its kind", job.kind),
                ));
            }
            if job.status == Status::Failed && spec == job.spec {
                return Err(ApiError::invalid(
                    ".",
                    "this is the spec that failed; change it where the failure demands",
                ));
            }
            spec
        };
        if !st.store.requeue_stopped(&key, &spec)? {
            return Err(ApiError::Conflict(format!(
                "job {key} changed state; try again"
            )));
        }
        Ok(())
    })
    .await?;
    state.queue.notify();
    let job = load_job(&state, &id).await?;
    Ok((StatusCode::ACCEPTED, Json(JobView::from_record(job))).into_response())
}

/// List the artifacts of a job.
#[utoipa::path(
    get, path = "/api/jobs/{id}/artifacts", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The artifacts written so far", body = ArtifactList),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn list_artifacts(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ArtifactList>, ApiError> {
    let store = state.store.clone();
    let key = id.clone();
    let items = blocking(move || {
        if store.get_job(&key)?.is_none() {
            return Err(job_not_found(&key));
        }
        Ok(store.list_artifacts(&key)?)
    })
    .await?;
    Ok(Json(ArtifactList {
        items: items.into_iter().map(ArtifactView::from_record).collect(),
    }))
}

/// Download an artifact. The name is looked up in the artifact table, never used as a path.
#[utoipa::path(
    get, path = "/api/jobs/{id}/artifacts/{name}", tag = "jobs",
    params(("id" = String, Path, description = "Job id"), ("name" = String, Path, description = "Artifact name")),
    responses(
        (status = 200, description = "The file, with its content type"),
        (status = 404, description = "No such job or artifact", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_artifact(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let store = state.store.clone();
    let dir = state.queue.job_dir(&id);
    let (key, artifact_name) = (id.clone(), name.clone());
    let (content_type, bytes) = blocking(move || {
        let not_found =
            || ApiError::NotFound(format!("job {key} has no artifact {artifact_name:?}"));
        let artifact = store
            .get_artifact(&key, &artifact_name)?
            .ok_or_else(not_found)?;
        // The file name came from our own table; check it anyway.
        if !is_valid_artifact_name(&artifact.file) {
            return Err(not_found());
        }
        match std::fs::read(dir.join(&artifact.file)) {
            Ok(bytes) => Ok((artifact.content_type, bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(not_found()),
            Err(e) => Err(e.into()),
        }
    })
    .await?;
    let content_type = HeaderValue::from_str(&content_type)
        .unwrap_or_else(|_| HeaderValue::from_static("application/octet-stream"));
    let mut response = bytes.into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, content_type);
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("sandbox"),
    );
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(response)
}
