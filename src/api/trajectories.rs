//! /api/trajectories: upload, list, show and delete trajectories of other engines: MD
//! trajectories (DCD as CHARMM and NAMD write it, XTC and TRR as GROMACS writes them), each with
//! an uploaded structure (PDB, GRO or PSF) as its topology, which membrane.analyze sources name
//! as `{"trajectory": "<id>"}`; and CPD particles with cell labels (LAMMPS text dumps, extended
//! XYZ with a cell column), which need no topology and which cpd.analyze names.
//!
//! The body streams to a file in the data directory, counted against
//! `--max-trajectory-bytes`; the whole file is then read once, frame by frame, and refused with
//! 422 naming what does not match its topology (atom count, no box in the file or the
//! topology), the first frame that cannot be read (truncated, triclinic, another format; for
//! the text formats also the line), or for CPD particles a frame with other particles or cells
//! than the first.

use axum::Json;
use axum::body::Body;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use tokio::io::AsyncWriteExt;
use traj::read::Format;
use traj::read::cells::BoxBounds;
use utoipa::{IntoParams, ToSchema};

use super::error::{ApiError, Problem};
use super::structures::{check_content_type, check_name, invalid_body, load_structure};
use super::views::rfc3339;
use super::{AppState, blocking};
use crate::store::Store;
use crate::store::now_ms;
use crate::store::structures::StructureRecord;
use crate::store::structures::canonical_structure_id;
use crate::store::trajectories::{
    CellSpan, DeleteTrajectoryError, FrameSpan, TrajectoryRecord, referenced_trajectories,
};

/// Query of `POST /api/trajectories`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryUploadParams {
    /// The uploaded structure (PDB, GRO or PSF) whose atoms, in its order, every frame holds:
    /// required for `dcd`, `xtc` and `trr`; `lammps-dump` and `xyz` take none.
    pub structure: Option<String>,
    /// `dcd`, `xtc` or `trr` (MD), or `lammps-dump` or `xyz` (CPD particles with cell labels).
    pub format: Option<String>,
    /// A label, at most 200 characters.
    pub name: Option<String>,
}

/// Query of `GET /api/trajectories`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrajectoryListParams {
    /// Page size, 1..=500 (default 50).
    pub limit: Option<u32>,
    /// Trajectories to skip (default 0).
    pub offset: Option<u64>,
}

/// An uploaded trajectory.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrajectoryView {
    /// A UUID; membrane.analyze sources and cpd.analyze name it as `{"trajectory": "<id>"}`.
    pub id: String,
    /// The structure that is its topology (null for CPD particles, which need none).
    pub structure: Option<String>,
    /// `dcd`, `xtc`, `trr`, `lammps-dump` or `xyz`.
    pub format: String,
    pub name: Option<String>,
    /// File size in bytes.
    pub bytes: u64,
    /// Atoms (CPD: particles) per frame.
    pub atoms: u64,
    pub frames: u64,
    /// MD: time of the first and last frame, ps, as the file records them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_time_ps: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_time_ps: Option<f64>,
    /// CPD: distinct cells (molecules).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cells: Option<u64>,
    /// CPD: the step of the first and last frame, as the file records them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_step: Option<i64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_step: Option<i64>,
    /// CPD: the particles carry a type column (cpd.analyze's default aggregate labels).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub has_types: Option<bool>,
    /// CPD: the first frame's box, in the file's length unit.
    #[serde(rename = "box", skip_serializing_if = "Option::is_none")]
    pub box_bounds: Option<BoxView>,
    /// Every frame has its own box (otherwise the topology's box is used for all).
    pub has_box: bool,
    /// SHA-256 of the file, hex.
    pub sha256: String,
    /// RFC 3339 UTC.
    pub created_at: String,
    pub url: String,
}

/// The box of a frame of CPD particles.
#[derive(Debug, Serialize, ToSchema)]
pub struct BoxView {
    /// Lower bounds on x, y, z.
    pub lo: [f64; 3],
    /// Upper bounds on x, y, z.
    pub hi: [f64; 3],
    /// Which axes are periodic (LAMMPS `pp`, XYZ `pbc`).
    pub periodic: [bool; 3],
}

impl From<BoxBounds> for BoxView {
    fn from(b: BoxBounds) -> Self {
        Self {
            lo: b.lo,
            hi: b.hi,
            periodic: b.periodic,
        }
    }
}

impl TrajectoryView {
    fn from_record(t: TrajectoryRecord) -> Self {
        let (times, cells) = match t.span {
            FrameSpan::Times {
                first_time_ps,
                last_time_ps,
            } => (Some((first_time_ps, last_time_ps)), None),
            FrameSpan::Cells(span) => (None, Some(span)),
        };
        Self {
            url: format!("/api/trajectories/{}", t.id),
            id: t.id,
            structure: (!t.structure_id.is_empty()).then_some(t.structure_id),
            format: t.format.name().to_string(),
            name: t.name,
            bytes: t.bytes,
            atoms: t.atoms,
            frames: t.frames,
            first_time_ps: times.map(|t| t.0),
            last_time_ps: times.map(|t| t.1),
            cells: cells.as_ref().map(|c| c.cells),
            first_step: cells.as_ref().map(|c| c.first_step),
            last_step: cells.as_ref().map(|c| c.last_step),
            has_types: cells.as_ref().map(|c| c.has_types),
            box_bounds: cells.and_then(|c| c.box_bounds).map(BoxView::from),
            has_box: t.has_box,
            sha256: t.sha256,
            created_at: rfc3339(t.created_at),
        }
    }
}

/// A page of trajectories, newest first.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrajectoryPage {
    pub items: Vec<TrajectoryView>,
    pub total: u64,
    pub limit: u32,
    pub offset: u64,
    pub next_offset: Option<u64>,
}

fn trajectory_not_found(id: &str) -> ApiError {
    ApiError::NotFound(format!("no uploaded trajectory with id {id}"))
}

/// Every `{"trajectory": "<id>"}` of a job spec must name an uploaded trajectory: 422 naming
/// the field path otherwise. Blocking (SQLite).
pub fn check_references(store: &Store, spec: &serde_json::Value) -> Result<(), ApiError> {
    for (path, id) in referenced_trajectories(spec) {
        let exists = match canonical_structure_id(&id) {
            Some(canonical) => store.get_trajectory(&canonical)?.is_some(),
            None => false,
        };
        if !exists {
            return Err(ApiError::invalid(
                path,
                format!(
                    "no uploaded trajectory with id {id:?}; upload one with POST /api/trajectories \
                     (GET /api/trajectories lists them)"
                ),
            ));
        }
    }
    Ok(())
}

/// Removes an upload's partial file when dropped, unless it was kept.
struct PartialFile(Option<std::path::PathBuf>);

impl Drop for PartialFile {
    fn drop(&mut self) {
        if let Some(path) = self.0.take() {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Streams `body` into `path`: its size and SHA-256, or 413 past `limit` bytes.
async fn receive(
    body: Body,
    path: &std::path::Path,
    limit: u64,
) -> Result<(u64, String), ApiError> {
    let mut file = tokio::fs::File::create(path).await?;
    let mut hasher = sha2::Sha256::new();
    let mut bytes = 0u64;
    let mut stream = body.into_data_stream();
    while let Some(chunk) = stream.next().await {
        let chunk = chunk.map_err(|e| invalid_body(format!("the upload was interrupted: {e}")))?;
        bytes += chunk.len() as u64;
        if bytes > limit {
            return Err(ApiError::PayloadTooLarge {
                limit: limit as usize,
            });
        }
        hasher.update(&chunk);
        file.write_all(&chunk).await?;
    }
    file.flush().await?;
    let sha256 = hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    Ok((bytes, sha256))
}

/// Upload a trajectory.
///
/// The body is the file itself (`curl --data-binary @run.xtc`), streamed to disk and then read
/// whole once. MD formats (`dcd`, `xtc`, `trr`) need `structure`, their topology; CPD particles
/// with cell labels (`lammps-dump`, `xyz`) take none. Refused with 422: an unknown format or
/// structure, a missing structure for an MD format or one given for a CPD format, a System XML
/// as topology, a file whose atom count differs from the structure's, frames without a box when
/// the topology has none either, CPD frames with other particles or cells than the first, and a
/// file that cannot be read to its end (the detail names the frame, and the line of a text
/// file).
#[utoipa::path(
    post, path = "/api/trajectories", tag = "trajectories", params(TrajectoryUploadParams),
    request_body(description = "The trajectory file (DCD, XTC, TRR, LAMMPS text dump or extended XYZ)",
        content(("application/octet-stream"))),
    responses(
        (status = 201, description = "Stored", body = TrajectoryView,
         headers(("Location" = String, description = "URL of the trajectory"))),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body over --max-trajectory-bytes", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid file or parameter; `field` is `.` for the file, else the parameter", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn upload_trajectory(
    State(state): State<AppState>,
    headers: HeaderMap,
    params: Result<Query<TrajectoryUploadParams>, QueryRejection>,
    body: Body,
) -> Result<Response, ApiError> {
    const FORMATS: &str = "dcd, xtc or trr (MD, with a structure), lammps-dump or xyz (CPD particles with cell labels)";
    let Query(params) = params.map_err(|e| ApiError::invalid("query", e.body_text()))?;
    check_content_type(&headers)?;
    let format = match params.format.as_deref() {
        Some(name) => Format::parse(name).ok_or_else(|| {
            ApiError::invalid(
                "format",
                format!("unknown format {name:?}; expected {FORMATS}"),
            )
        })?,
        None => return Err(ApiError::invalid("format", format!("required: {FORMATS}"))),
    };
    let topology = match (format.holds_cells(), params.structure) {
        (true, None) => None,
        (true, Some(_)) => {
            return Err(ApiError::invalid(
                "format",
                format!(
                    "{} holds CPD particles with cell labels and takes no topology structure; \
                     with a structure the format is dcd, xtc or trr",
                    format.name()
                ),
            ));
        }
        (false, None) => {
            return Err(ApiError::invalid(
                "structure",
                "required: the uploaded structure (PDB, GRO or PSF) that is the trajectory's topology",
            ));
        }
        (false, Some(structure_id)) => Some(md_topology(&state, &structure_id).await?),
    };
    let name = check_name(params.name)?;
    let store = state.store.clone();
    let upload = {
        let store = store.clone();
        blocking(move || Ok(store.trajectory_upload_path()?)).await?
    };
    let mut partial = PartialFile(Some(upload.clone()));
    let (bytes, sha256) = receive(body, &upload, state.max_trajectory_bytes).await?;
    if bytes == 0 {
        return Err(invalid_body(
            "the body is empty: send the file as the request body",
        ));
    }
    let record = blocking(move || {
        let scan = match &topology {
            Some(structure) => scan_md(&upload, format, structure)?,
            None => scan_cells(&upload, format)?,
        };
        let record = TrajectoryRecord {
            id: uuid::Uuid::new_v4().hyphenated().to_string(),
            structure_id: topology.map(|s| s.id).unwrap_or_default(),
            format,
            name,
            bytes,
            atoms: scan.atoms,
            frames: scan.frames,
            span: scan.span,
            has_box: scan.has_box,
            sha256,
            created_at: now_ms(),
        };
        store.add_trajectory(&record, &upload)?;
        Ok(record)
    })
    .await?;
    partial.0 = None;
    tracing::info!(trajectory = %record.id, format = record.format.name(), frames = record.frames,
        bytes = record.bytes, "trajectory uploaded");
    let location = HeaderValue::from_str(&format!("/api/trajectories/{}", record.id))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let mut response = (
        StatusCode::CREATED,
        Json(TrajectoryView::from_record(record)),
    )
        .into_response();
    response.headers_mut().insert(header::LOCATION, location);
    Ok(response)
}

/// The uploaded structure `structure_id` as the topology of an MD trajectory: 422 naming
/// `structure` when there is none or it names no atoms.
async fn md_topology(state: &AppState, structure_id: &str) -> Result<StructureRecord, ApiError> {
    let structure = load_structure(state, structure_id).await.map_err(|_| {
        ApiError::invalid(
            "structure",
            format!(
                "no uploaded structure with id {structure_id:?}; upload it with POST /api/structures"
            ),
        )
    })?;
    if structure.atoms.is_none() {
        return Err(ApiError::invalid(
            "structure",
            "an OpenMM System XML names no atoms; upload the PDB, GRO or PSF of the system as the topology",
        ));
    }
    Ok(structure)
}

/// What the scan of an upload found.
struct Scan {
    atoms: u64,
    frames: u64,
    span: FrameSpan,
    has_box: bool,
}

/// Reads an MD trajectory whole: its frames must hold the topology's atoms, and have a box
/// where the topology has none.
fn scan_md(
    upload: &std::path::Path,
    format: Format,
    structure: &StructureRecord,
) -> Result<Scan, ApiError> {
    let summary = traj::read::scan(upload, format)
        .map_err(|e| invalid_body(format!("{} file: {e}", format.name().to_uppercase())))?;
    let topology_atoms = structure.atoms.unwrap_or_default();
    if summary.n_atoms as u64 != topology_atoms {
        return Err(invalid_body(format!(
            "the trajectory has {} atoms per frame, its topology (structure {}) {topology_atoms}",
            summary.n_atoms, structure.id
        )));
    }
    if !summary.has_box && structure.box_angstrom.is_none() {
        return Err(invalid_body(
            "frames without a box, and the topology has none either: the analyses need the \
             periodic box (write the trajectory with its box, or give the topology a CRYST1 \
             record or GRO box line)",
        ));
    }
    Ok(Scan {
        atoms: summary.n_atoms as u64,
        frames: summary.frames as u64,
        span: FrameSpan::Times {
            first_time_ps: summary.first_time_ps,
            last_time_ps: summary.last_time_ps,
        },
        has_box: summary.has_box,
    })
}

/// Reads a trajectory of CPD particles whole: every frame must hold the first's particles in
/// the same cells, and there must be particles.
fn scan_cells(upload: &std::path::Path, format: Format) -> Result<Scan, ApiError> {
    let what = match format {
        Format::LammpsDump => "LAMMPS dump",
        _ => "XYZ file",
    };
    let summary = traj::read::cells::scan(upload, format)
        .map_err(|e| invalid_body(format!("{what}: {e}")))?;
    if summary.particles == 0 {
        return Err(invalid_body(format!(
            "{what}: the frames hold no particles"
        )));
    }
    Ok(Scan {
        atoms: summary.particles as u64,
        frames: summary.frames as u64,
        has_box: summary.bounds.is_some(),
        span: FrameSpan::Cells(CellSpan {
            cells: summary.cells as u64,
            first_step: summary.first_step,
            last_step: summary.last_step,
            has_types: summary.has_types,
            box_bounds: summary.bounds,
        }),
    })
}

/// List uploaded trajectories, newest first.
#[utoipa::path(
    get, path = "/api/trajectories", tag = "trajectories", params(TrajectoryListParams),
    responses(
        (status = 200, description = "A page of trajectories", body = TrajectoryPage),
        (status = 422, description = "Invalid query parameter", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn list_trajectories(
    State(state): State<AppState>,
    params: Result<Query<TrajectoryListParams>, QueryRejection>,
) -> Result<Json<TrajectoryPage>, ApiError> {
    let Query(params) = params.map_err(|e| ApiError::invalid("query", e.body_text()))?;
    let limit = super::page_limit(params.limit)?;
    let offset = super::page_offset(params.offset)?;
    let store = state.store.clone();
    let (items, total) = blocking(move || Ok(store.list_trajectories(limit, offset)?)).await?;
    let next = offset + items.len() as u64;
    Ok(Json(TrajectoryPage {
        items: items.into_iter().map(TrajectoryView::from_record).collect(),
        total,
        limit,
        offset,
        next_offset: (next < total).then_some(next),
    }))
}

/// Show an uploaded trajectory.
#[utoipa::path(
    get, path = "/api/trajectories/{id}", tag = "trajectories",
    params(("id" = String, Path, description = "Trajectory id")),
    responses(
        (status = 200, description = "The trajectory", body = TrajectoryView),
        (status = 404, description = "No such trajectory", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_trajectory(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<TrajectoryView>, ApiError> {
    let store = state.store.clone();
    let key = id.clone();
    let record = blocking(move || Ok(store.get_trajectory(&key)?))
        .await?
        .ok_or_else(|| trajectory_not_found(&id))?;
    Ok(Json(TrajectoryView::from_record(record)))
}

/// Delete an uploaded trajectory and its file.
///
/// Refused (409) while a queued or running job names it.
#[utoipa::path(
    delete, path = "/api/trajectories/{id}", tag = "trajectories",
    params(("id" = String, Path, description = "Trajectory id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "Token required", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such trajectory", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Queued or running jobs use it", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn delete_trajectory(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let store = state.store.clone();
    let key = id.clone();
    let deleted = blocking(move || match store.delete_trajectory(&key) {
        Ok(deleted) => Ok(deleted),
        Err(DeleteTrajectoryError::InUse(jobs)) => Err(ApiError::Conflict(format!(
            "trajectory {key} is used by queued or running jobs ({}); cancel them or let them \
             finish first",
            jobs.join(", ")
        ))),
        Err(DeleteTrajectoryError::Io(e)) => Err(e.into()),
    })
    .await?;
    if deleted {
        Ok(StatusCode::NO_CONTENT.into_response())
    } else {
        Err(trajectory_not_found(&id))
    }
}
