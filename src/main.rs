//! The `volbatch` binary: parses the command line, runs it, prints `volbatch: error: ...`
//! and exits with the error kind's code on failure.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = match volbatch::cli::with_implicit_render(std::env::args_os().collect()) {
        Ok(args) => args,
        Err(m) => {
            eprintln!("volbatch: error: {m}");
            return ExitCode::from(2);
        }
    };
    let cli = match volbatch::cli::Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match volbatch::cli::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("volbatch: error: {}", e.message);
            ExitCode::from(e.kind.exit_code())
        }
    }
}
