//! Hostile input through the real server: a fuzz pass of a few thousand generated bad requests
//! (every kind's preset spec mutated leaf by leaf: wrong types, non-finite and near-overflow
//! numbers, overlong strings, unknown fields), cross-site requests, errors the framework makes
//! itself, paging offsets that would wrap, and the values that used to pass validation and
//! then hang or fail a job. Every answer must be 202 or a 4xx problem+json, in bounded time,
//! and the server must stay up.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

/// One HTTP/1.1 exchange on a fresh connection: status, content type and body.
struct Answer {
    status: u16,
    content_type: String,
    body: Vec<u8>,
}

fn exchange(base: &str, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Answer {
    let addr = base.trim_start_matches("http://");
    let mut stream = TcpStream::connect(addr).expect("connecting to the server");
    stream
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (name, value) in headers {
        head.push_str(&format!("{name}: {value}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).unwrap();
    stream.write_all(body).unwrap();
    let mut raw = Vec::new();
    let _ = stream.read_to_end(&mut raw);
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or(raw.len());
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut rest = raw[(split + 4).min(raw.len())..].to_vec();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let header = |name: &str| {
        head.lines()
            .filter_map(|l| l.split_once(':'))
            .find(|(k, _)| k.trim().eq_ignore_ascii_case(name))
            .map(|(_, v)| v.trim().to_string())
    };
    if header("transfer-encoding").is_some_and(|v| v.eq_ignore_ascii_case("chunked")) {
        rest = dechunk(&rest);
    }
    Answer {
        status,
        content_type: header("content-type").unwrap_or_default(),
        body: rest,
    }
}

fn dechunk(mut data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(end) = data.windows(2).position(|w| w == b"\r\n") {
        let size =
            usize::from_str_radix(String::from_utf8_lossy(&data[..end]).trim(), 16).unwrap_or(0);
        if size == 0 {
            break;
        }
        let start = end + 2;
        out.extend_from_slice(&data[start..(start + size).min(data.len())]);
        data = &data[(start + size + 2).min(data.len())..];
    }
    out
}

/// Asserts a 4xx problem+json whose `status` is the HTTP status.
fn assert_problem(answer: &Answer, what: &str) -> Value {
    assert!(
        (400..500).contains(&answer.status),
        "{what}: status {} {}",
        answer.status,
        String::from_utf8_lossy(&answer.body)
    );
    assert_eq!(answer.content_type, "application/problem+json", "{what}");
    let p: Value = serde_json::from_slice(&answer.body)
        .unwrap_or_else(|e| panic!("{what}: not JSON ({e}): {:?}", answer.body));
    assert_eq!(p["status"], answer.status, "{what}: {p}");
    p
}

const JSON: (&str, &str) = ("Content-Type", "application/json");

/// Every mutation of one leaf or container of `spec` that a hostile client would try.
fn mutations(spec: &Value) -> Vec<Value> {
    let mut paths = Vec::new();
    collect_paths(spec, &mut Vec::new(), &mut paths);
    let long = "x".repeat(10_000);
    let mut out = Vec::new();
    for path in paths {
        let original = lookup(spec, &path).clone();
        let mut replacements = vec![
            json!("x"),
            Value::Null,
            json!(true),
            json!([]),
            json!({}),
            json!(long),
            json!(-1),
            json!(0),
        ];
        if let Some(v) = original.as_f64() {
            replacements.extend([
                json!(1.7976931348623157e308),
                json!(-1.7976931348623157e308),
                json!(1e308),
                json!(5e-324),
                json!(1e20),
                json!(-v),
                json!(v * (1.0 + 1e-9)),
                json!(v * 1e6),
            ]);
        }
        if original.is_object() {
            let mut with_unknown = original.clone();
            with_unknown["zz_unknown_field"] = json!(1);
            replacements.push(with_unknown);
        }
        if let Some(items) = original.as_array()
            && let Some(first) = items.first()
        {
            replacements.push(json!(vec![first.clone(); 5000]));
        }
        for r in replacements {
            let mut mutated = spec.clone();
            *lookup_mut(&mut mutated, &path) = r;
            out.push(mutated);
        }
    }
    out
}

#[derive(Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn collect_paths(v: &Value, prefix: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    if !prefix.is_empty() {
        out.push(prefix.clone());
    }
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                if prefix.is_empty() && k == "kind" {
                    continue;
                }
                prefix.push(Step::Key(k.clone()));
                collect_paths(child, prefix, out);
                prefix.pop();
            }
        }
        // The first three entries of an array stand for the rest.
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate().take(3) {
                prefix.push(Step::Index(i));
                collect_paths(child, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn lookup<'a>(v: &'a Value, path: &[Step]) -> &'a Value {
    path.iter().fold(v, |v, s| match s {
        Step::Key(k) => &v[k.as_str()],
        Step::Index(i) => &v[*i],
    })
}

fn lookup_mut<'a>(v: &'a mut Value, path: &[Step]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        Step::Key(k) => &mut v[k.as_str()],
        Step::Index(i) => &mut v[*i],
    })
}

/// A few thousand generated bad requests: every answer is 202 (a mutation that is still a
/// valid spec; the job is cancelled at once) or a 4xx problem+json, none takes more than a few
/// seconds, and the server answers its health check at the end.
#[test]
fn generated_bad_requests_get_problems_and_leave_the_server_up() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            workers: 1,
            ..Options::default()
        },
    );
    let presets = s.get("/api/presets").json();
    let mut bodies: Vec<Vec<u8>> = Vec::new();
    for preset in presets.as_array().unwrap() {
        // Every preset's spec, mutated leaf by leaf; a fixed stride keeps each preset's share
        // at most 150 requests.
        let all = mutations(&preset["spec"]);
        let stride = all.len().div_ceil(150).max(1);
        bodies.extend(
            all.iter()
                .step_by(stride)
                .map(|m| serde_json::to_vec(m).unwrap()),
        );
    }
    for raw in [
        &b"{"[..],
        b"NaN",
        b"{\"kind\": NaN}",
        b"{\"kind\": \"fusion.curve\", \"tau\": Infinity}",
        b"[]",
        b"null",
        b"{\"kind\": 7}",
        b"{\"kind\": \"no.such.kind\"}",
        b"\xff\xfe",
    ] {
        bodies.push(raw.to_vec());
    }
    bodies.push(format!("{}1{}", "[".repeat(5000), "]".repeat(5000)).into_bytes());
    bodies.push(
        format!(
            r#"{{"kind": "fusion.curve", "model": {}, "tau": 1, "t_end": 2}}"#,
            "{\"a\":".repeat(200) + "1" + &"}".repeat(200)
        )
        .into_bytes(),
    );
    let started = Instant::now();
    let (mut accepted, mut refused) = (0, 0);
    let mut slowest = Duration::ZERO;
    for body in &bodies {
        let t = Instant::now();
        let answer = exchange(&s.base, "POST", "/api/jobs", &[JSON], body);
        let took = t.elapsed();
        slowest = slowest.max(took);
        assert!(
            took < Duration::from_secs(10),
            "{took:?} for {}",
            String::from_utf8_lossy(&body[..body.len().min(300)])
        );
        if answer.status == 202 {
            accepted += 1;
            let job: Value = serde_json::from_slice(&answer.body).unwrap();
            let id = job["id"].as_str().unwrap();
            let cancel = exchange(&s.base, "POST", &format!("/api/jobs/{id}/cancel"), &[], b"");
            assert!(
                matches!(cancel.status, 202 | 409),
                "cancel: {}",
                cancel.status
            );
        } else {
            refused += 1;
            assert_problem(
                &answer,
                &String::from_utf8_lossy(&body[..body.len().min(300)]),
            );
        }
    }
    println!(
        "{} requests ({accepted} accepted and cancelled, {refused} refused) in {:.1?}, slowest {slowest:?}",
        bodies.len(),
        started.elapsed()
    );
    assert!(bodies.len() >= 2000, "only {} requests", bodies.len());
    let health = s.get("/api/health").json();
    assert_eq!(health["status"], "ok", "{health}");
}

/// A page of another site cannot submit, cancel or delete: a body that is not JSON is 415 (a
/// browser sends text/plain, form and multipart bodies cross-site without asking), and a
/// foreign `Origin` or `Sec-Fetch-Site` is 403. curl, scripts and the server's own page pass.
#[test]
fn cross_site_requests_are_refused() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let evil = ("Origin", "http://evil.example");
    for content_type in [
        "text/plain",
        "application/x-www-form-urlencoded",
        "multipart/form-data; boundary=x",
    ] {
        let a = exchange(
            &s.base,
            "POST",
            "/api/jobs",
            &[("Content-Type", content_type)],
            CURVE.as_bytes(),
        );
        assert_eq!(a.status, 415, "{content_type}");
        assert_problem(&a, content_type);
        let a = exchange(
            &s.base,
            "POST",
            "/api/jobs",
            &[("Content-Type", content_type), evil],
            CURVE.as_bytes(),
        );
        assert_eq!(a.status, 403, "{content_type} from another origin");
        assert_problem(&a, content_type);
    }
    let a = exchange(&s.base, "POST", "/api/jobs", &[], CURVE.as_bytes());
    assert_eq!(a.status, 415, "no Content-Type");
    let a = exchange(
        &s.base,
        "POST",
        "/api/jobs",
        &[JSON, evil],
        CURVE.as_bytes(),
    );
    assert_eq!(a.status, 403);
    let a = exchange(
        &s.base,
        "POST",
        "/api/jobs",
        &[JSON, ("Sec-Fetch-Site", "cross-site")],
        CURVE.as_bytes(),
    );
    assert_eq!(a.status, 403);
    let a = exchange(
        &s.base,
        "POST",
        "/api/jobs",
        &[JSON, ("Origin", "null")],
        CURVE.as_bytes(),
    );
    assert_eq!(a.status, 403);
    // The server's own page: its Origin is the server's address.
    let own = s.base.clone();
    let a = exchange(
        &s.base,
        "POST",
        "/api/jobs",
        &[
            JSON,
            ("Origin", own.as_str()),
            ("Sec-Fetch-Site", "same-origin"),
        ],
        CURVE.as_bytes(),
    );
    assert_eq!(a.status, 202, "{}", String::from_utf8_lossy(&a.body));
    let id = serde_json::from_slice::<Value>(&a.body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    s.wait_finished(&id, Duration::from_secs(60));
    let a = exchange(&s.base, "DELETE", &format!("/api/jobs/{id}"), &[evil], b"");
    assert_eq!(a.status, 403);
    assert_eq!(s.job(&id)["status"], "succeeded", "the job is still there");
    let a = exchange(
        &s.base,
        "POST",
        "/api/structures",
        &[evil, ("Content-Type", "chemical/x-pdb")],
        b"ATOM",
    );
    assert_eq!(a.status, 403);
    // GETs stay open to any origin (they change nothing).
    let a = exchange(&s.base, "GET", "/api/jobs", &[evil], b"");
    assert_eq!(a.status, 200);
}

/// Errors the framework makes itself are problem+json too: 405, a path that is not UTF-8,
/// an overlong request target (414) and oversized headers (431); offsets that would wrap a
/// signed 64-bit integer are 422.
#[test]
fn every_error_is_problem_json() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let a = exchange(&s.base, "PUT", "/api/jobs", &[JSON], b"{}");
    assert_eq!(a.status, 405);
    assert_problem(&a, "PUT /api/jobs");
    let a = exchange(&s.base, "GET", "/api/jobs/%ff%fe", &[], b"");
    assert_eq!(a.status, 400);
    assert_problem(&a, "non-UTF-8 path");
    let long = format!("/api/jobs?kind={}", "k".repeat(20_000));
    let a = exchange(&s.base, "GET", &long, &[], b"");
    assert_eq!(a.status, 414);
    assert_problem(&a, "long target");
    let big = "v".repeat(8_000);
    let headers: Vec<(String, String)> = (0..6)
        .map(|i| (format!("X-Big-{i}"), big.clone()))
        .collect();
    let refs: Vec<(&str, &str)> = headers
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    let a = exchange(&s.base, "GET", "/api/jobs", &refs, b"");
    assert_eq!(a.status, 431);
    assert_problem(&a, "big headers");
    for path in [
        "/api/jobs?limit=2&offset=18446744073709551615",
        "/api/jobs?offset=9223372036854775808",
        "/api/structures?offset=18446744073709551615",
    ] {
        let a = exchange(&s.base, "GET", path, &[], b"");
        assert_eq!(a.status, 422, "{path}");
        assert_eq!(assert_problem(&a, path)["field"], "offset");
    }
    let a = exchange(
        &s.base,
        "GET",
        "/api/jobs?offset=9223372036854775807",
        &[],
        b"",
    );
    assert_eq!(a.status, 200);
    let page: Value = serde_json::from_slice(&a.body).unwrap();
    assert_eq!(page["items"], json!([]));
    assert_eq!(page["next_offset"], Value::Null);
}

/// Specs that used to be accepted and then hung a worker, failed at run time or "succeeded"
/// with meaningless numbers are refused at submit, naming the field.
#[test]
fn values_the_engines_cannot_take_are_refused_at_submit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let preset = s.get("/api/presets/spheres-S1").json()["spec"].clone();
    for (index, huge) in [(28, 1.7976931348623157e308), (0, 1e308), (3, -5.0)] {
        let mut spec = preset.clone();
        spec["series"][0]["y"][index] = json!(huge);
        let p = s.post("/api/jobs", &spec.to_string()).problem(422);
        assert_eq!(p["field"], format!("series[0].y[{index}]"), "{p}");
    }
    let mut spec = preset.clone();
    spec["series"][0]["sigma"] = json!(vec![
        1e-300;
        spec["series"][0]["t"].as_array().unwrap().len()
    ]);
    let p = s.post("/api/jobs", &spec.to_string()).problem(422);
    assert_eq!(p["field"], "series[0].sigma[0]", "{p}");
    let tau = CURVE.replace(r#""tau":1.0"#, r#""tau":1e12"#);
    let p = s.post("/api/jobs", &tau).problem(422);
    assert_eq!(p["field"], "tau", "{p}");
    let step = r#"{"kind": "cpd.aggregate", "cells": 20, "parameters": {"time_step": 1e-2}}"#;
    let p = s.post("/api/jobs", step).problem(422);
    assert_eq!(p["field"], "parameters.time_step", "{p}");
    assert!(p["reason"].as_str().unwrap().contains("stable"), "{p}");
    let step = r#"{"kind": "cpd.aggregate", "cells": 20, "parameters": {"time_step": 4e-4}}"#;
    s.post("/api/jobs", step).problem(422);
    // A trajectory selection is at most 4096 characters; one that long validates in a
    // fraction of a second on the 37,001-atom bilayer (16 KB took 8.6 s before).
    let clause = "name P N or ";
    let long = clause.repeat(4096 / clause.len() - 1) + "name P";
    assert!(long.len() <= 4096);
    let spec = |selection: &str| {
        json!({"kind": "md.run", "structure": {"preset": "fs-bilayer"}, "duration_ps": 0.1,
               "trajectory": {"interval_ps": 0.1, "selection": selection}})
        .to_string()
    };
    let started = Instant::now();
    let r = s.post("/api/jobs", &spec(&long));
    assert_eq!(r.status, 202, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    s.post(&format!("/api/jobs/{id}/cancel"), "");
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    let too_long = format!("{long} or name C21");
    let p = s.post("/api/jobs", &spec(&too_long)).problem(422);
    assert_eq!(p["field"], "trajectory.selection", "{p}");
    assert!(p["reason"].as_str().unwrap().contains("4096"), "{p}");
    // Slower particles (friction 4) take a 4x larger step.
    let slow = r#"{"kind": "cpd.aggregate", "cells": 20, "equilibration_time": 0.1, "parameters": {"time_step": 4e-4, "friction": 4.0}}"#;
    let r = s.post("/api/jobs", slow);
    assert_eq!(r.status, 202, "{}", r.text());
}
