//! The `fitmirror` binary: parse the command line, run, map the outcome to an
//! exit code (0 ok, 1 bad configuration or usage, 2 runtime failure).

use std::process::ExitCode;

fn main() -> ExitCode {
    fitmirror::cli::main()
}
