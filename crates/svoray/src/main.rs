//! `svoray`: the command line. Thin: it parses flags, calls the library crates and reports.
//! Every failure prints `error: ...` with its causes and exits with status 2.

mod cli;
mod convert;
mod info;
mod output;
mod render;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    let result = match cli.command {
        cli::Command::Render(args) => render::run(args),
        cli::Command::Info(args) => info::run(args),
        cli::Command::Convert(args) => convert::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
