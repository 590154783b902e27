//! Test harness: starts the real `cpdmd` binary on a free port with a temporary data directory
//! and drives it with the `curl` command.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use serde_json::Value;

pub const BIN: &str = env!("CARGO_BIN_EXE_cpdmd");

/// The long job of the issue (progress and a checkpoint per grid row). The issue's 24 x 24 grid
/// runs in well under a second now, too short to cancel or kill reliably mid-run, so the grid is
/// 96 x 96 (about 11 s on 2 cores).
pub const LONG_SWEEP: &str = r#"{"kind":"fusion.sweep","geometry":"spheres","a0":{"min":0.3,"max":1.0,"n":96},"lambda_a_tau":{"min":0.1,"max":10.0,"n":96}}"#;
/// A small sweep (3 x 3).
pub const SMALL_SWEEP: &str = r#"{"kind":"fusion.sweep","geometry":"spheres","a0":{"min":0.3,"max":1.0,"n":3},"lambda_a_tau":{"min":0.1,"max":10.0,"n":3}}"#;
/// A quick job that writes results.json, curve.csv and curve.svg.
pub const CURVE: &str = r#"{"kind":"fusion.curve","model":{"geometry":"spheres","b":1.0},"tau":1.0,"t_end":3.0,"points":50}"#;

pub struct Server {
    child: Child,
    _stdout: BufReader<ChildStdout>,
    pub base: String,
    pub data: PathBuf,
    pub log: PathBuf,
}

pub struct Options<'a> {
    pub workers: usize,
    pub token: Option<&'a str>,
    pub extra: &'a [&'a str],
}

impl Default for Options<'_> {
    fn default() -> Self {
        Options {
            workers: 2,
            token: None,
            extra: &[],
        }
    }
}

fn unique(prefix: &str) -> String {
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A fresh temporary directory (removed with the returned guard).
pub fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("cpdmd-test-")
        .tempdir()
        .expect("creating a temp dir")
}

/// A `serve` command with a clean environment (no CPDMD_* from the caller).
pub fn serve_command(data: &Path, addr: &str, opts: &Options<'_>, log: &Path) -> Command {
    let mut cmd = Command::new(BIN);
    cmd.arg("serve")
        .args(["--addr", addr])
        .arg("--data")
        .arg(data)
        .args(["--workers", &opts.workers.to_string()])
        .args(opts.extra);
    for (k, _) in std::env::vars() {
        if k.starts_with("CPDMD_") {
            cmd.env_remove(k);
        }
    }
    if let Some(t) = opts.token {
        cmd.env("CPDMD_TOKEN", t);
    }
    cmd.env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).expect("creating the server log"));
    cmd
}

impl Server {
    pub fn start(data: &Path) -> Server {
        Server::start_with(data, &Options::default())
    }

    /// Starts the server on 127.0.0.1 with an OS-chosen port and waits until it listens.
    pub fn start_with(data: &Path, opts: &Options<'_>) -> Server {
        let log = std::env::temp_dir().join(unique("cpdmd-server") + ".log");
        let child = serve_command(data, "127.0.0.1:0", opts, &log)
            .spawn()
            .expect("starting cpdmd");
        Server::listening(child, data, log)
    }

    /// Waits until the started `child` prints the address it listens on.
    fn listening(mut child: Child, data: &Path, log: PathBuf) -> Server {
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let Some(base) = line.trim().strip_prefix("cpdmd listening on ") else {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "server did not start: {line:?}\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            );
        };
        Server {
            base: base.to_string(),
            child,
            _stdout: stdout,
            data: data.to_path_buf(),
            log,
        }
    }

    /// Starts the server with its data directory on a `size_kib` tmpfs of its own, mounted in a
    /// user and mount namespace of its own (`unshare -rm`), so that a test can fill its disk
    /// through [`Server::data_from_outside`]. None, with the reason printed, where the platform
    /// does not allow such a namespace.
    pub fn start_in_tmpfs(data: &Path, size_kib: u64, opts: &Options<'_>) -> Option<Server> {
        std::fs::create_dir_all(data).unwrap();
        let probe = Command::new("unshare")
            .args(["-rm", "sh", "-c"])
            .arg("mount -t tmpfs -o size=64k tmpfs \"$0\"")
            .arg(data)
            .output();
        match probe {
            Ok(out) if out.status.success() => {}
            Ok(out) => {
                println!(
                    "skipped: no tmpfs in a namespace of our own here (unshare -rm): {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                );
                return None;
            }
            Err(e) => {
                println!("skipped: unshare is not available: {e}");
                return None;
            }
        }
        let log = std::env::temp_dir().join(unique("cpdmd-server") + ".log");
        let serve = serve_command(data, "127.0.0.1:0", opts, &log);
        let mut cmd = Command::new("unshare");
        cmd.args(["-rm", "sh", "-c"])
            .arg(format!(
                "mount -t tmpfs -o size={size_kib}k tmpfs \"$0\" && exec \"$@\""
            ))
            .arg(data)
            .arg(serve.get_program())
            .args(serve.get_args());
        for (k, v) in serve.get_envs() {
            match v {
                Some(v) => cmd.env(k, v),
                None => cmd.env_remove(k),
            };
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).unwrap());
        let child = cmd.spawn().expect("starting cpdmd in a namespace");
        Some(Server::listening(child, data, log))
    }

    /// The server's data directory as this process reaches it: through `/proc/<pid>/root`
    /// when the server runs in a mount namespace of its own.
    pub fn data_from_outside(&self) -> PathBuf {
        let root = PathBuf::from(format!("/proc/{}/root", self.child.id()));
        root.join(self.data.strip_prefix("/").unwrap_or(&self.data))
    }

    /// The server's peak resident memory so far (VmHWM), bytes; None off Linux.
    pub fn peak_rss_bytes(&self) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib * 1024)
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// The server's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kills the server with SIGKILL (no shutdown of any kind).
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    pub fn get(&self, path: &str) -> Resp {
        curl(&[&self.url(path)])
    }

    pub fn post(&self, path: &str, body: &str) -> Resp {
        curl(&[
            "-X",
            "POST",
            "-H",
            "Content-Type: application/json",
            "--data-binary",
            body,
            &self.url(path),
        ])
    }

    /// POSTs the file at `file` as the raw body (an upload) to `path` (with its query).
    pub fn upload(&self, path: &str, file: &Path) -> Resp {
        let at = format!("@{}", file.display());
        curl(&[
            "-X",
            "POST",
            "-H",
            "Content-Type: application/octet-stream",
            "--data-binary",
            &at,
            &self.url(path),
        ])
    }

    pub fn delete(&self, path: &str) -> Resp {
        curl(&["-X", "DELETE", &self.url(path)])
    }

    /// Submits a spec and returns the job id (asserting 202).
    pub fn submit(&self, spec: &str) -> String {
        let r = self.post("/api/jobs", spec);
        assert_eq!(r.status, 202, "submit {spec}: {}", r.text());
        let id = r.json()["id"].as_str().unwrap().to_string();
        assert_eq!(
            r.header("location").as_deref(),
            Some(format!("/api/jobs/{id}").as_str())
        );
        id
    }

    pub fn job(&self, id: &str) -> Value {
        let r = self.get(&format!("/api/jobs/{id}"));
        assert_eq!(r.status, 200, "{}", r.text());
        r.json()
    }

    /// Polls a job until `pred` holds, panicking after `timeout`.
    pub fn wait_job(&self, id: &str, timeout: Duration, pred: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let job = self.job(id);
            if pred(&job) {
                return job;
            }
            if start.elapsed() > timeout {
                panic!(
                    "job {id} did not reach the expected state in {timeout:?}: {job}\n{}",
                    self.log()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Waits until job `id` has written its first checkpoint.
    pub fn wait_checkpoint(&self, id: &str) {
        let checkpoint = self.data.join("jobs").join(id).join(".checkpoint");
        let waited = Instant::now();
        while !checkpoint.exists() {
            let job = self.job(id);
            assert!(
                !matches!(job["status"].as_str(), Some("succeeded" | "failed")),
                "job {id} ended before its first checkpoint (make its run longer): {job}"
            );
            assert!(
                waited.elapsed() < Duration::from_secs(120),
                "no checkpoint: {job}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Kills the server (SIGKILL), starts it again on the same data and waits for job `id`:
    /// it succeeds, resumed from a checkpoint (`resumed_from_step` > 0). Its summary.
    pub fn kill_and_resume(self, id: &str, opts: &Options<'_>) -> (Server, Value) {
        let data = self.data.clone();
        self.kill();
        let s = Server::start_with(&data, opts);
        let done = s.wait_finished(id, Duration::from_secs(300));
        assert_eq!(done["status"], "succeeded", "{done}");
        let summary = done["summary"].clone();
        assert!(
            summary["resumed_from_step"].as_u64().unwrap() > 0,
            "the job did not resume from its checkpoint: {summary}"
        );
        (s, summary)
    }

    /// The bytes of one artifact (asserting a 200).
    pub fn artifact(&self, id: &str, name: &str) -> Vec<u8> {
        let r = self.get(&format!("/api/jobs/{id}/artifacts/{name}"));
        assert_eq!(r.status, 200, "{name}: {}", r.text());
        r.body
    }

    /// Asserts that the job's artifact listing holds every name of `want`.
    pub fn assert_artifacts(&self, id: &str, want: &[&str]) {
        let list = self.get(&format!("/api/jobs/{id}/artifacts")).json();
        let names: Vec<&str> = list["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["name"].as_str().unwrap())
            .collect();
        for name in want {
            assert!(names.contains(name), "{name} missing from {names:?}");
        }
    }

    /// Asserts that job `id` wrote only artifacts its kind declares (`GET /api/kinds`), and
    /// every one the kind writes always when it succeeded.
    pub fn assert_declared_artifacts(&self, id: &str) {
        let job = self.job(id);
        let kinds = self.get("/api/kinds").json();
        let kind = kinds
            .as_array()
            .unwrap()
            .iter()
            .find(|k| k["name"] == job["kind"])
            .expect("the job's kind");
        let declared: Vec<(&str, bool)> = kind["artifacts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| (a["name"].as_str().unwrap(), a["when"].is_null()))
            .collect();
        let list = self.get(&format!("/api/jobs/{id}/artifacts")).json();
        let written: Vec<&str> = list["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["name"].as_str().unwrap())
            .collect();
        // A declared `<k>` stands for a number: `snapshot_<k>.svg` is `snapshot_1.svg`, ….
        let matches = |declared: &str, name: &str| match declared.split_once("<k>") {
            Some((prefix, suffix)) => name
                .strip_prefix(prefix)
                .and_then(|rest| rest.strip_suffix(suffix))
                .is_some_and(|k| !k.is_empty() && k.chars().all(|c| c.is_ascii_digit())),
            None => declared == name,
        };
        for name in &written {
            assert!(
                declared.iter().any(|(d, _)| matches(d, name)),
                "{} wrote {name}, which it does not declare: {declared:?}",
                job["kind"]
            );
        }
        if job["status"] == "succeeded" {
            for (name, always) in &declared {
                assert!(
                    !always || written.contains(name),
                    "{} did not write {name}: {written:?}",
                    job["kind"]
                );
            }
        }
    }

    /// Waits until job `id` has finished and checks its artifacts against its kind's
    /// declaration ([`Server::assert_declared_artifacts`]).
    pub fn wait_finished(&self, id: &str, timeout: Duration) -> Value {
        let job = self.wait_job(id, timeout, |j| {
            matches!(
                j["status"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            )
        });
        self.assert_declared_artifacts(id);
        job
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.log);
    }
}

#[derive(Debug)]
pub struct Resp {
    pub status: u16,
    /// Response headers, names lower-cased.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Resp {
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }

    pub fn header(&self, name: &str) -> Option<String> {
        self.headers
            .iter()
            .rev()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.clone())
    }

    /// Asserts a problem+json answer with this status and returns it.
    pub fn problem(&self, status: u16) -> Value {
        assert_eq!(self.status, status, "{}", self.text());
        assert_eq!(
            self.header("content-type").as_deref(),
            Some("application/problem+json"),
            "{}",
            self.text()
        );
        let p = self.json();
        assert_eq!(p["status"], status);
        for k in ["type", "title", "detail"] {
            assert!(p[k].is_string(), "problem lacks {k}: {p}");
        }
        p
    }
}

/// Runs `curl` with `args` and returns status, headers and body.
pub fn curl(args: &[&str]) -> Resp {
    let headers_file = std::env::temp_dir().join(unique("cpdmd-curl") + ".headers");
    let out = Command::new("curl")
        .args(["-sS", "--max-time", "30", "-D"])
        .arg(&headers_file)
        .args(args)
        .output()
        .expect("running curl (is it installed?)");
    let raw = std::fs::read_to_string(&headers_file).unwrap_or_default();
    let _ = std::fs::remove_file(&headers_file);
    assert!(
        out.status.success(),
        "curl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // With `Expect: 100-continue` there are several header blocks; the last one counts.
    let block = raw
        .split("\r\n\r\n")
        .filter(|b| b.starts_with("HTTP/"))
        .last()
        .unwrap_or("");
    let mut lines = block.lines();
    let status = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    Resp {
        status,
        headers,
        body: out.stdout,
    }
}

/// `cpdmd run SPEC --out OUT --data DATA`, asserting success: its summary (stdout) and its
/// progress log (stderr).
pub fn run_cli(spec: &Path, out: &Path, data: &Path) -> (Value, String) {
    let run = Command::new(BIN)
        .arg("run")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .arg("--data")
        .arg(data)
        .output()
        .expect("running cpdmd run");
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{stderr}");
    (
        serde_json::from_slice(&run.stdout).expect("the summary on stdout"),
        stderr,
    )
}
