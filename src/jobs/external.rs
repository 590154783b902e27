//! Runs on other engines (GROMACS, OpenMM, LAMMPS): the commands the operator configured, and a
//! supervised process that outlives the server.
//!
//! The commands come only from the server's configuration (`--gromacs`, `--gromacs-mdrun`,
//! `--openmm-python`, `--lammps`), never from a request: a spec chooses an engine by name, and the job runs
//! the configured command with arguments and files of its own making, in its own directory.
//!
//! The process runs in its own process group with its output in a log file and its pid in
//! `engine.pid`, so a server killed with `kill -9` leaves it running: the job, resumed when the
//! server comes back, finds the pid and waits for that process again (re-attaches) instead of
//! starting a second one. A cancel sends SIGTERM to the group (GROMACS writes a checkpoint and
//! stops; the OpenMM script saves one) and, after a grace period, SIGKILL.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;

/// The operator's commands, each split into words (no shell is involved).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EngineCommands {
    /// The `gmx` binary for `grompp` and `energy` (e.g. `gmx`, `gmx_d`).
    pub gromacs: Option<Vec<String>>,
    /// The command that runs `mdrun` (default `<gromacs> mdrun`), e.g.
    /// `srun gmx_mpi mdrun -ntomp 8`; the job appends `-deffnm run -cpi run.cpt`.
    pub gromacs_mdrun: Option<Vec<String>>,
    /// The Python interpreter (with OpenMM) that runs `run_openmm.py`, e.g. `python3` or
    /// `srun --gpus 1 python3`.
    pub openmm_python: Option<Vec<String>>,
    /// The LAMMPS binary that runs cpd.export's deck, e.g. `lmp` or `srun lmp`; the job appends
    /// `-in <input> -log log.lammps`.
    pub lammps: Option<Vec<String>>,
}

/// The engines other than this one that a job may hand its run to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Gromacs,
    Openmm,
    Lammps,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::Gromacs => "gromacs",
            Engine::Openmm => "openmm",
            Engine::Lammps => "lammps",
        }
    }
}

impl EngineCommands {
    /// No external engines (the default of a server started without the flags).
    pub const NONE: EngineCommands = EngineCommands {
        gromacs: None,
        gromacs_mdrun: None,
        openmm_python: None,
        lammps: None,
    };

    /// Whether `engine` is configured, and if not, what the operator would set.
    pub fn check(&self, engine: Engine) -> Result<(), String> {
        match engine {
            Engine::Gromacs if self.gromacs.is_none() => Err(
                "this server runs no GROMACS: its operator starts it with --gromacs <gmx binary> \
                 (and optionally --gromacs-mdrun <launcher and mdrun>)"
                    .into(),
            ),
            Engine::Openmm if self.openmm_python.is_none() => Err(
                "this server runs no OpenMM: its operator starts it with --openmm-python \
                 <python with openmm>"
                    .into(),
            ),
            Engine::Lammps if self.lammps.is_none() => Err(
                "this server runs no LAMMPS: its operator starts it with --lammps <lmp binary or \
                 launcher>"
                    .into(),
            ),
            _ => Ok(()),
        }
    }

    /// `gmx` and a subcommand.
    pub fn gmx(&self, subcommand: &str) -> Vec<String> {
        let mut argv = self.gromacs.clone().unwrap_or_default();
        argv.push(subcommand.into());
        argv
    }

    /// The mdrun command line.
    pub fn mdrun(&self) -> Vec<String> {
        self.gromacs_mdrun
            .clone()
            .unwrap_or_else(|| self.gmx("mdrun"))
    }

    pub fn python(&self) -> Vec<String> {
        self.openmm_python.clone().unwrap_or_default()
    }

    pub fn lmp(&self) -> Vec<String> {
        self.lammps.clone().unwrap_or_default()
    }
}

/// A configured command line, split into words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Argv(pub Vec<String>);

/// Splits a configured command into words (whitespace; no quoting, no shell).
pub fn words(command: &str) -> Result<Argv, String> {
    let argv: Vec<String> = command.split_whitespace().map(String::from).collect();
    if argv.is_empty() {
        return Err("an empty command".into());
    }
    Ok(Argv(argv))
}

/// Where a supervised process's pid is kept, in its working directory.
const PID_FILE: &str = "engine.pid";
/// How long a cancelled process has to stop after SIGTERM before SIGKILL.
const GRACE: Duration = Duration::from_secs(60);
/// How often the process, the cancel flag and the progress are looked at.
const POLL: Duration = Duration::from_millis(250);

/// How a supervised run ended.
#[derive(Debug, PartialEq, Eq)]
pub enum Ending {
    /// Exited with status 0 (or, re-attached, exited: the caller checks the outputs).
    Exited,
    Failed(String),
    Cancelled,
}

/// The process: our child, or one a previous server process started (re-attached by pid).
enum Running {
    Child(Child),
    Adopted(i32),
}

fn alive(pid: i32) -> bool {
    // Signal 0 tests for existence; a zombie (exited, not yet reaped) counts as gone.
    // SAFETY: kill with signal 0 sends nothing.
    let exists = unsafe { libc::kill(pid, 0) } == 0;
    exists
        && std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| {
                !s.rsplit(')')
                    .next()
                    .unwrap_or("")
                    .trim_start()
                    .starts_with('Z')
            })
            .unwrap_or(true)
}

/// Whether process `pid` works in `dir` (a pid the system reused for another program does not).
fn runs_in(pid: i32, dir: &Path) -> bool {
    let cwd = std::fs::read_link(format!("/proc/{pid}/cwd"));
    match (cwd, dir.canonicalize()) {
        (Ok(cwd), Ok(dir)) => cwd == dir,
        _ => false,
    }
}

fn signal_group(pid: i32, signal: i32) {
    // SAFETY: signalling the process group the supervised process leads.
    unsafe {
        libc::kill(-pid, signal);
    }
}

/// The end of a growing log file (its last 64 KiB), as text: what progress is read from, at
/// a cost that does not grow with the run.
pub fn log_end(path: &Path) -> Option<String> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut file = std::fs::File::open(path).ok()?;
    let length = file.metadata().ok()?.len();
    file.seek(SeekFrom::Start(length.saturating_sub(64 * 1024)))
        .ok()?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes).ok()?;
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

/// The last lines of a log, for a failure message.
pub fn log_tail(path: &Path, lines: usize) -> String {
    let text = log_end(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Runs `argv` in `dir` with stdout and stderr appended to `log`, or re-attaches to the process
/// `dir`'s pid file names when it still runs; until it ends, calls `on_poll` every 250 ms
/// (progress from the engine's files) and handles a cancel. The pid file is removed when the
/// process has ended.
pub fn supervise(
    ctx: &JobContext,
    dir: &Path,
    argv: &[String],
    log: &Path,
    mut on_poll: impl FnMut(),
) -> Result<Ending, JobError> {
    let pid_file = dir.join(PID_FILE);
    let adopted = std::fs::read_to_string(&pid_file)
        .ok()
        .and_then(|s| s.trim().parse::<i32>().ok())
        .filter(|&pid| pid > 0 && alive(pid) && runs_in(pid, dir));
    let mut running = match adopted {
        Some(pid) => Running::Adopted(pid),
        None => Running::Child(launch(dir, argv, log, &pid_file)?),
    };
    let pid = match &running {
        Running::Child(c) => c.id() as i32,
        Running::Adopted(pid) => *pid,
    };
    let mut cancelled_at: Option<Instant> = None;
    let ending = loop {
        let exited = match &mut running {
            Running::Child(child) => child
                .try_wait()
                .map_err(|e| JobError::Failed(format!("waiting for {}: {e}", argv[0])))?
                .map(|status| match status.code() {
                    Some(0) => Ending::Exited,
                    code => Ending::Failed(format!(
                        "{} exited with {}; the end of {}:\n{}",
                        argv.join(" "),
                        code.map_or("a signal".to_string(), |c| format!("status {c}")),
                        log.display(),
                        log_tail(log, 20)
                    )),
                }),
            Running::Adopted(pid) => (!alive(*pid)).then_some(Ending::Exited),
        };
        if let Some(ending) = exited {
            break match cancelled_at {
                Some(_) => Ending::Cancelled,
                None => ending,
            };
        }
        on_poll();
        match cancelled_at {
            None if ctx.is_cancelled() => {
                signal_group(pid, libc::SIGTERM);
                cancelled_at = Some(Instant::now());
            }
            Some(t) if t.elapsed() > GRACE => signal_group(pid, libc::SIGKILL),
            _ => {}
        }
        std::thread::sleep(POLL);
    };
    let _ = std::fs::remove_file(&pid_file);
    Ok(ending)
}

fn launch(dir: &Path, argv: &[String], log: &Path, pid_file: &Path) -> Result<Child, JobError> {
    use std::os::unix::process::CommandExt as _;
    let failed = |e: std::io::Error| JobError::Failed(format!("starting {}: {e}", argv.join(" ")));
    let out = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(failed)?;
    let err = out.try_clone().map_err(failed)?;
    let child = Command::new(&argv[0])
        .args(&argv[1..])
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        // Its own process group: a signal to the server's group does not reach it, and a
        // cancel reaches every process it starts (MPI ranks, a launcher's children).
        .process_group(0)
        .spawn()
        .map_err(failed)?;
    std::fs::write(pid_file, child.id().to_string()).map_err(failed)?;
    Ok(child)
}

/// Runs a short preparation command (`gmx grompp`, `gmx energy`) to completion, with `stdin`
/// fed to it; fails with the end of its output.
pub fn run_to_end(dir: &Path, argv: &[String], stdin: &str) -> Result<String, JobError> {
    use std::io::Write as _;
    let failed = |why: String| JobError::Failed(format!("{}: {why}", argv.join(" ")));
    let mut child = Command::new(&argv[0])
        .args(&argv[1..])
        .current_dir(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| failed(e.to_string()))?;
    if let Some(mut input) = child.stdin.take() {
        let _ = input.write_all(stdin.as_bytes());
    }
    let out = child
        .wait_with_output()
        .map_err(|e| failed(e.to_string()))?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    if !out.status.success() {
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(25)..].join("\n");
        return Err(failed(format!("failed:\n{tail}")));
    }
    Ok(text)
}

/// The working directory of a job's external run.
pub fn work_dir(ctx: &JobContext) -> Result<PathBuf, JobError> {
    let dir = ctx.dir().join("engine");
    std::fs::create_dir_all(&dir)
        .map_err(|e| JobError::Failed(format!("creating {}: {e}", dir.display())))?;
    Ok(dir)
}
