//! The registry of job kinds and presets.

use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::jobs::kind::{FieldError, JobKind, Limits, Preset};

/// Why a spec was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SpecError {
    /// The spec is wrong (answered 422).
    Invalid(FieldError),
    /// The validator itself crashed (answered 500).
    Internal(String),
}

pub struct Registry {
    kinds: Vec<JobKind>,
    presets: Vec<Preset>,
}

impl Registry {
    pub fn new(kinds: Vec<JobKind>, presets: Vec<Preset>) -> Registry {
        let mut seen = std::collections::HashSet::new();
        for k in &kinds {
            assert!(seen.insert(k.name), "job kind {} registered twice", k.name);
        }
        let mut seen = std::collections::HashSet::new();
        for p in &presets {
            assert!(
                seen.insert(p.name.as_str()),
                "preset {} registered twice",
                p.name
            );
        }
        Registry { kinds, presets }
    }

    /// The kinds and presets compiled into this binary.
    pub fn builtin() -> Registry {
        let mut kinds = Vec::new();
        kinds.extend(crate::jobs::fusion::kinds());
        kinds.extend(crate::jobs::cpd::kinds());
        kinds.extend(crate::jobs::md::kinds());
        kinds.extend(crate::jobs::membrane::kinds());
        let mut presets = Vec::new();
        presets.extend(crate::jobs::fusion::presets());
        presets.extend(crate::jobs::cpd::presets());
        presets.extend(crate::jobs::md::presets());
        Registry::new(kinds, presets)
    }

    pub fn kinds(&self) -> &[JobKind] {
        &self.kinds
    }

    pub fn kind(&self, name: &str) -> Option<&JobKind> {
        self.kinds.iter().find(|k| k.name == name)
    }

    /// The README's table of the artifacts of every kind (between its `artifacts` markers).
    #[cfg(test)]
    pub fn artifacts_table(&self) -> String {
        let mut table =
            String::from("| Kind | Artifacts (always) | Artifacts (when) |\n|---|---|---|\n");
        for kind in &self.kinds {
            let always: Vec<String> = kind
                .artifacts
                .iter()
                .filter(|a| a.when.is_none())
                .map(|a| format!("`{}`", a.name))
                .collect();
            let sometimes: Vec<String> = kind
                .artifacts
                .iter()
                .filter_map(|a| a.when.map(|w| format!("`{}` ({w})", a.name)))
                .collect();
            table.push_str(&format!(
                "| `{}` | {} | {} |\n",
                kind.name,
                always.join(", "),
                sometimes.join(", ")
            ));
        }
        table
    }

    pub fn presets(&self) -> &[Preset] {
        &self.presets
    }

    pub fn preset(&self, name: &str) -> Option<&Preset> {
        self.presets.iter().find(|p| p.name == name)
    }

    fn kind_names(&self) -> String {
        if self.kinds.is_empty() {
            return "(no job kinds are compiled into this build)".to_string();
        }
        let names: Vec<_> = self.kinds.iter().map(|k| k.name).collect();
        format!("one of: {}", names.join(", "))
    }

    /// Checks the whole spec: an object whose `"kind"` names a registered kind, then that kind's
    /// own validation.
    pub fn validate(
        &self,
        spec: &serde_json::Value,
        limits: &Limits,
    ) -> Result<&JobKind, SpecError> {
        let Some(obj) = spec.as_object() else {
            return Err(SpecError::Invalid(FieldError::new(
                ".",
                "a job spec must be a JSON object with a \"kind\" field",
            )));
        };
        let kind_name = match obj.get("kind") {
            None => {
                return Err(SpecError::Invalid(FieldError::new(
                    "kind",
                    format!("missing field `kind`; expected {}", self.kind_names()),
                )));
            }
            Some(serde_json::Value::String(s)) => s.as_str(),
            Some(other) => {
                return Err(SpecError::Invalid(FieldError::new(
                    "kind",
                    format!("expected a string, found {other}; {}", self.kind_names()),
                )));
            }
        };
        let Some(kind) = self.kind(kind_name) else {
            return Err(SpecError::Invalid(FieldError::new(
                "kind",
                format!(
                    "unknown job kind {kind_name:?}; expected {}",
                    self.kind_names()
                ),
            )));
        };
        match catch_unwind(AssertUnwindSafe(|| (kind.validate)(spec, limits))) {
            Ok(Ok(())) => Ok(kind),
            Ok(Err(e)) => Err(SpecError::Invalid(e)),
            Err(panic) => Err(SpecError::Internal(format!(
                "validation of {} crashed: {}",
                kind.name,
                crate::jobs::worker::panic_message(&panic)
            ))),
        }
    }
}

#[cfg(test)]
mod tests {

    /// The README's artifact table is the one the kinds declare (regenerate it from this
    /// test's message), and every kind declares results.json and at least one SVG with a CSV.
    #[test]
    fn the_readme_lists_the_artifacts_the_kinds_declare() {
        let registry = Registry::builtin();
        let table = registry.artifacts_table();
        let readme = include_str!("../../README.md");
        let begin = "<!-- artifacts:begin -->\n";
        let end = "<!-- artifacts:end -->";
        let inside = readme
            .split_once(begin)
            .and_then(|(_, rest)| rest.split_once(end))
            .map(|(inside, _)| inside);
        assert_eq!(
            inside,
            Some(table.as_str()),
            "README.md's artifact table differs from the code's; put this between the markers:\n{table}"
        );
        for kind in registry.kinds() {
            let names: Vec<&str> = kind.artifacts.iter().map(|a| a.name).collect();
            assert!(names.contains(&"results.json"), "{}", kind.name);
            // An export hands a model to another engine: it computes nothing to plot.
            if kind.name.ends_with(".export") {
                continue;
            }
            assert!(names.iter().any(|n| n.ends_with(".svg")), "{}", kind.name);
            assert!(names.iter().any(|n| n.ends_with(".csv")), "{}", kind.name);
        }
    }
    use super::*;
    use crate::jobs::context::JobContext;
    use crate::jobs::kind::JobError;
    use serde_json::{Value, json};

    fn validate_echo(spec: &Value, _: &Limits) -> Result<(), FieldError> {
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct Spec {
            kind: String,
            n: u32,
        }
        let spec: Spec = serde_path_to_error::deserialize(spec).map_err(FieldError::from_serde)?;
        if spec.n > 10 {
            return Err(FieldError::new("n", "must be in 0..=10"));
        }
        Ok(())
    }

    fn validate_panics(_: &Value, _: &Limits) -> Result<(), FieldError> {
        panic!("boom")
    }

    fn run_echo(spec: &Value, _: &mut JobContext) -> Result<Value, JobError> {
        Ok(spec.clone())
    }

    fn registry() -> Registry {
        let echo = JobKind {
            name: "test.echo",
            description: "echo",
            validate: validate_echo,
            run: run_echo,
            schema: || json!({"type": "object"}),
            artifacts: &[],
        };
        let panics = JobKind {
            name: "test.panics",
            validate: validate_panics,
            ..echo
        };
        Registry::new(vec![echo, panics], Vec::new())
    }

    fn field(r: Result<&JobKind, SpecError>) -> String {
        match r {
            Err(SpecError::Invalid(e)) => e.path,
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn validation_names_the_field() {
        let r = registry();
        let l = Limits::default();
        assert_eq!(
            r.validate(&json!({"kind": "test.echo", "n": 3}), &l)
                .unwrap()
                .name,
            "test.echo"
        );
        assert_eq!(field(r.validate(&json!([1]), &l)), ".");
        assert_eq!(field(r.validate(&json!({}), &l)), "kind");
        assert_eq!(field(r.validate(&json!({"kind": 3}), &l)), "kind");
        assert_eq!(field(r.validate(&json!({"kind": "nope"}), &l)), "kind");
        assert_eq!(
            field(r.validate(&json!({"kind": "test.echo", "n": "x"}), &l)),
            "n"
        );
        assert_eq!(
            field(r.validate(&json!({"kind": "test.echo", "n": 11}), &l)),
            "n"
        );
        assert!(matches!(
            r.validate(&json!({"kind": "test.panics"}), &l),
            Err(SpecError::Internal(_))
        ));
    }

    #[test]
    fn builtin_registry_is_consistent() {
        let r = Registry::builtin();
        let l = Limits::default();
        for p in r.presets() {
            let kind = r
                .validate(&p.spec, &l)
                .unwrap_or_else(|e| panic!("preset {}: {e:?}", p.name));
            assert_eq!(kind.name, p.kind, "preset {}", p.name);
        }
        for k in r.kinds() {
            assert!((k.schema)().is_object(), "schema of {}", k.name);
        }
    }

    /// Every built-in preset passes its kind's validation under the default limits (the
    /// full-length CPD scenes included).
    #[test]
    fn every_builtin_preset_is_valid() {
        let r = Registry::builtin();
        let l = Limits::default();
        for p in r.presets() {
            if let Err(e) = r.validate(&p.spec, &l) {
                panic!("preset {}: {e:?}", p.name);
            }
        }
    }
}
