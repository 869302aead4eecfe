//! Command output: `println!` and `print!` that end the process quietly
//! when the reader of stdout has gone.

/// `println!` for command output: a closed stdout (the reader of a pipe
/// gone, `fitmirror db inspect X | head -1`) ends the process quietly with
/// exit 0, as `SIGPIPE` would for a C tool, instead of std's panic.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::util::output::write_stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::util::output::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` for command output; see [`outln!`](crate::outln).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::util::output::write_stdout(format_args!($($arg)*))
    };
}

/// Writes command output to stdout. `EPIPE` exits 0 at once (nothing more
/// can be told to a reader that left); another write error (a full disk
/// behind a redirection) exits 2 with a message.
pub fn write_stdout(args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let r = std::io::stdout().lock().write_fmt(args);
    match r {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "fitmirror: error: stdout: {e}");
            std::process::exit(2)
        }
    }
}
