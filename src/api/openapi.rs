//! The OpenAPI description, generated from the handler annotations and the view types; the
//! spec schema of every job kind comes from the registry at start.

use axum::Json;
use axum::extract::State;
use serde_json::{Value, json};
use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};

use super::AppState;
use super::error::Problem;
use super::structures::{StructureFormatName, StructurePage, StructureView};
use super::trajectories::{TrajectoryPage, TrajectoryView};
use super::views::{
    ArtifactDocView, ArtifactList, ArtifactView, Health, JobPage, JobSpec, JobStatus, JobView,
    KindView, PresetView, RateView,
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
        super::jobs::resume_job,
        super::jobs::list_artifacts,
        super::jobs::get_artifact,
        super::catalog::list_kinds,
        super::catalog::list_presets,
        super::catalog::get_preset,
        super::catalog::health,
        super::structures::upload_structure,
        super::structures::list_structures,
        super::structures::get_structure,
        super::structures::get_structure_file,
        super::structures::delete_structure,
        super::trajectories::upload_trajectory,
        super::trajectories::list_trajectories,
        super::trajectories::get_trajectory,
        super::trajectories::delete_trajectory,
    ),
    components(schemas(
        JobSpec, JobView, JobStatus, JobPage, ArtifactView, ArtifactList, KindView, PresetView,
        ArtifactDocView,
        RateView, Health, Problem, StructureView, StructurePage, StructureFormatName,
        TrajectoryView, TrajectoryPage
    )),
    modifiers(&BearerAuth),
    tags((name = "jobs", description = "Submit and follow jobs"),
         (name = "catalog", description = "Job kinds, presets, health"),
         (name = "structures", description = "Uploaded structures: PDB and OpenMM System XML for MD jobs; PDB, GRO and PSF topologies of uploaded trajectories"),
         (name = "trajectories", description = "Uploaded trajectories of other engines: DCD, XTC, TRR with a topology for membrane.analyze; LAMMPS dumps and extended XYZ of CPD particles for cpd.analyze"))
)]
struct ApiDoc;

/// Rewrites the local references of a standalone JSON schema (`#/$defs/X`, `#/definitions/X`)
/// to the component names its definitions get in the OpenAPI document.
fn rewrite_refs(value: &mut Value, names: &std::collections::HashMap<String, String>) {
    match value {
        Value::Object(map) => {
            if let Some(Value::String(r)) = map.get_mut("$ref") {
                let local = r
                    .strip_prefix("#/$defs/")
                    .or_else(|| r.strip_prefix("#/definitions/"));
                if let Some(name) = local.and_then(|n| names.get(n)) {
                    *r = format!("#/components/schemas/{name}");
                }
            }
            for v in map.values_mut() {
                rewrite_refs(v, names);
            }
        }
        Value::Array(items) => {
            for v in items {
                rewrite_refs(v, names);
            }
        }
        _ => {}
    }
}

/// Moves the definitions of a kind's schema into `components.schemas` (keeping a name when the
/// definition is the same as one there already, else prefixing it with the kind) and returns
/// the schema with its references rewritten.
fn hoist_definitions(doc: &mut Value, kind: &str, mut schema: Value) -> Value {
    let mut defs = serde_json::Map::new();
    if let Some(obj) = schema.as_object_mut() {
        obj.remove("$schema");
        for key in ["$defs", "definitions"] {
            if let Some(Value::Object(d)) = obj.remove(key) {
                defs.extend(d);
            }
        }
    }
    // Compare with what is there already as it would look once its references are rewritten.
    let identity = defs.keys().map(|n| (n.clone(), n.clone())).collect();
    let components = &doc["components"]["schemas"];
    let mut names = std::collections::HashMap::new();
    for (name, def) in &defs {
        let mut rewritten = def.clone();
        rewrite_refs(&mut rewritten, &identity);
        let taken = components
            .get(name)
            .is_some_and(|existing| *existing != rewritten);
        let component = if taken {
            format!("{kind}.{name}")
        } else {
            name.clone()
        };
        names.insert(name.clone(), component);
    }
    for (name, mut def) in defs {
        rewrite_refs(&mut def, &names);
        doc["components"]["schemas"][&names[&name]] = def;
    }
    rewrite_refs(&mut schema, &names);
    schema
}

/// The complete document: the generated one plus a `spec.<kind>` schema per kind (its
/// definitions hoisted into the components), and `JobSpec` replaced by a `oneOf` over them,
/// discriminated by `kind`.
pub fn document(registry: &Registry) -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).unwrap_or_else(|_| json!({}));
    doc["info"]["version"] = json!(env!("CARGO_PKG_VERSION"));
    if registry.kinds().is_empty() {
        return doc;
    }
    let mut refs = Vec::new();
    let mut mapping = serde_json::Map::new();
    for kind in registry.kinds() {
        let mut schema = hoist_definitions(&mut doc, kind.name, (kind.schema)());
        if let Some(obj) = schema.as_object_mut() {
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

    /// Every `$ref` of the document points at a schema that exists.
    fn assert_refs_resolve(doc: &Value) {
        fn walk(v: &Value, doc: &Value) {
            match v {
                Value::Object(map) => {
                    if let Some(Value::String(r)) = map.get("$ref") {
                        let name = r
                            .strip_prefix("#/components/schemas/")
                            .unwrap_or_else(|| panic!("non-component reference {r}"));
                        assert!(
                            doc["components"]["schemas"].get(name).is_some(),
                            "dangling reference {r}"
                        );
                    }
                    map.values().for_each(|x| walk(x, doc));
                }
                Value::Array(items) => items.iter().for_each(|x| walk(x, doc)),
                _ => {}
            }
        }
        walk(doc, doc);
    }

    #[test]
    fn kind_definitions_are_hoisted() {
        use crate::jobs::kind::{JobKind, Limits};
        fn ok(_: &Value, _: &Limits) -> Result<(), crate::jobs::kind::FieldError> {
            Ok(())
        }
        fn run(
            _: &Value,
            _: &mut crate::jobs::context::JobContext,
        ) -> Result<Value, crate::jobs::kind::JobError> {
            Ok(json!({}))
        }
        let a = JobKind {
            name: "t.a",
            description: "a",
            validate: ok,
            run,
            schema: || {
                json!({"$schema": "x", "type": "object",
                "properties": {"m": {"$ref": "#/$defs/Model"}, "r": {"$ref": "#/$defs/Range"}},
                "$defs": {"Model": {"type": "object", "properties": {"r": {"$ref": "#/$defs/Range"}}},
                          "Range": {"type": "number"}}})
            },
            artifacts: &[],
        };
        let b = JobKind {
            name: "t.b",
            schema: || {
                json!({"type": "object", "properties": {"m": {"$ref": "#/definitions/Model"}},
                "definitions": {"Model": {"type": "string"}}})
            },
            ..a
        };
        let doc = document(&Registry::new(vec![a, b], Vec::new()));
        assert_refs_resolve(&doc);
        let schemas = &doc["components"]["schemas"];
        assert_eq!(schemas["Range"]["type"], "number");
        assert_eq!(schemas["Model"]["type"], "object");
        assert_eq!(schemas["t.b.Model"]["type"], "string");
        assert!(schemas["spec.t.a"].get("$defs").is_none());
    }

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
            "/api/structures",
            "/api/structures/{id}",
            "/api/structures/{id}/file",
        ] {
            assert!(paths.contains_key(p), "missing {p}");
        }
        assert!(doc["components"]["schemas"]["JobView"].is_object());
        assert!(doc["components"]["schemas"]["Problem"].is_object());
        for k in Registry::builtin().kinds() {
            assert!(doc["components"]["schemas"][format!("spec.{}", k.name)].is_object());
        }
        assert_refs_resolve(&doc);
    }
}
