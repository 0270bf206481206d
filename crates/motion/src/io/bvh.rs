//! BVH (Biovision hierarchy) reader and forward kinematics.
//!
//! Accepts any joint tree and any channel order per joint (3-channel rotation joints, 6-channel
//! joints anywhere, `CHANNELS 0`), `End Site` blocks, Windows line endings, tabs, braces on the
//! same line as the keyword, and `#` or `//` comments. Every error carries the 1-based line number.
//!
//! Conventions (those of the Biovision format as Blender and MotionBuilder use it):
//! - rotation channels are in degrees and compose in the listed order, so
//!   `Zrotation Xrotation Yrotation` means `R = Rz · Rx · Ry` (a child point `p` maps to the
//!   parent frame as `R · p`);
//! - a joint's local translation is its `OFFSET` plus its position channels (the root's `OFFSET`
//!   is usually zero, in which case this is the same as the channels replacing it);
//! - positions are joint origins; `End Site`s are kept in [`Bvh`] but are not joints of the
//!   resulting [`Motion`] (CMU's 31 joints are its 31 `ROOT`/`JOINT` entries).
//!
//! Units: BVH has none. [`Bvh::detect_unit_scale`] picks the factor to metres among metres,
//! centimetres, millimetres, inches and CMU's ASF unit (1/0.45 inch, i.e. 0.0254/0.45 m: the
//! CMU ASF files declare `:length 0.45`) as the one that makes the rest skeleton's largest extent
//! closest to a 1.7 m adult. For CMU 01_01 that is the ASF unit, which gives a thigh of 0.40 m.
//!
//! Joints whose name ends in [`HELPER_SUFFIX`] are alignment helpers written by choreo's BVH
//! writer (a zero-offset joint that gives one bone its own rotation); they are folded into
//! their parent when converting to a [`Motion`].

use glam::{DQuat, DVec3};

use crate::{Fps, Joint, Motion, MotionError, Skeleton};

/// Name suffix of the alignment helper joints written by [`super::bvh_write`].
pub const HELPER_SUFFIX: &str = "__link";

/// One transform channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Self::Xposition,
            "yposition" => Self::Yposition,
            "zposition" => Self::Zposition,
            "xrotation" => Self::Xrotation,
            "yrotation" => Self::Yrotation,
            "zrotation" => Self::Zrotation,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Xposition => "Xposition",
            Self::Yposition => "Yposition",
            Self::Zposition => "Zposition",
            Self::Xrotation => "Xrotation",
            Self::Yrotation => "Yrotation",
            Self::Zrotation => "Zrotation",
        }
    }
}

/// A joint of a parsed BVH file (units of the file).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Offsets of this joint's `End Site` blocks.
    pub end_sites: Vec<[f64; 3]>,
}

/// A parsed BVH file: the hierarchy and the raw channel values.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame (`Frame Time`).
    pub frame_time: f64,
    /// Channel values, frame-major, in hierarchy order; `num_channels()` per frame.
    pub values: Vec<f64>,
}

/// What went wrong where in a BVH file (lines are 1-based).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhError {
    #[error("line {line}: unexpected end of file, expected {expected}")]
    UnexpectedEof { line: usize, expected: &'static str },
    #[error("line {line}: expected {expected}, found `{found}`")]
    UnexpectedToken {
        line: usize,
        found: String,
        expected: &'static str,
    },
    #[error("line {line}: unknown keyword `{found}`")]
    UnknownKeyword { line: usize, found: String },
    #[error("line {line}: `{found}` is not a number")]
    BadNumber { line: usize, found: String },
    #[error("line {line}: non-finite value `{found}`")]
    NonFinite { line: usize, found: String },
    #[error("line {line}: unknown channel `{found}`")]
    BadChannel { line: usize, found: String },
    #[error("line {line}: CHANNELS {count} (a joint has at most 6 channels)")]
    TooManyChannels { line: usize, count: usize },
    #[error("line {line}: frame has {found} values, the hierarchy declares {expected} channels")]
    ChannelCount {
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("line {line}: file ends after {found} of {declared} declared frames (truncated?)")]
    Truncated {
        line: usize,
        declared: usize,
        found: usize,
    },
    #[error("line {line}: {message}")]
    Invalid { line: usize, message: String },
}

/// One token and the line it is on.
type Tok<'a> = (usize, &'a str);

/// Splits a line into tokens, dropping comments and separating braces glued to words.
fn tokenize_line<'a>(line_no: usize, line: &'a str, out: &mut Vec<Tok<'a>>) {
    let line = strip_comment(line);
    for word in line.split_whitespace() {
        let mut rest = word;
        while !rest.is_empty() {
            match rest.find(['{', '}']) {
                Some(0) => {
                    out.push((line_no, &rest[..1]));
                    rest = &rest[1..];
                }
                Some(i) => {
                    out.push((line_no, &rest[..i]));
                    rest = &rest[i..];
                }
                None => {
                    out.push((line_no, rest));
                    rest = "";
                }
            }
        }
    }
}

fn strip_comment(line: &str) -> &str {
    let cut = [line.find('#'), line.find("//")]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(line.len());
    line[..cut].trim_end_matches('\r')
}

fn number(tok: Option<Tok<'_>>, last_line: usize, expected: &'static str) -> Result<f64, BvhError> {
    let (line, s) = tok.ok_or(BvhError::UnexpectedEof {
        line: last_line,
        expected,
    })?;
    parse_f64(line, s)
}

fn parse_f64(line: usize, s: &str) -> Result<f64, BvhError> {
    let v: f64 = s.parse().map_err(|_| BvhError::BadNumber {
        line,
        found: s.to_string(),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(BvhError::NonFinite {
            line,
            found: s.to_string(),
        })
    }
}

/// Parses BVH text.
pub fn parse(text: &str) -> Result<Bvh, BvhError> {
    let lines: Vec<&str> = text.lines().collect();
    let n_lines = lines.len().max(1);
    // The hierarchy is tokenised up to the MOTION keyword; frames are read line by line so a
    // wrong value count can name its line.
    let mut toks: Vec<Tok<'_>> = Vec::new();
    let mut motion_line = None;
    for (i, l) in lines.iter().enumerate() {
        let start = toks.len();
        tokenize_line(i + 1, l, &mut toks);
        if let Some(k) = toks[start..]
            .iter()
            .position(|t| t.1.eq_ignore_ascii_case("MOTION"))
        {
            if start + k + 1 != toks.len() {
                return Err(BvhError::UnexpectedToken {
                    line: i + 1,
                    found: toks[start + k + 1].1.to_string(),
                    expected: "end of line after MOTION",
                });
            }
            toks.truncate(start + k);
            motion_line = Some(i);
            break;
        }
    }
    let joints = parse_hierarchy(&toks, n_lines)?;
    let motion_line = motion_line.ok_or(BvhError::UnexpectedEof {
        line: n_lines,
        expected: "MOTION",
    })?;
    let num_channels: usize = joints.iter().map(|j| j.channels.len()).sum();
    if num_channels == 0 {
        return Err(BvhError::Invalid {
            line: motion_line + 1,
            message: "the hierarchy declares no channels".into(),
        });
    }

    // Header: `Frames: N` and `Frame Time: t`, skipping blank and comment lines.
    let mut idx = motion_line + 1;
    let mut header = |what: &'static str, keys: &[&str]| -> Result<(usize, String), BvhError> {
        while idx < lines.len() && strip_comment(lines[idx]).trim().is_empty() {
            idx += 1;
        }
        let Some(raw) = lines.get(idx) else {
            return Err(BvhError::UnexpectedEof {
                line: n_lines,
                expected: what,
            });
        };
        let line_no = idx + 1;
        idx += 1;
        let l = strip_comment(raw).trim();
        let lower = l.to_ascii_lowercase();
        for key in keys {
            if let Some(rest) = lower.strip_prefix(key) {
                let value = l[l.len() - rest.len()..].trim_start_matches(':').trim();
                return Ok((line_no, value.to_string()));
            }
        }
        Err(BvhError::UnexpectedToken {
            line: line_no,
            found: l.to_string(),
            expected: what,
        })
    };
    let (fl, frames_s) = header("`Frames: N`", &["frames"])?;
    let declared: usize = frames_s.trim().parse().map_err(|_| BvhError::BadNumber {
        line: fl,
        found: frames_s.clone(),
    })?;
    let (tl, time_s) = header("`Frame Time: seconds`", &["frame time", "frametime"])?;
    let frame_time = parse_f64(tl, time_s.trim())?;
    if frame_time <= 0.0 {
        return Err(BvhError::Invalid {
            line: tl,
            message: format!("frame time {frame_time} must be positive"),
        });
    }

    // Never trust the declared count for allocation: a corrupt header could ask for terabytes.
    let cap = declared.min(text.len() / (2 * num_channels) + 1);
    let mut values = Vec::with_capacity(cap.saturating_mul(num_channels));
    let mut found = 0usize;
    for (i, raw) in lines.iter().enumerate().skip(idx) {
        let line = i + 1;
        let l = strip_comment(raw);
        if l.trim().is_empty() {
            continue;
        }
        if found == declared {
            // Real files have more frame lines than declared (Boxing_Toes: one extra);
            // like Assimp, read the declared count and ignore the rest.
            break;
        }
        let before = values.len();
        for s in l.split_whitespace() {
            values.push(parse_f64(line, s)?);
        }
        let got = values.len() - before;
        if got != num_channels {
            return Err(BvhError::ChannelCount {
                line,
                found: got,
                expected: num_channels,
            });
        }
        found += 1;
    }
    if found < declared {
        return Err(BvhError::Truncated {
            line: n_lines,
            declared,
            found,
        });
    }
    if found == 0 {
        return Err(BvhError::Invalid {
            line: fl,
            message: "no frames".into(),
        });
    }
    Ok(Bvh {
        joints,
        frame_time,
        values,
    })
}

fn parse_hierarchy(toks: &[Tok<'_>], n_lines: usize) -> Result<Vec<BvhJoint>, BvhError> {
    let last_line = toks.last().map_or(n_lines, |t| t.0);
    let mut it = toks.iter().copied().peekable();
    match it.next() {
        Some((_, t)) if t.eq_ignore_ascii_case("HIERARCHY") => {}
        Some((line, t)) => {
            return Err(BvhError::UnexpectedToken {
                line,
                found: t.to_string(),
                expected: "HIERARCHY",
            });
        }
        None => {
            return Err(BvhError::UnexpectedEof {
                line: n_lines,
                expected: "HIERARCHY",
            });
        }
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    // Open blocks: Some(joint index) for joints, None for an End Site.
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut end_site_offset: Option<[f64; 3]> = None;
    let expect_open = |it: &mut std::iter::Peekable<_>| -> Result<(), BvhError> {
        match Iterator::next(it) {
            Some((_, "{")) => Ok(()),
            Some((line, t)) => Err(BvhError::UnexpectedToken {
                line,
                found: String::from(t),
                expected: "`{`",
            }),
            None => Err(BvhError::UnexpectedEof {
                line: last_line,
                expected: "`{`",
            }),
        }
    };
    while let Some((line, tok)) = it.next() {
        let key = tok.to_ascii_uppercase();
        match key.as_str() {
            "ROOT" | "JOINT" => {
                if key == "ROOT" && !joints.is_empty() {
                    return Err(BvhError::Invalid {
                        line,
                        message: "a second ROOT (one skeleton per file is supported)".into(),
                    });
                }
                if key == "JOINT" && stack.is_empty() {
                    return Err(BvhError::UnexpectedToken {
                        line,
                        found: tok.to_string(),
                        expected: "ROOT",
                    });
                }
                let parent = match stack.last() {
                    Some(Some(p)) => Some(*p),
                    Some(None) => {
                        return Err(BvhError::Invalid {
                            line,
                            message: "a joint inside an End Site".into(),
                        });
                    }
                    None => None,
                };
                let mut name_parts = Vec::new();
                while let Some(&(l, t)) = it.peek() {
                    if l != line || t == "{" || t == "}" {
                        break;
                    }
                    name_parts.push(t);
                    it.next();
                }
                if name_parts.is_empty() {
                    return Err(BvhError::Invalid {
                        line,
                        message: format!("{key} without a name"),
                    });
                }
                expect_open(&mut it)?;
                joints.push(BvhJoint {
                    name: name_parts.join(" "),
                    parent,
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    end_sites: Vec::new(),
                });
                stack.push(Some(joints.len() - 1));
            }
            "END" | "ENDSITE" => {
                if key == "END" {
                    match it.next() {
                        Some((_, t)) if t.eq_ignore_ascii_case("Site") => {}
                        Some((l, t)) => {
                            return Err(BvhError::UnexpectedToken {
                                line: l,
                                found: t.to_string(),
                                expected: "`Site` after `End`",
                            });
                        }
                        None => {
                            return Err(BvhError::UnexpectedEof {
                                line: last_line,
                                expected: "`Site`",
                            });
                        }
                    }
                }
                if !matches!(stack.last(), Some(Some(_))) {
                    return Err(BvhError::Invalid {
                        line,
                        message: "End Site outside a joint".into(),
                    });
                }
                expect_open(&mut it)?;
                stack.push(None);
                end_site_offset = None;
            }
            "OFFSET" => {
                let mut o = [0.0; 3];
                for v in &mut o {
                    *v = number(it.next(), last_line, "an OFFSET value")?;
                }
                match stack.last() {
                    Some(Some(j)) => joints[*j].offset = o,
                    Some(None) => end_site_offset = Some(o),
                    None => {
                        return Err(BvhError::Invalid {
                            line,
                            message: "OFFSET outside a joint".into(),
                        });
                    }
                }
            }
            "CHANNELS" => {
                let Some(Some(j)) = stack.last().copied() else {
                    return Err(BvhError::Invalid {
                        line,
                        message: "CHANNELS outside a joint".into(),
                    });
                };
                let (cl, cs) = it.next().ok_or(BvhError::UnexpectedEof {
                    line: last_line,
                    expected: "a channel count",
                })?;
                let count: usize = cs.parse().map_err(|_| BvhError::BadNumber {
                    line: cl,
                    found: cs.to_string(),
                })?;
                if count > 6 {
                    return Err(BvhError::TooManyChannels { line: cl, count });
                }
                let mut channels = Vec::with_capacity(count);
                for _ in 0..count {
                    let (l, t) = it.next().ok_or(BvhError::UnexpectedEof {
                        line: last_line,
                        expected: "a channel name",
                    })?;
                    let c = Channel::parse(t).ok_or_else(|| BvhError::BadChannel {
                        line: l,
                        found: t.to_string(),
                    })?;
                    if channels.contains(&c) {
                        return Err(BvhError::BadChannel {
                            line: l,
                            found: format!("{t} (listed twice)"),
                        });
                    }
                    channels.push(c);
                }
                joints[j].channels = channels;
            }
            "}" => match stack.pop() {
                Some(Some(_)) => {}
                Some(None) => {
                    let Some(Some(j)) = stack.last().copied() else {
                        return Err(BvhError::Invalid {
                            line,
                            message: "End Site outside a joint".into(),
                        });
                    };
                    let o = end_site_offset.take().ok_or(BvhError::Invalid {
                        line,
                        message: "End Site without OFFSET".into(),
                    })?;
                    joints[j].end_sites.push(o);
                }
                None => {
                    return Err(BvhError::UnexpectedToken {
                        line,
                        found: "}".into(),
                        expected: "a keyword (unbalanced `}`)",
                    });
                }
            },
            _ => {
                return Err(BvhError::UnknownKeyword {
                    line,
                    found: tok.to_string(),
                });
            }
        }
    }
    if !stack.is_empty() {
        return Err(BvhError::UnexpectedEof {
            line: last_line,
            expected: "`}` closing the hierarchy before MOTION",
        });
    }
    if joints.is_empty() {
        return Err(BvhError::UnexpectedEof {
            line: last_line,
            expected: "ROOT",
        });
    }
    Ok(joints)
}

/// Local rotation of a joint from its channel values (degrees), composed in listed order.
pub(crate) fn local_transform(joint: &BvhJoint, values: &[f64]) -> (DQuat, DVec3) {
    let mut q = DQuat::IDENTITY;
    let mut t = DVec3::from_array(joint.offset);
    for (c, &v) in joint.channels.iter().zip(values) {
        match c {
            Channel::Xposition => t.x += v,
            Channel::Yposition => t.y += v,
            Channel::Zposition => t.z += v,
            Channel::Xrotation => q *= DQuat::from_rotation_x(v.to_radians()),
            Channel::Yrotation => q *= DQuat::from_rotation_y(v.to_radians()),
            Channel::Zrotation => q *= DQuat::from_rotation_z(v.to_radians()),
        }
    }
    (q, t)
}

impl Bvh {
    pub fn num_channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    pub fn num_frames(&self) -> usize {
        self.values.len() / self.num_channels().max(1)
    }

    /// Global joint positions (file units) of every joint for one frame of channel values.
    pub fn forward_kinematics(&self, frame: &[f64], out: &mut Vec<DVec3>) {
        out.clear();
        let mut rot: Vec<DQuat> = Vec::with_capacity(self.joints.len());
        let mut k = 0;
        for j in &self.joints {
            let n = j.channels.len();
            let (q, t) = local_transform(j, frame.get(k..k + n).unwrap_or(&[]));
            k += n;
            let (gq, gp) = match j.parent {
                Some(p) => (rot[p] * q, out[p] + rot[p] * t),
                None => (q, t),
            };
            rot.push(gq);
            out.push(gp);
        }
    }

    /// Rest-pose positions (file units) of joints and end sites.
    fn rest_points(&self) -> Vec<DVec3> {
        let mut pos: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let mut points = Vec::new();
        for j in &self.joints {
            let base = j.parent.map_or(DVec3::ZERO, |p| pos[p]);
            let p = base + DVec3::from_array(j.offset);
            points.extend(j.end_sites.iter().map(|e| p + DVec3::from_array(*e)));
            pos.push(p);
        }
        points.extend(pos);
        points
    }

    /// Factor from file units to metres (see the module docs): the candidate unit that makes
    /// the rest skeleton's largest extent closest to 1.7 m.
    pub fn detect_unit_scale(&self) -> f64 {
        let pts = self.rest_points();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in &pts {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let extent = (hi - lo).max_element();
        if !(extent.is_finite() && extent > 0.0) {
            return 1.0;
        }
        const UNITS: [f64; 5] = [1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45];
        UNITS
            .into_iter()
            .min_by(|a, b| {
                let da = (extent * a / 1.7).ln().abs();
                let db = (extent * b / 1.7).ln().abs();
                da.total_cmp(&db)
            })
            .unwrap_or(1.0)
    }

    /// Joint positions in metres (scale from [`Self::detect_unit_scale`]) as a [`Motion`],
    /// with choreo's alignment helper joints folded away.
    pub fn to_motion(&self) -> Result<Motion, MotionError> {
        self.to_motion_scaled(self.detect_unit_scale())
    }

    /// As [`Self::to_motion`] with an explicit factor from file units to metres.
    pub fn to_motion_scaled(&self, scale: f64) -> Result<Motion, MotionError> {
        // Map BVH joints to kept joints; helpers pass their parent on to their children.
        let mut kept_index: Vec<Option<usize>> = Vec::with_capacity(self.joints.len());
        let mut effective_parent: Vec<Option<usize>> = Vec::with_capacity(self.joints.len());
        let mut carried_offset: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let mut joints = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            let own = DVec3::from_array(j.offset);
            let (parent, offset) = match j.parent {
                Some(p) => match kept_index[p] {
                    Some(k) => (Some(k), own),
                    None => (effective_parent[p], carried_offset[p] + own),
                },
                None => (None, own),
            };
            let is_helper = j.parent.is_some() && j.name.ends_with(HELPER_SUFFIX);
            if is_helper {
                kept_index.push(None);
            } else {
                kept_index.push(Some(joints.len()));
                joints.push(Joint {
                    name: j.name.clone(),
                    parent,
                    offset: (offset * scale).as_vec3().to_array(),
                });
            }
            effective_parent.push(parent);
            carried_offset.push(if is_helper { offset } else { DVec3::ZERO });
            debug_assert_eq!(kept_index.len(), i + 1);
        }
        let skeleton = Skeleton::new(joints)?;
        let nc = self.num_channels();
        let mut positions = Vec::with_capacity(self.num_frames() * skeleton.len());
        let mut buf = Vec::new();
        for frame in self.values.chunks_exact(nc) {
            self.forward_kinematics(frame, &mut buf);
            for (p, k) in buf.iter().zip(&kept_index) {
                if k.is_some() {
                    positions.push((*p * scale).as_vec3().to_array());
                }
            }
        }
        Motion::new(Fps::new(1.0 / self.frame_time)?, skeleton, positions)
    }
}

/// Fuzzing entry point (used by `fuzz/` and `tests/fuzz_bvh.rs`): parses arbitrary bytes,
/// converts, writes the result with choreo's BVH writer and re-reads it. Any panic inside is a
/// bug; `Err` means choreo wrote a BVH it cannot read back, also a bug. Input that is simply
/// invalid returns `Ok`.
#[doc(hidden)]
pub fn fuzz_one(data: &[u8]) -> Result<(), String> {
    let Ok(text) = std::str::from_utf8(data) else {
        return Ok(());
    };
    let Ok(bvh) = parse(text) else {
        return Ok(());
    };
    let Ok(motion) = bvh.to_motion() else {
        return Ok(());
    };
    let Ok(out) = super::bvh_write::to_string(&motion) else {
        return Ok(());
    };
    match parse(&out) {
        Ok(back) if back.num_frames() == motion.num_frames() => Ok(()),
        Ok(back) => Err(format!(
            "re-read {} frames of {}",
            back.num_frames(),
            motion.num_frames()
        )),
        Err(e) => Err(format!("choreo's own BVH does not re-read: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "HIERARCHY\r\nROOT Hips {\r\n  OFFSET 0 0 0\r\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n  JOINT Leg  # the left leg\r\n  {\r\n    OFFSET 0 -10 0\r\n    CHANNELS 3 Xrotation Yrotation Zrotation\r\n    End Site\r\n    {\r\n      OFFSET 0 -10 0\r\n    }\r\n  }\r\n}\r\nMOTION\r\nFrames: 2\r\nFrame Time: 0.5\r\n1 2 3 0 0 0 0 0 0\r\n0 0 0 0 90 0 0 0 0\r\n";

    #[test]
    fn parses_crlf_comments_and_end_sites() {
        let b = parse(TINY).unwrap();
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.joints[1].name, "Leg");
        assert_eq!(b.joints[1].end_sites, vec![[0.0, -10.0, 0.0]]);
        assert_eq!(b.num_frames(), 2);
        assert_eq!(b.frame_time, 0.5);
        let mut out = Vec::new();
        b.forward_kinematics(&b.values[..9], &mut out);
        assert!((out[1] - DVec3::new(1.0, -8.0, 3.0)).length() < 1e-12);
        // A 90° X rotation on the root swings the leg from -y to -z.
        b.forward_kinematics(&b.values[9..], &mut out);
        assert!(
            (out[1] - DVec3::new(0.0, 0.0, -10.0)).length() < 1e-9,
            "{out:?}"
        );
    }

    #[test]
    fn channel_order_is_respected() {
        // Rz(90)·Rx(90) applied to (0,-1,0): Rx takes it to (0,0,-1), Rz keeps it there.
        // Rx(90)·Rz(90): Rz takes it to (1,0,0), Rx keeps it.
        for (order, want) in [
            ("Zrotation Xrotation", DVec3::new(0.0, 0.0, -1.0)),
            ("Xrotation Zrotation", DVec3::new(1.0, 0.0, 0.0)),
        ] {
            let text = format!(
                "HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 2 {order}\nJOINT b\n{{\nOFFSET 0 -1 0\nCHANNELS 0\n}}\n}}\nMOTION\nFrames: 1\nFrame Time: 1\n90 90\n"
            );
            let b = parse(&text).unwrap();
            let mut out = Vec::new();
            b.forward_kinematics(&b.values, &mut out);
            assert!((out[1] - want).length() < 1e-9, "{order}: {:?}", out[1]);
        }
    }

    fn err(text: &str) -> BvhError {
        parse(text).expect_err("should fail")
    }

    #[test]
    fn malformed_files_name_the_line() {
        let truncated = TINY.replace("0 0 0 0 90 0 0 0 0\r\n", "");
        assert!(matches!(
            err(&truncated),
            BvhError::Truncated {
                declared: 2,
                found: 1,
                ..
            }
        ));
        let short = TINY.replace("0 0 0 0 90 0 0 0 0", "0 0 0 0 90 0 0 0");
        assert_eq!(
            err(&short),
            BvhError::ChannelCount {
                line: 19,
                found: 8,
                expected: 9
            }
        );
        let nan = TINY.replace("1 2 3", "1 nan 3");
        assert!(matches!(err(&nan), BvhError::NonFinite { line: 18, .. }));
        let inf = TINY.replace("1 2 3", "1 1e999 3");
        assert!(matches!(err(&inf), BvhError::NonFinite { line: 18, .. }));
        let unknown = TINY.replace("CHANNELS 3", "CHANNELZ 3");
        assert!(matches!(
            err(&unknown),
            BvhError::UnknownKeyword { line: 8, .. }
        ));
        let bad_count = TINY.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation");
        assert!(matches!(
            err(&bad_count),
            BvhError::BadChannel { line: 9, .. }
        ));
        let unclosed = TINY.replace("  }\r\n}\r\nMOTION", "  }\r\nMOTION");
        assert!(matches!(err(&unclosed), BvhError::UnexpectedEof { .. }));
        let bad_num = TINY.replace("OFFSET 0 -10 0\r\n    CH", "OFFSET 0 x 0\r\n    CH");
        assert!(matches!(err(&bad_num), BvhError::BadNumber { line: 7, .. }));
        let extra = format!("{TINY}1 1 1 1 1 1 1 1 1\n");
        assert_eq!(parse(&extra).unwrap().num_frames(), 2);
        assert!(matches!(err(""), BvhError::UnexpectedEof { .. }));
        let huge = TINY.replace("Frames: 2", "Frames: 99999999999999");
        assert!(matches!(err(&huge), BvhError::Truncated { .. }));
        let zero_time = TINY.replace("Frame Time: 0.5", "Frame Time: 0");
        assert!(matches!(
            err(&zero_time),
            BvhError::Invalid { line: 17, .. }
        ));
    }

    #[test]
    fn helpers_fold_into_their_parent() {
        let text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nJOINT c__link\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Yrotation Xrotation\nJOINT c\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 90 0 0\n";
        let m = parse(text).unwrap().to_motion_scaled(1.0).unwrap();
        assert_eq!(m.num_joints(), 2);
        assert_eq!(m.skeleton().parent(1), Some(0));
        assert_eq!(m.skeleton().joints()[1].offset, [0.0, 1.0, 0.0]);
        let p = m.frame(0)[1];
        assert!((p[0] + 1.0).abs() < 1e-6 && p[1].abs() < 1e-6, "{p:?}");
        assert!((m.fps().get() - 25.0).abs() < 1e-9);
    }
}
