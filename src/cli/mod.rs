//! The command line: flags parsed by clap, validated into typed inputs,
//! then handed to the library. `main` maps the outcome to an exit code.

/// Prints a line to standard output, returning an [`OutputError`] from the
/// enclosing function when it cannot (a closed pipe, a full disk) instead
/// of panicking as `println!` does.
macro_rules! say {
    ($($t:tt)*) => {
        $crate::cli::say(format_args!($($t)*))?
    };
}

pub(crate) mod args;
mod daemon;
mod dataset;
mod eval;
mod genmaps;
mod import;
mod plan;
mod progress;
mod upload;

pub use args::{Cli, Command};

use crate::error::{ErrorKind, Kind};

/// Exit code: a route was found / the job is done.
pub const EXIT_OK: u8 = 0;
/// Exit code: any other failure.
pub const EXIT_FAILURE: u8 = 1;
/// Exit code: invalid input (bad file, field, flag, cell).
pub const EXIT_INVALID: u8 = 2;
/// Exit code: no feasible route exists.
pub const EXIT_INFEASIBLE: u8 = 3;
/// Exit code: the link or the autopilot failed (timeout, NACK, mismatch).
pub const EXIT_LINK: u8 = 4;
/// Exit code: something failed after the autopilot accepted a change; the
/// message (and `vehicle_state` in `--json`) says what it holds now.
pub const EXIT_VEHICLE_CHANGED: u8 = 5;
/// Exit code: `replay` found a mission that breaks the map, or a flight
/// outside its mission's cells.
pub const EXIT_VIOLATIONS: u8 = 6;

// The command line's own errors know their kind here, so that `error`
// need not know the command line.
crate::error::always_kind!(Failure: OutputError);
crate::error::always_kind!(Input: InputError);

/// Standard output could not be written (`riskplan ... | head`, a full disk).
#[derive(Debug, thiserror::Error)]
#[error("cannot write the output: {0}")]
pub struct OutputError(pub std::io::Error);

/// Writes one line to standard output.
pub(crate) fn say(args: std::fmt::Arguments) -> Result<(), OutputError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args).and_then(|()| out.write_all(b"\n")).map_err(OutputError)
}

/// Invalid input that is not about a map file (a flag's value).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// Runs a parsed command line, returning the exit code.
pub fn run(cli: Cli) -> Result<u8, Failure> {
    if cli.ort_threads == 0 {
        return Err(InputError("--ort-threads must be at least 1".into()).into());
    }
    if let Some(m) = cli.model.as_ref().filter(|m| !m.is_file()) {
        return Err(InputError(format!("--model {}: no such ONNX model file", m.display())).into());
    }
    // The daemon says what it does; the other commands only warn.
    let level = if matches!(cli.command, Command::Daemon(_)) { "info" } else { "warn" };
    init_logging(level, cli.log_format);
    let runtime = crate::heuristic::onnx::RuntimeSettings {
        library: cli.ort_lib.clone(),
        models: cli.models.clone(),
        intra_threads: Some(cli.ort_threads),
        model: cli.model.clone(),
        off_route_weight: cli.off_route_weight,
    };
    match cli.command {
        Command::Plan(a) => plan::run(a, runtime),
        Command::Eval(a) => eval::run(a, runtime),
        Command::GenMaps(a) => genmaps::run(a),
        Command::Render(a) => plan::render(a),
        Command::Import(a) => import::run(a),
        Command::Upload(a) => upload::upload(a, runtime),
        Command::Download(a) => upload::download(a),
        Command::Clear(a) => upload::clear(a),
        Command::Daemon(a) => daemon::daemon(a, runtime),
        Command::Replay(a) => daemon::replay(a),
        Command::Dataset(a) => dataset::run(a),
    }
}

/// With `--json`, a failure that no JSON result has told yet is printed as
/// one: `"status": "refused"` for bad input, else `"failed"`; with
/// `"vehicle_state": "previous"` (it holds what it held) unless the failure
/// came after the vehicle accepted a change (exit 5: `"unknown"`, and the
/// error says what it holds). The error goes on to stderr and the exit code.
pub(super) fn json_failure(json: bool, told: bool, r: Result<u8, Failure>) -> Result<u8, Failure> {
    if let (true, false, Err(e)) = (json, told, &r) {
        let status = if e.kind == ErrorKind::Input { "refused" } else { "failed" };
        let _ = say(format_args!("{}", failure_json(e, status)));
    }
    r
}

/// A failure as the JSON object of [`json_failure`], with `status`.
pub(super) fn failure_json(e: &Failure, status: &str) -> serde_json::Value {
    let changed = e.kind == ErrorKind::VehicleChanged;
    serde_json::json!({
        "status": status,
        "error": e.to_string(),
        "exit_code": e.exit_code(),
        "vehicle_changed": changed,
        "vehicle_state": if changed { "unknown" } else { "previous" },
    })
}

/// Logs to stderr, filtered by `RUST_LOG` (default `level`): plain text,
/// coloured only when stderr is a terminal and `NO_COLOR` is unset or
/// empty (no escape codes in a file or the journal), or JSON lines.
fn init_logging(level: &str, format: args::LogFormat) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| level.into());
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let fmt = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = match format {
        args::LogFormat::Text => fmt.with_ansi(colour).try_init(),
        args::LogFormat::Json => fmt.json().try_init(),
    };
}

/// A failed command: the error, with its causes, and the kind that picks
/// the exit code. Every module error converts into it with `?`.
#[derive(Debug)]
pub struct Failure {
    /// What kind of failure.
    pub kind: ErrorKind,
    /// The error and its causes.
    pub error: anyhow::Error,
}

impl<E: Kind + std::error::Error + Send + Sync + 'static> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure { kind: e.kind(), error: e.into() }
    }
}

impl std::fmt::Display for Failure {
    /// The error and its causes, `: ` between them; a cause the message
    /// already spells out (`cannot write F: {source}`) is not said twice.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut said = self.error.to_string();
        for cause in self.error.chain().skip(1) {
            let c = cause.to_string();
            if !said.contains(&c) {
                said.push_str(": ");
                said.push_str(&c);
            }
        }
        f.write_str(&said)
    }
}

impl Failure {
    /// The exit code for this failure's kind.
    pub fn exit_code(&self) -> u8 {
        match self.kind {
            ErrorKind::Input => EXIT_INVALID,
            ErrorKind::Link => EXIT_LINK,
            ErrorKind::VehicleChanged => EXIT_VEHICLE_CHANGED,
            ErrorKind::Failure => EXIT_FAILURE,
        }
    }
}
