//! The OpenAPI description, generated from the handler annotations and the view types; the
//! spec schema of every job kind comes from the registry at start.

use axum::Json;
use axum::extract::State;
use serde_json::{Value, json};
use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};

use super::AppState;
use super::error::Problem;
use super::views::{
    ArtifactList, ArtifactView, Health, JobPage, JobSpec, JobStatus, JobView, KindView, PresetView,
};
use crate::jobs::registry::Registry;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "cpdmd",
        description = "Runs scientific engines (fusion theory, CPD, MD) as jobs. When the server \
                       has CPDMD_TOKEN set, POST and DELETE need `Authorization: Bearer <token>`."
    ),
    paths(
        super::jobs::submit_job,
        super::jobs::list_jobs,
        super::jobs::get_job,
        super::jobs::delete_job,
        super::jobs::cancel_job,
        super::jobs::list_artifacts,
        super::jobs::get_artifact,
        super::catalog::list_kinds,
        super::catalog::list_presets,
        super::catalog::get_preset,
        super::catalog::health,
    ),
    components(schemas(
        JobSpec, JobView, JobStatus, JobPage, ArtifactView, ArtifactList, KindView, PresetView,
        Health, Problem
    )),
    modifiers(&BearerAuth),
    tags((name = "jobs", description = "Submit and follow jobs"),
         (name = "catalog", description = "Job kinds, presets, health"))
)]
struct ApiDoc;

/// The complete document: the generated one plus a `spec.<kind>` schema per kind, and `JobSpec`
/// replaced by a `oneOf` over them, discriminated by `kind`.
pub fn document(registry: &Registry) -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).unwrap_or_else(|_| json!({}));
    doc["info"]["version"] = json!(env!("CARGO_PKG_VERSION"));
    if registry.kinds().is_empty() {
        return doc;
    }
    let mut refs = Vec::new();
    let mut mapping = serde_json::Map::new();
    for kind in registry.kinds() {
        let mut schema = (kind.schema)();
        if let Some(obj) = schema.as_object_mut() {
            obj.remove("$schema");
            obj.entry("description")
                .or_insert_with(|| json!(kind.description));
        }
        let key = format!("spec.{}", kind.name);
        let reference = format!("#/components/schemas/{key}");
        doc["components"]["schemas"][&key] = schema;
        refs.push(json!({"$ref": reference}));
        mapping.insert(kind.name.to_string(), json!(reference));
    }
    doc["components"]["schemas"]["JobSpec"] = json!({
        "description": "A job spec: `kind` selects the schema.",
        "oneOf": refs,
        "discriminator": {"propertyName": "kind", "mapping": mapping},
    });
    doc
}

/// The OpenAPI 3.1 description of this API.
pub async fn openapi_json(State(state): State<AppState>) -> Json<Value> {
    Json((*state.openapi).clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn document_lists_every_route() {
        let doc = document(&Registry::builtin());
        let paths = doc["paths"].as_object().unwrap();
        for p in [
            "/api/jobs",
            "/api/jobs/{id}",
            "/api/jobs/{id}/cancel",
            "/api/jobs/{id}/artifacts",
            "/api/jobs/{id}/artifacts/{name}",
            "/api/kinds",
            "/api/presets",
            "/api/presets/{name}",
            "/api/health",
        ] {
            assert!(paths.contains_key(p), "missing {p}");
        }
        assert!(doc["components"]["schemas"]["JobView"].is_object());
        assert!(doc["components"]["schemas"]["Problem"].is_object());
        for k in Registry::builtin().kinds() {
            assert!(doc["components"]["schemas"][format!("spec.{}", k.name)].is_object());
        }
    }
}
