//! Spec parsing and range checks shared by every job kind: serde parsing that names the field
//! path, range checks that name the allowed range, the JSON schema of a spec, and the geometry
//! of a pair of aggregates (fusion theory and CPD scenes).

use crate::jobs::kind::FieldError;
use fusion::Geometry;
use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Parses a whole spec (its `kind` tag removed) into `T`, naming the failing field.
pub fn parse<T: DeserializeOwned>(spec: &serde_json::Value) -> Result<T, FieldError> {
    let mut body = spec.clone();
    if let Some(object) = body.as_object_mut() {
        object.remove("kind");
    }
    serde_path_to_error::deserialize(&body).map_err(FieldError::from_serde)
}

/// `lo <= value <= hi` and finite, or a field error naming the range.
pub fn check(path: &str, value: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must be a finite number in [{lo}, {hi}] (got {value})"),
        ))
    }
}

/// `value > lo`, `value <= hi` and finite.
pub fn check_positive(path: &str, value: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must be a finite number in (0, {hi}] (got {value})"),
        ))
    }
}

pub fn check_count(path: &str, n: usize, lo: usize, hi: usize) -> Result<(), FieldError> {
    if (lo..=hi).contains(&n) {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must hold between {lo} and {hi} entries (got {n})"),
        ))
    }
}

/// Every value finite and in [lo, hi], or a field error naming the first that is not.
pub fn check_each(path: &str, values: &[f64], lo: f64, hi: f64) -> Result<(), FieldError> {
    match values
        .iter()
        .position(|v| !(v.is_finite() && *v >= lo && *v <= hi))
    {
        Some(i) => Err(FieldError::new(
            format!("{path}[{i}]"),
            format!(
                "must be a finite number in [{lo}, {hi}] (got {})",
                values[i]
            ),
        )),
        None => Ok(()),
    }
}

/// Every string field named `key` in a spec, at any depth: its JSON path (as
/// serde_path_to_error writes paths, e.g. `structure.upload` or `systems[1].upload`), its value
/// and the object that holds it.
pub fn string_fields<'a>(
    spec: &'a serde_json::Value,
    key: &str,
) -> Vec<(
    String,
    &'a str,
    &'a serde_json::Map<String, serde_json::Value>,
)> {
    fn walk<'a>(
        value: &'a serde_json::Value,
        key: &str,
        path: &mut String,
        found: &mut Vec<(
            String,
            &'a str,
            &'a serde_json::Map<String, serde_json::Value>,
        )>,
    ) {
        match value {
            serde_json::Value::Object(map) => {
                for (name, child) in map {
                    let len = path.len();
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(name);
                    match child {
                        serde_json::Value::String(text) if name == key => {
                            found.push((path.clone(), text, map));
                        }
                        _ => walk(child, key, path, found),
                    }
                    path.truncate(len);
                }
            }
            serde_json::Value::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    let len = path.len();
                    path.push_str(&format!("[{i}]"));
                    walk(item, key, path, found);
                    path.truncate(len);
                }
            }
            _ => {}
        }
    }
    let mut found = Vec::new();
    walk(spec, key, &mut String::new(), &mut found);
    found
}

/// The JSON schema of a spec type, with the `kind` tag it is posted under.
pub fn schema_with_kind<T: JsonSchema>(kind: &str) -> serde_json::Value {
    let mut schema = serde_json::to_value(schemars::schema_for!(T)).unwrap_or_default();
    if let Some(object) = schema.as_object_mut() {
        if let Some(props) = object.get_mut("properties").and_then(|p| p.as_object_mut()) {
            props.insert("kind".into(), serde_json::json!({ "const": kind }));
        }
        if let Some(required) = object.get_mut("required").and_then(|r| r.as_array_mut()) {
            required.insert(0, serde_json::json!("kind"));
        }
    }
    schema
}

/// The shape of the fusing aggregates: spheres or cylinders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GeometrySpec {
    Spheres,
    Cylinders,
}

impl From<GeometrySpec> for Geometry {
    fn from(g: GeometrySpec) -> Self {
        match g {
            GeometrySpec::Spheres => Geometry::Spheres,
            GeometrySpec::Cylinders => Geometry::Cylinders,
        }
    }
}

/// Refuses a field of the object at `path` (`""`: the spec itself) that the schema of `T`
/// does not name: serde's `deny_unknown_fields` for a struct that flattens another.
pub fn known_fields<T: JsonSchema>(spec: &serde_json::Value, path: &str) -> Result<(), FieldError> {
    let schema = serde_json::to_value(schemars::schema_for!(T)).unwrap_or_default();
    let Some(known) = schema.get("properties").and_then(|p| p.as_object()) else {
        return Ok(());
    };
    let Some(object) = spec.as_object() else {
        return Ok(());
    };
    match object
        .keys()
        .find(|key| key.as_str() != "kind" && !known.contains_key(key.as_str()))
    {
        Some(key) => Err(FieldError::new(
            format!("{path}{key}"),
            format!(
                "unknown field; expected one of {}",
                known
                    .keys()
                    .map(String::as_str)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
        None => Ok(()),
    }
}
