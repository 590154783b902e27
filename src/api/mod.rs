//! HTTP API: routes, request validation, problem responses and the static web page.
//!
//! Routes are thin: they parse, call the store or the queue inside `spawn_blocking`, and map
//! records to the view types of [`views`].

pub mod catalog;
pub mod error;
pub mod jobs;
pub mod openapi;
pub mod views;
pub mod web;

use std::sync::Arc;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{Method, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use tower_http::catch_panic::CatchPanicLayer;

use crate::jobs::kind::Limits;
use crate::jobs::registry::Registry;
use crate::jobs::worker::Queue;
use crate::store::Store;
use error::ApiError;

/// Everything a handler needs.
#[derive(Clone)]
pub struct AppState {
    pub store: Arc<Store>,
    pub registry: Arc<Registry>,
    pub queue: Arc<Queue>,
    pub limits: Limits,
    pub max_body_bytes: usize,
    /// When set, POST and DELETE need `Authorization: Bearer <token>`.
    pub token: Option<Arc<str>>,
    pub workers: usize,
    /// The OpenAPI document, generated once at start.
    pub openapi: Arc<serde_json::Value>,
}

/// Runs blocking work (SQLite, files, validation) off the async executor.
pub async fn blocking<T, F>(f: F) -> Result<T, ApiError>
where
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
    T: Send + 'static,
{
    tokio::task::spawn_blocking(f).await?
}

pub fn router(state: AppState) -> Router {
    let max_body = state.max_body_bytes;
    Router::new()
        .route("/api/health", get(catalog::health))
        .route("/api/kinds", get(catalog::list_kinds))
        .route("/api/presets", get(catalog::list_presets))
        .route("/api/presets/{name}", get(catalog::get_preset))
        .route("/api/openapi.json", get(openapi::openapi_json))
        .route("/api/jobs", post(jobs::submit_job).get(jobs::list_jobs))
        .route(
            "/api/jobs/{id}",
            get(jobs::get_job).delete(jobs::delete_job),
        )
        .route("/api/jobs/{id}/cancel", post(jobs::cancel_job))
        .route("/api/jobs/{id}/artifacts", get(jobs::list_artifacts))
        .route("/api/jobs/{id}/artifacts/{name}", get(jobs::get_artifact))
        .route("/", get(web::index))
        .route("/index.html", get(web::index))
        .route("/app.js", get(web::app_js))
        .route("/style.css", get(web::style_css))
        .fallback(not_found)
        .layer(middleware::from_fn_with_state(state.clone(), require_token))
        .layer(DefaultBodyLimit::max(max_body))
        .layer(CatchPanicLayer::custom(panic_response))
        .with_state(state)
}

async fn not_found(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("no route for {method} {}", uri.path()))
}

fn panic_response(panic: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let msg = crate::jobs::worker::panic_message(&panic);
    ApiError::Internal(format!("the request handler panicked: {msg}")).into_response()
}

/// Compares in time independent of where the strings differ.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// With a token configured, every request that changes state (POST, PUT, PATCH, DELETE) must
/// carry `Authorization: Bearer <token>`; GETs stay open.
async fn require_token(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let Some(token) = &state.token {
        let changes_state = matches!(
            *request.method(),
            Method::POST | Method::PUT | Method::PATCH | Method::DELETE
        );
        if changes_state {
            let presented = request
                .headers()
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .map(str::trim);
            let ok = presented.is_some_and(|p| constant_time_eq(p.as_bytes(), token.as_bytes()));
            if !ok {
                return ApiError::Unauthorized.into_response();
            }
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_comparison() {
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"abcd"));
    }
}
