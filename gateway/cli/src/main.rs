//! `gateway`: drive robot joints over CAN — experiments, the joint server (`serve`), status,
//! monitor, decode, encode. Parses the command line, runs one command, and on failure prints a
//! one-line reason to stderr and exits with the documented code:
//! 0 success, 1 bad input or an output that could not be written, 2 a run stopped on a fault,
//! 3 a bus error, 130 a signal (SIGINT, SIGTERM and every other catchable terminating signal).

#[macro_use]
mod output;

mod args;
mod backup;
mod calibrate;
mod clear;
mod compare;
mod decode;
mod encode;
mod enumerate;
mod exit;
mod experiment;
mod foxglove;
mod identify;
mod impedance;
mod lines;
mod monitor;
mod net;
mod param;
mod plot;
mod progress;
mod reboot;
mod remote;
mod sdo;
mod serve;
mod sine;
mod status;
mod step;
mod tune;

use std::process::ExitCode;

use clap::Parser;
use tracing_subscriber::EnvFilter;

fn main() -> ExitCode {
    // Logs go through a bounded queue to a writer thread: the control thread never waits on
    // stderr. Warnings and errors show by default; Zenoh's own warnings (a refused connection
    // retried, …) only with RUST_LOG, since what matters reaches us as an error.
    let (writer, _flush_on_exit) = tracing_appender::non_blocking(std::io::stderr());
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| EnvFilter::new("warn,zenoh=error")),
        )
        .with_writer(writer)
        .init();
    let cli = match args::Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) => {
            // Help and version are successes; every usage error exits 1.
            let code = if error.use_stderr() { 1 } else { 0 };
            let _ = error.print();
            return ExitCode::from(code);
        }
    };
    if let Err(why) = output::check_standard_output() {
        eprintln!("gateway: {why}");
        return ExitCode::from(1);
    }
    let result = args::run(cli);
    // A command that could not print its output failed, even when its run went well (the
    // run's own error, with its code, comes first).
    let result = result.and_then(|()| match output::failure() {
        Some(why) => Err(exit::ExitError {
            code: 1,
            message: why.to_owned(),
        }
        .into()),
        None => Ok(()),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("gateway: {}", exit::one_line(&error));
            ExitCode::from(exit::code_of(&error))
        }
    }
}
