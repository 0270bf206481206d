//! Expression: the music shapes *how big* and *how bouncy* every frame of the dance is, on top
//! of the move choice ([`crate::choreograph`]).
//!
//! Choosing moves by loudness only speaks at move boundaries, every bar or two; between them a
//! move plays as captured and the music tells nothing the motion's own past does not. Dancers
//! also follow the music within a move (Shiratori et al. 2006 match intensity continuously;
//! Kim et al. 2003 exaggerate or damp a move's amplitude), so this pass does three things:
//!
//! - **amplitude**: the upper body (spine, head, arms) is drawn towards its slow average pose
//!   in quiet passages and left as captured in loud ones. Each bone's direction is interpolated
//!   between its own Gaussian-smoothed direction and the captured one by
//!   `quiet_amplitude + (1 - quiet_amplitude) * loudness rank`, and bone lengths are kept;
//! - **accents**: a rising loudness (an onset) adds up to `accent_gain` to that amplitude for a
//!   short decaying moment, so hits in the music are hits in the dance;
//! - **bounce**: the pelvis dips by up to `bounce_m` on every beat (lowest on the beat, as real
//!   dancers do, rather than a dead stop), deeper when the music is louder. The feet stay where
//!   they were and the knees bend (two-bone IK), so the bounce is a knee bend, not a sink into
//!   the floor.
//!
//! - **hits** (off by default; `choreo data build --hits onsets|beats`): on the strongest
//!   onsets (a sudden rise of the loudness, which the motion's own past cannot foresee) the arms
//!   snap to a pose and the knees drop; the music's brightness at the onset decides which pose
//!   (arms up in a V for a bright onset, a forward punch for a dark one). These are the frames
//!   where only the music says what comes next, the kind of cue a next-frame model can learn.
//!   [`HitTiming::Onset`] snaps on the onset itself; [`HitTiming::Beat`] (the default model's
//!   last stage) snaps into the pose just before an accented beat and holds it on the beat.
//!
//! The legs are never scaled, so foot contacts of the mocap survive.

use crate::song_cues::{half_beat_grid, loudness_rank};
use choreo_eval::bas::music_beat_frames;
use choreo_motion::h36m;
use choreo_motion::signal::{GaussianKernel, gaussian_smooth};

/// Settings of [`express`]; [`Default`] gives the corpus values.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpressionParams {
    /// Upper-body amplitude of the quietest frame of a song, relative to the move as captured
    /// (default 0.35; 1 turns the amplitude rule off).
    pub quiet_amplitude: f64,
    /// Extra amplitude on the strongest onsets of a song (default 0.25; 0 turns accents off).
    pub accent_gain: f64,
    /// Decay time constant of an accent in seconds (default 0.15 s).
    pub accent_decay_seconds: f64,
    /// Standard deviation in seconds of the Gaussian that gives each bone its slow average
    /// direction, the pose that quiet passages shrink towards (default 0.75 s).
    pub base_smooth_seconds: f64,
    /// Standard deviation in seconds of the loudness smoothing before it is ranked (default
    /// 0.25 s: faster than the move choice's, so the amplitude follows a phrase within a move).
    pub loudness_smooth_seconds: f64,
    /// Pelvis dip on the beat at full loudness, metres (default 0.05 m; 0 turns it off).
    pub bounce_m: f64,
    /// Fraction of the dip that remains in the quietest passage (default 0.3).
    pub quiet_bounce: f64,
    /// How far the arms move towards the hit pose on the strongest onset of a loud passage,
    /// 0 to 1 (default 0: no hits; [`HITS_STRENGTH`] with `choreo data build --hits`; what
    /// each [`HitTiming`] did to the network is in models/default/README.md).
    pub hit_strength: f64,
    /// Onset strength, as a fraction of the song's 95th-percentile loudness rise, from which an
    /// onset is a hit (default 0.5).
    pub hit_threshold: f64,
    /// Extra pelvis drop of a full-strength hit, metres (default 0.06 m).
    pub hit_dip_m: f64,
    /// Shortest time between two hits, seconds (default 0.5 s).
    pub hit_min_gap_seconds: f64,
    /// Whether a hit starts on its onset or lands on an accented beat (default
    /// [`HitTiming::Onset`]).
    pub hit_timing: HitTiming,
}

/// When a hit happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HitTiming {
    /// The arms start moving on the onset itself (the first hits experiment): the snap's
    /// fastest frames fall where the music hits, which moves the speed minima off the beat.
    #[default]
    Onset,
    /// On a beat with an onset (an accented beat) the arms land the pose on the beat, as a
    /// dancer does: they snap into it over the four frames before, hold it on the beat and
    /// ease out of it until the beat after, so the hit stops on the beat.
    Beat,
}

impl Default for ExpressionParams {
    fn default() -> Self {
        Self {
            quiet_amplitude: 0.35,
            accent_gain: 0.25,
            accent_decay_seconds: 0.15,
            base_smooth_seconds: 0.75,
            loudness_smooth_seconds: 0.25,
            bounce_m: 0.05,
            quiet_bounce: 0.3,
            hit_strength: 0.0,
            hit_threshold: 0.5,
            hit_dip_m: 0.06,
            hit_min_gap_seconds: 0.5,
            hit_timing: HitTiming::Onset,
        }
    }
}

/// The hit strength of `choreo data build --hits`.
pub const HITS_STRENGTH: f64 = 0.8;

/// Which pose a hit snaps the arms to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HitPose {
    /// Both arms up and out in a V (a bright onset).
    ArmsUp,
    /// Both arms thrust forward at shoulder height (a dark onset).
    Punch,
}

/// One hit: its onset frame, strength in `(0, 1]` and pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub frame: usize,
    pub strength: f64,
    pub pose: HitPose,
}

/// The hits of a song: every frame whose loudness rise reaches `threshold` of the song's
/// 95th-percentile rise, at least `min_gap` frames after the previous hit, the strongest first
/// within a gap. The strength grows with the rise and the loudness rank (a loud passage hits
/// harder); `timbre` above its song median (a bright onset) picks [`HitPose::ArmsUp`].
pub fn hits(
    loudness: &[f64],
    rank: &[f64],
    timbre: &[f64],
    threshold: f64,
    min_gap: usize,
) -> Vec<Hit> {
    let n = loudness.len().min(rank.len()).min(timbre.len());
    let frames: Vec<usize> = (1..n).collect();
    pick_hits(loudness, rank, timbre, &frames, 0, threshold, min_gap)
}

/// The hits of a song that land on its beats: every beat (a frame of `beat_frames`) with an
/// onset on it or one frame either side whose rise reaches `threshold` of the song's
/// 95th-percentile rise, chosen, sized and posed as in [`hits`]. A hit's frame is its beat.
pub fn beat_hits(
    loudness: &[f64],
    rank: &[f64],
    timbre: &[f64],
    beat_frames: &[usize],
    threshold: f64,
    min_gap: usize,
) -> Vec<Hit> {
    pick_hits(loudness, rank, timbre, beat_frames, 1, threshold, min_gap)
}

/// The hits among `frames`: a frame's rise is the largest within `reach` frames of it, and
/// its pose is picked by the brightness where that rise is.
fn pick_hits(
    loudness: &[f64],
    rank: &[f64],
    timbre: &[f64],
    frames: &[usize],
    reach: usize,
    threshold: f64,
    min_gap: usize,
) -> Vec<Hit> {
    let n = loudness.len().min(rank.len()).min(timbre.len());
    if n < 2 {
        return Vec::new();
    }
    let (rise, scale) = rises(&loudness[..n]);
    let Some(scale) = scale else {
        return Vec::new();
    };
    let mut bright: Vec<f64> = timbre[..n].to_vec();
    bright.sort_by(f64::total_cmp);
    let median = bright[n / 2];
    // Each frame's strongest onset within reach: (frame, onset frame, rise).
    let mut candidates: Vec<(usize, usize, f64)> = frames
        .iter()
        .filter(|&&t| t < n)
        .filter_map(|&t| {
            let onset = (t.saturating_sub(reach)..(t + reach + 1).min(n))
                .max_by(|&a, &b| rise[a].total_cmp(&rise[b]).then(b.cmp(&a)))?;
            (rise[onset] >= threshold * scale).then_some((t, onset, rise[onset]))
        })
        .collect();
    // Strongest candidates first; a candidate within `min_gap` of a taken hit is dropped.
    candidates.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
    let mut taken: Vec<(usize, usize, f64)> = Vec::new();
    for c in candidates {
        if taken.iter().all(|h| h.0.abs_diff(c.0) >= min_gap.max(1)) {
            taken.push(c);
        }
    }
    taken.sort_unstable_by_key(|h| h.0);
    taken
        .into_iter()
        .map(|(t, onset, r)| Hit {
            frame: t,
            strength: (r / scale).min(1.0) * (0.4 + 0.6 * rank[t]),
            pose: if timbre[onset] > median {
                HitPose::ArmsUp
            } else {
                HitPose::Punch
            },
        })
        .collect()
}

/// Weight of a hit `age` frames after its onset: a two-frame attack, two frames held, then an
/// exponential release with a time constant of four frames, cut at 16 frames.
fn hit_envelope(age: usize) -> f64 {
    match age {
        0 => 0.6,
        1..=3 => 1.0,
        4..=16 => (-((age - 3) as f64) / 4.0).exp(),
        _ => 0.0,
    }
}

/// Longest ease of a landing hit into its pose or out of it, frames (one second at 24 fps):
/// beats further apart than this start the ease this long before the beat.
const LANDING_LONGEST: usize = 24;

/// Frames a landing hit takes to reach its pose: a snap the pose history cannot foresee.
const LANDING_ATTACK: usize = 4;

/// Weight of a landing hit at frame `t`, for a hit on the beat at frame `beat` whose
/// neighbouring beats are at `prev` and `next`: a smoothstep from 0 to 1 over the
/// [`LANDING_ATTACK`] frames before the frame before the beat (never before `prev`), held on
/// the beat, and a smoothstep back to 0 on the frame before `next`. So the hit adds no speed
/// between the frame before a beat and the beat itself, and its motion beats are the music's.
fn landing_envelope(t: usize, prev: usize, beat: usize, next: usize) -> f64 {
    let prev = prev.max(beat.saturating_sub(1 + LANDING_ATTACK));
    let smoothstep = |x: f64| x * x * (3.0 - 2.0 * x);
    let ease = |from: usize, to: usize, t: usize| -> f64 {
        if to <= from {
            1.0
        } else {
            smoothstep((t - from) as f64 / (to - from) as f64)
        }
    };
    let arrive = beat.saturating_sub(1).max(prev);
    let leave = next.saturating_sub(1).max(beat);
    if t <= prev || t >= leave {
        0.0
    } else if t < arrive {
        ease(prev, arrive, t)
    } else if t <= beat {
        1.0
    } else {
        1.0 - ease(beat, leave, t)
    }
}

/// The beats before and after the beat at `beat` among the sorted `beat_frames`, at most
/// [`LANDING_LONGEST`] frames away (a song's first and last beat ease that long).
fn neighbour_beats(beat_frames: &[usize], beat: usize) -> (usize, usize) {
    let floor = beat.saturating_sub(LANDING_LONGEST);
    let prev = beat_frames
        .iter()
        .copied()
        .filter(|&b| b + 1 < beat)
        .max()
        .map_or(floor, |b| b.max(floor));
    let next = beat_frames
        .iter()
        .copied()
        .filter(|&b| b > beat + 1)
        .min()
        .map_or(beat + LANDING_LONGEST, |b| b.min(beat + LANDING_LONGEST));
    (prev, next)
}

/// Each frame's loudness rise from the previous one (0 for a fall), and the 95th percentile of
/// the rises (`None` when the loudness never rises).
fn rises(loudness: &[f64]) -> (Vec<f64>, Option<f64>) {
    let rise: Vec<f64> = (0..loudness.len())
        .map(|t| {
            if t == 0 {
                0.0
            } else {
                (loudness[t] - loudness[t - 1]).max(0.0)
            }
        })
        .collect();
    let mut sorted: Vec<f64> = rise.iter().copied().filter(|r| *r > 0.0).collect();
    sorted.sort_by(f64::total_cmp);
    let scale = sorted.get((sorted.len() as f64 * 0.95) as usize).copied();
    (rise, scale)
}

/// Per-frame accent strength in `[0, 1]`: the loudness rise from the previous frame, divided by
/// the song's 95th-percentile rise, held with an exponential decay of `decay_frames`.
pub fn accents(loudness: &[f64], decay_frames: f64) -> Vec<f64> {
    let (rise, scale) = rises(loudness);
    let Some(scale) = scale else {
        return vec![0.0; loudness.len()];
    };
    let keep = if decay_frames > 0.0 {
        (-1.0 / decay_frames).exp()
    } else {
        0.0
    };
    let mut held = 0.0f64;
    rise.iter()
        .map(|r| {
            held = (held * keep).max((r / scale).min(1.0));
            held
        })
        .collect()
}

/// Beat phase in `[0, 1)` of each frame (0 on a beat), from beat times in seconds extended
/// with the median interval before the first and after the last beat. `None` with fewer than
/// two beats.
pub fn beat_phase(beats: &[f64], frames: usize, fps: f64) -> Option<Vec<f64>> {
    // The choreographer's grid: the same cleaned and extended beats, every other knot.
    let grid = half_beat_grid(beats, frames as f64 / fps).ok()?;
    let b: Vec<f64> = grid.iter().copied().step_by(2).collect();
    let mut k = 0;
    Some(
        (0..frames)
            .map(|f| {
                let t = f as f64 / fps;
                while k + 2 < b.len() && b[k + 1] <= t {
                    k += 1;
                }
                ((t - b[k]) / (b[k + 1] - b[k])).clamp(0.0, 1.0 - 1e-9)
            })
            .collect(),
    )
}

/// Upper-body joints whose bone (from the parent) the amplitude rule scales, parents first.
const UPPER: [usize; 10] = [
    h36m::SPINE,
    h36m::THORAX,
    h36m::NECK,
    h36m::HEAD,
    h36m::LSHOULDER,
    h36m::LELBOW,
    h36m::LWRIST,
    h36m::RSHOULDER,
    h36m::RELBOW,
    h36m::RWRIST,
];

/// Applies the expression rules to a dance of H36M joint positions (frame-major, 17 per frame)
/// at `fps`, given the song's `beats` (seconds), per-frame `loudness` (any monotone scale,
/// e.g. MFCC 0) and `timbre` (brightness, e.g. MFCC 1; it picks the hit pose). Frames beyond
/// the loudness are left alone; fewer than two beats skip the bounce.
pub fn express(
    positions: &mut [[f32; 3]],
    fps: f64,
    beats: &[f64],
    loudness: &[f64],
    timbre: &[f64],
    params: &ExpressionParams,
) {
    let joints = h36m::NUM_JOINTS;
    let frames = (positions.len() / joints).min(loudness.len());
    if frames < 2 {
        return;
    }
    let loudness = &loudness[..frames];
    let rank = loudness_rank(loudness, params.loudness_smooth_seconds * fps);
    let accent = accents(loudness, params.accent_decay_seconds * fps);
    let amplitude: Vec<f64> = (0..frames)
        .map(|t| {
            params.quiet_amplitude
                + (1.0 - params.quiet_amplitude) * rank[t]
                + params.accent_gain * accent[t]
        })
        .collect();
    scale_upper_body(
        positions,
        frames,
        &amplitude,
        params.base_smooth_seconds * fps,
    );
    // Hit weights and poses of every frame, in the order they apply.
    let mut hit_at: Vec<Vec<(f64, HitPose)>> = vec![Vec::new(); frames];
    if params.hit_strength > 0.0 {
        let min_gap = (params.hit_min_gap_seconds * fps).round() as usize;
        match params.hit_timing {
            HitTiming::Onset => {
                for hit in hits(loudness, &rank, timbre, params.hit_threshold, min_gap) {
                    for (age, slot) in hit_at.iter_mut().skip(hit.frame).enumerate() {
                        let w = hit_envelope(age);
                        if w == 0.0 {
                            break;
                        }
                        // The latest onset's hit wins where two overlap.
                        *slot = vec![(w * hit.strength, hit.pose)];
                    }
                }
            }
            HitTiming::Beat => {
                // Unbounded: a beat past the last frame still says when the last release ends.
                let beat_frames = music_beat_frames(beats, fps, usize::MAX);
                let found = beat_hits(
                    loudness,
                    &rank,
                    timbre,
                    &beat_frames,
                    params.hit_threshold,
                    min_gap,
                );
                for hit in found {
                    let (prev, next) = neighbour_beats(&beat_frames, hit.frame);
                    for (t, slot) in hit_at.iter_mut().enumerate().take(next).skip(prev) {
                        let w = landing_envelope(t, prev, hit.frame, next);
                        // Where a release meets the next attack, the next pose is turned
                        // to from the last one's, so the arms never jump.
                        if w > 0.0 {
                            slot.push((w * hit.strength, hit.pose));
                        }
                    }
                }
            }
        }
        for (t, slot) in hit_at.iter().enumerate() {
            for (w, pose) in slot {
                strike(
                    &mut positions[t * joints..(t + 1) * joints],
                    *pose,
                    (params.hit_strength * w).min(1.0),
                );
            }
        }
    }
    let phase = if params.bounce_m > 0.0 {
        beat_phase(beats, frames, fps)
    } else {
        None
    };
    for t in 0..frames {
        let mut dip = 0.0;
        if let Some(phase) = &phase {
            let depth =
                params.bounce_m * (params.quiet_bounce + (1.0 - params.quiet_bounce) * rank[t]);
            dip += depth * 0.5 * (1.0 + (std::f64::consts::TAU * phase[t]).cos());
        }
        let hit = hit_at[t].iter().map(|(w, _)| *w).fold(0.0, f64::max);
        dip += params.hit_dip_m * hit;
        bend_knees(&mut positions[t * joints..(t + 1) * joints], dip as f32);
    }
}

/// Turns both arms of one frame towards `pose` by `weight` (0 keeps the frame, 1 is the pose):
/// each upper arm and forearm direction is interpolated towards the pose's direction in the
/// frame's facing (from the hips), keeping bone lengths; the shoulders stay.
fn strike(frame: &mut [[f32; 3]], pose: HitPose, weight: f64) {
    if weight <= 0.0 {
        return;
    }
    let (l, r) = (to64(frame[h36m::LHIP]), to64(frame[h36m::RHIP]));
    // Left of the dancer, level with the floor; forward as in `bend_knees`.
    let side = [l[0] - r[0], 0.0, l[2] - r[2]];
    let n = norm(side);
    if n < 1e-6 {
        return;
    }
    let left = [side[0] / n, 0.0, side[2] / n];
    let forward = [-left[2], 0.0, left[0]];
    let arms = [
        (h36m::LSHOULDER, h36m::LELBOW, h36m::LWRIST, 1.0),
        (h36m::RSHOULDER, h36m::RELBOW, h36m::RWRIST, -1.0),
    ];
    for (shoulder, elbow, wrist, sign) in arms {
        let (upper, fore) = match pose {
            HitPose::ArmsUp => {
                let out = [sign * left[0] * 0.6, 0.8, sign * left[2] * 0.6];
                (out, [sign * left[0] * 0.3, 0.95, sign * left[2] * 0.3])
            }
            HitPose::Punch => {
                let ahead = [
                    forward[0] + sign * left[0] * 0.25,
                    0.0,
                    forward[2] + sign * left[2] * 0.25,
                ];
                (ahead, ahead)
            }
        };
        let s = to64(frame[shoulder]);
        let e = to64(frame[elbow]);
        let w = to64(frame[wrist]);
        let new_e = add(s, turn_towards(sub(e, s), upper, weight));
        let new_w = add(new_e, turn_towards(sub(w, e), fore, weight));
        frame[elbow] = to32(new_e);
        frame[wrist] = to32(new_w);
    }
}

/// `bone` turned towards the direction `target` by `weight`, keeping its length.
fn turn_towards(bone: [f64; 3], target: [f64; 3], weight: f64) -> [f64; 3] {
    let length = norm(bone);
    let tn = norm(target);
    if length < 1e-9 || tn < 1e-9 {
        return bone;
    }
    let a = [bone[0] / length, bone[1] / length, bone[2] / length];
    let b = [target[0] / tn, target[1] / tn, target[2] / tn];
    let mixed = [
        a[0] + weight * (b[0] - a[0]),
        a[1] + weight * (b[1] - a[1]),
        a[2] + weight * (b[2] - a[2]),
    ];
    let m = norm(mixed);
    // Exactly opposite directions mix to nothing halfway; keep the bone there.
    if m < 1e-6 {
        return bone;
    }
    [
        length * mixed[0] / m,
        length * mixed[1] / m,
        length * mixed[2] / m,
    ]
}

/// Interpolates every upper-body bone between its smoothed and captured direction by the
/// frame's amplitude, keeping its length, and rebuilds the joints from the root outwards.
fn scale_upper_body(positions: &mut [[f32; 3]], frames: usize, amplitude: &[f64], sigma: f64) {
    let joints = h36m::NUM_JOINTS;
    // The captured bone vectors, read before any joint moves.
    let bone = |p: &[[f32; 3]], t: usize, j: usize, parent: usize| -> [f64; 3] {
        let (a, b) = (p[t * joints + parent], p[t * joints + j]);
        [
            f64::from(b[0] - a[0]),
            f64::from(b[1] - a[1]),
            f64::from(b[2] - a[2]),
        ]
    };
    let mut captured: Vec<Vec<[f64; 3]>> = Vec::with_capacity(UPPER.len());
    let mut base: Vec<Vec<[f64; 3]>> = Vec::with_capacity(UPPER.len());
    for &j in &UPPER {
        let parent = h36m::PARENTS[j].unwrap_or(h36m::HIP);
        let v: Vec<[f64; 3]> = (0..frames).map(|t| bone(positions, t, j, parent)).collect();
        let mut smooth = vec![[0.0; 3]; frames];
        for axis in 0..3 {
            let x: Vec<f64> = v.iter().map(|b| b[axis]).collect();
            let s = gaussian_smooth(&x, sigma, GaussianKernel::Scipy { truncate: 4.0 });
            for (out, value) in smooth.iter_mut().zip(s) {
                out[axis] = value;
            }
        }
        captured.push(v);
        base.push(smooth);
    }
    for t in 0..frames {
        let a = amplitude[t];
        for (k, &j) in UPPER.iter().enumerate() {
            let parent = h36m::PARENTS[j].unwrap_or(h36m::HIP);
            let (c, b) = (captured[k][t], base[k][t]);
            let length = norm(c);
            let mixed = [
                b[0] + a * (c[0] - b[0]),
                b[1] + a * (c[1] - b[1]),
                b[2] + a * (c[2] - b[2]),
            ];
            let n = norm(mixed);
            // A bone whose average direction cancels out (a full turn within the smoothing
            // window) keeps its captured direction.
            let dir = if n > 1e-6 * length.max(1e-9) {
                [mixed[0] / n, mixed[1] / n, mixed[2] / n]
            } else if length > 0.0 {
                [c[0] / length, c[1] / length, c[2] / length]
            } else {
                continue;
            };
            let p = positions[t * joints + parent];
            positions[t * joints + j] = [
                p[0] + (length * dir[0]) as f32,
                p[1] + (length * dir[1]) as f32,
                p[2] + (length * dir[2]) as f32,
            ];
        }
    }
}

/// Lowers the pelvis and everything above it by `dip` metres in one frame and bends each knee
/// so the ankles stay where they were (the analytic two-bone solution in the plane of hip,
/// ankle and the captured knee).
fn bend_knees(frame: &mut [[f32; 3]], dip: f32) {
    if dip <= 0.0 {
        return;
    }
    let legs = [
        (h36m::RHIP, h36m::RKNEE, h36m::RANKLE),
        (h36m::LHIP, h36m::LKNEE, h36m::LANKLE),
    ];
    let lower_leg: Vec<usize> = legs.iter().flat_map(|&(_, k, a)| [k, a]).collect();
    let old = frame.to_vec();
    for (j, p) in frame.iter_mut().enumerate() {
        if !lower_leg.contains(&j) {
            p[1] -= dip;
        }
    }
    for (hip, knee, ankle) in legs {
        let h = to64(frame[hip]);
        let a = to64(old[ankle]);
        let k0 = to64(old[knee]);
        let l1 = norm(sub(to64(old[knee]), to64(old[hip])));
        let l2 = norm(sub(a, k0));
        let d = sub(a, h);
        let dist = norm(d);
        if dist < 1e-9 || l1 < 1e-9 || l2 < 1e-9 {
            continue;
        }
        let u = [d[0] / dist, d[1] / dist, d[2] / dist];
        let reach = dist.clamp((l1 - l2).abs() + 1e-6, l1 + l2 - 1e-6);
        let along = (l1 * l1 - l2 * l2 + reach * reach) / (2.0 * reach);
        let out = (l1 * l1 - along * along).max(0.0).sqrt();
        // The knee bends the way it did: the captured knee's offset across the hip-ankle line;
        // a straight leg bends forward, where the pelvis faces ((lhip - rhip) x up).
        let rel = sub(k0, h);
        let mut v = across(rel, u);
        if norm(v) < 0.01 {
            let (l, r) = (old[h36m::LHIP], old[h36m::RHIP]);
            let forward = [f64::from(r[2] - l[2]), 0.0, f64::from(l[0] - r[0])];
            v = across(forward, u);
        }
        let nv = norm(v);
        if nv < 1e-9 {
            continue;
        }
        v = [v[0] / nv, v[1] / nv, v[2] / nv];
        let new_knee = [
            h[0] + along * u[0] + out * v[0],
            h[1] + along * u[1] + out * v[1],
            h[2] + along * u[2] + out * v[2],
        ];
        let new_ankle = [
            h[0] + reach * u[0],
            h[1] + reach * u[1],
            h[2] + reach * u[2],
        ];
        frame[knee] = to32(new_knee);
        frame[ankle] = to32(new_ankle);
    }
}

/// The part of `a` perpendicular to the unit vector `u`.
fn across(a: [f64; 3], u: [f64; 3]) -> [f64; 3] {
    let k = dot(a, u);
    [a[0] - k * u[0], a[1] - k * u[1], a[2] - k * u[2]]
}

fn to64(p: [f32; 3]) -> [f64; 3] {
    [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
}

fn to32(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::swing;

    const FPS: f64 = 24.0;

    fn bone_length(frame: &[[f32; 3]], j: usize) -> f64 {
        let parent = h36m::PARENTS[j].unwrap_or(h36m::HIP);
        norm(sub(to64(frame[j]), to64(frame[parent])))
    }

    fn wrist_speed(positions: &[[f32; 3]], frames: std::ops::Range<usize>) -> f64 {
        let j = h36m::NUM_JOINTS;
        let n = frames.len() as f64;
        frames
            .map(|t| {
                norm(sub(
                    to64(positions[(t + 1) * j + h36m::LWRIST]),
                    to64(positions[t * j + h36m::LWRIST]),
                ))
            })
            .sum::<f64>()
            / n
    }

    /// A 20 s swing whose music is quiet for 10 s, then loud: the quiet half's swing shrinks
    /// more than the loud half's, and no bone changes length.
    #[test]
    fn quiet_music_shrinks_the_upper_body_and_keeps_bones() {
        let motion = swing(FPS, 20.0, 1.0);
        let captured = motion.positions().to_vec();
        let frames = captured.len() / h36m::NUM_JOINTS;
        let loudness: Vec<f64> = (0..frames)
            .map(|t| if t < frames / 2 { -30.0 } else { -10.0 })
            .collect();
        let params = ExpressionParams {
            bounce_m: 0.0,
            accent_gain: 0.0,
            hit_strength: 0.0,
            ..ExpressionParams::default()
        };
        let mut p = captured.clone();
        express(&mut p, FPS, &[], &loudness, &loudness, &params);
        let quiet = 24..200;
        let loud = 280..456;
        let before = wrist_speed(&captured, quiet.clone()) / wrist_speed(&captured, loud.clone());
        let after = wrist_speed(&p, quiet) / wrist_speed(&p, loud);
        assert!(
            (before - 1.0).abs() < 0.05,
            "the captured swing is even: {before}"
        );
        // Amplitude follows the loudness *rank*: the quiet half spans ranks 0-0.5 (amplitude
        // 0.35-0.67), the loud half 0.5-1 (0.67-1).
        assert!(
            after < 0.85,
            "quiet/loud wrist speed after expression: {after}"
        );
        for t in 0..frames {
            let (a, b) = (&captured[t * 17..(t + 1) * 17], &p[t * 17..(t + 1) * 17]);
            for j in 1..17 {
                let (la, lb) = (bone_length(a, j), bone_length(b, j));
                assert!((la - lb).abs() < 1e-4, "frame {t} joint {j}: {la} -> {lb}");
            }
            for j in [h36m::HIP, h36m::RANKLE, h36m::LANKLE, h36m::RKNEE] {
                assert_eq!(
                    a[j], b[j],
                    "legs and root are not scaled (frame {t}, joint {j})"
                );
            }
        }
    }

    /// With beats every half second the pelvis is lowest on the beat, the ankles do not move
    /// and the legs keep their length (the knees bend forward).
    #[test]
    fn the_pelvis_dips_on_the_beat_with_the_feet_planted() {
        let motion = swing(FPS, 10.0, 0.0);
        let captured = motion.positions().to_vec();
        let frames = captured.len() / 17;
        let beats: Vec<f64> = (0..20).map(|k| 0.25 + 0.5 * f64::from(k)).collect();
        let loudness = vec![-20.0; frames];
        let params = ExpressionParams {
            quiet_amplitude: 1.0,
            accent_gain: 0.0,
            ..ExpressionParams::default()
        };
        let mut p = captured.clone();
        express(&mut p, FPS, &beats, &loudness, &loudness, &params);
        let height: Vec<f32> = (0..frames).map(|t| p[t * 17][1]).collect();
        let lows = choreo_motion::signal::local_minima(
            &height.iter().map(|&h| f64::from(h)).collect::<Vec<_>>(),
            choreo_motion::signal::MinimumRule::Strict { order: 2 },
        );
        assert!(lows.len() >= 15, "{} pelvis lows", lows.len());
        for low in lows {
            let t = low as f64 / FPS;
            let off = beats
                .iter()
                .map(|b| (b - t).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(
                off <= 0.5 / FPS + 1e-9,
                "pelvis low at {t} s is {off} s from a beat"
            );
        }
        let dip = captured[0][1] - height.iter().copied().fold(f32::INFINITY, f32::min);
        assert!(dip > 0.005 && dip <= 0.0501, "deepest dip {dip} m");
        for t in 0..frames {
            let (a, b) = (&captured[t * 17..(t + 1) * 17], &p[t * 17..(t + 1) * 17]);
            for j in [h36m::RANKLE, h36m::LANKLE] {
                for axis in 0..3 {
                    assert!(
                        (a[j][axis] - b[j][axis]).abs() < 1e-5,
                        "ankle {j} moved at frame {t}"
                    );
                }
            }
            for j in [h36m::RKNEE, h36m::RANKLE, h36m::LKNEE, h36m::LANKLE] {
                assert!((bone_length(a, j) - bone_length(b, j)).abs() < 1e-4);
            }
            // Forward is +z for the rest pose: a bent knee moves forward, never backward.
            assert!(b[h36m::RKNEE][2] >= a[h36m::RKNEE][2] - 1e-6);
        }
    }

    /// A sudden rise of the loudness is a hit: within two frames the arms reach most of the
    /// pose its brightness picks and the pelvis drops, bones keep their length, and 16 frames
    /// later the frame is as before. A steady song has no hits.
    #[test]
    fn an_onset_snaps_the_arms_to_the_pose_its_brightness_picks() {
        let motion = swing(FPS, 6.0, 0.0);
        let captured = motion.positions().to_vec();
        let frames = captured.len() / 17;
        let loudness: Vec<f64> = (0..frames)
            .map(|t| if !(48..96).contains(&t) { -30.0 } else { -10.0 })
            .collect();
        let dark = vec![-1.0; frames];
        let bright: Vec<f64> = (0..frames)
            .map(|t| if t == 48 { 1.0 } else { 0.0 })
            .collect();
        let params = ExpressionParams {
            quiet_amplitude: 1.0,
            accent_gain: 0.0,
            bounce_m: 0.0,
            hit_strength: HITS_STRENGTH,
            ..ExpressionParams::default()
        };
        let found = hits(&loudness, &vec![1.0; frames], &bright, 0.5, 12);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!((found[0].frame, found[0].pose), (48, HitPose::ArmsUp));
        assert!(hits(&vec![-20.0; frames], &vec![1.0; frames], &dark, 0.5, 12).is_empty());
        for (timbre, pose) in [(&bright, HitPose::ArmsUp), (&dark, HitPose::Punch)] {
            let mut p = captured.clone();
            express(&mut p, FPS, &[], &loudness, timbre, &params);
            let at = |t: usize, j: usize| to64(p[t * 17 + j]);
            let before = |t: usize, j: usize| to64(captured[t * 17 + j]);
            assert_eq!(
                p[..48 * 17],
                captured[..48 * 17],
                "nothing moves before the onset"
            );
            let forearm = sub(at(49, h36m::LWRIST), at(49, h36m::LELBOW));
            let up = forearm[1] / norm(forearm);
            match pose {
                HitPose::ArmsUp => assert!(up > 0.6, "forearm up {up}"),
                // The rest pose faces +z: a punch points the forearm there.
                HitPose::Punch => assert!(forearm[2] / norm(forearm) > 0.6, "{forearm:?}"),
            }
            assert!(
                at(49, h36m::HIP)[1] < before(49, h36m::HIP)[1] - 0.03,
                "pelvis drops"
            );
            for t in 0..frames {
                let (a, b) = (&captured[t * 17..(t + 1) * 17], &p[t * 17..(t + 1) * 17]);
                for j in 1..17 {
                    assert!((bone_length(a, j) - bone_length(b, j)).abs() < 1e-4);
                }
            }
            assert_eq!(p[65 * 17..96 * 17], captured[65 * 17..96 * 17], "released");
        }
    }

    /// An onset on a beat (or a frame beside it) is a landing hit: the arms start moving five
    /// frames before the beat, arrive at the pose on the frame before it and hold it on the
    /// beat, and are back as captured on the frame before the next beat. An onset between beats is no
    /// hit, and where one hit's release meets the next one's attack the arms turn from pose to
    /// pose without a jump.
    #[test]
    fn an_accented_beat_lands_the_pose_on_the_beat() {
        let motion = swing(FPS, 6.0, 0.0);
        let captured = motion.positions().to_vec();
        let frames = captured.len() / 17;
        let beats: Vec<f64> = (0..12).map(|k| f64::from(k) * 0.5).collect();
        // Onsets one frame after the beat at frame 48 and between the beats at 72 and 84.
        let loudness: Vec<f64> = (0..frames)
            .map(|t| match t {
                49..=60 => -10.0,
                78..=90 => -12.0,
                _ => -30.0,
            })
            .collect();
        let bright: Vec<f64> = (0..frames)
            .map(|t| if (47..=50).contains(&t) { 1.0 } else { 0.0 })
            .collect();
        let beat_frames: Vec<usize> = (0..12).map(|k| k * 12).collect();
        let found = beat_hits(
            &loudness,
            &vec![1.0; frames],
            &bright,
            &beat_frames,
            0.5,
            12,
        );
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].frame, 48);
        let params = ExpressionParams {
            quiet_amplitude: 1.0,
            accent_gain: 0.0,
            bounce_m: 0.0,
            hit_strength: 1.0,
            hit_timing: HitTiming::Beat,
            ..ExpressionParams::default()
        };
        let mut p = captured.clone();
        express(&mut p, FPS, &beats, &loudness, &bright, &params);
        let at = |t: usize, j: usize| to64(p[t * 17 + j]);
        assert_eq!(p[..44 * 17], captured[..44 * 17], "still until the attack");
        let forearm = sub(at(48, h36m::LWRIST), at(48, h36m::LELBOW));
        assert!(forearm[1] / norm(forearm) > 0.9, "on the pose: {forearm:?}");
        // Speed into frame t, as BAS reads it.
        let speed = |t: usize| norm(sub(at(t, h36m::LWRIST), at(t - 1, h36m::LWRIST)));
        assert!(speed(45) > 0.05, "snapping: {}", speed(45));
        assert!(speed(48) < 1e-6, "held on the beat: {}", speed(48));
        assert!(
            speed(47) < speed(45) / 2.0 && speed(49) < speed(54) / 4.0,
            "easing in and out: {} {} {} {}",
            speed(45),
            speed(47),
            speed(49),
            speed(54)
        );
        assert_eq!(
            p[59 * 17..],
            captured[59 * 17..],
            "released, no hit off the beat"
        );
        for t in 0..frames {
            let (a, b) = (&captured[t * 17..(t + 1) * 17], &p[t * 17..(t + 1) * 17]);
            for j in 1..17 {
                assert!((bone_length(a, j) - bone_length(b, j)).abs() < 1e-4);
            }
        }

        // Two accented beats 12 frames apart, bright then dark: the second snap starts while
        // the first pose is released, without a jump.
        let loudness: Vec<f64> = (0..frames)
            .map(|t| match t {
                48..=59 => -10.0,
                60..=70 => 10.0,
                _ => -30.0,
            })
            .collect();
        let timbre: Vec<f64> = (0..frames)
            .map(|t| if t < 55 { 1.0 } else { -1.0 })
            .collect();
        let found = beat_hits(
            &loudness,
            &vec![1.0; frames],
            &timbre,
            &beat_frames,
            0.5,
            12,
        );
        let poses: Vec<(usize, HitPose)> = found.iter().map(|h| (h.frame, h.pose)).collect();
        assert_eq!(poses, [(48, HitPose::ArmsUp), (60, HitPose::Punch)]);
        let mut p = captured.clone();
        express(&mut p, FPS, &beats, &loudness, &timbre, &params);
        let at = |t: usize, j: usize| to64(p[t * 17 + j]);
        let forearm = sub(at(60, h36m::LWRIST), at(60, h36m::LELBOW));
        assert!(
            forearm[2] / norm(forearm) > 0.9,
            "punch on its beat: {forearm:?}"
        );
        let speed = |t: usize| norm(sub(at(t, h36m::LWRIST), at(t - 1, h36m::LWRIST)));
        let change = norm(sub(at(60, h36m::LWRIST), at(48, h36m::LWRIST)));
        let largest = (37..72).map(speed).fold(0.0, f64::max);
        // The attack's smoothstep moves 0.344 of the way in its fastest frame, the release
        // adds a little; a jump would move most of the way at once.
        assert!(
            largest < 0.45 * change,
            "largest wrist step {largest} m of a {change} m pose change"
        );
        assert!(speed(60) < 1e-6, "held on the second beat");
    }

    /// Accents follow rises of the loudness and decay; a flat song has none.
    #[test]
    fn accents_mark_loudness_rises() {
        let mut loudness = vec![-20.0; 100];
        for l in loudness.iter_mut().skip(50) {
            *l = -5.0;
        }
        let a = accents(&loudness, 3.0);
        assert_eq!(a[49], 0.0);
        assert!((a[50] - 1.0).abs() < 1e-12);
        assert!(a[53] < a[51] && a[53] > 0.0);
        assert!(accents(&vec![-20.0; 100], 3.0).iter().all(|&x| x == 0.0));
    }

    #[test]
    fn beat_phase_is_zero_on_beats_and_extends_past_them() {
        let phase = beat_phase(&[1.0, 2.0, 3.0], 96, FPS).unwrap();
        assert!(phase[24].abs() < 1e-9 && phase[48].abs() < 1e-9);
        assert!((phase[36] - 0.5).abs() < 1e-9);
        assert!(
            (phase[12] - 0.5).abs() < 1e-9,
            "before the first beat: {}",
            phase[12]
        );
        assert!(
            (phase[84] - 0.5).abs() < 1e-9,
            "after the last beat: {}",
            phase[84]
        );
        assert!(beat_phase(&[1.0], 96, FPS).is_none());
    }
}
