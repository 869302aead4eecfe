//! The `fitmirror` binary: parse the command line, run, map the outcome to an
//! exit code (0 ok, 1 bad configuration or usage, 2 runtime failure).

use std::process::ExitCode;

#[global_allocator]
static GLOBAL: fitmirror::util::alloc_count::CountingAlloc =
    fitmirror::util::alloc_count::CountingAlloc;

fn main() -> ExitCode {
    fitmirror::util::alloc_count::mark_installed();
    fitmirror::cli::main()
}
