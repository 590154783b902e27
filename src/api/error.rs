//! The one error type of the API, answered as `application/problem+json` (RFC 9457).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::jobs::kind::FieldError;
use crate::jobs::registry::SpecError;

pub const PROBLEM_JSON: &str = "application/problem+json";

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ApiError {
    /// The body is not JSON (400).
    MalformedJson(String),
    /// A field has a wrong type, is missing or out of range (422).
    Invalid { field: String, reason: String },
    /// The body exceeds the configured limit (413).
    PayloadTooLarge { limit: usize },
    /// A compressed upload unpacks to more than the limit (413).
    UnpackedTooLarge { limit: u64 },
    /// No such job, artifact, preset or route (404).
    NotFound(String),
    /// The job is in a state that does not allow the request (409).
    Conflict(String),
    /// A token is configured and the request lacks it (401).
    Unauthorized,
    /// A state-changing request from another site's page (403).
    Forbidden(String),
    /// The body is not of the media type the route takes (415).
    UnsupportedMediaType(String),
    /// The data directory is full (507); nothing was changed.
    InsufficientStorage(String),
    /// A bug or an I/O failure (500).
    Internal(String),
}

/// A problem details object (RFC 9457).
#[derive(Debug, Serialize, ToSchema)]
pub struct Problem {
    /// A URI reference naming the problem type.
    #[serde(rename = "type")]
    #[schema(example = "/problems/invalid-field")]
    pub type_: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    /// The offending field, as a path like `series[0].t` (422 only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// Why the field is refused, naming the allowed range (422 only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) => StatusCode::BAD_REQUEST,
            ApiError::Invalid { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::PayloadTooLarge { .. } | ApiError::UnpackedTooLarge { .. } => {
                StatusCode::PAYLOAD_TOO_LARGE
            }
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::InsufficientStorage(_) => StatusCode::INSUFFICIENT_STORAGE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ApiError {
        ApiError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    pub fn problem(&self) -> Problem {
        let (slug, title, detail, field, reason) = match self {
            ApiError::MalformedJson(msg) => (
                "malformed-json",
                "Malformed JSON",
                format!("the request body is not valid JSON: {msg}"),
                None,
                None,
            ),
            ApiError::Invalid { field, reason } => (
                "invalid-field",
                "Invalid field",
                format!("field `{field}`: {reason}"),
                Some(field.clone()),
                Some(reason.clone()),
            ),
            ApiError::PayloadTooLarge { limit } => (
                "payload-too-large",
                "Payload too large",
                format!("the request body exceeds the limit of {limit} bytes"),
                None,
                None,
            ),
            ApiError::UnpackedTooLarge { limit } => (
                "payload-too-large",
                "Payload too large",
                format!(
                    "the gzip-compressed file unpacks to more than the limit of {limit} bytes \
                     (--max-unpacked-factor times --max-structure-bytes)"
                ),
                None,
                None,
            ),
            ApiError::NotFound(what) => ("not-found", "Not found", what.clone(), None, None),
            ApiError::Conflict(what) => ("conflict", "Conflict", what.clone(), None, None),
            ApiError::Unauthorized => (
                "unauthorized",
                "Unauthorized",
                "this request needs the header `Authorization: Bearer <CPDMD_TOKEN>`".to_string(),
                None,
                None,
            ),
            ApiError::Forbidden(what) => ("forbidden", "Forbidden", what.clone(), None, None),
            ApiError::UnsupportedMediaType(what) => (
                "unsupported-media-type",
                "Unsupported media type",
                what.clone(),
                None,
                None,
            ),
            ApiError::InsufficientStorage(what) => (
                "insufficient-storage",
                "Insufficient storage",
                what.clone(),
                None,
                None,
            ),
            ApiError::Internal(what) => ("internal", "Internal error", what.clone(), None, None),
        };
        Problem {
            type_: format!("/problems/{slug}"),
            title: title.to_string(),
            status: self.status().as_u16(),
            detail,
            field,
            reason,
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.problem().detail)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(msg) = &self {
            tracing::error!("internal error: {msg}");
        }
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut response = (self.status(), body).into_response();
        let headers = response.headers_mut();
        headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if self == ApiError::Unauthorized {
            headers.insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"cpdmd\""),
            );
        }
        response
    }
}

impl From<FieldError> for ApiError {
    fn from(e: FieldError) -> Self {
        ApiError::Invalid {
            field: e.path,
            reason: e.reason,
        }
    }
}

impl From<SpecError> for ApiError {
    fn from(e: SpecError) -> Self {
        match e {
            SpecError::Invalid(f) => f.into(),
            SpecError::Internal(msg) => ApiError::Internal(msg),
        }
    }
}

/// 507: the data directory is full (`why`, the store's or the file system's error).
fn storage_full(why: impl std::fmt::Display) -> ApiError {
    ApiError::InsufficientStorage(format!(
        "the data directory is full; nothing was changed (delete finished jobs or free space): {why}"
    ))
}

impl From<rusqlite::Error> for ApiError {
    fn from(e: rusqlite::Error) -> Self {
        if crate::store::is_storage_full(&e) {
            storage_full(e)
        } else {
            ApiError::Internal(format!("database: {e}"))
        }
    }
}

impl From<tokio::task::JoinError> for ApiError {
    fn from(e: tokio::task::JoinError) -> Self {
        ApiError::Internal(format!("a blocking task failed: {e}"))
    }
}

impl From<std::io::Error> for ApiError {
    fn from(e: std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::StorageFull {
            storage_full(e)
        } else {
            ApiError::Internal(format!("I/O: {e}"))
        }
    }
}

/// A problem+json answer of a status the error enum does not name (405 of the router, 400 of
/// a path that is not UTF-8, 414, 431): the title from the status, `detail` as given or, when
/// empty, from the status alone.
pub fn status_problem(status: StatusCode, detail: &str) -> Response {
    let detail = if detail.trim().is_empty() {
        status
            .canonical_reason()
            .unwrap_or("error")
            .to_ascii_lowercase()
    } else {
        detail.trim().to_string()
    };
    let title = status.canonical_reason().unwrap_or("Error");
    let problem = Problem {
        type_: format!("/problems/{}", title.to_ascii_lowercase().replace(' ', "-")),
        title: title.to_string(),
        status: status.as_u16(),
        detail,
        field: None,
        reason: None,
    };
    let body = serde_json::to_vec(&problem).unwrap_or_default();
    let mut response = (status, body).into_response();
    response
        .headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problems_carry_status_and_field() {
        let p = ApiError::invalid("series[0].t", "must be in 0..=1e6").problem();
        assert_eq!(p.status, 422);
        assert_eq!(p.field.as_deref(), Some("series[0].t"));
        assert!(p.detail.contains("0..=1e6"));
        let v = serde_json::to_value(ApiError::NotFound("no job x".into()).problem()).unwrap();
        assert_eq!(v["type"], "/problems/not-found");
        assert_eq!(v["status"], 404);
        assert!(v.get("field").is_none());
    }

    #[test]
    fn responses_are_problem_json() {
        let r = ApiError::Unauthorized.into_response();
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
        assert_eq!(r.headers()[header::CONTENT_TYPE], PROBLEM_JSON);
        assert!(r.headers().contains_key(header::WWW_AUTHENTICATE));
        assert_eq!(
            ApiError::PayloadTooLarge { limit: 1 }
                .into_response()
                .status(),
            StatusCode::PAYLOAD_TOO_LARGE
        );
    }
}
