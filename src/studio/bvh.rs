//! BVH (Biovision hierarchy) motion files: parser and forward kinematics.
//!
//! Accepts any hierarchy, any channel order per joint and position channels
//! on any joint (the Bandai-Namco clips carry six channels on every joint).
//! A joint's local transform is `T * R1 * R2 * R3` with the rotations in the
//! order its `CHANNELS` line lists them (the usual BVH convention). Position
//! channels replace the matching components of the joint's `OFFSET` (the
//! Bandai-Namco files repeat the offsets there; adding them would double
//! every bone). Angles are degrees.
//!
//! Every error names the file and the 1-based line; malformed input never
//! panics. The parser keeps the whole motion as one `f64` array
//! (`frames * channels`), so loading allocates once per file.

use std::path::{Path, PathBuf};

/// One channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
}

/// One joint of the hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    /// Index of the parent joint (`None` for a root).
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame's values.
    pub first_channel: usize,
    /// Offset of an `End Site` child, if any.
    pub end_site: Option<[f64; 3]>,
}

/// A parsed BVH file. Joints are in file order, so a parent always precedes
/// its children.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    pub frame_count: usize,
    /// Seconds per frame.
    pub frame_time: f64,
    /// `frame_count * channel_count` values, frame-major.
    pub values: Vec<f64>,
    channel_count: usize,
}

/// What went wrong reading a BVH file.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
}

struct Tokens<'a> {
    toks: Vec<(usize, &'a str)>,
    pos: usize,
    path: &'a Path,
    last_line: usize,
}

impl<'a> Tokens<'a> {
    fn err(&self, line: usize, msg: impl Into<String>) -> BvhError {
        BvhError::Parse {
            path: self.path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }
    fn line(&self) -> usize {
        self.toks.get(self.pos).map_or(self.last_line, |t| t.0)
    }
    fn next(&mut self, what: &str) -> Result<(usize, &'a str), BvhError> {
        match self.toks.get(self.pos) {
            Some(&t) => {
                self.pos += 1;
                Ok(t)
            }
            None => Err(self.err(
                self.last_line,
                format!("unexpected end of file, expected {what}"),
            )),
        }
    }
    fn expect(&mut self, word: &str) -> Result<usize, BvhError> {
        let (l, t) = self.next(&format!("`{word}`"))?;
        if t.eq_ignore_ascii_case(word) {
            Ok(l)
        } else {
            Err(self.err(l, format!("expected `{word}`, found `{t}`")))
        }
    }
    fn number(&mut self, what: &str) -> Result<f64, BvhError> {
        let (l, t) = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.err(l, format!("{what}: `{t}` is not a finite number"))),
        }
    }
    fn vec3(&mut self, what: &str) -> Result<[f64; 3], BvhError> {
        Ok([self.number(what)?, self.number(what)?, self.number(what)?])
    }
}

impl Bvh {
    /// Reads and parses a BVH file.
    pub fn read(path: &Path) -> Result<Bvh, BvhError> {
        let text = std::fs::read_to_string(path).map_err(|source| BvhError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Bvh::parse(&text, path)
    }

    /// Parses BVH text; `path` is used in error messages only.
    pub fn parse(text: &str, path: &Path) -> Result<Bvh, BvhError> {
        // The hierarchy is token-based; the motion section is line-based
        // (one frame per line), so split the text at the MOTION keyword.
        let mut hier_toks = Vec::new();
        let mut motion_line = None;
        let mut last_line = 1;
        'outer: for (li, line) in text.lines().enumerate() {
            last_line = li + 1;
            for tok in line.split_whitespace() {
                if tok.eq_ignore_ascii_case("MOTION") {
                    motion_line = Some(li);
                    break 'outer;
                }
                hier_toks.push((li + 1, tok));
            }
        }
        let mut t = Tokens {
            toks: hier_toks,
            pos: 0,
            path,
            last_line,
        };
        t.expect("HIERARCHY")?;
        let mut joints: Vec<BvhJoint> = Vec::new();
        let mut channel_count = 0usize;
        // Stack of open joints; `None` marks an End Site block.
        let mut stack: Vec<Option<usize>> = Vec::new();
        loop {
            if t.pos >= t.toks.len() {
                break;
            }
            let (l, kw) = t.next("a keyword")?;
            match kw.to_ascii_uppercase().as_str() {
                "ROOT" | "JOINT" => {
                    let is_root = kw.eq_ignore_ascii_case("ROOT");
                    if is_root && !stack.is_empty() {
                        return Err(t.err(l, "ROOT inside another joint"));
                    }
                    if !is_root && stack.is_empty() {
                        return Err(t.err(l, "JOINT outside any ROOT"));
                    }
                    let parent = match stack.last() {
                        Some(Some(p)) => Some(*p),
                        Some(None) => return Err(t.err(l, "JOINT inside an End Site")),
                        None => None,
                    };
                    let (_, name) = t.next("a joint name")?;
                    if name == "{" {
                        return Err(t.err(l, "joint without a name"));
                    }
                    if joints.iter().any(|j| j.name == name) {
                        return Err(t.err(l, format!("duplicate joint name `{name}`")));
                    }
                    t.expect("{")?;
                    let ol = t.expect("OFFSET")?;
                    let offset = t.vec3("OFFSET value")?;
                    let _ = ol;
                    let cl = t.expect("CHANNELS")?;
                    let n = t.number("channel count")?;
                    if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                        return Err(t.err(cl, format!("channel count {n} is not 0..=6")));
                    }
                    let mut channels = Vec::with_capacity(n as usize);
                    for _ in 0..n as usize {
                        let (cl, c) = t.next("a channel name")?;
                        let ch = Channel::parse(c)
                            .ok_or_else(|| t.err(cl, format!("unknown channel `{c}`")))?;
                        if channels.contains(&ch) {
                            return Err(t.err(cl, format!("channel `{c}` listed twice")));
                        }
                        channels.push(ch);
                    }
                    joints.push(BvhJoint {
                        name: name.to_string(),
                        parent,
                        offset,
                        first_channel: channel_count,
                        channels,
                        end_site: None,
                    });
                    channel_count += n as usize;
                    stack.push(Some(joints.len() - 1));
                }
                "END" => {
                    let owner = match stack.last() {
                        Some(Some(p)) => *p,
                        _ => return Err(t.err(l, "End Site outside a joint")),
                    };
                    t.expect("Site")?;
                    t.expect("{")?;
                    t.expect("OFFSET")?;
                    let off = t.vec3("End Site OFFSET value")?;
                    t.expect("}")?;
                    joints[owner].end_site = Some(off);
                }
                "}" => {
                    if stack.pop().is_none() {
                        return Err(t.err(l, "unbalanced `}`"));
                    }
                }
                _ => return Err(t.err(l, format!("unexpected `{kw}` in HIERARCHY"))),
            }
        }
        if !stack.is_empty() {
            return Err(t.err(t.line(), "unclosed joint block before MOTION"));
        }
        if joints.is_empty() {
            return Err(t.err(t.line(), "no ROOT joint"));
        }
        let Some(mli) = motion_line else {
            return Err(t.err(last_line, "missing MOTION section"));
        };

        // MOTION: "Frames: n", "Frame Time: t", then one line per frame.
        let mut lines = text
            .lines()
            .enumerate()
            .skip(mli + 1)
            .filter(|(_, l)| !l.trim().is_empty());
        let bad = |line: usize, msg: String| BvhError::Parse {
            path: path.to_path_buf(),
            line,
            msg,
        };
        let (fl, frames_line) = lines
            .next()
            .ok_or_else(|| bad(mli + 1, "missing `Frames:` line".into()))?;
        let frame_count = frames_line
            .trim()
            .strip_prefix("Frames:")
            .and_then(|s| s.trim().parse::<usize>().ok())
            .ok_or_else(|| {
                bad(
                    fl + 1,
                    format!("expected `Frames: N`, found `{}`", frames_line.trim()),
                )
            })?;
        let (tl, time_line) = lines
            .next()
            .ok_or_else(|| bad(fl + 1, "missing `Frame Time:` line".into()))?;
        let frame_time = time_line
            .trim()
            .strip_prefix("Frame Time:")
            .and_then(|s| s.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| {
                bad(
                    tl + 1,
                    format!(
                        "expected `Frame Time: seconds`, found `{}`",
                        time_line.trim()
                    ),
                )
            })?;
        let mut values = Vec::with_capacity(frame_count * channel_count);
        let mut seen = 0usize;
        let mut end_line = tl + 1;
        for (li, line) in lines {
            end_line = li + 1;
            if seen == frame_count {
                return Err(bad(
                    li + 1,
                    format!("more frame lines than the declared {frame_count}"),
                ));
            }
            let before = values.len();
            for tok in line.split_whitespace() {
                match tok.parse::<f64>() {
                    Ok(v) if v.is_finite() => values.push(v),
                    _ => return Err(bad(li + 1, format!("`{tok}` is not a finite number"))),
                }
            }
            let n = values.len() - before;
            if n != channel_count {
                return Err(bad(
                    li + 1,
                    format!("frame has {n} values, the hierarchy has {channel_count} channels"),
                ));
            }
            seen += 1;
        }
        if seen != frame_count {
            return Err(bad(
                end_line,
                format!("declared {frame_count} frames, found {seen}"),
            ));
        }
        Ok(Bvh {
            joints,
            frame_count,
            frame_time,
            values,
            channel_count,
        })
    }

    /// Channels per frame.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// Index of the joint called `name` (exact match).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The channel values of one frame.
    pub fn frame(&self, i: usize) -> &[f64] {
        &self.values[i * self.channel_count..(i + 1) * self.channel_count]
    }

    /// World positions (file units) of every joint at frame `i`, written into
    /// `out` (resized to the joint count). `i` is clamped to the last frame.
    pub fn world_positions(&self, i: usize, out: &mut Vec<[f64; 3]>) {
        let i = i.min(self.frame_count.saturating_sub(1));
        let vals = if self.frame_count == 0 {
            &[][..]
        } else {
            self.frame(i)
        };
        out.clear();
        let mut rots: Vec<[[f64; 3]; 3]> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let mut trans = j.offset;
            let mut rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            for (k, ch) in j.channels.iter().enumerate() {
                let v = vals.get(j.first_channel + k).copied().unwrap_or(0.0);
                match ch {
                    Channel::Xposition => trans[0] = v,
                    Channel::Yposition => trans[1] = v,
                    Channel::Zposition => trans[2] = v,
                    Channel::Xrotation => rot = mul64(&rot, &axis_rot(0, v.to_radians())),
                    Channel::Yrotation => rot = mul64(&rot, &axis_rot(1, v.to_radians())),
                    Channel::Zrotation => rot = mul64(&rot, &axis_rot(2, v.to_radians())),
                }
            }
            let (pos, world_rot) = match j.parent {
                Some(p) => {
                    let pr = &rots[p];
                    let pp = out[p];
                    let t = mulv64(pr, trans);
                    ([pp[0] + t[0], pp[1] + t[1], pp[2] + t[2]], mul64(pr, &rot))
                }
                None => (trans, rot),
            };
            out.push(pos);
            rots.push(world_rot);
        }
    }
}

fn axis_rot(axis: usize, a: f64) -> [[f64; 3]; 3] {
    let (s, c) = a.sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

fn mul64(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

fn mulv64(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 90 0 0 90 0 0 0 0
";

    fn p() -> &'static Path {
        Path::new("t.bvh")
    }

    #[test]
    fn parses_and_runs_forward_kinematics() {
        let b = Bvh::parse(SMALL, p()).unwrap();
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.channel_count(), 9);
        assert_eq!(b.frame_count, 2);
        let mut w = Vec::new();
        b.world_positions(0, &mut w);
        assert_eq!(w[1], [0.0, 100.0, 0.0]);
        // Frame 1: root rotated 90 degrees about X: the chest offset (0,10,0)
        // turns to (0,0,10).
        b.world_positions(1, &mut w);
        assert!((w[1][0] - 1.0).abs() < 1e-9 && (w[1][1] - 90.0).abs() < 1e-9);
        assert!((w[1][2] - 10.0).abs() < 1e-9, "{:?}", w[1]);
    }

    fn err_line(text: &str) -> usize {
        match Bvh::parse(text, p()) {
            Err(BvhError::Parse { line, .. }) => line,
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn malformed_files_name_the_line() {
        assert_eq!(
            err_line(&SMALL.replace("Yrotation Xrotation", "Yrotation Wrotation")),
            9
        );
        assert_eq!(
            err_line(&SMALL.replace("OFFSET 0 10 0", "OFFSET 0 ten 0")),
            8
        );
        assert_eq!(
            err_line(&SMALL.replace("1 90 0 0 90 0 0 0 0", "1 90 0 0 90 0 0 0")),
            20
        );
        assert_eq!(err_line(&SMALL.replace("Frames: 2", "Frames: 3")), 20);
        assert_eq!(err_line(&SMALL.replace("Frames: 2", "Frames: x")), 17);
        assert_eq!(
            err_line(&SMALL.replace("  }\n}\nMOTION", "  }\nMOTION")),
            15
        );
        assert_eq!(err_line("HIERARCHY\nROOT a\n{\n OFFSET 0 0\n"), 4);
        assert_eq!(err_line(""), 1);
    }
}
