//! Skeleton track files: the project's CSV and PRECOG-style recordings.
//!
//! # The project's CSV (`skeleton.csv`)
//!
//! UTF-8 text, one header line then one line per frame, comma-separated:
//!
//! ```text
//! t_ms,clip,HipCenter.x,HipCenter.y,HipCenter.z,HipCenter.state,Spine.x,...,FootRight.state
//! 0.000,0,0.012,-0.015,2.907,2,...
//! ```
//!
//! * `t_ms`: capture time in milliseconds, a float, strictly increasing
//!   within a clip (a repeated or earlier time is an error naming its line).
//! * `clip`: a non-negative integer; it changes where a new contiguous
//!   recording starts (the DP only continues runs within a clip).
//! * then, for each of the 20 joints in SDK order, `x`, `y`, `z` in metres
//!   (Kinect skeleton space) and `state` (0 not tracked, 1 inferred, 2 tracked).
//!   `nan` coordinates are accepted and make the joint not tracked; a
//!   coordinate beyond [`MAX_COORD_M`] is an error; a joint at exactly
//!   (0, 0, 0) is not tracked (the Kinect's own "no measurement").
//!
//! Blank lines and lines starting with `#` are ignored. Columns are matched by
//! header name, so a file must carry every column exactly once.
//!
//! # PRECOG 2016 (`SeqN_S.csv`)
//!
//! Header: the 20 joint names separated by `; `. Each frame: 20 fields
//! `x y z` separated by `;`, then an integer action id. No timestamps: 30 Hz
//! is assumed, and the whole file is one clip.
//!
//! [`Track::read`] picks the format from the first line (and the file name);
//! recordings of other tools and public datasets (UTKinect-Action3D, MSR
//! Action3D, NTU RGB+D, CSV with a mapping file) are read by
//! [`super::formats`]. Every error names the file, the line and the column
//! (1-based) and nothing panics. A file
//! in which no frame has a single usable joint (all zero, or all not
//! tracked) is an error naming its first frame's line.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::{JOINT_COUNT, Joint, JointState, Skeleton};

/// Largest plausible |coordinate| of a joint, metres (the Kinect sees up to
/// about 4 m; 10 m leaves room for other trackers, as the UDP feed does).
pub const MAX_COORD_M: f64 = 10.0;

/// Largest track file read (bytes): about 180,000 frames of the project's
/// CSV, an hour and a half at 30 Hz.
pub const MAX_TRACK_BYTES: u64 = 256 << 20;

/// Frame period assumed for files without timestamps.
pub const PRECOG_FRAME_MS: f64 = 1000.0 / 30.0;

/// A sequence of skeletons with the clip each frame belongs to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    pub frames: Vec<Skeleton>,
    /// Clip id per frame (same length as `frames`).
    pub clips: Vec<u32>,
}

/// What went wrong reading or writing a track file.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}:{col}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        col: usize,
        msg: String,
    },
}

impl Track {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True for a track without frames.
    /// Frames whose torso is usable (`Skeleton::has_torso`): what the
    /// pipeline can dress.
    pub fn usable_frames(&self) -> usize {
        self.frames.iter().filter(|s| s.has_torso()).count()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Appends one frame.
    pub fn push(&mut self, clip: u32, s: Skeleton) {
        self.frames.push(s);
        self.clips.push(clip);
    }

    /// Reads a track, choosing the format from the content and the file
    /// name ([`super::formats`]); a CSV with named columns is read through
    /// its sidecar mapping file ([`super::formats::mapped_csv`]). Only a
    /// regular file of at most [`MAX_TRACK_BYTES`] is read.
    pub fn read(path: &Path) -> Result<Track, TrackError> {
        let text =
            crate::util::files::read_regular_text(path, MAX_TRACK_BYTES).map_err(|source| {
                TrackError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        Track::parse_at(&text, path)
    }

    /// Parses a track from text; `path` is used in error messages and to
    /// recognise layouts by file name only (no file is opened, so a named
    /// column CSV is refused: it needs [`Track::parse_at`]).
    pub fn parse(text: &str, path: &Path) -> Result<Track, TrackError> {
        super::formats::parse(text, path, None)
    }

    /// Parses the text of the track file at `path`, reading the sidecar
    /// mapping file beside it when there is one
    /// ([`super::formats::mapped_csv::sidecar_path`]).
    pub fn parse_at(text: &str, path: &Path) -> Result<Track, TrackError> {
        let mapping = super::formats::mapped_csv::load_sidecar(path)?;
        super::formats::parse(text, path, mapping.as_ref())
    }

    /// The CSV header line (without newline).
    pub fn csv_header() -> String {
        let mut h = String::from("t_ms,clip");
        for j in Joint::ALL {
            for c in ["x", "y", "z", "state"] {
                let _ = write!(h, ",{}.{}", j.name(), c);
            }
        }
        h
    }

    /// Renders the track in the project's CSV format.
    pub fn to_csv(&self) -> String {
        let mut out = Track::csv_header();
        out.push('\n');
        for (s, clip) in self.frames.iter().zip(&self.clips) {
            let _ = write!(out, "{:.3},{}", s.t_ms, clip);
            for (p, st) in s.joints.iter().zip(&s.states) {
                let _ = write!(out, ",{:.6},{:.6},{:.6},{}", p[0], p[1], p[2], *st as u8);
            }
            out.push('\n');
        }
        out
    }

    /// Writes the track atomically (temp file, fsync, rename).
    pub fn write_csv(&self, path: &Path) -> Result<(), TrackError> {
        write_atomic(path, self.to_csv().as_bytes()).map_err(|source| TrackError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Writes `bytes` to `path` atomically: a temp file beside it, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

pub(super) fn perr(path: &Path, line: usize, col: usize, msg: impl Into<String>) -> TrackError {
    TrackError::Parse {
        path: path.to_path_buf(),
        line,
        col,
        msg: msg.into(),
    }
}

/// Splits `line` by `sep`, yielding (1-based column, field).
pub(super) fn fields(line: &str, sep: char) -> impl Iterator<Item = (usize, &str)> {
    let mut col = 1;
    line.split(sep).map(move |f| {
        let c = col;
        col += f.len() + sep.len_utf8();
        (c, f)
    })
}

pub(super) fn parse_f64(
    path: &Path,
    line: usize,
    col: usize,
    s: &str,
    what: &str,
) -> Result<f64, TrackError> {
    let t = s.trim();
    t.parse::<f64>()
        .map_err(|_| perr(path, line, col, format!("{what}: `{t}` is not a number")))
}

pub(super) fn parse_csv(text: &str, path: &Path) -> Result<Track, TrackError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let (hline, header) = lines.next().expect("caller checked a first line");
    // column index -> (slot): 0 = t_ms, 1 = clip, 2 + 4*j + c = joint j component c.
    let slots_total = 2 + 4 * JOINT_COUNT;
    let mut slot_of_col: Vec<usize> = Vec::new();
    let mut seen = vec![false; slots_total];
    for (col, name) in fields(header, ',') {
        let name = name.trim();
        let slot = match name {
            "t_ms" => 0,
            "clip" => 1,
            _ => {
                let (jn, comp) = name.rsplit_once('.').ok_or_else(|| {
                    perr(path, hline + 1, col, format!("unknown column `{name}`"))
                })?;
                let j = Joint::from_name(jn).ok_or_else(|| {
                    perr(
                        path,
                        hline + 1,
                        col,
                        format!("unknown joint `{jn}` in column `{name}`"),
                    )
                })?;
                let c = match comp {
                    "x" => 0,
                    "y" => 1,
                    "z" => 2,
                    "state" => 3,
                    _ => {
                        return Err(perr(
                            path,
                            hline + 1,
                            col,
                            format!("unknown component `{comp}` in column `{name}`"),
                        ));
                    }
                };
                2 + 4 * j.index() + c
            }
        };
        if seen[slot] {
            return Err(perr(
                path,
                hline + 1,
                col,
                format!("duplicate column `{name}`"),
            ));
        }
        seen[slot] = true;
        slot_of_col.push(slot);
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        let name = match missing {
            0 => "t_ms".to_string(),
            1 => "clip".to_string(),
            m => {
                let j = Joint::ALL[(m - 2) / 4];
                format!("{}.{}", j.name(), ["x", "y", "z", "state"][(m - 2) % 4])
            }
        };
        return Err(perr(path, hline + 1, 1, format!("missing column `{name}`")));
    }

    let mut track = Track::default();
    let mut values = vec![0.0f64; slots_total];
    let mut first_line = None;
    // (clip, t_ms, line) of the previous frame.
    let mut prev: Option<(u32, f64, usize)> = None;
    for (li, line) in lines {
        let lno = li + 1;
        first_line.get_or_insert(lno);
        let mut n = 0;
        let mut end_col = 1;
        let mut t_col = 1;
        for (col, f) in fields(line, ',') {
            end_col = col + f.len();
            if n >= slot_of_col.len() {
                return Err(perr(
                    path,
                    lno,
                    col,
                    format!("too many fields: expected {}", slot_of_col.len()),
                ));
            }
            let slot = slot_of_col[n];
            let t = f.trim();
            let v = if slot >= 2 && (slot - 2) % 4 != 3 && t.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                parse_f64(path, lno, col, f, "value")?
            };
            if slot == 1 && (v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64) {
                return Err(perr(
                    path,
                    lno,
                    col,
                    format!("clip `{t}` is not a non-negative integer"),
                ));
            }
            if slot == 0 && !v.is_finite() {
                return Err(perr(path, lno, col, format!("t_ms `{t}` is not finite")));
            }
            if slot == 0 {
                t_col = col;
            }
            if slot >= 2 && (slot - 2) % 4 != 3 && v.abs() > MAX_COORD_M {
                return Err(perr(
                    path,
                    lno,
                    col,
                    format!("coordinate `{t}` m is beyond {MAX_COORD_M} m: not a body"),
                ));
            }
            if slot >= 2
                && (slot - 2) % 4 == 3
                && JointState::from_u8(v as u8)
                    .is_none_or(|_| v.fract() != 0.0 || !(0.0..=2.0).contains(&v))
            {
                return Err(perr(
                    path,
                    lno,
                    col,
                    format!("state `{t}` is not 0, 1 or 2"),
                ));
            }
            values[slot] = v;
            n += 1;
        }
        if n != slot_of_col.len() {
            return Err(perr(
                path,
                lno,
                end_col,
                format!("line has {n} fields, expected {}", slot_of_col.len()),
            ));
        }
        let clip = values[1] as u32;
        if let Some((pc, pt, pl)) = prev
            && pc == clip
            && values[0] <= pt
        {
            return Err(perr(
                path,
                lno,
                t_col,
                format!(
                    "t_ms {} does not increase within clip {clip} (line {pl} has {pt})",
                    values[0]
                ),
            ));
        }
        prev = Some((clip, values[0], lno));
        let mut s = Skeleton {
            t_ms: values[0],
            ..Skeleton::default()
        };
        for j in 0..JOINT_COUNT {
            let b = 2 + 4 * j;
            s.joints[j] = [values[b] as f32, values[b + 1] as f32, values[b + 2] as f32];
            s.states[j] = JointState::from_u8(values[b + 3] as u8).unwrap_or_default();
        }
        sanitize_read(&mut s);
        track.push(clip, s);
    }
    check_some_usable(&track, path, first_line)?;
    Ok(track)
}

/// NaN joints (`Skeleton::sanitize`) and joints at exactly (0, 0, 0) become
/// not tracked.
pub(super) fn sanitize_read(s: &mut Skeleton) {
    s.sanitize();
    for (p, st) in s.joints.iter().zip(s.states.iter_mut()) {
        if *p == [0.0; 3] {
            *st = JointState::NotTracked;
        }
    }
}

/// A recording in which no frame has a usable joint is refused, at its
/// first frame's line.
pub(super) fn check_some_usable(
    t: &Track,
    path: &Path,
    first_line: Option<usize>,
) -> Result<(), TrackError> {
    match first_line {
        Some(line)
            if !t
                .frames
                .iter()
                .any(|f| f.states.iter().any(|s| s.is_usable())) =>
        {
            Err(perr(
                path,
                line,
                1,
                format!(
                    "none of the {} frames has a usable joint (all at (0, 0, 0) or not tracked)",
                    t.len()
                ),
            ))
        }
        _ => Ok(()),
    }
}

pub(super) fn parse_precog(text: &str, path: &Path) -> Result<Track, TrackError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (hline, header) = lines.next().expect("caller checked a first line");
    for (i, (col, name)) in fields(header, ';').enumerate() {
        let name = name.trim();
        match Joint::ALL.get(i) {
            Some(j) if j.name() == name => {}
            Some(j) => {
                return Err(perr(
                    path,
                    hline + 1,
                    col,
                    format!("expected joint `{}`, found `{name}`", j.name()),
                ));
            }
            None => return Err(perr(path, hline + 1, col, "more than 20 joint names")),
        }
    }
    let mut track = Track::default();
    let mut first_line = None;
    for (frame, (li, line)) in lines.enumerate() {
        let lno = li + 1;
        first_line.get_or_insert(lno);
        let mut s = Skeleton {
            t_ms: frame as f64 * PRECOG_FRAME_MS,
            ..Skeleton::default()
        };
        let mut n = 0;
        let mut end_col = 1;
        for (col, f) in fields(line, ';') {
            end_col = col + f.len();
            if n < JOINT_COUNT {
                let mut k = 0;
                let mut sub = col;
                for part in f.split(' ') {
                    if part.is_empty() {
                        sub += 1;
                        continue;
                    }
                    if k >= 3 {
                        return Err(perr(path, lno, sub, "more than 3 coordinates in a joint"));
                    }
                    let v = if part.eq_ignore_ascii_case("nan") {
                        f64::NAN
                    } else {
                        parse_f64(path, lno, sub, part, "coordinate")?
                    };
                    if v.abs() > MAX_COORD_M {
                        return Err(perr(
                            path,
                            lno,
                            sub,
                            format!("coordinate `{part}` m is beyond {MAX_COORD_M} m: not a body"),
                        ));
                    }
                    s.joints[n][k] = v as f32;
                    k += 1;
                    sub += part.len() + 1;
                }
                if k != 3 {
                    return Err(perr(
                        path,
                        lno,
                        col,
                        format!(
                            "joint {} has {k} coordinates, expected 3",
                            Joint::ALL[n].name()
                        ),
                    ));
                }
                s.states[n] = JointState::Tracked;
            } else if n == JOINT_COUNT {
                let t = f.trim();
                if t.parse::<u32>().is_err() {
                    return Err(perr(
                        path,
                        lno,
                        col,
                        format!("action id `{t}` is not an integer"),
                    ));
                }
            } else {
                return Err(perr(path, lno, col, "more than 21 fields"));
            }
            n += 1;
        }
        if n < JOINT_COUNT + 1 {
            return Err(perr(
                path,
                lno,
                end_col,
                format!("line has {n} fields, expected 21 (20 joints and an action id)"),
            ));
        }
        sanitize_read(&mut s);
        track.push(0, s);
    }
    check_some_usable(&track, path, first_line)?;
    Ok(track)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Track {
        let mut t = Track::default();
        for i in 0..5 {
            let mut joints = [[0.0f32; 3]; JOINT_COUNT];
            for (j, p) in joints.iter_mut().enumerate() {
                *p = [j as f32 * 0.01 + i as f32 * 0.001, -(j as f32) * 0.02, 2.5];
            }
            let mut s = Skeleton::tracked(i as f64 * 33.333, joints);
            s.states[7] = JointState::Inferred;
            t.push(if i < 3 { 0 } else { 1 }, s);
        }
        t
    }

    #[test]
    fn csv_round_trip() {
        let t = sample();
        let back = Track::parse(&t.to_csv(), Path::new("x.csv")).unwrap();
        assert_eq!(back.clips, t.clips);
        for (a, b) in back.frames.iter().zip(&t.frames) {
            assert_eq!(a.states, b.states);
            assert!((a.t_ms - b.t_ms).abs() < 1e-3);
            for (p, q) in a.joints.iter().zip(&b.joints) {
                for k in 0..3 {
                    assert!((p[k] - q[k]).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn csv_errors_name_line_and_column() {
        let t = sample();
        let csv = t.to_csv();
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        lines[2] = lines[2].replacen(",2.500000,", ",abc,", 1);
        let err = Track::parse(&lines.join("\n"), Path::new("bad.csv")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("bad.csv:3:"), "{msg}");
        assert!(msg.contains("`abc` is not a number"), "{msg}");
        // Truncated line.
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        let cut = lines[3].rfind(',').unwrap();
        lines[3].truncate(cut);
        let msg = Track::parse(&lines.join("\n"), Path::new("bad.csv"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("bad.csv:4:"), "{msg}");
        assert!(msg.contains("fields"), "{msg}");
        // NaN coordinate: accepted, joint not tracked.
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        lines[1] = lines[1].replacen(",2.500000,2", ",nan,2", 1);
        let tr = Track::parse(&lines.join("\n"), Path::new("ok.csv")).unwrap();
        assert_eq!(tr.frames[0].states[0], JointState::NotTracked);
    }

    #[test]
    fn precog_parses_and_rejects() {
        let header = Joint::ALL
            .iter()
            .map(|j| j.name())
            .collect::<Vec<_>>()
            .join("; ");
        let joint = "0.1 0.2 2.9";
        let good = vec![joint; 20].join(";") + ";0";
        let text = format!("{header}\n{good}\n{good}\n");
        let t = Track::parse(&text, Path::new("p.csv")).unwrap();
        assert_eq!(t.len(), 2);
        assert!((t.frames[1].t_ms - PRECOG_FRAME_MS).abs() < 1e-9);
        // 59 values: the last joint has 2 coordinates.
        let bad = vec![joint; 19].join(";") + ";0.1 0.2;0";
        let msg = Track::parse(&format!("{header}\n{good}\n{bad}\n"), Path::new("p.csv"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("p.csv:3:"), "{msg}");
        assert!(msg.contains("2 coordinates"), "{msg}");
        let bad = good.replacen("0.2", "x0.2", 1);
        let msg = Track::parse(&format!("{header}\n{bad}\n"), Path::new("p.csv"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("p.csv:2:5:"), "{msg}");
    }
}
