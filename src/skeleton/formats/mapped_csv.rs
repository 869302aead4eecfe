//! CSV exports of any tool, read through a mapping file that names the
//! columns.
//!
//! A CSV whose header the project does not know is read when a sidecar
//! mapping file sits beside it: for `walk.csv`, `walk.mapping.toml`
//! ([`sidecar_path`]). The sidecar is found by every command that reads a
//! track (`track`, `replay`, `db build`, `eval real`, the replay skeleton
//! source), because they all go through [`Track::read`](crate::skeleton::Track::read);
//! a mapping file beside a CSV of a known layout takes precedence.
//!
//! ```toml
//! delimiter = ","          # optional: "," (default), ";" or "\t"
//!
//! [time]
//! column = "time"          # the timestamp column; omit it to use `fps`
//! unit = "s"               # s, ms (default), us or ns
//! # fps = 30.0             # frame rate of a file without a time column
//!
//! [space]
//! unit = "mm"              # m (default), cm or mm
//! left = "+x"              # file axis pointing to the sensor's left: "-x" for a mirrored export
//! up = "+y"                # file axis pointing up
//! away = "+z"              # file axis pointing away from the sensor
//!
//! [joints]                 # SDK joint names; joints left out are not tracked
//! Head = { x = "head_x", y = "head_y", z = "head_z" }
//! ShoulderLeft = { x = "l_sho_x", y = "l_sho_y", z = "l_sho_z", state = "l_sho_state" }
//! ```
//!
//! Kinect skeleton space has +x to the sensor's left (the right of a
//! shopper facing it), +y up and +z away from the sensor; `left`, `up` and
//! `away` say which signed file axis becomes each of those, so a tool that
//! reports a mirror image (x to the sensor's right) says `left = "-x"`, and
//! a z-up tool says `up = "+z"`. Timestamps become milliseconds from the
//! first row and must increase strictly; a `state` column holds the SDK's
//! values (0 not tracked, 1 inferred, 2 tracked), otherwise mapped joints
//! are tracked. An empty cell or `nan` makes the joint not tracked. The
//! whole file is one clip.
//!
//! Errors in the mapping name the mapping file, line and column; errors in
//! the data name the CSV's line and column.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::super::track::{MAX_COORD_M, check_some_usable, parse_f64, perr, sanitize_read};
use super::super::{JOINT_COUNT, Joint, JointState, Skeleton, Track, TrackError};
use crate::util::toml_span::{line_col, span_of};

/// Largest mapping file read, bytes.
pub const MAX_MAPPING_BYTES: u64 = 1 << 20;

/// The sidecar mapping file of a track: `DIR/NAME.mapping.toml` for
/// `DIR/NAME.csv` (any extension, or none).
pub fn sidecar_path(track: &Path) -> PathBuf {
    let stem = track
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    track.with_file_name(format!("{stem}.mapping.toml"))
}

/// Reads the sidecar mapping of `track` when it exists.
pub fn load_sidecar(track: &Path) -> Result<Option<Mapping>, TrackError> {
    let side = sidecar_path(track);
    if side == track || !side.exists() {
        return Ok(None);
    }
    let text =
        crate::util::files::read_regular_text(&side, MAX_MAPPING_BYTES).map_err(|source| {
            TrackError::Io {
                path: side.clone(),
                source,
            }
        })?;
    Mapping::parse(&text, &side).map(Some)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMapping {
    delimiter: Option<String>,
    #[serde(default)]
    time: RawTime,
    #[serde(default)]
    space: RawSpace,
    joints: BTreeMap<String, RawJoint>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTime {
    column: Option<String>,
    unit: Option<String>,
    fps: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpace {
    unit: Option<String>,
    left: Option<String>,
    up: Option<String>,
    away: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    x: String,
    y: String,
    z: String,
    state: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
enum Clock {
    /// Column name and its unit in milliseconds.
    Column(String, f64),
    /// Frame period, ms.
    Period(f64),
}

/// The columns of one joint.
#[derive(Clone, Debug, PartialEq)]
struct JointColumns {
    joint: Joint,
    xyz: [String; 3],
    state: Option<String>,
}

/// A validated mapping file.
#[derive(Clone, Debug, PartialEq)]
pub struct Mapping {
    /// The mapping file, for messages.
    pub path: PathBuf,
    delimiter: char,
    clock: Clock,
    /// Metres per file length unit.
    scale_m: f64,
    /// For Kinect axis k (x, y, z): the file axis and its sign.
    axes: [(usize, f32); 3],
    joints: Vec<JointColumns>,
}

impl Mapping {
    /// Parses and checks a mapping file's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Mapping, TrackError> {
        let at = |key: &str, msg: String| {
            let (line, col) = line_col(text, span_of(text, key));
            perr(path, line, col, msg)
        };
        let raw: RawMapping = toml::from_str(text).map_err(|e| {
            let (line, col) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            perr(path, line, col, e.message().trim().to_string())
        })?;
        let delimiter = match raw.delimiter.as_deref() {
            None | Some(",") => ',',
            Some(";") => ';',
            Some("\t") => '\t',
            Some(d) => {
                return Err(at(
                    "delimiter",
                    format!("delimiter `{d}`: expected \",\", \";\" or \"\\t\""),
                ));
            }
        };
        let clock = match (&raw.time.column, raw.time.fps) {
            (Some(_), Some(_)) => {
                return Err(at(
                    "time.fps",
                    "give `time.column` or `time.fps`, not both".into(),
                ));
            }
            (Some(c), None) => {
                let ms = match raw.time.unit.as_deref() {
                    Some("s") => 1000.0,
                    None | Some("ms") => 1.0,
                    Some("us") => 1e-3,
                    Some("ns") => 1e-6,
                    Some(u) => {
                        return Err(at(
                            "time.unit",
                            format!("time unit `{u}`: expected s, ms, us or ns"),
                        ));
                    }
                };
                Clock::Column(c.clone(), ms)
            }
            (None, Some(fps)) if fps.is_finite() && (1.0..=1000.0).contains(&fps) => {
                Clock::Period(1000.0 / fps)
            }
            (None, Some(fps)) => {
                return Err(at("time.fps", format!("fps {fps} is not within 1..=1000")));
            }
            (None, None) => {
                return Err(at(
                    "time",
                    "the timestamps are unknown: give `time.column` (and `time.unit`) or \
                     `time.fps`"
                        .into(),
                ));
            }
        };
        let scale_m = match raw.space.unit.as_deref() {
            None | Some("m") => 1.0,
            Some("cm") => 0.01,
            Some("mm") => 0.001,
            Some(u) => {
                return Err(at(
                    "space.unit",
                    format!("length unit `{u}`: expected m, cm or mm"),
                ));
            }
        };
        let mut axes = [(0usize, 1.0f32); 3];
        let defaults = ["+x", "+y", "+z"];
        let given = [&raw.space.left, &raw.space.up, &raw.space.away];
        for (k, key) in ["left", "up", "away"].iter().enumerate() {
            let s = given[k].as_deref().unwrap_or(defaults[k]);
            let sign = match s.as_bytes().first() {
                Some(b'+') => 1.0,
                Some(b'-') => -1.0,
                _ => 0.0,
            };
            let axis = match s.get(1..) {
                Some("x") => 0,
                Some("y") => 1,
                Some("z") => 2,
                _ => 3,
            };
            if sign == 0.0 || axis == 3 {
                return Err(at(
                    &format!("space.{key}"),
                    format!("axis `{s}`: expected +x, -x, +y, -y, +z or -z"),
                ));
            }
            if axes[..k].iter().any(|a| a.0 == axis) {
                return Err(at(
                    &format!("space.{key}"),
                    format!(
                        "axis `{s}` is already used: left, up and away need three different axes"
                    ),
                ));
            }
            axes[k] = (axis, sign);
        }
        if raw.joints.is_empty() {
            return Err(at("joints", "no joint is mapped".into()));
        }
        let mut joints = Vec::new();
        for (name, j) in raw.joints {
            let joint = Joint::from_name(&name).ok_or_else(|| {
                at(
                    &format!("joints.{name}"),
                    format!("unknown joint `{name}`: expected an SDK name (HipCenter, Spine, ..., FootRight)"),
                )
            })?;
            joints.push(JointColumns {
                joint,
                xyz: [j.x, j.y, j.z],
                state: j.state,
            });
        }
        joints.sort_by_key(|j| j.joint);
        Ok(Mapping {
            path: path.to_path_buf(),
            delimiter,
            clock,
            scale_m,
            axes,
            joints,
        })
    }
}

/// A cell without surrounding blanks and double quotes.
fn cell(s: &str) -> &str {
    let t = s.trim();
    t.strip_prefix('"')
        .and_then(|t| t.strip_suffix('"'))
        .unwrap_or(t)
}

/// Column index of `name` in the header, once.
fn column(
    header: &[(usize, &str)],
    name: &str,
    what: &str,
    path: &Path,
    hline: usize,
    m: &Mapping,
) -> Result<usize, TrackError> {
    let mut found = header
        .iter()
        .enumerate()
        .filter(|(_, (_, h))| cell(h) == name);
    match (found.next(), found.next()) {
        (Some((i, _)), None) => Ok(i),
        (Some(_), Some((_, (col, _)))) => Err(perr(
            path,
            hline,
            *col,
            format!(
                "column `{name}` ({what} in {}) appears twice",
                m.path.display()
            ),
        )),
        (None, _) => Err(perr(
            path,
            hline,
            1,
            format!(
                "no column `{name}` ({what} in {}) in the header",
                m.path.display()
            ),
        )),
    }
}

/// Parses a CSV with the columns `m` names.
pub fn parse(text: &str, path: &Path, m: &Mapping) -> Result<Track, TrackError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|(i, l)| (i + 1, l));
    let Some((hline, header)) = lines.next() else {
        return Err(perr(path, 1, 1, "empty track file"));
    };
    let header: Vec<(usize, &str)> = super::super::track::fields(header, m.delimiter).collect();
    let time_col = match &m.clock {
        Clock::Column(name, _) => Some(column(&header, name, "time", path, hline, m)?),
        Clock::Period(_) => None,
    };
    let mut cols: Vec<(Joint, [usize; 3], Option<usize>)> = Vec::new();
    for j in &m.joints {
        let what = format!("joint {}", j.joint.name());
        let mut xyz = [0; 3];
        for (c, name) in j.xyz.iter().enumerate() {
            xyz[c] = column(&header, name, &what, path, hline, m)?;
        }
        let state = match &j.state {
            Some(s) => Some(column(&header, s, &what, path, hline, m)?),
            None => None,
        };
        cols.push((j.joint, xyz, state));
    }
    let mut track = Track::default();
    let mut first_line = None;
    let mut t0 = None;
    let mut prev: Option<(f64, usize)> = None;
    let mut row: Vec<(usize, &str)> = Vec::with_capacity(header.len());
    for (lno, line) in lines {
        first_line.get_or_insert(lno);
        row.clear();
        row.extend(super::super::track::fields(line, m.delimiter));
        if row.len() != header.len() {
            let end = line.len() + 1;
            return Err(perr(
                path,
                lno,
                end,
                format!("line has {} fields, the header {}", row.len(), header.len()),
            ));
        }
        let t_ms = match (&m.clock, time_col) {
            (Clock::Column(_, unit_ms), Some(c)) => {
                let (col, f) = row[c];
                let v = parse_f64(path, lno, col, cell(f), "time")? * unit_ms;
                if !v.is_finite() {
                    return Err(perr(
                        path,
                        lno,
                        col,
                        format!("time `{}` is not finite", cell(f)),
                    ));
                }
                if let Some((p, pl)) = prev
                    && v <= p
                {
                    return Err(perr(
                        path,
                        lno,
                        col,
                        format!(
                            "time `{}` does not increase (line {pl} is later or equal)",
                            cell(f)
                        ),
                    ));
                }
                prev = Some((v, lno));
                v - *t0.get_or_insert(v)
            }
            (Clock::Period(ms), _) => track.len() as f64 * ms,
            (Clock::Column(..), None) => 0.0,
        };
        let mut s = Skeleton {
            t_ms,
            ..Skeleton::default()
        };
        for &(joint, xyz, state) in &cols {
            let mut file = [0.0f64; 3];
            for (c, &i) in xyz.iter().enumerate() {
                let (col, f) = row[i];
                let t = cell(f);
                file[c] = if t.is_empty() || t.eq_ignore_ascii_case("nan") {
                    f64::NAN
                } else {
                    let v = parse_f64(path, lno, col, t, "coordinate")? * m.scale_m;
                    if v.is_nan() || v.abs() > MAX_COORD_M {
                        return Err(perr(
                            path,
                            lno,
                            col,
                            format!("coordinate `{t}` is beyond {MAX_COORD_M} m: not a body"),
                        ));
                    }
                    v
                };
            }
            let k = joint.index();
            for (axis, &(from, sign)) in m.axes.iter().enumerate() {
                s.joints[k][axis] = sign * file[from] as f32;
            }
            s.states[k] = match state {
                None => JointState::Tracked,
                Some(i) => {
                    let (col, f) = row[i];
                    let t = cell(f);
                    t.parse::<f64>()
                        .ok()
                        .filter(|v| v.fract() == 0.0 && (0.0..=2.0).contains(v))
                        .and_then(|v| JointState::from_u8(v as u8))
                        .ok_or_else(|| {
                            perr(path, lno, col, format!("state `{t}` is not 0, 1 or 2"))
                        })?
                }
            };
        }
        sanitize_read(&mut s);
        track.push(0, s);
    }
    if track.is_empty() {
        return Err(perr(path, hline, 1, "no rows after the header"));
    }
    check_some_usable(&track, path, first_line)?;
    debug_assert!(track.frames.iter().all(|f| f.joints.len() == JOINT_COUNT));
    Ok(track)
}

#[cfg(test)]
mod tests {
    use super::super::test_pose::{assert_close, never_panics, t_pose};
    use super::*;

    /// A mapping for a z-up, mirrored, millimetre export with columns in
    /// its own order and names.
    const MAPPING: &str = r#"
[time]
column = "time"
unit = "s"

[space]
unit = "mm"
left = "-x"
up = "+z"
away = "+y"

[joints]
Head = { x = "head_x", y = "head_y", z = "head_z" }
HipCenter = { x = "pelvis_x", y = "pelvis_y", z = "pelvis_z", state = "pelvis_ok" }
ShoulderLeft = { x = "lsho_x", y = "lsho_y", z = "lsho_z" }
ShoulderRight = { x = "rsho_x", y = "rsho_y", z = "rsho_z" }
HipLeft = { x = "lhip_x", y = "lhip_y", z = "lhip_z" }
HipRight = { x = "rhip_x", y = "rhip_y", z = "rhip_z" }
"#;

    const MAPPED: [(Joint, &str); 6] = [
        (Joint::Head, "head"),
        (Joint::HipCenter, "pelvis"),
        (Joint::ShoulderLeft, "lsho"),
        (Joint::ShoulderRight, "rsho"),
        (Joint::HipLeft, "lhip"),
        (Joint::HipRight, "rhip"),
    ];

    /// The T-pose in the export's space: file x = -kinect x, file y =
    /// kinect z, file z = kinect y, millimetres; columns in reverse order.
    fn sample(frames: usize) -> String {
        let mut cols = vec!["time".to_string(), "pelvis_ok".to_string()];
        for (_, n) in MAPPED.iter().rev() {
            for c in ["z", "x", "y"] {
                cols.push(format!("{n}_{c}"));
            }
        }
        let mut out = cols.join(",") + "\n";
        for f in 0..frames {
            let pose = t_pose(f as f32 * 0.01);
            let mut row = vec![format!("{:.4}", 12.5 + f as f64 * 0.04), "2".into()];
            for (j, _) in MAPPED.iter().rev() {
                let p = pose[j.index()];
                let file = [-p[0] * 1000.0, p[2] * 1000.0, p[1] * 1000.0];
                row.extend([file[2], file[0], file[1]].map(|v| format!("{v:.3}")));
            }
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }

    fn mapping() -> Mapping {
        Mapping::parse(MAPPING, Path::new("walk.mapping.toml")).unwrap()
    }

    #[test]
    fn reads_named_columns_through_the_mapping() {
        let t = parse(&sample(3), Path::new("walk.csv"), &mapping()).unwrap();
        assert_eq!(t.len(), 3);
        let want = t_pose(0.02);
        for (j, _) in MAPPED {
            let (a, b) = (t.frames[2].joint(j), want[j.index()]);
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-5, "{}: {a:?} vs {b:?}", j.name());
            }
        }
        assert!(
            (t.frames[1].t_ms - 40.0).abs() < 1e-6,
            "{}",
            t.frames[1].t_ms
        );
        assert_eq!(t.frames[0].state(Joint::ElbowLeft), JointState::NotTracked);
        assert!(t.frames.iter().all(|f| f.has_torso()));
        let s = &t.frames[0];
        assert!(s.joint(Joint::ShoulderRight)[0] > s.joint(Joint::ShoulderLeft)[0]);
    }

    #[test]
    fn mapping_errors_name_the_mapping_file_line() {
        let p = Path::new("m.toml");
        let e = |t: &str| Mapping::parse(t, p).unwrap_err().to_string();
        let bad = MAPPING.replace("left = \"-x\"", "left = \"-q\"");
        assert!(e(&bad).starts_with("m.toml:8:1: axis `-q`"), "{}", e(&bad));
        let bad = MAPPING.replace("away = \"+y\"", "away = \"-z\"");
        assert!(e(&bad).contains("already used"), "{}", e(&bad));
        let bad = MAPPING.replace("Head =", "Nose =");
        assert!(
            e(&bad).starts_with("m.toml:13:1: unknown joint `Nose`"),
            "{}",
            e(&bad)
        );
        let bad = MAPPING.replace("unit = \"s\"", "unit = \"s\"\nrate = 3");
        assert!(e(&bad).starts_with("m.toml:5:"), "{}", e(&bad));
        let bad = MAPPING.replace("column = \"time\"\n", "");
        assert!(e(&bad).contains("timestamps are unknown"), "{}", e(&bad));
        let m = Mapping::parse(
            &MAPPING.replace("column = \"time\"\nunit = \"s\"", "fps = 25"),
            p,
        )
        .unwrap();
        let t = parse(&sample(2), Path::new("w.csv"), &m).unwrap();
        assert!((t.frames[1].t_ms - 40.0).abs() < 1e-9);
    }

    #[test]
    fn data_errors_name_the_csv_line() {
        let m = mapping();
        let p = Path::new("w.csv");
        let text = sample(3);
        let e = parse(&text.replacen("head_x", "head_q", 1), p, &m)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("w.csv:1:1: no column `head_x` (joint Head in walk.mapping.toml)"),
            "{e}"
        );
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        lines[2] = lines[2].replacen(",2,", ",5,", 1);
        let e = parse(&lines.join("\n"), p, &m).unwrap_err().to_string();
        assert!(e.starts_with("w.csv:3:9: state `5`"), "{e}");
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        lines[3] = lines[3].replacen("12.5800", "12.5000", 1);
        let e = parse(&lines.join("\n"), p, &m).unwrap_err().to_string();
        assert!(
            e.starts_with("w.csv:4:1: time `12.5000` does not increase"),
            "{e}"
        );
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let far = lines[1].replacen(",2,", ",2,12000,", 1);
        let far = far[..far.rfind(',').unwrap()].to_string();
        lines[1] = far;
        let e = parse(&lines.join("\n"), p, &m).unwrap_err().to_string();
        assert!(
            e.starts_with("w.csv:2:") && e.contains("`12000` is beyond 10 m"),
            "{e}"
        );
    }

    #[test]
    fn sidecar_is_found_by_track_read() {
        let dir = std::env::temp_dir().join(format!("fitmirror-mapped-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("walk.csv");
        std::fs::write(&csv, sample(2)).unwrap();
        let e = Track::read(&csv).unwrap_err().to_string();
        assert!(e.contains("walk.mapping.toml"), "{e}");
        std::fs::write(dir.join("walk.mapping.toml"), MAPPING).unwrap();
        let t = Track::read(&csv).unwrap();
        assert_eq!(t.len(), 2);
        assert_close(
            &[t.frames[0].joint(Joint::Head); JOINT_COUNT],
            &[t_pose(0.0)[Joint::Head.index()]; JOINT_COUNT],
            1e-5,
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn garbled_input_never_panics() {
        let m = mapping();
        let text = sample(3);
        let accepted = never_panics(&text, |t| parse(t, Path::new("w.csv"), &m).is_ok());
        assert!(accepted > 0);
        let mut n = 0;
        for cut in 0..MAPPING.len() {
            n += usize::from(Mapping::parse(&MAPPING[..cut], Path::new("m.toml")).is_ok());
        }
        assert!(n > 0);
    }
}
