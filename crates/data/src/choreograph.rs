//! Beat-synchronous synthesis: a walk through the motion graph whose moves are time-warped so
//! every motion beat lands on a music beat (Kim et al. 2003, *Rhythmic-motion synthesis based on
//! motion-beat analysis*).
//!
//! The song's beats are extended to cover the whole song (with the median beat interval before
//! the first and after the last beat) and subdivided into half beats. Each move maps its motion
//! beats onto every `step`-th half beat (`step` = 2 is one motion beat per music beat, 4 is
//! half time, 1 double time), choosing the step whose warp factors stay inside [`WarpLimits`] and
//! are closest to 1. The next move is drawn among the cheapest pose-similar feasible ones; it is
//! turned to face where the previous move ended, placed where it ended, and its first
//! [`ChoreoParams::blend_seconds`] are blended from the previous end pose (a decaying offset, so
//! the join is continuous). When no move fits, the dancer holds the pose for one beat.
//!
//! With the music's loudness ([`choreograph_to_music`]) the choice also matches intensity, as
//! music-driven animation does (Shiratori et al. 2006): each candidate's energy (its mean joint
//! speed after the warp, ranked among the pool's moves) is compared with the music's loudness
//! over the stretch it would fill (ranked within the song), and the gap costs
//! [`ChoreoParams::intensity_weight_m`]. Quiet passages get slow, small moves or half time; loud
//! ones fast moves or double time, so the music says *what* the dancer does, not only *when*.

use crate::DataError;
use crate::facing::{rotate_y, wrap_angle, yaw};
use crate::graph::{JOINTS, MoveLibrary, frame_at};
use crate::song_cues::{LEVEL_SMOOTH_SECONDS, half_beat_grid, loudness_rank};
use crate::warp::{WarpLimits, render, warp_factors};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Settings of [`choreograph`]; [`Default`] gives the corpus values.
#[derive(Debug, Clone, PartialEq)]
pub struct ChoreoParams {
    /// Output frame rate (default 24 fps, the model's rate).
    pub fps: f64,
    pub warp: WarpLimits,
    /// Length of the blended join in seconds (default 0.25 s).
    pub blend_seconds: f64,
    /// The next move is drawn among this many cheapest feasible candidates (default 8).
    pub candidates: usize,
    /// Softness of that draw in metres of pose distance (default 0.05 m): lower = greedier.
    pub temperature_m: f64,
    /// Half-beat steps to try per motion beat (default 2, 4, 1, 6, 8); odd steps put motion
    /// beats on off-beats and cost [`ChoreoParams::offbeat_penalty`].
    pub steps: Vec<usize>,
    pub offbeat_penalty: f64,
    /// Added to a candidate's cost (metres) for each of the last [`ChoreoParams::memory`] moves
    /// taken from the same clip variant (default 0.03 m), so one clip's seamless continuation
    /// does not win every time and the dance visits the whole pool.
    pub repeat_penalty_m: f64,
    /// How many recent moves the repeat penalty looks at (default 6).
    pub memory: usize,
    /// Cost, in metres of pose distance, of a move whose energy rank is the whole range away
    /// from the music's loudness rank (default 0.3 m: a full mismatch outweighs a poor join,
    /// a 10 % mismatch weighs like a 3 cm one). 0 ignores the loudness.
    pub intensity_weight_m: f64,
    /// Standard deviation of the Gaussian that smooths the loudness before it is ranked, in
    /// seconds (default 0.5 s: a phrase's level, not a single drum hit).
    pub loudness_smooth_seconds: f64,
    /// Cost, in metres of pose distance, of a move that runs across a bar line without
    /// starting and ending on one, when the song's bars are known (default 0.05 m, the draw's
    /// temperature: moves fill bars the way a dancer counts them, and a poor join still loses
    /// to a good one). 0 ignores the bars.
    pub bar_penalty_m: f64,
    /// Bonus, in metres of pose distance, for the move (and step) that started at the same
    /// place of an earlier bar that this bar's music repeats ([`crate::song_structure`]), when
    /// the bars and the MFCCs are known: a returning section gets its routine back. 0 (the
    /// default) ignores the structure; [`ECHO_BONUS_M`] is what `choreo data build
    /// --structure` uses.
    pub echo_bonus_m: f64,
}

/// The echo bonus of `choreo data build --structure` (0.3 m, a full loudness mismatch): it has
/// to outweigh a poorer join than the first time, since the move before differs. Half of it
/// echoed only 38 % of a returning section's moves in the unit test, this all of them.
pub const ECHO_BONUS_M: f64 = 0.3;

impl Default for ChoreoParams {
    fn default() -> Self {
        Self {
            fps: 24.0,
            warp: WarpLimits::default(),
            blend_seconds: 0.25,
            candidates: 8,
            temperature_m: 0.05,
            steps: vec![2, 4, 1, 6, 8],
            offbeat_penalty: 0.5,
            repeat_penalty_m: 0.03,
            memory: 6,
            intensity_weight_m: 0.3,
            loudness_smooth_seconds: LEVEL_SMOOTH_SECONDS,
            bar_penalty_m: 0.05,
            echo_bonus_m: 0.0,
        }
    }
}

/// Provenance of one placed move (stored in the corpus manifest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Source clip name; `None` for a held pose.
    pub clip: Option<String>,
    pub mirrored: bool,
    /// Source span in seconds.
    pub source_start_s: f64,
    pub source_end_s: f64,
    /// Output frames `[start, end)`.
    pub start_frame: usize,
    pub end_frame: usize,
    /// Warp factor (output / source duration) of every beat interval of the move.
    pub warp_factors: Vec<f64>,
    /// Half beats per motion beat (2 = on every beat).
    pub step: usize,
    /// Pose distance of the join into this move, metres.
    pub join_cost_m: f64,
    /// The music's loudness rank (0 quietest .. 1 loudest of the song) over the move, when the
    /// dance was matched to the music's intensity.
    #[serde(default)]
    pub music_rank: Option<f64>,
    /// The move's energy rank (0 slowest .. 1 fastest of the pool) after its warp.
    #[serde(default)]
    pub energy_rank: Option<f64>,
    /// Whether the move repeats the one at the same place of an earlier section whose music
    /// this bar repeats ([`ChoreoParams::echo_bonus_m`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub echo: bool,
}

/// The synthesised dance.
#[derive(Debug, Clone)]
pub struct Choreography {
    pub fps: f64,
    pub frames: usize,
    /// H36M joint positions, frame-major (`frames * 17`).
    pub positions: Vec<[f32; 3]>,
    pub placements: Vec<Placement>,
    /// Output times (seconds) where a motion beat of a move was placed.
    pub placed_beats: Vec<f64>,
}

struct Fit {
    mv: usize,
    step: usize,
    intervals: usize,
    cost: f64,
    join: f64,
    /// When matched to the loudness.
    ranks: Option<Ranks>,
    /// Whether it repeats an earlier section's move here.
    echo: bool,
}

/// (music loudness rank, move energy rank), each in `[0, 1]`.
type Ranks = (f64, f64);

/// What intensity matching reads: the song's per-frame loudness rank and the pool's energies.
struct Intensity {
    /// Rank in `[0, 1]` of each frame's smoothed loudness within the song.
    music_rank: Vec<f64>,
    /// Mean joint speeds (m/s) of the pool's moves as captured, sorted.
    pool_speeds: Vec<f64>,
    fps: f64,
}

impl Intensity {
    fn new(loudness: &[f64], pool_speeds: Vec<f64>, params: &ChoreoParams) -> Option<Self> {
        if loudness.is_empty() || params.intensity_weight_m <= 0.0 || pool_speeds.is_empty() {
            return None;
        }
        let music_rank = loudness_rank(loudness, params.loudness_smooth_seconds * params.fps);
        let mut pool_speeds = pool_speeds;
        pool_speeds.sort_by(f64::total_cmp);
        Some(Intensity {
            music_rank,
            pool_speeds,
            fps: params.fps,
        })
    }

    /// (music rank over `out`, energy rank of a move of `speed_mps` captured over `src`).
    fn ranks(&self, src: &[f64], out: &[f64], speed_mps: f64) -> Ranks {
        let (s0, s1) = (src[0], src[src.len() - 1]);
        let (o0, o1) = (out[0], out[out.len() - 1]);
        // `Intensity::new` never keeps an empty song, so the span holds at least one frame.
        let frames = self.music_rank.len();
        let frame = |t: f64| (t * self.fps).round().max(0.0) as usize;
        let f0 = frame(o0).min(frames - 1);
        let f1 = frame(o1).clamp(f0 + 1, frames);
        let span = &self.music_rank[f0..f1];
        let music = span.iter().sum::<f64>() / span.len() as f64;
        // A warp that stretches the move over a longer stretch slows it by the same factor.
        let speed = speed_mps * (s1 - s0) / (o1 - o0).max(1e-9);
        let below = self.pool_speeds.partition_point(|&v| v < speed);
        let energy = below as f64 / self.pool_speeds.len() as f64;
        (music, energy)
    }
}

/// What the choreographer hears of a song.
#[derive(Debug, Clone, Copy, Default)]
pub struct MusicCues<'a> {
    /// Beat times (s).
    pub beats: &'a [f64],
    /// The beats that start a bar (s); empty when the bars are not known.
    pub downbeats: &'a [f64],
    /// One loudness value per output frame at [`ChoreoParams::fps`], any monotone scale such
    /// as dB or MFCC 0; empty: timing only.
    pub loudness: &'a [f64],
    /// The music's MFCCs per output frame, for the song's structure
    /// ([`ChoreoParams::echo_bonus_m`]); empty: no structure.
    pub mfcc: &'a [[f32; 26]],
}

/// Synthesises `duration` seconds of dance to the music `beats` (seconds) from moves of
/// `library` whose variant satisfies `allowed` (e.g. one style pool), timing only: which move
/// comes next does not depend on the music. Deterministic for a given `rng` state.
pub fn choreograph(
    library: &MoveLibrary,
    allowed: &dyn Fn(&crate::graph::Variant) -> bool,
    beats: &[f64],
    duration: f64,
    params: &ChoreoParams,
    rng: &mut impl Rng,
) -> Result<Choreography, DataError> {
    let cues = MusicCues {
        beats,
        ..MusicCues::default()
    };
    choreograph_to_music(library, allowed, &cues, duration, params, rng)
}

/// [`choreograph`] that also matches each move's energy to the music's loudness and, when the
/// bars are known, keeps moves inside bars ([`ChoreoParams::bar_penalty_m`]).
pub fn choreograph_to_music(
    library: &MoveLibrary,
    allowed: &dyn Fn(&crate::graph::Variant) -> bool,
    music: &MusicCues<'_>,
    duration: f64,
    params: &ChoreoParams,
    rng: &mut impl Rng,
) -> Result<Choreography, DataError> {
    let (beats, loudness) = (music.beats, music.loudness);
    let song_err = |problem: String| DataError::Song {
        song: "(beats)".into(),
        problem,
    };
    if !(duration.is_finite() && duration > 0.0) {
        return Err(song_err(format!("duration {duration} s is not positive")));
    }
    let grid = half_beat_grid(beats, duration).map_err(song_err)?;
    // Which half beats of the grid start a bar (the grid keeps the beats it was given); none
    // when the bars are not known.
    let on_bar_line: Vec<bool> = if music.downbeats.is_empty() {
        Vec::new()
    } else {
        grid.iter()
            .map(|&t| music.downbeats.iter().any(|&d| (d - t).abs() < 1e-3))
            .collect()
    };
    let bar_lines: &[bool] = if params.bar_penalty_m > 0.0 {
        &on_bar_line
    } else {
        &[]
    };
    let echoes = Echoes::new(&grid, &on_bar_line, music, params);
    let pool: Vec<usize> = (0..library.moves.len())
        .filter(|&m| allowed(&library.variants[library.moves[m].variant]))
        .collect();
    if pool.is_empty() {
        return Err(DataError::NoMoves("no move matches the style pool".into()));
    }
    let intensity = Intensity::new(
        loudness,
        pool.iter().map(|&m| library.moves[m].speed_mps).collect(),
        params,
    );
    let fps = params.fps;
    let frames = (duration * fps).round() as usize;
    let mut positions: Vec<[f32; 3]> = Vec::with_capacity(frames * JOINTS);
    let mut placements = Vec::new();
    let mut placed_beats = Vec::new();
    // State at the current knot: global end pose, heading, and the move that produced it.
    let mut end_pose: Option<Vec<[f32; 3]>> = None;
    let mut heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let mut last_move: Option<usize> = None;
    let mut recent: Vec<usize> = Vec::new(); // variants of the latest moves, newest last
    let mut cursor = 0usize;
    let frame_of = |t: f64| ((t * fps).ceil().max(0.0) as usize).min(frames);
    // The (move, step) that started at each half beat of the grid.
    let mut started: Vec<Option<(usize, usize)>> = vec![None; grid.len()];

    while cursor + 1 < grid.len() && frame_of(grid[cursor]) < frames {
        let fits = feasible(
            library,
            &pool,
            &grid,
            cursor,
            last_move,
            &recent,
            intensity.as_ref(),
            bar_lines,
            params,
        );
        let fits = echoes.favour(fits, cursor, &started, params);
        let chosen = pick(&fits, params, rng);
        let Some(fit) = chosen else {
            // Hold the pose for one beat: nothing can be warped onto this stretch of beats.
            let next = (cursor + 2).min(grid.len() - 1);
            let pose = end_pose
                .clone()
                .unwrap_or_else(|| first_pose(library, pool[0], heading));
            let (f0, f1) = (frame_of(grid[cursor]), frame_of(grid[next]));
            for _ in f0..f1 {
                positions.extend_from_slice(&pose);
            }
            placements.push(Placement {
                clip: None,
                mirrored: false,
                source_start_s: 0.0,
                source_end_s: 0.0,
                start_frame: f0,
                end_frame: f1,
                warp_factors: Vec::new(),
                step: next - cursor,
                join_cost_m: 0.0,
                music_rank: None,
                energy_rank: None,
                echo: false,
            });
            end_pose = Some(pose);
            cursor = next;
            continue;
        };
        let mv = &library.moves[fit.mv];
        let variant = &library.variants[mv.variant];
        let src: Vec<f64> = mv.beats[..=fit.intervals].to_vec();
        let out: Vec<f64> = (0..=fit.intervals)
            .map(|k| grid[cursor + k * fit.step])
            .collect();
        let (f0, f1) = (frame_of(out[0]), frame_of(out[fit.intervals]));
        let mut frames_out = render(&variant.motion, &src, &out, fps, f0, f1);
        // Align: same heading and floor position as where the previous move ended.
        let start = frame_at(&variant.motion, src[0]);
        let (root0, yaw0) = (start[0], yaw(start));
        let target_root = end_pose.as_ref().map_or([0.0, root0[1], 0.0], |p| p[0]);
        let turn = wrap_angle(heading - yaw0);
        let place = |p: [f32; 3]| {
            let q = rotate_y(p, turn, root0);
            [
                q[0] - root0[0] + target_root[0],
                q[1],
                q[2] - root0[2] + target_root[2],
            ]
        };
        for p in frames_out.iter_mut() {
            *p = place(*p);
        }
        let placed_start: Vec<[f32; 3]> = start.iter().map(|&p| place(p)).collect();
        if let Some(prev) = &end_pose {
            blend_in(&mut frames_out, prev, &placed_start, f0, out[0], params);
        }
        positions.extend_from_slice(&frames_out);
        let end: Vec<[f32; 3]> = frame_at(&variant.motion, src[fit.intervals])
            .iter()
            .map(|&p| place(p))
            .collect();
        heading = yaw(&end);
        end_pose = Some(end);
        placed_beats.extend(out.iter().copied().filter(|&t| t >= 0.0 && t < duration));
        placements.push(Placement {
            clip: Some(variant.clip.clone()),
            mirrored: variant.mirrored,
            source_start_s: src[0],
            source_end_s: src[fit.intervals],
            start_frame: f0,
            end_frame: f1,
            warp_factors: warp_factors(&src, &out),
            step: fit.step,
            join_cost_m: fit.join,
            music_rank: fit.ranks.map(|r| r.0),
            energy_rank: fit.ranks.map(|r| r.1),
            echo: fit.echo,
        });
        started[cursor] = Some((fit.mv, fit.step));
        last_move = Some(fit.mv);
        recent.push(mv.variant);
        if recent.len() > params.memory {
            recent.remove(0);
        }
        cursor += fit.intervals * fit.step;
    }
    positions.truncate(frames * JOINTS);
    // The grid always reaches past the song's end, so this only pads a final rounding frame.
    while positions.len() < frames * JOINTS {
        let last: Vec<[f32; 3]> = positions[positions.len().saturating_sub(JOINTS)..].to_vec();
        if last.is_empty() {
            break;
        }
        positions.extend_from_slice(&last);
    }
    placed_beats.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    Ok(Choreography {
        fps,
        frames,
        positions,
        placements,
        placed_beats,
    })
}

/// Where on the grid a repeated bar's earlier twin lies, for [`ChoreoParams::echo_bonus_m`].
struct Echoes {
    /// For each half beat of the grid, the half beat at the same place of the bar its bar
    /// repeats.
    twin: Vec<Option<usize>>,
}

impl Echoes {
    /// `on_bar_line`: which half beats of `grid` start a bar (empty when the bars are not
    /// known).
    fn new(
        grid: &[f64],
        on_bar_line: &[bool],
        music: &MusicCues<'_>,
        params: &ChoreoParams,
    ) -> Self {
        let mut twin = vec![None; grid.len()];
        if params.echo_bonus_m <= 0.0 || music.mfcc.is_empty() {
            return Self { twin };
        }
        // Bars as half-beat spans of the grid, and as frame spans of the music.
        let bar_starts: Vec<usize> = (0..on_bar_line.len()).filter(|&g| on_bar_line[g]).collect();
        let frames: Vec<usize> = bar_starts
            .iter()
            .map(|&g| ((grid[g] * params.fps).round().max(0.0) as usize).min(music.mfcc.len()))
            .collect();
        let repeats = crate::song_structure::repeated_bars(music.mfcc, &frames);
        for (b, repeat) in repeats.iter().enumerate() {
            let Some(a) = *repeat else { continue };
            let end = bar_starts.get(b + 1).copied().unwrap_or(grid.len());
            let twin_end = bar_starts.get(a + 1).copied().unwrap_or(grid.len());
            for (offset, slot) in twin[bar_starts[b]..end].iter_mut().enumerate() {
                let t = bar_starts[a] + offset;
                if t < twin_end {
                    *slot = Some(t);
                }
            }
        }
        Self { twin }
    }

    /// `fits` with the move that started at the twin of `cursor`, if it fits here at the same
    /// step, made [`ChoreoParams::echo_bonus_m`] cheaper.
    fn favour(
        &self,
        mut fits: Vec<Fit>,
        cursor: usize,
        started: &[Option<(usize, usize)>],
        params: &ChoreoParams,
    ) -> Vec<Fit> {
        let echo = self
            .twin
            .get(cursor)
            .copied()
            .flatten()
            .and_then(|t| started.get(t).copied().flatten());
        if let Some((mv, step)) = echo {
            for f in fits.iter_mut().filter(|f| f.mv == mv && f.step == step) {
                f.cost -= params.echo_bonus_m;
                f.echo = true;
            }
        }
        fits
    }
}

/// Every (move, step) that fits the grid from `cursor` within the warp limits, with its cost.
#[allow(clippy::too_many_arguments)]
fn feasible(
    library: &MoveLibrary,
    pool: &[usize],
    grid: &[f64],
    cursor: usize,
    last_move: Option<usize>,
    recent: &[usize],
    intensity: Option<&Intensity>,
    bar_lines: &[bool],
    params: &ChoreoParams,
) -> Vec<Fit> {
    let mut fits = Vec::new();
    for &m in pool {
        if Some(m) == last_move && pool.len() > 1 {
            continue;
        }
        let mv = &library.moves[m];
        let join = last_move.map_or(0.0, |l| library.transition_cost(l, m));
        let repeats = recent.iter().filter(|&&v| v == mv.variant).count() as f64;
        let intervals = mv.beats.len() - 1;
        let mut best: Option<(usize, f64, Option<Ranks>)> = None;
        for &step in &params.steps {
            if step == 0 || cursor + intervals * step >= grid.len() {
                continue;
            }
            let out: Vec<f64> = (0..=intervals).map(|k| grid[cursor + k * step]).collect();
            let factors = warp_factors(&mv.beats, &out);
            if !factors.iter().all(|&f| params.warp.contains(f)) {
                continue;
            }
            let timing = factors.iter().map(|f| f.ln().abs()).sum::<f64>() / intervals as f64
                + if step % 2 == 1 {
                    params.offbeat_penalty
                } else {
                    0.0
                };
            // Timing cost is dimensionless; 0.1 of it weighs like 1 cm of pose distance.
            let ranks = intensity.map(|i| i.ranks(&mv.beats, &out, mv.speed_mps));
            let end = cursor + intervals * step;
            let cost = 0.1 * timing
                + ranks.map_or(0.0, |(music, energy)| {
                    params.intensity_weight_m * (music - energy).abs()
                })
                + if crosses_bar(bar_lines, cursor, end) {
                    params.bar_penalty_m
                } else {
                    0.0
                };
            if best.is_none_or(|(_, c, _)| cost < c) {
                best = Some((step, cost, ranks));
            }
        }
        if let Some((step, cost, ranks)) = best {
            fits.push(Fit {
                mv: m,
                step,
                intervals,
                cost: join + cost + params.repeat_penalty_m * repeats,
                join,
                ranks,
                echo: false,
            });
        }
    }
    fits
}

/// Whether a move over grid half beats `start..=end` runs across a bar line without starting
/// and ending on one (never, when `bar_lines` is empty: the bars are not known).
fn crosses_bar(bar_lines: &[bool], start: usize, end: usize) -> bool {
    let on = |i: usize| bar_lines.get(i).copied().unwrap_or(false);
    let inside = (start + 1..end).any(on);
    inside && !(on(start) && on(end))
}

/// Draws among the cheapest candidates with weights `exp(-cost / temperature)`.
fn pick<'a>(fits: &'a [Fit], params: &ChoreoParams, rng: &mut impl Rng) -> Option<&'a Fit> {
    let mut order: Vec<&Fit> = fits.iter().collect();
    order.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.mv.cmp(&b.mv)));
    order.truncate(params.candidates.max(1));
    let best = order.first()?.cost;
    let weights: Vec<f64> = order
        .iter()
        .map(|f| (-(f.cost - best) / params.temperature_m.max(1e-6)).exp())
        .collect();
    let total: f64 = weights.iter().sum();
    let mut r = rng.random::<f64>() * total;
    for (f, w) in order.iter().zip(&weights) {
        if r < *w {
            return Some(f);
        }
        r -= w;
    }
    order.last().copied()
}

/// The first frame of a move, turned to `heading` at the origin (for a hold before any move).
fn first_pose(library: &MoveLibrary, m: usize, heading: f64) -> Vec<[f32; 3]> {
    let mv = &library.moves[m];
    let pose = frame_at(&library.variants[mv.variant].motion, mv.beats[0]);
    let root = pose[0];
    let turn = heading - yaw(pose);
    pose.iter()
        .map(|&p| {
            let q = rotate_y(p, turn, root);
            [q[0] - root[0], q[1], q[2] - root[2]]
        })
        .collect()
}

/// Adds the offset `prev - start`, decaying with a smoothstep over `blend_seconds`, to the
/// first frames of a move that starts at output time `t0` (its first rendered frame is `f0`).
fn blend_in(
    frames: &mut [[f32; 3]],
    prev: &[[f32; 3]],
    start: &[[f32; 3]],
    f0: usize,
    t0: f64,
    params: &ChoreoParams,
) {
    let offset: Vec<[f32; 3]> = prev
        .iter()
        .zip(start)
        .map(|(p, s)| [p[0] - s[0], p[1] - s[1], p[2] - s[2]])
        .collect();
    for (i, frame) in frames.chunks_exact_mut(JOINTS).enumerate() {
        let u = (((f0 + i) as f64 / params.fps - t0) / params.blend_seconds.max(1e-6)).max(0.0);
        if u >= 1.0 {
            break;
        }
        let w = (1.0 - u * u * (3.0 - 2.0 * u)) as f32;
        for (p, o) in frame.iter_mut().zip(&offset) {
            for k in 0..3 {
                p[k] += w * o[k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{ClipInput, LibraryParams};
    use crate::speed_minima::{BeatParams, motion_beats};
    use crate::testutil::swing;
    use choreo_motion::{Fps, Motion, Skeleton};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn library() -> MoveLibrary {
        let clips = [(1.0, "swing_1hz"), (0.7, "swing_07hz")].map(|(hz, name)| ClipInput {
            name: name.into(),
            style: "test".into(),
            motion: swing(60.0, 6.0, hz),
        });
        MoveLibrary::new(&clips, &LibraryParams::default()).unwrap()
    }

    fn song(bpm: f64, offset: f64, duration: f64) -> Vec<f64> {
        let step = 60.0 / bpm;
        (0..)
            .map(|k| offset + k as f64 * step)
            .take_while(|&t| t < duration)
            .collect()
    }

    /// A song that is quiet for 20 s and loud for 20 s gets slower moves (or half time) in its
    /// quiet half than in its loud half; without the loudness the halves are alike.
    #[test]
    fn loud_music_gets_energetic_moves() {
        let lib = library();
        let (duration, fps) = (40.0, 24.0);
        let beats = song(110.0, 0.2, duration);
        let frames = (duration * fps) as usize;
        let loudness: Vec<f64> = (0..frames)
            .map(|f| if f < frames / 2 { -30.0 } else { -10.0 })
            .collect();
        let speed_in = |dance: &Choreography, half: usize| {
            let motion = Motion::new(
                Fps::new(fps).unwrap(),
                Skeleton::h36m(),
                dance.positions.clone(),
            )
            .unwrap();
            let speed = crate::speed_minima::mean_speed(&motion);
            let (a, b) = (half * frames / 2, (half + 1) * frames / 2);
            speed[a..b].iter().sum::<f64>() / (b - a) as f64
        };
        let params = ChoreoParams::default();
        let cues = MusicCues {
            beats: &beats,
            loudness: &loudness,
            ..MusicCues::default()
        };
        let matched = choreograph_to_music(
            &lib,
            &|_| true,
            &cues,
            duration,
            &params,
            &mut ChaCha8Rng::seed_from_u64(3),
        )
        .unwrap();
        let (quiet, loud) = (speed_in(&matched, 0), speed_in(&matched, 1));
        let ranked = matched.placements.iter().filter(|p| p.music_rank.is_some());
        assert!(ranked.count() > 10, "placements record their ranks");
        let timing_only = choreograph(
            &lib,
            &|_| true,
            &beats,
            duration,
            &params,
            &mut ChaCha8Rng::seed_from_u64(3),
        )
        .unwrap();
        let (q, l) = (speed_in(&timing_only, 0), speed_in(&timing_only, 1));
        eprintln!("matched: quiet {quiet:.3} loud {loud:.3} m/s; timing only: {q:.3} {l:.3} m/s");
        // Two swing clips give a narrow energy range: the contrast is in the ratio of halves.
        assert!(
            loud / quiet > 1.15 * (l / q),
            "matched: quiet half {quiet:.3} m/s, loud half {loud:.3} m/s; timing only: {q:.3}, {l:.3}"
        );
    }

    /// A song in the form A B A B C (four bars each): with the structure known, the second
    /// A and B are danced with the moves the first ones had, at the same places; without it
    /// they get new moves.
    #[test]
    fn a_returning_section_gets_its_moves_back() {
        let lib = library();
        let (bpm, fps) = (110.0, 24.0);
        let bar_s = 4.0 * 60.0 / bpm;
        let duration = 20.0 * bar_s;
        let beats = song(bpm, 0.0, duration);
        let downbeats: Vec<f64> = beats.iter().copied().step_by(4).collect();
        let frames = (duration * fps).round() as usize;
        let section = |f: usize| {
            let s = (f as f64 / fps / (4.0 * bar_s)) as usize;
            [0, 1, 0, 1, 2][s.min(4)]
        };
        let mfcc: Vec<[f32; 26]> = (0..frames)
            .map(|f| {
                let (s, bar) = (section(f), (f as f64 / fps / bar_s) as usize % 4);
                std::array::from_fn(|k| {
                    ((s as f32 + 1.0) * (k as f32 + 1.0) + bar as f32 * 1.7 * k as f32).sin() * 10.0
                })
            })
            .collect();
        let dance = |echo: f64| {
            let params = ChoreoParams {
                echo_bonus_m: echo,
                ..ChoreoParams::default()
            };
            let cues = MusicCues {
                beats: &beats,
                downbeats: &downbeats,
                mfcc: &mfcc,
                ..MusicCues::default()
            };
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            choreograph_to_music(&lib, &|_| true, &cues, duration, &params, &mut rng).unwrap()
        };
        // Share of the moves starting in the second A B that the first A B has at the same
        // place (8 bars earlier, within a frame).
        let echoed = |d: &Choreography| {
            let lag = 8.0 * bar_s * fps;
            let (from, to) = ((8.0 * bar_s * fps) as usize, (16.0 * bar_s * fps) as usize);
            let later: Vec<&Placement> = d
                .placements
                .iter()
                .filter(|p| p.clip.is_some() && p.start_frame >= from && p.start_frame < to)
                .collect();
            let same = later
                .iter()
                .filter(|p| {
                    d.placements.iter().any(|q| {
                        q.clip == p.clip
                            && q.mirrored == p.mirrored
                            && q.step == p.step
                            && (q.source_start_s - p.source_start_s).abs() < 1e-9
                            && (q.start_frame as f64 + lag - p.start_frame as f64).abs() <= 1.0
                    })
                })
                .count();
            same as f64 / later.len().max(1) as f64
        };
        let (with, without) = (echoed(&dance(ECHO_BONUS_M)), echoed(&dance(0.0)));
        eprintln!(
            "moves echoing the first A B: {with:.2} with the structure, {without:.2} without"
        );
        assert!(with > 0.7 && without < 0.4, "{with} vs {without}");
    }

    /// With the bars known (a downbeat every 4 beats) moves stay inside a bar or fill whole
    /// bars; without them they run across bar lines freely.
    #[test]
    fn known_bars_keep_moves_inside_them() {
        let lib = library();
        let duration = 40.0;
        let beats = song(110.0, 0.2, duration);
        let downbeats: Vec<f64> = beats.iter().copied().step_by(4).collect();
        let bar_frames: Vec<usize> = downbeats
            .iter()
            .map(|d| (d * 24.0).ceil() as usize)
            .collect();
        let crossing = |dance: &Choreography| {
            let crosses = |p: &&Placement| {
                let on = |f: usize| bar_frames.contains(&f);
                let inside = bar_frames
                    .iter()
                    .any(|&f| f > p.start_frame && f < p.end_frame);
                inside && !(on(p.start_frame) && on(p.end_frame))
            };
            let n = dance.placements.iter().filter(crosses).count();
            n as f64 / dance.placements.len() as f64
        };
        let params = ChoreoParams::default();
        let dance = |downbeats: &[f64]| {
            let cues = MusicCues {
                beats: &beats,
                downbeats,
                ..MusicCues::default()
            };
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            choreograph_to_music(&lib, &|_| true, &cues, duration, &params, &mut rng).unwrap()
        };
        let (with_bars, without) = (crossing(&dance(&downbeats)), crossing(&dance(&[])));
        eprintln!("moves across a bar line: {with_bars:.2} with bars, {without:.2} without");
        assert!(with_bars < 0.1 && without > 0.2, "{with_bars} vs {without}");
    }

    #[test]
    fn motion_beats_land_on_music_beats() {
        let lib = library();
        let duration = 30.0;
        let beats = song(100.0, 0.37, duration);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let dance = choreograph(
            &lib,
            &|_| true,
            &beats,
            duration,
            &ChoreoParams::default(),
            &mut rng,
        )
        .unwrap();
        assert_eq!(dance.frames, 720);
        assert_eq!(dance.positions.len(), 720 * 17);
        assert!(dance.positions.iter().flatten().all(|v| v.is_finite()));
        let limits = WarpLimits::default();
        for p in &dance.placements {
            assert!(p.warp_factors.iter().all(|&f| limits.contains(f)), "{p:?}");
        }
        // Every placed motion beat sits on a half-beat of the song.
        for &t in &dance.placed_beats {
            let d = beats
                .iter()
                .map(|&b| ((t - b) * 2.0 / 0.6 - ((t - b) * 2.0 / 0.6).round()).abs())
                .fold(f64::MAX, f64::min);
            assert!(d < 1e-6, "placed beat {t} is off the grid");
        }
        // Beats detected again in the synthesised dance fall within 2 frames of a music beat or
        // half beat far more often than chance (2 frames of 7.2-frame half beats: ~55%).
        let motion =
            Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), dance.positions).unwrap();
        let detected = motion_beats(&motion, &BeatParams::default());
        assert!(detected.len() > 20, "{detected:?}");
        let half = 0.3;
        let near = detected
            .iter()
            .filter(|&&f| {
                let t = f as f64 / 24.0 - 0.37;
                ((t / half) - (t / half).round()).abs() * half <= 2.0 / 24.0 + 1e-9
            })
            .count();
        let frac = near as f64 / detected.len() as f64;
        assert!(
            frac > 0.9,
            "only {near} of {} beats on the music",
            detected.len()
        );
    }

    #[test]
    fn same_seed_same_dance_other_seed_other_dance() {
        let lib = library();
        let beats = song(128.0, 0.1, 20.0);
        let run = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            choreograph(
                &lib,
                &|_| true,
                &beats,
                20.0,
                &ChoreoParams::default(),
                &mut rng,
            )
            .unwrap()
            .positions
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn joins_are_continuous() {
        let lib = library();
        let beats = song(90.0, 0.0, 20.0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let dance = choreograph(
            &lib,
            &|_| true,
            &beats,
            20.0,
            &ChoreoParams::default(),
            &mut rng,
        )
        .unwrap();
        // No joint jumps more than the swing's own peak per-frame travel (0.3 m x 2 pi x 1 Hz /
        // 24 fps ~ 8 cm, up to 2x when a move plays at double speed).
        for t in 1..dance.frames {
            for j in 0..17 {
                let (a, b) = (
                    dance.positions[(t - 1) * 17 + j],
                    dance.positions[t * 17 + j],
                );
                let d =
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                assert!(d < 0.2, "frame {t} joint {j} jumps {d} m");
            }
        }
    }

    #[test]
    fn impossible_tempo_holds_instead_of_breaking_limits() {
        let lib = library();
        // One beat every 4 s: even 8 half-beats per motion beat is far slower than 2x.
        let beats = song(15.0, 0.5, 30.0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let params = ChoreoParams {
            steps: vec![2],
            ..ChoreoParams::default()
        };
        let dance = choreograph(&lib, &|_| true, &beats, 30.0, &params, &mut rng).unwrap();
        assert!(dance.placements.iter().all(|p| p.clip.is_none()));
        assert_eq!(dance.positions.len(), dance.frames * 17);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let lib = library();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let p = ChoreoParams::default();
        assert!(choreograph(&lib, &|_| true, &[1.0], 10.0, &p, &mut rng).is_err());
        assert!(choreograph(&lib, &|_| true, &[1.0, 2.0], f64::NAN, &p, &mut rng).is_err());
        assert!(choreograph(&lib, &|_| false, &[1.0, 2.0], 5.0, &p, &mut rng).is_err());
    }
}
