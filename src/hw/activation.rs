//! Sockets handed over by the service manager (systemd socket activation).
//!
//! Under systemd the skeleton feed's UDP socket is made by
//! `systemd/fitmirror.socket` and passed to the daemon, which then runs
//! with `PrivateNetwork=yes` and without the `AF_INET`/`AF_INET6` address
//! families: it cannot open, bind or reach any network socket of its own,
//! yet it still hears the tracker on the host's loopback. Without a passed
//! socket (a manual run, the tests, another init system) the feed binds
//! its address itself, as before.
//!
//! The protocol is `sd_listen_fds(3)`: `LISTEN_PID` names the process the
//! sockets are for, `LISTEN_FDS` how many there are, starting at file
//! descriptor 3 (`SD_LISTEN_FDS_START`). The variables are read, not
//! removed: the daemon starts no other program that could misread them, and
//! changing the environment of a running (threaded) process is unsound.
//!
//! Invariants: a descriptor is taken only when `LISTEN_PID` is this process
//! and the descriptor is an `AF_INET`/`AF_INET6` datagram socket; it is
//! taken once per process ([`inherited_udp`] keeps it and hands out
//! duplicates, so the feed can be reopened after an error or a reload any
//! number of times); descriptors that are not datagram sockets are left
//! alone.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{FromRawFd, RawFd};
use std::sync::OnceLock;

/// The first passed descriptor (`SD_LISTEN_FDS_START`).
pub const LISTEN_FDS_START: RawFd = 3;

/// Most passed descriptors looked at (the unit passes one).
const MAX_LISTEN_FDS: u32 = 64;

/// What the environment says about passed descriptors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Passed {
    /// No `LISTEN_FDS`, or `LISTEN_PID` names another process.
    None,
    /// `count` descriptors from [`LISTEN_FDS_START`].
    Fds { count: u32 },
}

/// Why the environment's `LISTEN_*` variables were not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ActivationError {
    #[error("LISTEN_FDS `{0}` is not a count of descriptors")]
    BadCount(String),
    #[error("LISTEN_FDS {0}: more than {MAX_LISTEN_FDS} descriptors")]
    TooMany(u32),
    #[error("LISTEN_PID `{0}` is not a process id")]
    BadPid(String),
}

/// Why the passed socket could not be handed out.
#[derive(Debug, thiserror::Error)]
pub enum InheritError {
    /// The `LISTEN_*` variables are not usable.
    #[error(transparent)]
    Environment(ActivationError),
    /// A call on the passed socket failed (descriptor limit).
    #[error("inherited skeleton socket: {call}")]
    Socket {
        call: &'static str,
        #[source]
        source: std::io::Error,
    },
}

/// Reads `LISTEN_PID`/`LISTEN_FDS` as given (`None` = unset) for process
/// `me`. A `LISTEN_FDS` without `LISTEN_PID` is taken as meant for us
/// (`sd_listen_fds` requires the pid; some supervisors omit it, so it is
/// accepted only when absent, never when it names someone else).
pub fn parse_passed(
    listen_pid: Option<&str>,
    listen_fds: Option<&str>,
    me: u32,
) -> Result<Passed, ActivationError> {
    let Some(fds) = listen_fds else {
        return Ok(Passed::None);
    };
    if let Some(pid) = listen_pid {
        let pid: u32 = pid
            .trim()
            .parse()
            .map_err(|_| ActivationError::BadPid(pid.to_owned()))?;
        if pid != me {
            return Ok(Passed::None);
        }
    }
    let count: u32 = fds
        .trim()
        .parse()
        .map_err(|_| ActivationError::BadCount(fds.to_owned()))?;
    if count > MAX_LISTEN_FDS {
        return Err(ActivationError::TooMany(count));
    }
    Ok(if count == 0 {
        Passed::None
    } else {
        Passed::Fds { count }
    })
}

/// Whether `fd` is an open IPv4/IPv6 datagram socket.
fn is_udp_socket(fd: RawFd) -> bool {
    // SAFETY: fstat and getsockopt write only into the local values whose
    // sizes they are given; an fd that is not open makes them fail.
    unsafe {
        let mut st: libc::stat = std::mem::zeroed();
        if libc::fstat(fd, &mut st) != 0 || st.st_mode & libc::S_IFMT != libc::S_IFSOCK {
            return false;
        }
        let mut ty: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        if libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_TYPE,
            (&mut ty as *mut libc::c_int).cast(),
            &mut len,
        ) != 0
            || ty != libc::SOCK_DGRAM
        {
            return false;
        }
        let mut domain: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_DOMAIN,
            (&mut domain as *mut libc::c_int).cast(),
            &mut len,
        ) == 0
            && (domain == libc::AF_INET || domain == libc::AF_INET6)
    }
}

/// Takes the first passed UDP socket out of the process's descriptors.
fn take_udp(passed: Passed) -> Option<UdpSocket> {
    let Passed::Fds { count } = passed else {
        return None;
    };
    (0..count as RawFd)
        .map(|i| LISTEN_FDS_START + i)
        .find(|&fd| is_udp_socket(fd))
        .map(|fd| {
            // SAFETY: fd is an open socket passed to this process for its
            // use, checked above, and taken once (`inherited_udp` keeps the
            // one owner for the life of the process).
            let socket = unsafe { UdpSocket::from_raw_fd(fd) };
            // SAFETY: fcntl on an fd this process owns.
            unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
            socket
        })
}

/// The process's inherited skeleton-feed socket, once taken.
static INHERITED: OnceLock<Result<Option<UdpSocket>, ActivationError>> = OnceLock::new();

/// A duplicate of the UDP socket the service manager passed, if any, with
/// its address. Errors name the bad variable; a socket that cannot be
/// duplicated (descriptor limit) is an I/O error for the caller to report.
pub fn inherited_udp() -> Result<Option<(UdpSocket, SocketAddr)>, InheritError> {
    let kept = INHERITED.get_or_init(|| {
        let pid = std::env::var("LISTEN_PID").ok();
        let fds = std::env::var("LISTEN_FDS").ok();
        parse_passed(pid.as_deref(), fds.as_deref(), std::process::id()).map(take_udp)
    });
    match kept {
        Err(e) => Err(InheritError::Environment(e.clone())),
        Ok(None) => Ok(None),
        Ok(Some(socket)) => {
            let dup = socket.try_clone().map_err(|source| InheritError::Socket {
                call: "dup",
                source,
            })?;
            let local = dup.local_addr().map_err(|source| InheritError::Socket {
                call: "getsockname",
                source,
            })?;
            Ok(Some((dup, local)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::fd::AsRawFd;

    #[test]
    fn listen_variables_parse() {
        assert_eq!(parse_passed(None, None, 7), Ok(Passed::None));
        assert_eq!(
            parse_passed(Some("7"), Some("1"), 7),
            Ok(Passed::Fds { count: 1 })
        );
        // Meant for another process (a parent that forgot to unset them).
        assert_eq!(parse_passed(Some("8"), Some("1"), 7), Ok(Passed::None));
        assert_eq!(parse_passed(Some("7"), Some("0"), 7), Ok(Passed::None));
        assert_eq!(
            parse_passed(None, Some("2"), 7),
            Ok(Passed::Fds { count: 2 })
        );
        assert_eq!(
            parse_passed(Some("7"), Some("x"), 7),
            Err(ActivationError::BadCount("x".into()))
        );
        assert_eq!(
            parse_passed(Some("-1"), Some("1"), 7),
            Err(ActivationError::BadPid("-1".into()))
        );
        assert_eq!(
            parse_passed(Some("7"), Some("100000"), 7),
            Err(ActivationError::TooMany(100000))
        );
    }

    #[test]
    fn only_datagram_inet_sockets_are_taken() {
        let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
        assert!(is_udp_socket(udp.as_raw_fd()));
        let tcp = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        assert!(!is_udp_socket(tcp.as_raw_fd()));
        let (a, _b) = std::os::unix::net::UnixDatagram::pair().unwrap();
        assert!(!is_udp_socket(a.as_raw_fd()));
        let f = std::fs::File::open("/proc/self/stat").unwrap();
        assert!(!is_udp_socket(f.as_raw_fd()));
        assert!(!is_udp_socket(-1));
    }
}
