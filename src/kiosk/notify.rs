//! The systemd notification protocol (`sd_notify(3)`): datagrams of
//! `KEY=VALUE` lines to the socket named by `NOTIFY_SOCKET` (a path, or an
//! abstract name written with a leading `@`). A small implementation on
//! `std::os::unix::net::UnixDatagram` instead of a crate, because the frame
//! loop sends `WATCHDOG=1` and `STATUS=` every frame or second and must not
//! allocate: messages are composed in a fixed buffer owned by [`Notifier`].
//!
//! Invariants: after [`Notifier::from_env`] / [`Notifier::connect`] nothing
//! allocates (messages are at most [`MAX_MESSAGE`] bytes; longer status text
//! is cut at a character boundary and newlines in it become spaces, so a
//! status can never inject another assignment). When `NOTIFY_SOCKET` is
//! unset every call is a no-op returning `Ok`. The socket is non-blocking: a
//! full systemd queue returns an error instead of stalling the frame loop.
//! This module never sends `WATCHDOG=1` by itself: pings come from the frame
//! loop ([`Notifier::watchdog_tick`]), so a wedged loop starves the watchdog.
//!
//! Debian 12 ships systemd 252, which has no `Type=notify-reload`; a reload
//! is announced with `RELOADING=1` plus `MONOTONIC_USEC=` ([`Notifier::reloading`])
//! and closed with `READY=1`, which systemd 252 accepts for `Type=notify`.

use std::fmt::{self, Write as _};
use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::{Duration, Instant};

/// Longest message sent, bytes (systemd reads datagrams of any size; this
/// bounds our buffer, and a status line longer than this is cut).
pub const MAX_MESSAGE: usize = 512;

/// Ping interval when `WATCHDOG_USEC`/`WATCHDOG_PID` cannot be read.
pub const FALLBACK_PING: Duration = Duration::from_millis(500);
/// Shortest watchdog the fallback interval feeds (systemd's `WatchdogSec=`
/// of the unit is 10 s).
pub const MIN_WATCHDOG: Duration = Duration::from_secs(1);

/// Errors of the notification boundary.
#[derive(Debug, thiserror::Error)]
pub enum NotifyError {
    /// `NOTIFY_SOCKET` (or an address given to [`Notifier::connect`]) cannot
    /// be used.
    #[error("notify socket address {value:?}: {reason}")]
    Address { value: String, reason: &'static str },
    /// An environment variable has a value we cannot read.
    #[error("{var}={value:?}: {reason}")]
    Env {
        var: &'static str,
        value: String,
        reason: &'static str,
    },
    /// Creating the sending socket failed.
    #[error("cannot create the notify socket")]
    Socket(#[source] io::Error),
    /// Sending a message failed (`what` is the first assignment, e.g. `WATCHDOG=1`).
    #[error("sending {what} to the notify socket failed")]
    Send {
        what: &'static str,
        #[source]
        source: io::Error,
    },
}

/// The watchdog ping interval from `WATCHDOG_USEC` / `WATCHDOG_PID`: half
/// the timeout (as `sd_watchdog_enabled(3)` advises), or `None` when the
/// watchdog is off or meant for another process.
pub fn watchdog_interval(
    usec: Option<&str>,
    pid: Option<&str>,
    my_pid: u32,
) -> Result<Option<Duration>, NotifyError> {
    let Some(usec) = usec.filter(|s| !s.is_empty()) else {
        return Ok(None);
    };
    if let Some(pid) = pid.filter(|s| !s.is_empty()) {
        let p: u32 = pid.trim().parse().map_err(|_| NotifyError::Env {
            var: "WATCHDOG_PID",
            value: pid.to_string(),
            reason: "not a process id",
        })?;
        if p != my_pid {
            return Ok(None);
        }
    }
    let us: u64 = usec.trim().parse().map_err(|_| NotifyError::Env {
        var: "WATCHDOG_USEC",
        value: usec.to_string(),
        reason: "not a number of microseconds",
    })?;
    if us == 0 {
        return Ok(None);
    }
    Ok(Some(Duration::from_micros(us / 2)))
}

/// Parses a `NOTIFY_SOCKET` value into a socket address.
pub fn parse_address(value: &str) -> Result<SocketAddr, NotifyError> {
    let bad = |reason| NotifyError::Address {
        value: value.to_string(),
        reason,
    };
    if let Some(name) = value.strip_prefix('@') {
        if name.is_empty() {
            return Err(bad("empty abstract name"));
        }
        SocketAddr::from_abstract_name(name.as_bytes()).map_err(|_| bad("abstract name too long"))
    } else if value.starts_with('/') {
        SocketAddr::from_pathname(value).map_err(|_| bad("path too long or contains NUL"))
    } else if value.starts_with("vsock:") {
        Err(bad("AF_VSOCK notify sockets are not supported"))
    } else {
        Err(bad("neither an absolute path nor an @abstract name"))
    }
}

struct Target {
    sock: UnixDatagram,
    addr: SocketAddr,
}

/// A fixed-capacity text buffer; writes past the end are cut at a
/// character boundary, newlines become spaces when `flatten` is set.
struct MsgBuf {
    bytes: [u8; MAX_MESSAGE],
    len: usize,
    flatten: bool,
}

impl MsgBuf {
    fn clear(&mut self) {
        self.len = 0;
        self.flatten = false;
    }
    fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

impl fmt::Write for MsgBuf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let room = MAX_MESSAGE - self.len;
        let mut n = s.len().min(room);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        let dst = &mut self.bytes[self.len..self.len + n];
        dst.copy_from_slice(&s.as_bytes()[..n]);
        if self.flatten {
            for b in dst.iter_mut() {
                if *b == b'\n' || *b == b'\r' {
                    *b = b' ';
                }
            }
        }
        self.len += n;
        Ok(())
    }
}

/// Sends systemd notifications; a no-op when not started by systemd.
pub struct Notifier {
    target: Option<Target>,
    buf: MsgBuf,
    watchdog: Option<Duration>,
    last_ping: Option<Instant>,
}

impl Notifier {
    /// A notifier that sends nothing.
    pub fn disabled() -> Notifier {
        Notifier {
            target: None,
            buf: MsgBuf {
                bytes: [0; MAX_MESSAGE],
                len: 0,
                flatten: false,
            },
            watchdog: None,
            last_ping: None,
        }
    }

    /// From `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID`; disabled
    /// when `NOTIFY_SOCKET` is unset. The variables are left in the
    /// environment (removing them is `unsafe` in a threaded process).
    ///
    /// A watchdog variable that cannot be read does not disable the
    /// notifier (READY=1 must still go out, or systemd times the start
    /// out): it is returned beside the notifier for the log, and the loop
    /// pings every [`FALLBACK_PING`], which feeds any watchdog of
    /// [`MIN_WATCHDOG`] or more and is ignored by systemd when none is on.
    /// Only an unusable `NOTIFY_SOCKET` is an error.
    pub fn from_env() -> Result<(Notifier, Option<NotifyError>), NotifyError> {
        Notifier::from_vars(
            std::env::var("NOTIFY_SOCKET").ok().as_deref(),
            std::env::var("WATCHDOG_USEC").ok().as_deref(),
            std::env::var("WATCHDOG_PID").ok().as_deref(),
        )
    }

    /// [`Notifier::from_env`] on given values (tests).
    pub fn from_vars(
        sock: Option<&str>,
        usec: Option<&str>,
        pid: Option<&str>,
    ) -> Result<(Notifier, Option<NotifyError>), NotifyError> {
        let (watchdog, problem) = match watchdog_interval(usec, pid, std::process::id()) {
            Ok(w) => (w, None),
            Err(e) => (Some(FALLBACK_PING), Some(e)),
        };
        match sock.filter(|s| !s.is_empty()) {
            None => Ok((Notifier::disabled(), problem)),
            Some(addr) => Ok((Notifier::connect(addr, watchdog)?, problem)),
        }
    }

    /// To an explicit socket (`/path` or `@abstract`), with an explicit
    /// watchdog ping interval (tests, or a supervisor other than systemd).
    pub fn connect(address: &str, watchdog: Option<Duration>) -> Result<Notifier, NotifyError> {
        let addr = parse_address(address)?;
        let sock = UnixDatagram::unbound().map_err(NotifyError::Socket)?;
        sock.set_nonblocking(true).map_err(NotifyError::Socket)?;
        let mut n = Notifier::disabled();
        n.target = Some(Target { sock, addr });
        n.watchdog = watchdog;
        Ok(n)
    }

    /// True when messages go somewhere.
    pub fn is_enabled(&self) -> bool {
        self.target.is_some()
    }

    /// The watchdog ping interval (half of `WATCHDOG_USEC`), if the
    /// watchdog is on for this process.
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog
    }

    fn send(&mut self, what: &'static str) -> Result<(), NotifyError> {
        let Some(t) = &self.target else {
            return Ok(());
        };
        t.sock
            .send_to_addr(self.buf.as_bytes(), &t.addr)
            .map(|_| ())
            .map_err(|source| NotifyError::Send { what, source })
    }

    fn simple(&mut self, what: &'static str) -> Result<(), NotifyError> {
        if self.target.is_none() {
            return Ok(());
        }
        self.buf.clear();
        let _ = self.buf.write_str(what);
        self.send(what)
    }

    /// `READY=1`: start-up (or a reload) finished.
    pub fn ready(&mut self) -> Result<(), NotifyError> {
        self.simple("READY=1")
    }

    /// `STOPPING=1`: shutting down.
    pub fn stopping(&mut self) -> Result<(), NotifyError> {
        self.simple("STOPPING=1")
    }

    /// `WATCHDOG=1`, now. Prefer [`Notifier::watchdog_tick`] in the frame loop.
    pub fn watchdog(&mut self) -> Result<(), NotifyError> {
        self.simple("WATCHDOG=1")
    }

    /// Sends `WATCHDOG=1` when the watchdog is on and at least the ping
    /// interval has passed since the last ping; call it once per frame from
    /// the frame loop. Returns whether a ping went out.
    pub fn watchdog_tick(&mut self, now: Instant) -> Result<bool, NotifyError> {
        let Some(interval) = self.watchdog else {
            return Ok(false);
        };
        if self.target.is_none() {
            return Ok(false);
        }
        if let Some(last) = self.last_ping
            && now.saturating_duration_since(last) < interval
        {
            return Ok(false);
        }
        self.last_ping = Some(now);
        self.watchdog().map(|()| true)
    }

    /// `STATUS=<text>` (one line; cut to fit).
    pub fn status(&mut self, text: &str) -> Result<(), NotifyError> {
        self.status_fmt(format_args!("{text}"))
    }

    /// `STATUS=` formatted without allocating:
    /// `n.status_fmt(format_args!("fitting, {fps:.1} fps"))`.
    pub fn status_fmt(&mut self, args: fmt::Arguments<'_>) -> Result<(), NotifyError> {
        if self.target.is_none() {
            return Ok(());
        }
        self.buf.clear();
        let _ = self.buf.write_str("STATUS=");
        self.buf.flatten = true;
        let _ = self.buf.write_fmt(args);
        self.send("STATUS=")
    }

    /// `RELOADING=1` with `MONOTONIC_USEC=` now; follow with [`Notifier::ready`].
    pub fn reloading(&mut self) -> Result<(), NotifyError> {
        if self.target.is_none() {
            return Ok(());
        }
        let now = crate::util::clock::monotonic_usec();
        self.buf.clear();
        let _ = write!(self.buf, "RELOADING=1\nMONOTONIC_USEC={now}");
        self.send("RELOADING=1")
    }

    /// `EXTEND_TIMEOUT_USEC=`: asks systemd for `extra` more time (start-up
    /// or shutdown) from now; send it again before it runs out.
    pub fn extend_timeout(&mut self, extra: Duration) -> Result<(), NotifyError> {
        if self.target.is_none() {
            return Ok(());
        }
        self.buf.clear();
        let _ = write!(self.buf, "EXTEND_TIMEOUT_USEC={}", extra.as_micros());
        self.send("EXTEND_TIMEOUT_USEC=")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_interval_rules() {
        let me = 4242;
        assert_eq!(watchdog_interval(None, None, me).unwrap(), None);
        assert_eq!(
            watchdog_interval(Some("10000000"), None, me).unwrap(),
            Some(Duration::from_secs(5))
        );
        assert_eq!(
            watchdog_interval(Some("10000000"), Some("4242"), me).unwrap(),
            Some(Duration::from_secs(5))
        );
        assert_eq!(
            watchdog_interval(Some("10000000"), Some("1"), me).unwrap(),
            None
        );
        assert_eq!(watchdog_interval(Some("0"), None, me).unwrap(), None);
        assert!(matches!(
            watchdog_interval(Some("ten"), None, me),
            Err(NotifyError::Env {
                var: "WATCHDOG_USEC",
                ..
            })
        ));
        assert!(watchdog_interval(Some("1"), Some("x"), me).is_err());
    }

    /// Regression: an unparsable WATCHDOG_USEC (abc, -5) turned off every
    /// notification, READY=1 included (a start time-out under systemd).
    #[test]
    fn a_bad_watchdog_variable_still_sends_ready_and_pings() {
        let dir = std::env::temp_dir().join(format!("fitmirror-notify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("n.sock");
        let _ = std::fs::remove_file(&path);
        let rx = UnixDatagram::bind(&path).unwrap();
        rx.set_nonblocking(true).unwrap();
        let addr = path.to_str().unwrap();
        for (usec, pid) in [
            (Some("abc"), None),
            (Some("-5"), None),
            (Some("1000000"), Some("x")),
        ] {
            let (mut n, problem) = Notifier::from_vars(Some(addr), usec, pid).unwrap();
            let problem = problem.expect("the bad variable is reported").to_string();
            assert!(problem.contains("WATCHDOG_"), "{problem}");
            assert_eq!(n.watchdog_interval(), Some(FALLBACK_PING));
            assert!(FALLBACK_PING * 2 <= MIN_WATCHDOG);
            n.ready().unwrap();
            let mut buf = [0u8; 64];
            let k = rx.recv(&mut buf).unwrap();
            assert_eq!(&buf[..k], b"READY=1");
            assert!(n.watchdog_tick(Instant::now()).unwrap());
            let k = rx.recv(&mut buf).unwrap();
            assert_eq!(&buf[..k], b"WATCHDOG=1");
        }
        let (_, problem) = Notifier::from_vars(Some(addr), Some("2000000"), None).unwrap();
        assert!(problem.is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn addresses() {
        assert!(parse_address("/run/systemd/notify").is_ok());
        let a = parse_address("@sd-notify-1").unwrap();
        assert_eq!(a.as_abstract_name(), Some(&b"sd-notify-1"[..]));
        assert!(parse_address("relative").is_err());
        assert!(parse_address("@").is_err());
        assert!(parse_address("vsock:2:1234").is_err());
    }

    #[test]
    fn disabled_is_a_no_op() {
        let mut n = Notifier::disabled();
        assert!(!n.is_enabled());
        n.ready().unwrap();
        n.status("x").unwrap();
        assert!(!n.watchdog_tick(Instant::now()).unwrap());
    }

    #[test]
    fn long_status_is_cut_at_a_char_boundary_and_flattened() {
        let mut b = MsgBuf {
            bytes: [0; MAX_MESSAGE],
            len: 0,
            flatten: true,
        };
        let s = "é".repeat(400); // 800 bytes
        let _ = b.write_str("a\nb");
        let _ = b.write_str(&s);
        assert!(b.len <= MAX_MESSAGE);
        let text = std::str::from_utf8(b.as_bytes()).unwrap();
        assert!(text.starts_with("a b"));
        assert_eq!(b.len, 3 + 2 * ((MAX_MESSAGE - 3) / 2));
    }
}
