//! The service without any particular job kind: routes, bad input, access rules.

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

#[test]
fn health_catalog_openapi_and_page() {
    let dir = temp_dir();
    let s = Server::start(dir.path());

    let h = s.get("/api/health");
    assert_eq!(h.status, 200, "{}", h.text());
    let h = h.json();
    assert_eq!(h["status"], "ok");
    assert_eq!(h["workers"], 2);

    let kinds = s.get("/api/kinds").json();
    for k in kinds.as_array().unwrap() {
        assert!(
            k["name"].is_string() && k["description"].is_string() && k["schema"].is_object(),
            "{k}"
        );
    }
    let presets = s.get("/api/presets").json();
    for p in presets.as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let one = s.get(&format!("/api/presets/{name}"));
        assert_eq!(one.status, 200);
        assert_eq!(one.json()["spec"]["kind"], p["kind"], "preset {name}");
    }
    s.get("/api/presets/no-such-preset").problem(404);

    let doc = s.get("/api/openapi.json");
    assert_eq!(doc.status, 200);
    let doc = doc.json();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    for p in [
        "/api/jobs",
        "/api/jobs/{id}",
        "/api/jobs/{id}/artifacts/{name}",
        "/api/presets",
        "/api/kinds",
    ] {
        assert!(doc["paths"][p].is_object(), "openapi lacks {p}");
    }
    for k in kinds.as_array().unwrap() {
        let key = format!("spec.{}", k["name"].as_str().unwrap());
        assert!(
            doc["components"]["schemas"][&key].is_object(),
            "openapi lacks {key}"
        );
    }

    let page = s.get("/");
    assert_eq!(page.status, 200);
    assert!(
        page.header("content-type")
            .unwrap()
            .starts_with("text/html")
    );
    assert!(page.text().contains("/app.js"));
    let js = s.get("/app.js");
    assert_eq!(js.status, 200);
    assert!(
        js.header("content-type")
            .unwrap()
            .starts_with("text/javascript")
    );
    assert_eq!(s.get("/style.css").status, 200);
    s.get("/no/such/page").problem(404);
    s.get("/api/nothing").problem(404);
}

#[test]
fn bad_input_is_answered_with_problems() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            extra: &["--max-body-bytes", "2000"],
            ..Options::default()
        },
    );

    // Malformed JSON: 400.
    s.post("/api/jobs", r#"{"kind": "fusion.curve", "#)
        .problem(400);
    s.post("/api/jobs", "").problem(400);
    s.post("/api/jobs", "not json").problem(400);

    // Over the body limit: 413.
    let big = format!(
        r#"{{"kind": "fusion.curve", "pad": "{}"}}"#,
        "x".repeat(5000)
    );
    s.post("/api/jobs", &big).problem(413);

    // Not an object, missing or unknown kind: 422 naming the field.
    let p = s.post("/api/jobs", "[1, 2]").problem(422);
    assert_eq!(p["field"], ".");
    let p = s.post("/api/jobs", r#"{"tau": 1}"#).problem(422);
    assert_eq!(p["field"], "kind");
    let p = s.post("/api/jobs", r#"{"kind": 7}"#).problem(422);
    assert_eq!(p["field"], "kind");
    let p = s
        .post("/api/jobs", r#"{"kind": "no.such.kind"}"#)
        .problem(422);
    assert_eq!(p["field"], "kind");
    assert!(
        p["detail"].as_str().unwrap().contains("no.such.kind"),
        "{p}"
    );
    assert!(p["reason"].is_string());

    // Bad query parameters: 422.
    assert_eq!(
        s.get("/api/jobs?status=bogus").problem(422)["field"],
        "status"
    );
    assert_eq!(s.get("/api/jobs?limit=0").problem(422)["field"], "limit");
    assert_eq!(s.get("/api/jobs?limit=x").problem(422)["field"], "query");

    // Unknown jobs: 404, and artifact names are never paths.
    let missing = "00000000-0000-4000-8000-000000000000";
    s.get(&format!("/api/jobs/{missing}")).problem(404);
    s.delete(&format!("/api/jobs/{missing}")).problem(404);
    s.post(&format!("/api/jobs/{missing}/cancel"), "")
        .problem(404);
    s.get(&format!("/api/jobs/{missing}/artifacts"))
        .problem(404);
    s.get(&format!("/api/jobs/{missing}/artifacts/curve.svg"))
        .problem(404);
    s.get(&format!(
        "/api/jobs/{missing}/artifacts/..%2F..%2Fetc%2Fpasswd"
    ))
    .problem(404);
    s.get("/api/jobs/..%2F..%2Fetc%2Fpasswd/artifacts/passwd")
        .problem(404);
    let r = curl(&[
        "--path-as-is",
        &s.url(&format!(
            "/api/jobs/{missing}/artifacts/../../../../etc/passwd"
        )),
    ]);
    assert_eq!(r.status, 404);

    // Nothing above took the server down.
    assert_eq!(s.get("/api/health").status, 200);
    let list = s.get("/api/jobs").json();
    assert_eq!(list["total"], 0);
}

#[test]
fn token_guards_post_and_delete() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            token: Some("s3cret"),
            ..Options::default()
        },
    );
    let url = s.url("/api/jobs");
    let body = r#"{"kind": "no.such.kind"}"#;
    let r = curl(&["-X", "POST", "--data-binary", body, &url]);
    let p = r.problem(401);
    assert_eq!(p["title"], "Unauthorized");
    assert!(r.header("www-authenticate").unwrap().starts_with("Bearer"));
    curl(&[
        "-X",
        "POST",
        "-H",
        "Authorization: Bearer wrong",
        "--data-binary",
        body,
        &url,
    ])
    .problem(401);
    curl(&[
        "-X",
        "POST",
        "-H",
        "Authorization: s3cret",
        "--data-binary",
        body,
        &url,
    ])
    .problem(401);
    // With the token the request gets through to validation.
    curl(&[
        "-X",
        "POST",
        "-H",
        "Authorization: Bearer s3cret",
        "-H",
        "Content-Type: application/json",
        "--data-binary",
        body,
        &url,
    ])
    .problem(422);
    let missing = s.url("/api/jobs/00000000-0000-4000-8000-000000000000");
    curl(&["-X", "DELETE", &missing]).problem(401);
    curl(&[
        "-X",
        "DELETE",
        "-H",
        "Authorization: Bearer s3cret",
        &missing,
    ])
    .problem(404);
    // GETs stay open.
    assert_eq!(s.get("/api/jobs").status, 200);
    assert_eq!(s.get("/api/health").status, 200);
    assert_eq!(s.get("/").status, 200);
}

/// A second server on a data directory in use is refused at start, naming the first one's
/// process; the first keeps serving, and once it has stopped the directory can be served again.
#[test]
fn a_second_server_on_the_same_data_directory_is_refused() {
    let dir = temp_dir();
    let data = dir.path().join("data");
    let first = Server::start(&data);
    let log = dir.path().join("second.log");
    let out = serve_command(&data, "127.0.0.1:0", &Options::default(), &log)
        .output()
        .unwrap();
    assert!(!out.status.success(), "a second server must not start");
    let err = std::fs::read_to_string(&log).unwrap();
    assert!(
        err.contains("in use by another cpdmd server") && err.contains(&first.pid().to_string()),
        "{err}"
    );
    assert_eq!(first.get("/api/health").status, 200);
    first.kill();
    let again = Server::start(&data);
    assert_eq!(again.get("/api/health").status, 200);
}

#[test]
fn refuses_public_address_without_token() {
    let dir = temp_dir();
    let log = dir.path().join("serve.log");
    let out = serve_command(
        &dir.path().join("data"),
        "0.0.0.0:0",
        &Options::default(),
        &log,
    )
    .output()
    .unwrap();
    assert!(
        !out.status.success(),
        "serve on 0.0.0.0 without a token must fail"
    );
    let err = std::fs::read_to_string(&log).unwrap();
    assert!(
        err.contains("CPDMD_TOKEN") && err.contains("0.0.0.0"),
        "{err}"
    );

    // An empty token counts as none.
    let mut cmd = serve_command(
        &dir.path().join("data"),
        "0.0.0.0:0",
        &Options::default(),
        &log,
    );
    let out = cmd.env("CPDMD_TOKEN", "").output().unwrap();
    assert!(!out.status.success());

    // With a token it starts.
    let mut child = serve_command(
        &dir.path().join("data"),
        "0.0.0.0:0",
        &Options {
            token: Some("t"),
            ..Options::default()
        },
        &log,
    )
    .spawn()
    .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        line.starts_with("cpdmd listening on http://0.0.0.0:"),
        "{line:?}"
    );
}

#[test]
fn listing_stays_fast_and_pages() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    for _ in 0..20 {
        let start = Instant::now();
        let r = s.get("/api/jobs?limit=10&offset=0");
        assert_eq!(r.status, 200);
        assert!(start.elapsed() < Duration::from_millis(500));
        let page = r.json();
        assert_eq!(page["limit"], 10);
        assert!(page["items"].is_array());
    }
}

#[test]
fn run_subcommand_rejects_bad_files() {
    let dir = temp_dir();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{not json").unwrap();
    let out = Command::new(BIN).arg("run").arg(&bad).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not valid JSON"));

    let unknown = dir.path().join("unknown.json");
    std::fs::write(&unknown, r#"{"kind": "no.such.kind"}"#).unwrap();
    let out = Command::new(BIN)
        .arg("run")
        .arg(&unknown)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("kind"));
}
