//! cpdmd: a REST service that runs scientific engines as jobs.
//!
//! `cpdmd serve` (the default) runs the HTTP API, the worker pool and the web page;
//! `cpdmd run JOB.json` runs one job without a server.

mod api;
mod jobs;
mod plots;
mod store;

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand};

use jobs::kind::Limits;
use jobs::registry::Registry;
use jobs::worker::Queue;
use store::Store;
use store::lock::DataDirLock;

#[derive(Parser)]
#[command(
    name = "cpdmd",
    version,
    about = "Runs scientific engines as jobs behind a REST API"
)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Options of `serve`, which runs when no subcommand is given.
    #[command(flatten)]
    serve: ServeArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the API and the web page (the default).
    Serve(ServeArgs),
    /// Run one job without a server, writing its artifacts into a directory.
    Run(RunArgs),
}

#[derive(Args, Clone)]
struct LimitArgs {
    /// Largest number of points in any series of a spec.
    #[arg(long, env = "CPDMD_MAX_SERIES_POINTS", default_value = "100000", value_parser = parse_count)]
    max_series_points: usize,
    /// Largest job size (kind-defined: grid cells, steps, ...).
    #[arg(long, env = "CPDMD_MAX_JOB_SIZE", default_value = "1e6", value_parser = parse_count)]
    max_job_size: usize,
    /// Threads of the rayon pool of each running job (default: all cores).
    #[arg(long, env = "CPDMD_THREADS")]
    threads: Option<usize>,
    /// How many times the upload limit (`--max-structure-bytes`) a gzip-compressed upload may
    /// unpack to when a job reads it.
    #[arg(long, env = "CPDMD_MAX_UNPACKED_FACTOR", default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..=1024))]
    max_unpacked_factor: u64,
    /// The GROMACS binary (`gmx`, `gmx_d`) that prepares and analyses md.runs with
    /// `"engine": "gromacs"`; without it the server takes no such runs.
    #[arg(long, env = "CPDMD_GROMACS", value_parser = jobs::external::words)]
    gromacs: Option<jobs::external::Argv>,
    /// The command that runs them (default `<gromacs> mdrun`), e.g. `srun gmx_mpi mdrun`; the
    /// job appends `-deffnm run -cpi run.cpt`. Split at whitespace, no shell.
    #[arg(long, env = "CPDMD_GROMACS_MDRUN", value_parser = jobs::external::words, requires = "gromacs")]
    gromacs_mdrun: Option<jobs::external::Argv>,
    /// The Python with OpenMM that runs md.runs with `"engine": "openmm"` (e.g. `python3`, or
    /// `srun --gpus 1 python3`); without it the server takes no such runs.
    #[arg(long, env = "CPDMD_OPENMM_PYTHON", value_parser = jobs::external::words)]
    openmm_python: Option<jobs::external::Argv>,
    /// The LAMMPS that runs cpd.fusion jobs with `"engine": "lammps"` (e.g. `lmp`, or
    /// `srun -n 8 lmp`); without it the server takes no such runs.
    #[arg(long, env = "CPDMD_LAMMPS", value_parser = jobs::external::words)]
    lammps: Option<jobs::external::Argv>,
}

/// The default of `--max-structure-bytes`.
const DEFAULT_MAX_STRUCTURE_BYTES: usize = 64 * 1024 * 1024;

#[derive(Args, Clone)]
struct ServeArgs {
    /// Address to listen on. Beyond loopback, CPDMD_TOKEN must be set.
    #[arg(long, env = "CPDMD_ADDR", default_value = "127.0.0.1:8080")]
    addr: String,
    /// Data directory: the database and the job directories.
    #[arg(long, env = "CPDMD_DATA", default_value = "./var")]
    data: PathBuf,
    /// Jobs that run at the same time.
    #[arg(long, env = "CPDMD_WORKERS", default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
    workers: u16,
    /// Largest request body, in bytes.
    #[arg(long, env = "CPDMD_MAX_BODY_BYTES", default_value = "1048576", value_parser = parse_count)]
    max_body_bytes: usize,
    /// Largest uploaded structure (body of POST /api/structures), in bytes.
    #[arg(long, env = "CPDMD_MAX_STRUCTURE_BYTES", default_value_t = DEFAULT_MAX_STRUCTURE_BYTES, value_parser = parse_count)]
    max_structure_bytes: usize,
    /// Largest uploaded trajectory (body of POST /api/trajectories, streamed to disk), in bytes.
    #[arg(long, env = "CPDMD_MAX_TRAJECTORY_BYTES", default_value = "16e9", value_parser = parse_count)]
    max_trajectory_bytes: usize,
    #[command(flatten)]
    limits: LimitArgs,
}

#[derive(Args)]
struct RunArgs {
    /// The job spec (JSON file; `-` reads stdin).
    job: PathBuf,
    /// Output directory (default: ./run-<kind>-<unix time>). Rerunning into the same directory
    /// resumes from the checkpoint a kind saved there.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Data directory whose `structures/` holds the uploaded structures a spec names.
    #[arg(long, env = "CPDMD_DATA", default_value = "./var")]
    data: PathBuf,
    #[command(flatten)]
    limits: LimitArgs,
}

/// A count written as an integer or in scientific notation (`1e6`).
fn parse_count(s: &str) -> Result<usize, String> {
    if let Ok(n) = s.parse::<usize>() {
        return Ok(n);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x <= usize::MAX as f64 => {
            Ok(x as usize)
        }
        _ => Err(format!("{s:?} is not a non-negative whole number")),
    }
}

impl LimitArgs {
    /// The limits, with uploads of at most `max_structure_bytes`.
    fn limits(&self, max_structure_bytes: usize) -> Limits {
        Limits {
            max_series_points: self.max_series_points,
            max_job_size: self.max_job_size,
            max_unpacked_bytes: (max_structure_bytes as u64)
                .saturating_mul(self.max_unpacked_factor),
            engines: self.engines(),
        }
    }

    /// The configured engines, made to live as long as the process (a few bytes, leaked once
    /// per call at start-up).
    fn engines(&self) -> &'static jobs::external::EngineCommands {
        let commands = jobs::external::EngineCommands {
            gromacs: self.gromacs.clone().map(|a| a.0),
            gromacs_mdrun: self.gromacs_mdrun.clone().map(|a| a.0),
            openmm_python: self.openmm_python.clone().map(|a| a.0),
            lammps: self.lammps.clone().map(|a| a.0),
        };
        if commands == jobs::external::EngineCommands::NONE {
            return &jobs::external::EngineCommands::NONE;
        }
        Box::leak(Box::new(commands))
    }

    fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }

    fn compute_pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        rayon::ThreadPoolBuilder::new()
            .num_threads(self.threads())
            .thread_name(|i| format!("cpdmd-compute-{i}"))
            .build()
            .context("building the compute thread pool")
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let result = match cli.command {
        None => serve(cli.serve),
        Some(Command::Serve(args)) => serve(args),
        Some(Command::Run(args)) => run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// The token from CPDMD_TOKEN; an empty value counts as unset.
fn token_from_env() -> Option<String> {
    std::env::var("CPDMD_TOKEN")
        .ok()
        .filter(|t| !t.trim().is_empty())
}

fn resolve_addr(addr: &str) -> anyhow::Result<SocketAddr> {
    addr.to_socket_addrs()
        .with_context(|| format!("invalid listen address {addr:?} (expected HOST:PORT)"))?
        .next()
        .with_context(|| format!("listen address {addr:?} resolves to nothing"))
}

fn serve(args: ServeArgs) -> anyhow::Result<()> {
    let addr = resolve_addr(&args.addr)?;
    let token = token_from_env();
    if !addr.ip().is_loopback() && token.is_none() {
        bail!(
            "refusing to listen on {addr} without a token: beyond loopback, set CPDMD_TOKEN \
             (POST and DELETE then need `Authorization: Bearer <token>`), or listen on 127.0.0.1"
        );
    }
    let data = args.data.clone();
    // Held until the server exits: no second server recovers this one's running jobs.
    let _lock = DataDirLock::acquire(&data)?;
    let store = Arc::new(Store::open(&data)?);
    let recovery = store.recover_interrupted()?;
    let partial_uploads = store.remove_partial_trajectory_uploads()?;
    if partial_uploads > 0 {
        tracing::info!(
            partial_uploads,
            "removed trajectory uploads the last shutdown interrupted"
        );
    }
    if recovery.requeued + recovery.cancelled > 0 {
        tracing::info!(
            requeued = recovery.requeued,
            cancelled = recovery.cancelled,
            "recovered jobs interrupted by the last shutdown"
        );
    }
    let registry = Arc::new(Registry::builtin());
    let limits = args.limits.limits(args.max_structure_bytes);
    let queue = Queue::new(store.clone(), registry.clone(), data, limits);
    queue.start(args.workers as usize, args.limits.threads())?;

    let state = api::AppState {
        store,
        registry: registry.clone(),
        queue: queue.clone(),
        limits: args.limits.limits(args.max_structure_bytes),
        max_body_bytes: args.max_body_bytes,
        max_structure_bytes: args.max_structure_bytes,
        max_trajectory_bytes: args.max_trajectory_bytes as u64,
        token: token.map(Arc::from),
        workers: args.workers as usize,
        openapi: Arc::new(api::openapi::document(&registry)),
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("cpdmd-http")
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("binding {addr}"))?;
        let local = listener.local_addr()?;
        {
            use std::io::Write;
            let mut out = std::io::stdout();
            writeln!(out, "cpdmd listening on http://{local}")?;
            out.flush()?;
        }
        tracing::info!(%local, workers = args.workers, data = %args.data.display(), "serving");
        axum::serve(listener, api::router(state))
            .with_graceful_shutdown(shutdown_signal())
            .await
            .context("serving HTTP")?;
        anyhow::Ok(())
    })?;
    // Running jobs are not waited for: they are requeued at the next start and resume from
    // their checkpoints.
    queue.shutdown();
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutting down");
}

fn run(args: RunArgs) -> anyhow::Result<()> {
    let text = if args.job.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).context("reading the job from stdin")?
    } else {
        std::fs::read_to_string(&args.job)
            .with_context(|| format!("reading {}", args.job.display()))?
    };
    let spec: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", args.job.display()))?;
    let registry = Registry::builtin();
    let out = args.out.clone().unwrap_or_else(|| {
        let kind = spec.get("kind").and_then(|k| k.as_str()).unwrap_or("job");
        let secs = store::now_ms() / 1000;
        PathBuf::from(format!("run-{kind}-{secs}"))
    });
    let pool = args.limits.compute_pool()?;
    let summary = jobs::run_local(
        &registry,
        &args.limits.limits(DEFAULT_MAX_STRUCTURE_BYTES),
        &spec,
        &out,
        &args.data,
        &pool,
    )?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_accept_scientific_notation() {
        assert_eq!(parse_count("1e6"), Ok(1_000_000));
        assert_eq!(parse_count("1048576"), Ok(1_048_576));
        assert!(parse_count("1.5").is_err());
        assert!(parse_count("-1").is_err());
    }

    #[test]
    fn cli_parses() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
        let cli =
            Cli::try_parse_from(["cpdmd", "serve", "--addr", "127.0.0.1:0", "--workers", "3"])
                .unwrap();
        assert!(matches!(cli.command, Some(Command::Serve(ref a)) if a.workers == 3));
        let cli = Cli::try_parse_from(["cpdmd", "run", "job.json", "--out", "x"]).unwrap();
        assert!(matches!(cli.command, Some(Command::Run(_))));
        let cli = Cli::try_parse_from(["cpdmd", "--workers", "4"]).unwrap();
        assert!(cli.command.is_none() && cli.serve.workers == 4);
    }
}
