//! Network skeleton feed: a UDP listener that takes skeletons from another
//! process (a body tracker on the same box, or a tracking PC on the store
//! network) and implements [`SkeletonSource`] (rig B of the design).
//!
//! Owns: the wire formats (the little-endian binary datagram and the JSON
//! lines alternative, both specified in `docs/skeleton-datagram.md`), their
//! strict validation, per-sender sequence tracking and the counters of
//! dropped datagrams by reason.
//!
//! Invariants: the listener binds 127.0.0.1 unless the options name another
//! address, and takes datagrams only from senders in its allow-list
//! (loopback unless configured); every datagram is fully validated before
//! any of it reaches the caller (length, magic, version, flags, body count,
//! finite and plausible coordinates, joint states, unique body ids, a
//! sequence number above the sender's last); a rejected datagram is counted
//! under its [`RejectReason`] (in [`FeedCounters`], which the daemon shares
//! with its stats line) and dropped, and a warning naming every reason seen
//! is logged at most once per [`LOG_INTERVAL`].
//!
//! Sequence windows recover: a sender whose datagrams have all been stale
//! for [`RESYNC_AFTER_STALE`] in a row (one datagram far ahead, `u64::MAX`,
//! or a tracker restarted without a pause) is re-synchronised to its
//! current number, so a glitch costs a few frames, not the shopper. The
//! sender table is bounded ([`MAX_SENDERS`]); the sender with the most
//! accepted frames (the tracker, which streams at the frame rate) is never
//! the one pushed out by a new one.
//!
//! After [`UdpSkeletonSource::bind`] the receive path allocates nothing for
//! valid binary or JSON datagrams (the receive buffer, the sender table and
//! the counters are fixed-size); rejected JSON allocates serde_json's error
//! value, and the rate-limited log line may allocate in the subscriber.
//!
//! Must never: panic on any datagram, block longer than the caller's
//! timeout (plus scheduling), or let a NaN or an out-of-range joint through.

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

mod wire;

use wire::is_json;
pub use wire::{EncodeError, WireFrame, decode_binary, decode_json, encode_binary, encode_json};

use super::{Body, DeviceError, MAX_BODIES, SkeletonFrame, SkeletonSource};
use crate::skeleton::{JOINT_COUNT, JointState, Skeleton};

/// First four bytes of a binary skeleton datagram.
pub const MAGIC: [u8; 4] = *b"FMSK";
/// The binary (and JSON) format version this build reads and writes.
pub const VERSION: u16 = 1;
/// Bytes before the first body: magic, version, count, flags, sequence, timestamp.
pub const HEADER_LEN: usize = 24;
/// Bytes of one joint: x, y, z as f32 and the state as u8.
pub const JOINT_LEN: usize = 13;
/// Bytes of one body: the u32 id and 20 joints.
pub const BODY_LEN: usize = 4 + JOINT_COUNT * JOINT_LEN;
/// Largest valid binary datagram (6 bodies).
pub const MAX_BINARY_LEN: usize = HEADER_LEN + MAX_BODIES * BODY_LEN;
/// Largest accepted JSON datagram.
pub const MAX_JSON_LEN: usize = 32 * 1024;
/// Largest UDP payload: the receive buffer's size, so no datagram is cut
/// silently and oversized ones are recognised.
const RECV_BUF_LEN: usize = 65_536;
/// Plausible |x| and |y| of a joint, metres (the Kinect sees at most about
/// 4 m sideways at its 4 m range; 10 m leaves room for other trackers).
pub const MAX_ABS_XY_M: f32 = 10.0;
/// Plausible depth of a joint, metres (0 = not measured).
pub const MAX_Z_M: f32 = 12.0;
/// Senders whose sequence numbers are tracked at once; the longest silent
/// one (never the sender with the most accepted frames: the tracker) is
/// forgotten when a new one arrives.
pub const MAX_SENDERS: usize = 8;
/// Stale datagrams in a row after which a sender is re-synchronised to its
/// current sequence number (five frames at 30 fps: 170 ms).
pub const RESYNC_AFTER_STALE: u32 = 5;
/// A sender silent this long may restart its sequence from any value
/// (a restarted tracker counts from 0 again).
pub const SENDER_RESET_AFTER: Duration = Duration::from_secs(5);
/// At most one warning about dropped datagrams per this interval.
pub const LOG_INTERVAL: Duration = Duration::from_secs(60);
/// The feed's port, everywhere (daemon default, docs, example sender).
pub const DEFAULT_PORT: u16 = 7150;
/// Default listening address: loopback only.
pub const DEFAULT_BIND: SocketAddr =
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, DEFAULT_PORT));

/// Why a datagram was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// Shorter than the binary header (and not JSON).
    TooShort,
    /// Longer than [`MAX_BINARY_LEN`] (binary) or [`MAX_JSON_LEN`] (JSON).
    Oversized,
    /// Length does not match the body count.
    BadLength,
    /// Neither the binary magic nor a JSON object.
    BadMagic,
    /// A version this build does not read.
    BadVersion,
    /// Reserved flag bits set.
    BadFlags,
    /// More than [`MAX_BODIES`] bodies.
    TooManyBodies,
    /// A NaN or infinite coordinate.
    NonFinite,
    /// A coordinate outside the plausible range.
    OutOfRange,
    /// A joint state other than 0, 1, 2.
    BadJointState,
    /// Two bodies with the same id.
    DuplicateId,
    /// A sequence number not above the sender's last (replayed or old).
    StaleSequence,
    /// Malformed JSON or JSON of the wrong shape.
    BadJson,
    /// The sender's address is not in the allow-list.
    NotAllowed,
}

impl RejectReason {
    /// Every reason, in counter order.
    pub const ALL: [RejectReason; 14] = [
        RejectReason::TooShort,
        RejectReason::Oversized,
        RejectReason::BadLength,
        RejectReason::BadMagic,
        RejectReason::BadVersion,
        RejectReason::BadFlags,
        RejectReason::TooManyBodies,
        RejectReason::NonFinite,
        RejectReason::OutOfRange,
        RejectReason::BadJointState,
        RejectReason::DuplicateId,
        RejectReason::StaleSequence,
        RejectReason::BadJson,
        RejectReason::NotAllowed,
    ];

    /// A short snake_case name for logs and stats.
    pub const fn name(self) -> &'static str {
        match self {
            RejectReason::TooShort => "too_short",
            RejectReason::Oversized => "oversized",
            RejectReason::BadLength => "bad_length",
            RejectReason::BadMagic => "bad_magic",
            RejectReason::BadVersion => "bad_version",
            RejectReason::BadFlags => "bad_flags",
            RejectReason::TooManyBodies => "too_many_bodies",
            RejectReason::NonFinite => "non_finite",
            RejectReason::OutOfRange => "out_of_range",
            RejectReason::BadJointState => "bad_joint_state",
            RejectReason::DuplicateId => "duplicate_id",
            RejectReason::StaleSequence => "stale_sequence",
            RejectReason::BadJson => "bad_json",
            RejectReason::NotAllowed => "not_allowed",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// Counters of a listener since it was bound (a snapshot of [`FeedCounters`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UdpStats {
    /// Datagrams received (a JSON datagram with several lines counts once).
    pub datagrams: u64,
    /// Frames accepted and handed to the caller.
    pub accepted: u64,
    /// Times a sender was re-synchronised after a run of stale datagrams.
    pub resynced: u64,
    rejected: [u64; RejectReason::ALL.len()],
}

impl UdpStats {
    /// Frames dropped for `reason`.
    pub fn rejected(&self, reason: RejectReason) -> u64 {
        self.rejected[reason.index()]
    }

    /// Frames dropped for any reason.
    pub fn total_rejected(&self) -> u64 {
        self.rejected.iter().sum()
    }
}

/// `accepted A of D datagrams, resynced R, rejected: reason n, ...` (only
/// the reasons seen), for the stats line.
impl std::fmt::Display for UdpStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "accepted {} of {} datagrams, resynced {}, rejected {}",
            self.accepted,
            self.datagrams,
            self.resynced,
            self.total_rejected()
        )?;
        let mut first = true;
        for r in RejectReason::ALL {
            let n = self.rejected(r);
            if n > 0 {
                write!(f, "{} {} {n}", if first { ":" } else { "," }, r.name())?;
                first = false;
            }
        }
        Ok(())
    }
}

/// The listener's counters, shareable with another thread (the daemon's
/// stats line reads them while the source thread counts). Relaxed atomics:
/// each counter is exact, a snapshot need not be consistent across them.
#[derive(Debug, Default)]
pub struct FeedCounters {
    datagrams: AtomicU64,
    accepted: AtomicU64,
    resynced: AtomicU64,
    rejected: [AtomicU64; RejectReason::ALL.len()],
}

impl FeedCounters {
    /// The counters now.
    pub fn snapshot(&self) -> UdpStats {
        let mut rejected = [0u64; RejectReason::ALL.len()];
        for (o, c) in rejected.iter_mut().zip(&self.rejected) {
            *o = c.load(Ordering::Relaxed);
        }
        UdpStats {
            datagrams: self.datagrams.load(Ordering::Relaxed),
            accepted: self.accepted.load(Ordering::Relaxed),
            resynced: self.resynced.load(Ordering::Relaxed),
            rejected,
        }
    }
}

/// A network senders may come from: an address and a prefix length
/// (`127.0.0.0/8`, `192.168.1.20`, `::1`, `fd00::/8`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AllowedNet {
    pub addr: IpAddr,
    pub prefix: u8,
}

impl AllowedNet {
    /// Loopback only (the default allow-list): 127.0.0.0/8 and ::1.
    pub const LOOPBACK: [AllowedNet; 2] = [
        AllowedNet {
            addr: IpAddr::V4(Ipv4Addr::new(127, 0, 0, 0)),
            prefix: 8,
        },
        AllowedNet {
            addr: IpAddr::V6(Ipv6Addr::LOCALHOST),
            prefix: 128,
        },
    ];

    /// True when `ip` lies in this network (an IPv4-mapped IPv6 sender
    /// counts as its IPv4 address).
    pub fn contains(&self, ip: IpAddr) -> bool {
        match (self.addr, ip.to_canonical()) {
            (IpAddr::V4(net), IpAddr::V4(ip)) => {
                let mask = u32::MAX.checked_shl(32 - self.prefix as u32).unwrap_or(0);
                u32::from(net) & mask == u32::from(ip) & mask
            }
            (IpAddr::V6(net), IpAddr::V6(ip)) => {
                let mask = u128::MAX.checked_shl(128 - self.prefix as u32).unwrap_or(0);
                u128::from(net) & mask == u128::from(ip) & mask
            }
            _ => false,
        }
    }
}

impl std::str::FromStr for AllowedNet {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (a, p) = match s.split_once('/') {
            Some((a, p)) => (a, Some(p)),
            None => (s, None),
        };
        let addr: IpAddr = a
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: not an IP address or address/prefix"))?;
        let max = if addr.is_ipv4() { 32 } else { 128 };
        let prefix = match p {
            None => max,
            Some(p) => match p.trim().parse::<u8>() {
                Ok(n) if n <= max => n,
                _ => return Err(format!("`{s}`: prefix length must be 0 ..= {max}")),
            },
        };
        Ok(AllowedNet { addr, prefix })
    }
}

impl<'de> serde::Deserialize<'de> for AllowedNet {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Options of the UDP listener.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpOptions {
    /// Address to listen on; anything but loopback is an explicit choice.
    pub bind: SocketAddr,
    /// Accept JSON lines as well as binary datagrams.
    pub accept_json: bool,
    /// Senders accepted (default: loopback only); others are counted as
    /// [`RejectReason::NotAllowed`] and dropped.
    pub allow: Vec<AllowedNet>,
}

impl Default for UdpOptions {
    fn default() -> Self {
        UdpOptions {
            bind: DEFAULT_BIND,
            accept_json: true,
            allow: AllowedNet::LOOPBACK.to_vec(),
        }
    }
}

impl UdpOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if self.bind.ip().is_multicast() {
            return Err(crate::util::param::ParamError::new(
                "bind",
                format!(
                    "bind = {}: multicast addresses are not supported",
                    self.bind
                ),
            ));
        }
        if self.allow.is_empty() {
            return Err(crate::util::param::ParamError::new(
                "allow",
                "allow: empty, no sender could be heard",
            ));
        }
        if self.allow.len() > MAX_ALLOWED_NETS {
            return Err(crate::util::param::ParamError::new(
                "allow",
                format!(
                    "allow: {} networks, at most {MAX_ALLOWED_NETS}",
                    self.allow.len()
                ),
            ));
        }
        Ok(())
    }
}

impl UdpOptions {
    /// [`UdpOptions::validate`] as the device error the constructors return.
    fn checked(&self) -> Result<(), DeviceError> {
        self.validate().map_err(|e| DeviceError::Refused {
            device: format!("udp {}", self.bind),
            source: Box::new(e),
        })
    }
}

/// Most entries in the allow-list (each datagram is checked against all).
pub const MAX_ALLOWED_NETS: usize = 32;

#[derive(Clone, Copy, Debug)]
struct Sender {
    addr: SocketAddr,
    last_seq: u64,
    last_seen: Instant,
    /// Stale datagrams in a row.
    stale_run: u32,
    /// Frames accepted from this sender.
    accepted: u64,
}

/// What the sequence check decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SeqVerdict {
    Accept,
    Resynced,
    Stale,
}

/// Listens for skeleton datagrams on a UDP socket.
pub struct UdpSkeletonSource {
    socket: UdpSocket,
    local: SocketAddr,
    opts: UdpOptions,
    buf: Box<[u8]>,
    /// Unprocessed JSON lines of the last datagram: byte range and sender.
    pending: Option<(usize, usize, SocketAddr)>,
    senders: [Option<Sender>; MAX_SENDERS],
    counters: Arc<FeedCounters>,
    nonblocking: bool,
    last_log: Option<Instant>,
    /// Per reason, drops since the last warning.
    since_log: [u64; RejectReason::ALL.len()],
}

impl UdpSkeletonSource {
    /// Binds the socket, with counters of its own.
    pub fn bind(opts: UdpOptions) -> Result<Self, DeviceError> {
        UdpSkeletonSource::bind_counted(opts, Arc::default())
    }

    /// Binds the socket, counting into `counters` (shared with the stats line).
    pub fn bind_counted(
        opts: UdpOptions,
        counters: Arc<FeedCounters>,
    ) -> Result<Self, DeviceError> {
        opts.checked()?;
        let socket = UdpSocket::bind(opts.bind).map_err(|source| DeviceError::Io {
            device: format!("udp {}", opts.bind),
            call: "bind",
            source,
        })?;
        UdpSkeletonSource::from_socket(socket, opts, counters)
    }

    /// Listens on a socket bound elsewhere (passed by the service manager,
    /// [`crate::hw::activation`]); `opts.bind` only names it until its own
    /// address is known.
    pub fn from_socket(
        socket: UdpSocket,
        opts: UdpOptions,
        counters: Arc<FeedCounters>,
    ) -> Result<Self, DeviceError> {
        opts.checked()?;
        let device = || format!("udp {}", opts.bind);
        let local = socket.local_addr().map_err(|source| DeviceError::Io {
            device: device(),
            call: "getsockname",
            source,
        })?;
        // A passed socket may come non-blocking (`NonBlocking=yes`); the
        // waits below assume the blocking mode a fresh socket has.
        socket
            .set_nonblocking(false)
            .map_err(|source| DeviceError::Io {
                device: device(),
                call: "fcntl",
                source,
            })?;
        if !local.ip().is_loopback() {
            tracing::info!(%local, "skeleton feed listening beyond loopback");
        }
        Ok(UdpSkeletonSource {
            socket,
            local,
            opts,
            buf: vec![0u8; RECV_BUF_LEN].into_boxed_slice(),
            pending: None,
            senders: [None; MAX_SENDERS],
            counters,
            nonblocking: false,
            last_log: None,
            since_log: [0; RejectReason::ALL.len()],
        })
    }

    /// The address actually bound (port 0 in the options picks a free one).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Counters since `bind`.
    pub fn stats(&self) -> UdpStats {
        self.counters.snapshot()
    }

    fn io_err(&self, call: &'static str, source: std::io::Error) -> DeviceError {
        DeviceError::Io {
            device: format!("udp {}", self.local),
            call,
            source,
        }
    }

    fn set_wait(&mut self, wait: Duration) -> Result<(), DeviceError> {
        if wait.is_zero() {
            if !self.nonblocking {
                self.socket
                    .set_nonblocking(true)
                    .map_err(|e| self.io_err("fcntl(O_NONBLOCK)", e))?;
                self.nonblocking = true;
            }
        } else {
            if self.nonblocking {
                self.socket
                    .set_nonblocking(false)
                    .map_err(|e| self.io_err("fcntl(O_NONBLOCK)", e))?;
                self.nonblocking = false;
            }
            self.socket
                .set_read_timeout(Some(wait))
                .map_err(|e| self.io_err("setsockopt(SO_RCVTIMEO)", e))?;
        }
        Ok(())
    }

    fn reject(&mut self, reason: RejectReason, from: SocketAddr) {
        self.counters.rejected[reason.index()].fetch_add(1, Ordering::Relaxed);
        self.since_log[reason.index()] += 1;
        let now = Instant::now();
        if self
            .last_log
            .is_none_or(|t| now.duration_since(t) >= LOG_INTERVAL)
        {
            let mut reasons = String::new();
            for r in RejectReason::ALL {
                let n = self.since_log[r.index()];
                if n > 0 {
                    use std::fmt::Write as _;
                    let sep = if reasons.is_empty() { "" } else { ", " };
                    let _ = write!(reasons, "{sep}{} {n}", r.name());
                }
            }
            tracing::warn!(
                reason = reason.name(),
                %from,
                dropped = self.since_log.iter().sum::<u64>(),
                total_dropped = self.counters.snapshot().total_rejected(),
                "dropping invalid skeleton datagrams: {reasons}, last from {from} (logged at most once a minute)"
            );
            self.last_log = Some(now);
            self.since_log = [0; RejectReason::ALL.len()];
        }
    }

    /// Checks the sequence of `from` and records it when it is new; see the
    /// module doc for re-synchronisation and the bounded table.
    fn accept_sequence(&mut self, from: SocketAddr, seq: u64) -> SeqVerdict {
        let now = Instant::now();
        if let Some(s) = self.senders.iter_mut().flatten().find(|s| s.addr == from) {
            let restarted = now.duration_since(s.last_seen) >= SENDER_RESET_AFTER;
            s.last_seen = now;
            if seq <= s.last_seq && !restarted {
                s.stale_run += 1;
                if s.stale_run < RESYNC_AFTER_STALE {
                    return SeqVerdict::Stale;
                }
                s.last_seq = seq;
                s.stale_run = 0;
                return SeqVerdict::Resynced;
            }
            s.last_seq = seq;
            s.stale_run = 0;
            return SeqVerdict::Accept;
        }
        let slot = match self.senders.iter().position(Option::is_none) {
            Some(i) => i,
            None => {
                // The table is full: every slot is Some.
                let tracker = (0..MAX_SENDERS)
                    .max_by_key(|&i| self.senders[i].map_or(0, |s| s.accepted))
                    .unwrap_or(0);
                (0..MAX_SENDERS)
                    .filter(|&i| i != tracker)
                    .min_by_key(|&i| self.senders[i].map(|s| s.last_seen))
                    .unwrap_or(0)
            }
        };
        self.senders[slot] = Some(Sender {
            addr: from,
            last_seq: seq,
            last_seen: now,
            stale_run: 0,
            accepted: 0,
        });
        SeqVerdict::Accept
    }

    /// Validates one frame's sequence and copies it out; false when stale.
    fn deliver(&mut self, from: SocketAddr, w: &WireFrame, out: &mut SkeletonFrame) -> bool {
        match self.accept_sequence(from, w.seq) {
            SeqVerdict::Stale => {
                self.reject(RejectReason::StaleSequence, from);
                return false;
            }
            SeqVerdict::Resynced => {
                self.counters.resynced.fetch_add(1, Ordering::Relaxed);
                if self.last_log.is_none_or(|t| t.elapsed() >= LOG_INTERVAL) {
                    tracing::warn!(%from, seq = w.seq, "skeleton sender re-synchronised after {RESYNC_AFTER_STALE} stale datagrams in a row");
                }
            }
            SeqVerdict::Accept => {}
        }
        *out = w.frame;
        if let Some(s) = self.senders.iter_mut().flatten().find(|s| s.addr == from) {
            s.accepted += 1;
        }
        self.counters.accepted.fetch_add(1, Ordering::Relaxed);
        true
    }

    /// Processes the next pending JSON line; `Some(true)` when it produced a frame.
    fn next_pending_line(&mut self, out: &mut SkeletonFrame) -> Option<bool> {
        let (start, end, from) = self.pending?;
        let rest = &self.buf[start..end];
        let (line_end, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (start + i, start + i + 1),
            None => (end, end),
        };
        self.pending = (next < end).then_some((next, end, from));
        let line = &self.buf[start..line_end];
        if line.iter().all(u8::is_ascii_whitespace) {
            return Some(false);
        }
        match decode_json(line) {
            Ok(w) => Some(self.deliver(from, &w, out)),
            Err(r) => {
                self.reject(r, from);
                Some(false)
            }
        }
    }
}

impl SkeletonSource for UdpSkeletonSource {
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError> {
        let deadline = Instant::now() + timeout;
        loop {
            while self.pending.is_some() {
                if self.next_pending_line(out) == Some(true) {
                    return Ok(true);
                }
            }
            let wait = deadline.saturating_duration_since(Instant::now());
            self.set_wait(wait)?;
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(false);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // A previous send to an unreachable port can surface here on
                // some systems; it says nothing about incoming data.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(self.io_err("recvfrom", e)),
            };
            self.counters.datagrams.fetch_add(1, Ordering::Relaxed);
            if !self.opts.allow.iter().any(|net| net.contains(from.ip())) {
                self.reject(RejectReason::NotAllowed, from);
                if Instant::now() >= deadline {
                    return Ok(false);
                }
                continue;
            }
            let data = &self.buf[..n];
            if self.opts.accept_json && is_json(data) {
                if n > MAX_JSON_LEN {
                    self.reject(RejectReason::Oversized, from);
                } else {
                    self.pending = Some((0, n, from));
                }
            } else {
                match decode_binary(data) {
                    Ok(w) => {
                        if self.deliver(from, &w, out) {
                            return Ok(true);
                        }
                    }
                    Err(r) => self.reject(r, from),
                }
            }
            if self.pending.is_none() && Instant::now() >= deadline {
                return Ok(false);
            }
        }
    }

    fn describe(&self) -> String {
        format!(
            "udp skeleton feed on {}{}",
            self.local,
            if self.opts.accept_json {
                " (binary + JSON)"
            } else {
                " (binary)"
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(bodies: &[u32]) -> SkeletonFrame {
        let mut f = SkeletonFrame::default();
        for &id in bodies {
            let mut joints = [[0.0f32; 3]; JOINT_COUNT];
            for (j, p) in joints.iter_mut().enumerate() {
                *p = [
                    j as f32 * 0.01 - 0.1,
                    0.5 - j as f32 * 0.05,
                    2.0 + id as f32 * 0.1,
                ];
            }
            let mut s = Skeleton::tracked(0.0, joints);
            s.states[3] = JointState::Inferred;
            f.push(Body { id, skeleton: s });
        }
        f
    }

    #[test]
    fn binary_layout_is_as_documented() {
        assert_eq!(BODY_LEN, 264);
        assert_eq!(MAX_BINARY_LEN, 1608);
        let f = frame(&[7]);
        let mut buf = [0u8; MAX_BINARY_LEN];
        let n = encode_binary(&f, 0x0102, 0x0A0B, &mut buf).unwrap();
        assert_eq!(n, 24 + 264);
        assert_eq!(&buf[..8], b"FMSK\x01\x00\x01\x00");
        assert_eq!(buf[8..16], [0x02, 0x01, 0, 0, 0, 0, 0, 0]);
        assert_eq!(buf[16..24], [0x0B, 0x0A, 0, 0, 0, 0, 0, 0]);
        assert_eq!(buf[24..28], [7, 0, 0, 0]);
        // Joint 0 x = -0.1 as f32 LE, then its state 2 at offset 24+4+12.
        assert_eq!(buf[28..32], (-0.1f32).to_le_bytes());
        assert_eq!(buf[40], 2);
        // Joint 3 (Head) is inferred.
        assert_eq!(buf[28 + 3 * 13 + 12], 1);
        let w = decode_binary(&buf[..n]).unwrap();
        assert_eq!((w.seq, w.t_us), (0x0102, 0x0A0B));
        assert_eq!(
            w.frame.bodies()[0].skeleton.joints,
            f.bodies()[0].skeleton.joints
        );
        assert_eq!(
            w.frame.bodies()[0].skeleton.states,
            f.bodies()[0].skeleton.states
        );
    }

    #[test]
    fn binary_validation_names_each_fault() {
        let mut buf = [0u8; MAX_BINARY_LEN];
        let n = encode_binary(&frame(&[1, 2]), 5, 0, &mut buf).unwrap();
        let good = buf[..n].to_vec();
        let with = |f: &dyn Fn(&mut Vec<u8>)| {
            let mut d = good.clone();
            f(&mut d);
            decode_binary(&d).unwrap_err()
        };
        assert_eq!(with(&|d| d.truncate(10)), RejectReason::TooShort);
        assert_eq!(with(&|d| d.truncate(n - 1)), RejectReason::BadLength);
        assert_eq!(
            with(&|d| d.resize(MAX_BINARY_LEN + 1, 0)),
            RejectReason::Oversized
        );
        assert_eq!(with(&|d| d[0] = b'X'), RejectReason::BadMagic);
        assert_eq!(with(&|d| d[4] = 2), RejectReason::BadVersion);
        assert_eq!(with(&|d| d[7] = 1), RejectReason::BadFlags);
        assert_eq!(with(&|d| d[6] = 7), RejectReason::TooManyBodies);
        assert_eq!(with(&|d| d[6] = 3), RejectReason::BadLength);
        let x = HEADER_LEN + 4;
        assert_eq!(
            with(&|d| d[x..x + 4].copy_from_slice(&f32::NAN.to_le_bytes())),
            RejectReason::NonFinite
        );
        assert_eq!(
            with(&|d| d[x..x + 4].copy_from_slice(&11.0f32.to_le_bytes())),
            RejectReason::OutOfRange
        );
        assert_eq!(
            with(&|d| d[x + 8..x + 12].copy_from_slice(&(-0.5f32).to_le_bytes())),
            RejectReason::OutOfRange
        );
        assert_eq!(with(&|d| d[x + 12] = 3), RejectReason::BadJointState);
        let second = HEADER_LEN + BODY_LEN;
        assert_eq!(with(&|d| d[second] = 1), RejectReason::DuplicateId);
    }

    #[test]
    fn json_round_trips_and_is_strict() {
        let f = frame(&[3, 4]);
        let mut s = String::new();
        encode_json(&f, 9, 1500, &mut s);
        assert!(s.ends_with('\n'));
        let w = decode_json(s.trim_end().as_bytes()).unwrap();
        assert_eq!((w.seq, w.t_us, w.frame.count), (9, 1500, 2));
        assert_eq!(w.frame.t_ms, 1.5);
        assert_eq!(w.frame.bodies()[1].id, 4);
        assert_eq!(
            w.frame.bodies()[1].skeleton.joints,
            f.bodies()[1].skeleton.joints
        );
        let bad_v = s.replacen("\"v\":1", "\"v\":2", 1);
        assert_eq!(
            decode_json(bad_v.as_bytes()).unwrap_err(),
            RejectReason::BadVersion
        );
        let extra = s.replacen("\"seq\"", "\"x\":1,\"seq\"", 1);
        assert_eq!(
            decode_json(extra.as_bytes()).unwrap_err(),
            RejectReason::BadJson
        );
        let state = s.replacen(",2]", ",2.5]", 1);
        assert_eq!(
            decode_json(state.as_bytes()).unwrap_err(),
            RejectReason::BadJointState
        );
        let far = s.replacen("[-0.1,", "[-20,", 1);
        assert_eq!(
            decode_json(far.as_bytes()).unwrap_err(),
            RejectReason::OutOfRange
        );
        let six = frame(&[1, 2, 3, 4, 5, 6]);
        let mut s6 = String::new();
        encode_json(&six, 1, 1, &mut s6);
        assert_eq!(decode_json(s6.as_bytes()).unwrap().frame.count, 6);
        let body6 = &s6[s6.find("{\"id\":6").unwrap()..s6.len() - "]}\n".len()];
        let body7 = body6.replacen("\"id\":6", "\"id\":7", 1);
        let s7 = format!("{},{}]}}\n", &s6[..s6.len() - "]}\n".len()], body7);
        assert!(serde_json::from_str::<serde_json::Value>(&s7).is_ok());
        assert_eq!(
            decode_json(s7.as_bytes()).unwrap_err(),
            RejectReason::BadJson
        );
    }

    #[test]
    fn allowed_networks() {
        let n = |s: &str| s.parse::<AllowedNet>().unwrap();
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        assert!(
            AllowedNet::LOOPBACK
                .iter()
                .any(|a| a.contains(ip("127.0.0.1")))
        );
        assert!(
            AllowedNet::LOOPBACK
                .iter()
                .any(|a| a.contains(ip("127.8.9.1")))
        );
        assert!(AllowedNet::LOOPBACK.iter().any(|a| a.contains(ip("::1"))));
        assert!(
            AllowedNet::LOOPBACK
                .iter()
                .any(|a| a.contains(ip("::ffff:127.0.0.1")))
        );
        assert!(
            !AllowedNet::LOOPBACK
                .iter()
                .any(|a| a.contains(ip("192.168.1.2")))
        );
        assert!(n("192.168.1.0/24").contains(ip("192.168.1.77")));
        assert!(!n("192.168.1.0/24").contains(ip("192.168.2.1")));
        assert!(n("10.0.0.9").contains(ip("10.0.0.9")));
        assert!(!n("10.0.0.9").contains(ip("10.0.0.8")));
        assert!(n("0.0.0.0/0").contains(ip("8.8.8.8")));
        assert!(n("fd00::/8").contains(ip("fd12::1")));
        assert!(!n("fd00::/8").contains(ip("127.0.0.1")));
        assert!("10.0.0.0/33".parse::<AllowedNet>().is_err());
        assert!("nonsense".parse::<AllowedNet>().is_err());
        assert!("::/129".parse::<AllowedNet>().is_err());
    }

    #[test]
    fn stats_count_by_reason() {
        let mut st = UdpStats::default();
        st.rejected[RejectReason::BadJson.index()] += 2;
        st.rejected[RejectReason::TooShort.index()] += 1;
        assert_eq!(st.rejected(RejectReason::BadJson), 2);
        assert_eq!(st.total_rejected(), 3);
        st.accepted = 5;
        st.datagrams = 8;
        assert_eq!(
            st.to_string(),
            "accepted 5 of 8 datagrams, resynced 0, rejected 3: too_short 1, bad_json 2"
        );
        for (i, r) in RejectReason::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
    }
}
