//! Noticing changes to the garment folder: an inotify watch read without
//! blocking from the frame loop. A change (a garment renamed into place,
//! written and closed, removed) is reported once the folder has been quiet
//! for [`SETTLE`], so that a copy in progress or a burst of renames gives
//! one reload, not many; the daemon then re-opens the set exactly as on
//! SIGHUP (validated, swapped in whole, refused when nothing would be left).
//!
//! Invariants: [`GarmentWatch::poll`] is one `read(2)` on a non-blocking
//! descriptor into a buffer owned by the watch: it never blocks and
//! allocates nothing. Hidden names (`.x.garment.new`, an install in
//! progress) and names not ending in `.garment` are ignored, except the
//! installed catalogue (`.catalogue.toml`: display names and order, renamed
//! into place last by `fitmirror db sync`); a queue overflow or the folder
//! itself going away counts as a change.

use std::fs::File;
use std::io::Read as _;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::garment::catalogue::INSTALLED;

/// Quiet time after the last change before it is reported.
pub const SETTLE: Duration = Duration::from_millis(500);

/// Events that can change which garments are in the folder (from
/// `<sys/inotify.h>`).
const MASK: u32 = libc::IN_CLOSE_WRITE
    | libc::IN_MOVED_TO
    | libc::IN_MOVED_FROM
    | libc::IN_DELETE
    | libc::IN_CREATE
    | libc::IN_ATTRIB
    | libc::IN_DELETE_SELF
    | libc::IN_MOVE_SELF;

/// Bytes of the fixed `struct inotify_event` header (wd, mask, cookie, len).
const EVENT_HEADER: usize = 16;

/// A watch on one garment folder.
pub struct GarmentWatch {
    file: File,
    buf: Box<[u8]>,
    /// Time of the last relevant event not yet reported.
    pending: Option<Instant>,
}

impl GarmentWatch {
    /// Watches `dir`.
    pub fn new(dir: &Path) -> std::io::Result<GarmentWatch> {
        let fd = super::sys::inotify_watch(dir, MASK)?;
        Ok(GarmentWatch {
            file: File::from(fd),
            // Room for many events with names up to NAME_MAX.
            buf: vec![0u8; 16 * (EVENT_HEADER + 256)].into_boxed_slice(),
            pending: None,
        })
    }

    /// Reads what the kernel queued; true when a change has settled (then
    /// it is reported once). Never blocks, allocates nothing.
    pub fn poll(&mut self, now: Instant) -> bool {
        loop {
            match self.file.read(&mut self.buf) {
                Ok(0) => break,
                Ok(n) => {
                    if events_matter(&self.buf[..n]) {
                        self.pending = Some(now);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        match self.pending {
            Some(t) if now.saturating_duration_since(t) >= SETTLE => {
                self.pending = None;
                true
            }
            _ => false,
        }
    }
}

/// True when any event in `b` (whole `inotify_event`s) concerns a garment.
fn events_matter(b: &[u8]) -> bool {
    let u32_at = |o: usize| u32::from_ne_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let mut at = 0;
    let mut any = false;
    while at + EVENT_HEADER <= b.len() {
        let mask = u32_at(at + 4);
        let len = u32_at(at + 12) as usize;
        let name_end = (at + EVENT_HEADER + len).min(b.len());
        let padded = &b[at + EVENT_HEADER..name_end];
        let name = &padded[..padded.iter().position(|&c| c == 0).unwrap_or(padded.len())];
        if mask
            & (libc::IN_Q_OVERFLOW | libc::IN_DELETE_SELF | libc::IN_MOVE_SELF | libc::IN_IGNORED)
            != 0
            || (name.ends_with(b".garment") && !name.starts_with(b"."))
            || name == INSTALLED.as_bytes()
        {
            any = true;
        }
        at = name_end;
    }
    any
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(mask: u32, name: &str) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(&1i32.to_ne_bytes());
        v.extend_from_slice(&mask.to_ne_bytes());
        v.extend_from_slice(&0u32.to_ne_bytes());
        let padded = name.len().div_ceil(16) * 16;
        v.extend_from_slice(&(padded as u32).to_ne_bytes());
        v.extend_from_slice(name.as_bytes());
        v.resize(v.len() + padded - name.len(), 0);
        v
    }

    #[test]
    fn only_visible_garments_and_folder_events_matter() {
        assert!(events_matter(&event(libc::IN_MOVED_TO, "red.garment")));
        assert!(!events_matter(&event(
            libc::IN_CLOSE_WRITE,
            ".red.garment.new"
        )));
        assert!(!events_matter(&event(libc::IN_CREATE, ".red.garment")));
        assert!(!events_matter(&event(libc::IN_CREATE, "notes.txt")));
        assert!(events_matter(&event(libc::IN_Q_OVERFLOW, "")));
        assert!(events_matter(&event(libc::IN_MOVED_TO, ".catalogue.toml")));
        assert!(!events_matter(&event(
            libc::IN_CLOSE_WRITE,
            ".catalogue.toml.sync-new"
        )));
        let mut two = event(libc::IN_CREATE, "notes.txt");
        two.extend(event(libc::IN_DELETE, "blue.garment"));
        assert!(events_matter(&two));
        // A cut-off buffer is read as far as it goes, without panicking.
        assert!(!events_matter(&two[..20]));
    }

    #[test]
    fn a_rename_into_place_is_reported_once_after_it_settles() {
        let dir = std::env::temp_dir().join(format!("fitmirror-watch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = GarmentWatch::new(&dir).unwrap();
        let t0 = Instant::now();
        assert!(!w.poll(t0));
        std::fs::write(dir.join(".a.garment.new"), b"x").unwrap();
        assert!(!w.poll(t0));
        assert!(w.pending.is_none(), "hidden files are ignored");
        std::fs::rename(dir.join(".a.garment.new"), dir.join("a.garment")).unwrap();
        assert!(!w.poll(t0), "not settled yet");
        assert!(w.poll(t0 + SETTLE));
        assert!(!w.poll(t0 + SETTLE * 3), "reported once");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
