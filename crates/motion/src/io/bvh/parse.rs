//! Tokeniser and parser of BVH text (hierarchy and frame lines), with line-numbered errors.

use super::{Bvh, BvhError, BvhJoint, Channel};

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

/// At most 40 characters of a token for an error message: a 50 MB line must not be echoed.
fn excerpt(token: &str) -> String {
    const MAX: usize = 40;
    match token.char_indices().nth(MAX) {
        Some((end, _)) => format!("{}... ({} bytes)", &token[..end], token.len()),
        None => token.to_string(),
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
        found: excerpt(s),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(BvhError::NonFinite {
            line,
            found: excerpt(s),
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
                    found: excerpt(toks[start + k + 1].1),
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
            found: excerpt(l),
            expected: what,
        })
    };
    let (fl, frames_s) = header("`Frames: N`", &["frames"])?;
    let declared: usize = frames_s.trim().parse().map_err(|_| BvhError::BadNumber {
        line: fl,
        found: excerpt(&frames_s),
    })?;
    let (tl, time_s) = header("`Frame Time: seconds`", &["frame time", "frametime"])?;
    let frame_time = parse_f64(tl, time_s.trim())?;
    let fps = &choreo_limits::MOTION_FPS;
    let allowed = 1.0 / fps.end()..=1.0 / fps.start();
    if !allowed.contains(&frame_time) {
        return Err(BvhError::Invalid {
            line: tl,
            message: format!(
                "Frame Time {} s is outside {}..={} s ({}..={} fps)",
                excerpt(time_s.trim()),
                allowed.start(),
                allowed.end(),
                fps.start(),
                fps.end()
            ),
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
            // Real files have one frame line more than declared (Boxing_Toes); like Assimp,
            // read the declared count and ignore it. More than that is a wrong header, and
            // silently keeping a prefix of the dance would hide it.
            let extra = lines[i..]
                .iter()
                .filter(|l| !strip_comment(l).trim().is_empty())
                .count();
            if extra > 1 {
                return Err(BvhError::Invalid {
                    line: fl,
                    message: format!(
                        "`Frames: {declared}` but the file has {} frame lines",
                        declared + extra
                    ),
                });
            }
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
                found: excerpt(t),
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
                found: excerpt(t),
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
                        found: excerpt(tok),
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
                if joints.len() == choreo_limits::MAX_JOINTS {
                    return Err(BvhError::Invalid {
                        line,
                        message: format!(
                            "more than {} joints (the limit of one skeleton)",
                            choreo_limits::MAX_JOINTS
                        ),
                    });
                }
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
                                found: excerpt(t),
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
                    found: excerpt(cs),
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
                        found: excerpt(t),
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
                    found: excerpt(tok),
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

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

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
}
