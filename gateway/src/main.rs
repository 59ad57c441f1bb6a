//! The `gateway` binary: parses the command line, runs one command, and on failure prints a
//! one-line reason to stderr and exits non-zero.

mod cli;

use std::process::ExitCode;

use clap::Parser;
use tracing_subscriber::EnvFilter;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match cli::run(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("gateway: {error:#}");
            match error.downcast_ref::<cli::ExitError>() {
                Some(exit) => ExitCode::from(u8::try_from(exit.code).unwrap_or(1)),
                None => ExitCode::FAILURE,
            }
        }
    }
}
