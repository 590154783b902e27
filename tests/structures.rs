//! Uploaded structures (/api/structures) and the check that job specs name existing uploads.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use serde_json::{Value, json};

/// 1,157 TIP3P waters (3,471 atoms) in a 32.637 Å cube, written by OpenMM.
fn water_box() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/md/water_box.pdb")
}

fn system_xml_gz() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/md/fs_system_openmm.xml.gz")
}

/// Posts the file at `file` as the raw body of `POST /api/structures?{query}`.
fn upload(s: &Server, query: &str, file: &Path, content_type: &str, auth: Option<&str>) -> Resp {
    let body = format!("@{}", file.display());
    let ct = format!("Content-Type: {content_type}");
    let auth = auth.map(|t| format!("Authorization: Bearer {t}"));
    let mut args = vec!["-X", "POST", "-H", &ct, "--data-binary", &body];
    if let Some(a) = &auth {
        args.extend(["-H", a.as_str()]);
    }
    let url = s.url(&format!("/api/structures?{query}"));
    args.push(&url);
    curl(&args)
}

fn upload_text(s: &Server, dir: &Path, query: &str, text: &str) -> Resp {
    let file = dir.join("upload.pdb");
    std::fs::write(&file, text).unwrap();
    upload(s, query, &file, "chemical/x-pdb", None)
}

/// One HETATM record in the fixed PDB columns (81 bytes with the newline).
fn hetatm(serial: usize, name: &str, residue: usize, xyz: [f64; 3], element: &str) -> String {
    format!(
        "HETATM{:>5} {:<4} HOH A{:>4}    {:>8.3}{:>8.3}{:>8.3}  1.00  0.00          {:>2}  \n",
        serial % 100_000,
        name,
        residue % 10_000,
        xyz[0],
        xyz[1],
        xyz[2],
        element
    )
}

#[test]
fn upload_list_show_download_delete() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let original = std::fs::read(water_box()).unwrap();

    let r = upload(
        &s,
        "format=pdb&name=water%20box",
        &water_box(),
        "chemical/x-pdb",
        None,
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let up = r.json();
    let id = up["id"].as_str().unwrap().to_string();
    assert_eq!(
        r.header("location").as_deref(),
        Some(format!("/api/structures/{id}").as_str())
    );
    assert_eq!(up["format"], "pdb");
    assert_eq!(up["name"], "water box");
    assert_eq!(up["atoms"], 3471);
    assert_eq!(up["bytes"], original.len());
    assert_eq!(up["box_angstrom"], json!([32.637, 32.637, 32.637]));
    assert_eq!(up["gzip"], false);
    assert!(up["created_at"].as_str().unwrap().ends_with('Z'));
    assert!(
        s.data.join(format!("structures/{id}.pdb")).is_file(),
        "stored under <data>/structures"
    );

    // A gzip-compressed System XML, detected by its magic bytes.
    let r = upload(
        &s,
        "format=openmm-system-xml",
        &system_xml_gz(),
        "application/octet-stream",
        None,
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let xml = r.json();
    assert_eq!(
        (&xml["format"], &xml["gzip"], &xml["atoms"], &xml["name"]),
        (
            &json!("openmm-system-xml"),
            &json!(true),
            &Value::Null,
            &Value::Null
        )
    );
    let xml_id = xml["id"].as_str().unwrap();

    // Listing: newest first, paged like /api/jobs.
    let page = s.get("/api/structures").json();
    assert_eq!(page["total"], 2);
    assert_eq!(page["items"][0]["id"], xml_id);
    assert_eq!(page["items"][1]["id"], id.as_str());
    let page = s.get("/api/structures?limit=1").json();
    assert_eq!(
        (
            page["items"].as_array().unwrap().len(),
            &page["next_offset"]
        ),
        (1, &json!(1))
    );
    s.get("/api/structures?limit=0").problem(422);

    let one = s.get(&format!("/api/structures/{id}"));
    assert_eq!(one.status, 200);
    assert_eq!(one.json(), up);

    let file = s.get(&format!("/api/structures/{id}/file"));
    assert_eq!(file.status, 200);
    assert_eq!(
        file.header("content-type").as_deref(),
        Some("chemical/x-pdb")
    );
    assert!(file.body == original, "the file comes back byte-identical");
    let gz = s.get(&format!("/api/structures/{xml_id}/file"));
    assert_eq!(
        gz.header("content-type").as_deref(),
        Some("application/gzip")
    );
    assert!(gz.body == std::fs::read(system_xml_gz()).unwrap());

    // Ids are UUIDs looked up in the table, never paths.
    s.get("/api/structures/no-such-id").problem(404);
    s.get("/api/structures/..%2F..%2Fcpdmd.sqlite/file")
        .problem(404);
    s.get(&format!("/api/structures/{}", uuid::Uuid::new_v4()))
        .problem(404);

    // `cpdmd run` finds a structure uploaded to the server through the same data directory.
    let spec = dir.path().join("job.json");
    let mut job: Value = serde_json::from_str(CURVE).unwrap();
    job["structure"] = json!({"upload": id});
    std::fs::write(&spec, job.to_string()).unwrap();
    let run = |data: &Path| {
        Command::new(BIN)
            .arg("run")
            .arg(&spec)
            .arg("--out")
            .arg(dir.path().join("run-out"))
            .arg("--data")
            .arg(data)
            .env_remove("CPDMD_DATA")
            .output()
            .unwrap()
    };
    let found = run(&s.data);
    let stderr = String::from_utf8_lossy(&found.stderr);
    assert!(!stderr.contains("no uploaded structure"), "{stderr}");
    let elsewhere = run(&dir.path().join("elsewhere"));
    let stderr = String::from_utf8_lossy(&elsewhere.stderr);
    assert!(!elsewhere.status.success());
    assert!(
        stderr.contains("structure.upload") && stderr.contains("no uploaded structure"),
        "{stderr}"
    );

    let r = s.delete(&format!("/api/structures/{id}"));
    assert_eq!(r.status, 204, "{}", r.text());
    s.get(&format!("/api/structures/{id}")).problem(404);
    s.get(&format!("/api/structures/{id}/file")).problem(404);
    s.delete(&format!("/api/structures/{id}")).problem(404);
    assert!(!s.data.join(format!("structures/{id}.pdb")).exists());
    assert_eq!(s.get("/api/structures").json()["total"], 1);
}

#[test]
fn invalid_uploads_are_422_naming_the_problem() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let text = std::fs::read_to_string(water_box()).unwrap();

    // Line 3 is the first HETATM; break its x coordinate.
    let broken: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 2 {
                format!("{}{:>8}{}", &l[..30], "x.300", &l[38..])
            } else {
                l.to_string()
            }
        })
        .collect();
    let p = upload_text(&s, dir.path(), "", &(broken.join("\n") + "\n")).problem(422);
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.contains("line 3") && detail.contains("x.300"), "{p}");
    assert_eq!(p["field"], ".");

    let p = upload_text(&s, dir.path(), "", "REMARK nothing here\nEND\n").problem(422);
    assert!(p["detail"].as_str().unwrap().contains("no ATOM"), "{p}");
    let p = upload_text(&s, dir.path(), "", "").problem(422);
    assert!(p["detail"].as_str().unwrap().contains("empty"), "{p}");
    let bad_utf8 = dir.path().join("latin1.pdb");
    std::fs::write(&bad_utf8, b"REMARK caf\xe9\n").unwrap();
    let p = upload(&s, "", &bad_utf8, "text/plain", None).problem(422);
    assert!(p["detail"].as_str().unwrap().contains("UTF-8"), "{p}");

    let p = upload_text(&s, dir.path(), "format=gromacs", &text).problem(422);
    assert_eq!(p["field"], "format");
    let long = "n".repeat(201);
    let p = upload_text(&s, dir.path(), &format!("name={long}"), &text).problem(422);
    assert_eq!(p["field"], "name");
    let p = upload_text(&s, dir.path(), "format=openmm-system-xml", &text).problem(422);
    assert!(p["detail"].as_str().unwrap().contains("<System>"), "{p}");
    let p = upload(
        &s,
        "",
        &water_box(),
        "multipart/form-data; boundary=x",
        None,
    )
    .problem(422);
    assert_eq!(p["field"], "Content-Type");

    assert_eq!(s.get("/api/structures").json()["total"], 0);
    let stored = std::fs::read_dir(dir.path().join("structures"))
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(stored, 0, "refused uploads leave no file");
}

#[test]
fn job_specs_naming_a_missing_upload_are_refused_at_submit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let missing = "0b7c0f52-6a1e-4f0c-9d7e-2f6c1d9a4e11";
    let mut spec: Value = serde_json::from_str(CURVE).unwrap();
    spec["structure"] = json!({"upload": missing});
    let p = s.post("/api/jobs", &spec.to_string()).problem(422);
    assert_eq!(p["field"], "structure.upload", "{p}");
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains("no uploaded structure with id") && detail.contains(missing),
        "{p}"
    );
    // Not a UUID, and deeper in the spec.
    spec["structure"] = json!({"preset": "md-FS"});
    spec["systems"] = json!([{"preset": "x"}, {"upload": "../../etc/passwd"}]);
    let p = s.post("/api/jobs", &spec.to_string()).problem(422);
    assert_eq!(p["field"], "systems[1].upload", "{p}");
    assert_eq!(s.get("/api/jobs").json()["total"], 0);
}

#[test]
fn upload_limit_is_its_own_and_oversized_uploads_are_413() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            extra: &[
                "--max-structure-bytes",
                "100000",
                "--max-body-bytes",
                "2000",
            ],
            ..Options::default()
        },
    );
    // 281 kB over a 100 kB limit.
    let p = upload(&s, "", &water_box(), "chemical/x-pdb", None).problem(413);
    assert!(p["detail"].as_str().unwrap().contains("100000"), "{p}");
    assert_eq!(s.get("/api/health").status, 200, "the server keeps serving");

    // 100 waters (24 kB): over the JSON limit of the other routes, within this route's own.
    let mut text =
        String::from("CRYST1   10.000   10.000   10.000  90.00  90.00  90.00 P 1           1\n");
    for w in 0..100 {
        let o = [(w % 10) as f64, (w / 10) as f64, 0.0];
        text += &hetatm(3 * w + 1, " O", w + 1, o, "O");
        text += &hetatm(3 * w + 2, " H1", w + 1, [o[0] + 0.96, o[1], o[2]], "H");
        text += &hetatm(3 * w + 3, " H2", w + 1, [o[0], o[1] + 0.96, o[2]], "H");
    }
    assert!(text.len() > 2000);
    let r = upload_text(&s, dir.path(), "", &text);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["atoms"], 300);
    assert_eq!(r.json()["box_angstrom"], json!([10.0, 10.0, 10.0]));
    let big_job = format!(
        r#"{{"kind": "fusion.curve", "pad": "{}"}}"#,
        "x".repeat(5000)
    );
    s.post("/api/jobs", &big_job).problem(413);
}

#[test]
fn a_17_megabyte_pdb_uploads_with_the_default_limit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    // 70,000 waters on a grid: 210,000 atoms, 81 bytes a record; serials and residue numbers
    // wrap at the width of their columns as OpenMM writes them.
    let waters = 70_000;
    let mut text = String::with_capacity(waters * 3 * 81 + 100);
    text += "CRYST1  150.000  150.000  150.000  90.00  90.00  90.00 P 1           1\n";
    for w in 0..waters {
        let o = [
            (w % 48) as f64 * 3.1,
            ((w / 48) % 48) as f64 * 3.1,
            (w / 2304) as f64 * 3.1,
        ];
        text += &hetatm(3 * w + 1, " O", w + 1, o, "O");
        text += &hetatm(3 * w + 2, " H1", w + 1, [o[0] + 0.957, o[1], o[2]], "H");
        text += &hetatm(
            3 * w + 3,
            " H2",
            w + 1,
            [o[0] - 0.24, o[1] + 0.927, o[2]],
            "H",
        );
    }
    text += "END\n";
    assert!(text.len() > 16 * 1024 * 1024, "{} bytes", text.len());
    let r = upload_text(&s, dir.path(), "name=big", &text);
    assert_eq!(r.status, 201, "{}", r.text());
    let up = r.json();
    assert_eq!(up["atoms"], 3 * waters);
    assert_eq!(up["bytes"], text.len());
    let id = up["id"].as_str().unwrap();
    let back = s.get(&format!("/api/structures/{id}/file"));
    assert!(
        back.body == text.as_bytes(),
        "the file comes back byte-identical"
    );
}

/// A 10⁶-atom PDB (56 MB, the probe's size) is checked line by line at upload: the server's
/// peak memory grows by the body it holds and a few bytes per atom, not by a parsed structure
/// (640 MB before the streaming scanner; the bound here is generous).
#[test]
fn a_million_atom_pdb_uploads_in_bounded_memory() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let atoms = 1_000_000;
    let mut text = String::with_capacity(atoms * 56 + 100);
    text += "CRYST1  400.000  400.000  400.000  90.00  90.00  90.00 P 1           1\n";
    for i in 0..atoms {
        let (x, y, z) = (
            (i % 100) as f64 * 3.9,
            ((i / 100) % 100) as f64 * 3.9,
            (i / 10_000) as f64 * 3.9,
        );
        text += &format!(
            "ATOM  {:>5}  O   HOH {:>4}    {x:>8.3}{y:>8.3}{z:>8.3}\n",
            (i + 1) % 100_000,
            (i / 3 + 1) % 10_000
        );
    }
    let before = s.peak_rss_bytes();
    let r = upload_text(&s, dir.path(), "name=million", &text);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["atoms"], atoms);
    if let (Some(before), Some(after)) = (before, s.peak_rss_bytes()) {
        let grown = after.saturating_sub(before);
        println!(
            "{} MB uploaded; peak RSS {} MB -> {} MB (+{} MB)",
            text.len() >> 20,
            before >> 20,
            after >> 20,
            grown >> 20
        );
        assert!(grown < 400 << 20, "the upload took {} MB", grown >> 20);
    }
}

/// Non-finite coordinates, NaN angles and empty or negative boxes are refused naming the line.
#[test]
fn pdb_numbers_that_are_no_numbers_are_refused() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let atom = |x: &str| format!("ATOM      1  O   HOH     1    {x:>8}   0.000   0.000\n");
    for (text, line) in [
        (atom("nan"), 1),
        (atom("inf"), 1),
        (format!("{}{}", atom("1.0"), atom("-infinity")), 2),
        (
            format!(
                "CRYST1  NaN      10.000   10.000  90.00  90.00  90.00 P 1\n{}",
                atom("1.0")
            ),
            1,
        ),
        (
            format!(
                "CRYST1   10.000   10.000   10.000    NaN  90.00  90.00 P 1\n{}",
                atom("1.0")
            ),
            1,
        ),
        (
            format!(
                "CRYST1    0.000   10.000   10.000  90.00  90.00  90.00 P 1\n{}",
                atom("1.0")
            ),
            1,
        ),
        (
            format!(
                "CRYST1  -10.000   10.000   10.000  90.00  90.00  90.00 P 1\n{}",
                atom("1.0")
            ),
            1,
        ),
    ] {
        let r = upload_text(&s, dir.path(), "", &text);
        let p = r.problem(422);
        assert!(
            p["detail"]
                .as_str()
                .unwrap()
                .contains(&format!("PDB line {line}")),
            "{text:?}: {p}"
        );
    }
}

#[test]
fn uploads_and_deletes_need_the_token() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            token: Some("s3cret"),
            ..Options::default()
        },
    );
    upload(&s, "", &water_box(), "chemical/x-pdb", None).problem(401);
    let r = upload(&s, "", &water_box(), "chemical/x-pdb", Some("s3cret"));
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    assert_eq!(s.get("/api/structures").status, 200, "GETs stay open");
    s.delete(&format!("/api/structures/{id}")).problem(401);
    let r = curl(&[
        "-X",
        "DELETE",
        "-H",
        "Authorization: Bearer s3cret",
        &s.url(&format!("/api/structures/{id}")),
    ]);
    assert_eq!(r.status, 204, "{}", r.text());
}

#[test]
fn openapi_lists_the_structure_routes() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let doc = s.get("/api/openapi.json").json();
    for (path, methods) in [
        ("/api/structures", &["post", "get"][..]),
        ("/api/structures/{id}", &["get", "delete"][..]),
        ("/api/structures/{id}/file", &["get"][..]),
    ] {
        for m in methods {
            assert!(
                doc["paths"][path][m].is_object(),
                "openapi lacks {m} {path}"
            );
        }
    }
    assert!(doc["components"]["schemas"]["StructureView"].is_object());
}
