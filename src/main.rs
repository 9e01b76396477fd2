//! The `riskplan` executable: parse flags, run, map the outcome to an exit
//! code (the README's table; the kind of each error picks it).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = riskplan::cli::Cli::parse();
    match riskplan::cli::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(err.exit_code())
        }
    }
}
