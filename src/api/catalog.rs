//! /api/kinds, /api/presets, /api/health.

use axum::Json;
use axum::extract::{Path, State};

use super::error::{ApiError, Problem};
use super::views::{ArtifactDocView, Health, KindView, PresetView};
use super::{AppState, blocking};
use crate::jobs::kind::Preset;

fn preset_view(p: &Preset) -> PresetView {
    PresetView {
        name: p.name.clone(),
        kind: p.kind.clone(),
        description: p.description.clone(),
        spec: p.spec.clone(),
    }
}

/// The job kinds and the JSON schemas of their specs.
#[utoipa::path(get, path = "/api/kinds", tag = "catalog",
    responses((status = 200, description = "Job kinds", body = Vec<KindView>)))]
pub async fn list_kinds(State(state): State<AppState>) -> Json<Vec<KindView>> {
    Json(
        state
            .registry
            .kinds()
            .iter()
            .map(|k| KindView {
                name: k.name.to_string(),
                description: k.description.to_string(),
                schema: (k.schema)(),
                artifacts: k
                    .artifacts
                    .iter()
                    .map(|a| ArtifactDocView {
                        name: a.name.to_string(),
                        when: a.when.map(str::to_string),
                    })
                    .collect(),
            })
            .collect(),
    )
}

/// Named specs, ready to POST to /api/jobs.
#[utoipa::path(get, path = "/api/presets", tag = "catalog",
    responses((status = 200, description = "Presets", body = Vec<PresetView>)))]
pub async fn list_presets(State(state): State<AppState>) -> Json<Vec<PresetView>> {
    Json(state.registry.presets().iter().map(preset_view).collect())
}

/// One preset.
#[utoipa::path(get, path = "/api/presets/{name}", tag = "catalog",
    params(("name" = String, Path, description = "Preset name, e.g. spheres-S1")),
    responses(
        (status = 200, description = "The preset", body = PresetView),
        (status = 404, description = "No such preset", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_preset(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<PresetView>, ApiError> {
    state
        .registry
        .preset(&name)
        .map(|p| Json(preset_view(p)))
        .ok_or_else(|| ApiError::NotFound(format!("no preset named {name:?}")))
}

/// Liveness and queue counts.
#[utoipa::path(get, path = "/api/health", tag = "catalog",
    responses((status = 200, description = "The service is up", body = Health)))]
pub async fn health(State(state): State<AppState>) -> Result<Json<Health>, ApiError> {
    let store = state.store.clone();
    let (queued, running) = blocking(move || Ok(store.counts()?)).await?;
    let store_error = state.queue.store_problem();
    Ok(Json(Health {
        status: if store_error.is_some() {
            "degraded"
        } else {
            "ok"
        }
        .into(),
        store_writable: store_error.is_none(),
        store_error,
        version: env!("CARGO_PKG_VERSION").into(),
        workers: state.workers,
        queued,
        running,
        kinds: state
            .registry
            .kinds()
            .iter()
            .map(|k| k.name.to_string())
            .collect(),
    }))
}
