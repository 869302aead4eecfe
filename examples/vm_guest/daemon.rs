//! The daemon under test: `fitmirror run --config FILE`, with a
//! `NOTIFY_SOCKET` of our own to see READY=1, its stderr collected line by
//! line (each line stamped with the time it arrived), SIGTERM at the end.
//!
//! What the scenarios rely on (the daemon's contract): READY=1 once up;
//! stderr lines containing `state=fitting`, `state=fault`, `state=attract`
//! on state changes and `garment=NAME` on a garment switch; exit status 0
//! after SIGTERM.

use std::io::{BufRead as _, BufReader, Write as _};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::report::{CheckError, fail};
use crate::sys;

/// Whether this build's `fitmirror` has the subcommand `sub` (its `--help`
/// succeeds). `None` when it has; `Some(reason)` for the skip line otherwise.
pub fn missing_subcommand(bin: &Path, sub: &[&str]) -> Option<String> {
    let ok = Command::new(bin)
        .args(sub)
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    (!ok).then(|| {
        format!(
            "daemon not built (`fitmirror {} --help` fails)",
            sub.join(" ")
        )
    })
}

/// `text` without ANSI escape sequences (`ESC [ ... letter`), in case the
/// daemon colours its log although stderr is a pipe.
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            if chars.next() == Some('[') {
                for d in chars.by_ref() {
                    if d.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
            continue;
        }
        out.push(c);
    }
    out
}

/// One stderr line and when it arrived.
#[derive(Clone, Debug)]
pub struct LogLine {
    pub at: Instant,
    pub text: String,
}

pub struct Daemon {
    child: Child,
    lines: Arc<Mutex<Vec<LogLine>>>,
    notify: UnixDatagram,
    notify_path: PathBuf,
    pub started: Instant,
    pub ready_after: Option<Duration>,
    pub log_path: PathBuf,
    /// The last `STATUS=` text the daemon sent.
    last_status: Option<String>,
}

impl Daemon {
    /// Starts the daemon with `config`; its stderr is also copied to `log_path`.
    pub fn start(bin: &Path, config: &Path, log_path: &Path) -> Result<Daemon, CheckError> {
        let notify_path = log_path.with_extension("notify");
        let _ = std::fs::remove_file(&notify_path);
        let notify =
            UnixDatagram::bind(&notify_path).map_err(CheckError::io("bind", &notify_path))?;
        let mut child = Command::new(bin)
            .arg("run")
            .arg("--config")
            .arg(config)
            .env("NOTIFY_SOCKET", &notify_path)
            .env("RUST_BACKTRACE", "1")
            // Colour codes would split `state=fitting` into pieces.
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(CheckError::io("spawn", bin))?;
        let started = Instant::now();
        let stderr = child.stderr.take().expect("stderr was piped");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&lines);
        let mut copy =
            std::fs::File::create(log_path).map_err(CheckError::io("create", log_path))?;
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(raw) = line else { break };
                let text = strip_ansi(&raw);
                let _ = writeln!(copy, "{:8.3} {text}", started.elapsed().as_secs_f64());
                if let Ok(mut v) = sink.lock() {
                    v.push(LogLine {
                        at: Instant::now(),
                        text,
                    });
                }
            }
        });
        Ok(Daemon {
            child,
            lines,
            notify,
            notify_path,
            started,
            ready_after: None,
            log_path: log_path.to_owned(),
            last_status: None,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for READY=1 on the notify socket.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<Duration, CheckError> {
        let deadline = self.started + timeout;
        let mut buf = [0u8; 4096];
        loop {
            if let Some(status) = self.exited()? {
                return fail(format!("daemon exited with {status} before READY=1"));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(CheckError::Timeout {
                    what: "READY=1 on NOTIFY_SOCKET".into(),
                    ms: timeout.as_millis() as u64,
                });
            }
            self.notify
                .set_read_timeout(Some(left.min(Duration::from_millis(200))))
                .map_err(CheckError::io("set_read_timeout", &self.notify_path))?;
            match self.notify.recv(&mut buf) {
                Ok(n) => {
                    let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
                    self.note_status(&msg);
                    if msg.lines().any(|l| l == "READY=1") {
                        let t = self.started.elapsed();
                        self.ready_after = Some(t);
                        return Ok(t);
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(CheckError::io("recv", &self.notify_path)(e)),
            }
        }
    }

    fn note_status(&mut self, msg: &str) {
        if let Some(st) = msg.lines().rev().find_map(|l| l.strip_prefix("STATUS=")) {
            self.last_status = Some(st.to_owned());
        }
    }

    /// The daemon's latest `STATUS=` line (its one-line dashboard: state,
    /// frame rate, garment, devices), after reading what is queued.
    pub fn status(&mut self) -> Option<String> {
        let mut buf = [0u8; 4096];
        if self.notify.set_nonblocking(true).is_ok() {
            while let Ok(n) = self.notify.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
                self.note_status(&msg);
            }
            let _ = self.notify.set_nonblocking(false);
        }
        self.last_status.clone()
    }

    /// The exit status if the daemon has ended.
    pub fn exited(&mut self) -> Result<Option<std::process::ExitStatus>, CheckError> {
        self.child
            .try_wait()
            .map_err(CheckError::io("waitpid", "fitmirror"))
    }

    /// Number of stderr lines so far (a mark for [`Daemon::lines_since`]).
    pub fn mark(&self) -> usize {
        self.lines.lock().map(|v| v.len()).unwrap_or(0)
    }

    /// Lines that arrived after `mark`.
    pub fn lines_since(&self, mark: usize) -> Vec<LogLine> {
        self.lines
            .lock()
            .map(|v| v.get(mark..).unwrap_or(&[]).to_vec())
            .unwrap_or_default()
    }

    /// Waits for a line after `mark` containing `needle`; returns it.
    pub fn wait_line(
        &mut self,
        mark: usize,
        needle: &str,
        timeout: Duration,
    ) -> Result<LogLine, CheckError> {
        let t = Instant::now();
        loop {
            if let Some(l) = self
                .lines_since(mark)
                .into_iter()
                .find(|l| l.text.contains(needle))
            {
                return Ok(l);
            }
            if let Some(status) = self.exited()? {
                return fail(format!(
                    "daemon exited with {status} while waiting for {needle:?}"
                ));
            }
            if t.elapsed() >= timeout {
                return Err(CheckError::Timeout {
                    what: format!("a daemon log line containing {needle:?}"),
                    ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends SIGTERM and requires exit status 0 within `timeout`.
    pub fn stop(mut self, timeout: Duration) -> Result<Duration, CheckError> {
        let t = Instant::now();
        if let Some(status) = self.exited()? {
            return fail(format!("daemon had already exited with {status}"));
        }
        sys::kill(self.child.id(), libc::SIGTERM).map_err(CheckError::io("kill", "fitmirror"))?;
        loop {
            if let Some(status) = self.exited()? {
                if status.success() {
                    return Ok(t.elapsed());
                }
                return fail(format!("daemon exited with {status} after SIGTERM"));
            }
            if t.elapsed() >= timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Err(CheckError::Timeout {
                    what: "the daemon to exit after SIGTERM".into(),
                    ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The whole stderr so far, for failure reports.
    pub fn dump(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let _ = std::fs::remove_file(&self.notify_path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in daemon in Python (skipped without python3): READY=1 on
    /// NOTIFY_SOCKET, two state lines, exit 0 on SIGTERM.
    const STAND_IN: &str = r#"#!/usr/bin/env python3
import os, signal, socket, sys, time
if sys.argv[1:2] == ["run"] and "--help" in sys.argv:
    sys.exit(0)
if sys.argv[1:2] != ["run"]:
    sys.exit(2)
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.sendto(b"STATUS=starting\nREADY=1\n", os.environ["NOTIFY_SOCKET"])
print("level=info state=attract", file=sys.stderr, flush=True)
time.sleep(0.2)
print("level=info state=fitting garment=a-tshirt", file=sys.stderr, flush=True)
while True:
    time.sleep(1)
"#;

    #[test]
    fn ansi_codes_are_removed() {
        let coloured = "\u{1b}[2m2026\u{1b}[0m \u{1b}[32m INFO\u{1b}[0m \u{1b}[3mstate\u{1b}[0m\u{1b}[2m=\u{1b}[0mfitting";
        assert_eq!(strip_ansi(coloured), "2026  INFO state=fitting");
        assert_eq!(strip_ansi("plain garment=a"), "plain garment=a");
    }

    #[test]
    fn ready_lines_and_sigterm_with_a_stand_in() {
        let has_python = Command::new("python3")
            .arg("-c")
            .arg("pass")
            .status()
            .is_ok_and(|s| s.success());
        if !has_python {
            eprintln!("skipping: no python3 for the stand-in daemon");
            return;
        }
        let dir = tempfile::tempdir().expect("temp dir");
        let bin = dir.path().join("fitmirror");
        std::fs::write(&bin, STAND_IN).expect("write stand-in");
        std::fs::set_permissions(&bin, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .expect("chmod");
        assert_eq!(missing_subcommand(&bin, &["run"]), None);
        assert!(missing_subcommand(&bin, &["render"]).is_some());
        let cfg = dir.path().join("c.toml");
        let mut d = Daemon::start(&bin, &cfg, &dir.path().join("d.log")).expect("start");
        d.wait_ready(Duration::from_secs(20)).expect("READY=1");
        let l = d
            .wait_line(0, "state=fitting", Duration::from_secs(20))
            .expect("fitting");
        assert!(l.text.contains("garment=a-tshirt"));
        let mark = d.mark();
        assert!(
            d.wait_line(mark, "state=fault", Duration::from_millis(300))
                .is_err()
        );
        d.stop(Duration::from_secs(10))
            .expect("exit 0 after SIGTERM");
    }
}
