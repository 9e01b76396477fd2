//! The `riskplan` executable: parse flags, run, map the outcome to an exit
//! code (0 done, 1 failure, 2 invalid input, 3 no feasible route).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = riskplan::cli::Cli::parse();
    match riskplan::cli::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(riskplan::cli::exit_code(&err))
        }
    }
}
