//! How much a corpus's music says about its dance: the ceiling a music-driven model can reach.
//!
//! Measured before any training, on the corpus alone:
//! - **energy following** per window, the evaluation's metric
//!   ([`choreo_eval::music_following::energy_following`]: Pearson r of the dance's joint-speed
//!   and the music's loudness envelopes, loudness = MFCC 0), with the window's own music and
//!   with the music of its [`shuffled partner`](shuffled_partner) in the same split;
//! - **groove alignment** per window (pelvis lows on the beat), with its own beats and its
//!   partner's; and **structure following** (where the music repeats, the moves repeat), with
//!   its own music and its partner's;
//! - **a held-out classifier** from bar-level music features (loudness, its change since the
//!   previous bar, the broad timbre MFCC 1-2, all relative to the window; beat interval) to the energy
//!   class the choreography chose
//!   for that bar (the tercile of its mean joint speed among its window's bars): a
//!   nearest-centroid classifier on standardised features, trained on the training split's
//!   bars and scored on the held-out split's. Chance is the held-out share of its most common
//!   class. A corpus whose moves ignore the music scores chance here, whatever the model;
//! - **a style probe**: the same kind of classifier from a window's broad timbre (MFCC 1-2
//!   over the window) and beat interval to the style (move pool) its song was danced in, on
//!   held-out songs: chance when pools are dealt out at random, high when the music picks them;
//! - **a next-frame probe** ([`crate::next_frame_probe`]): the nats per coordinate that the music
//!   adds to a linear prediction of the next frame from the pose history, the data-side
//!   reference for a model's music gain.

use std::fmt;

use choreo_eval::music_following::{energy_following_of, groove_alignment, speed_envelope};
use choreo_eval::shuffled_partner;
use choreo_eval::structure_following::structure_following;

use crate::next_frame_probe::{self, NextFrameProbe};
use crate::speed_minima::mean_speed;
use crate::{Corpus, DataError, Split, Window};

/// Music beats per bar of the classifier's examples.
const BEATS_PER_BAR: usize = 4;
/// MFCCs a bar's features hold: 0 (loudness) and 1-2 (broad spectral shape). More timbre
/// dimensions only add noise to a nearest-centroid classifier on a few hundred bars.
const FEATURE_MFCCS: usize = 3;

/// Energy following of one split: mean r with the windows' own music and with their
/// partners' music.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Following {
    /// Windows measured.
    pub windows: usize,
    /// Mean Pearson r with each window's own music.
    pub own: f64,
    /// Mean Pearson r with the shuffled partner's music.
    pub shuffled: f64,
    /// Mean groove alignment ([`choreo_eval::music_following::groove_alignment`]: pelvis
    /// lows on the beat) with the window's own beats and with its partner's.
    pub groove_own: f64,
    pub groove_shuffled: f64,
    /// Mean structure following ([`choreo_eval::structure_following`]: repeated music,
    /// repeated moves) with the window's own music and with its partner's.
    pub structure_own: f64,
    pub structure_shuffled: f64,
}

/// The held-out classifier's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarClassifier {
    /// Training bars.
    pub train_bars: usize,
    /// Held-out bars scored.
    pub test_bars: usize,
    /// Share of held-out bars whose energy class was predicted.
    pub accuracy: f64,
    /// Share of the held-out split's most common class (the accuracy of always guessing it).
    pub chance: f64,
}

/// The style probe's result: does a song's music tell which move pool it was danced in?
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StyleProbe {
    /// Style labels in the training split.
    pub styles: usize,
    pub train_windows: usize,
    pub test_windows: usize,
    /// Share of held-out windows whose style was predicted.
    pub accuracy: f64,
    /// Share of the held-out split's most common style.
    pub chance: f64,
}

/// [`ceiling`]'s report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ceiling {
    /// Energy following on the training split.
    pub train: Following,
    /// Energy following on the held-out split.
    pub test: Following,
    /// Music -> energy class on held-out songs; None with too few bars.
    pub classifier: Option<BarClassifier>,
    /// Music -> style on held-out songs; None with fewer than two styles or too few windows.
    pub styles: Option<StyleProbe>,
    /// What the music adds to a linear next-frame prediction on held-out songs; None without
    /// frames to fit or score.
    pub next_frame: Option<NextFrameProbe>,
}

/// Measures `corpus` (see the module docs).
pub fn ceiling(corpus: &Corpus) -> Result<Ceiling, DataError> {
    let train: Vec<&Window> = corpus.windows(Split::Train).collect();
    let test: Vec<&Window> = corpus.windows(Split::Test).collect();
    Ok(Ceiling {
        train: following(&train)?,
        test: following(&test)?,
        classifier: classify(&train, &test)?,
        styles: classify_styles(&train, &test),
        next_frame: next_frame_probe::probe(&train, &test)?,
    })
}

fn following(windows: &[&Window]) -> Result<Following, DataError> {
    let n = windows.len();
    if n == 0 {
        return Ok(Following {
            windows: 0,
            own: 0.0,
            shuffled: 0.0,
            groove_own: 0.0,
            groove_shuffled: 0.0,
            structure_own: 0.0,
            structure_shuffled: 0.0,
        });
    }
    let fps = crate::corpus::FPS;
    let invalid = |i: usize| {
        move |source| DataError::Metric {
            window: i,
            song: windows[i].song.clone(),
            source,
        }
    };
    let motions: Vec<choreo_motion::Motion> = windows
        .iter()
        .map(|w| w.motion())
        .collect::<Result<_, DataError>>()?;
    let (mut own, mut shuffled) = (0.0, 0.0);
    let (mut groove_own, mut groove_shuffled) = (0.0, 0.0);
    let (mut structure_own, mut structure_shuffled) = (0.0, 0.0);
    for (i, motion) in motions.iter().enumerate() {
        let speed = speed_envelope(motion);
        own += energy_following_of(&speed, &windows[i].loudness(), fps).map_err(invalid(i))?;
        let partner = windows[shuffled_partner(i, n)];
        shuffled += energy_following_of(&speed, &partner.loudness(), fps).map_err(invalid(i))?;
        groove_own += groove_alignment(motion, &windows[i].beat_times()).map_err(invalid(i))?;
        groove_shuffled += groove_alignment(motion, &partner.beat_times()).map_err(invalid(i))?;
        // The bars are the dance's own (its moves were placed on them); the partner's music
        // fills them.
        let bars = windows[i].beat_frames();
        structure_own +=
            structure_following(motion, &bars, &windows[i].mfcc).map_err(invalid(i))?;
        structure_shuffled +=
            structure_following(motion, &bars, &partner.mfcc).map_err(invalid(i))?;
    }
    let n_f = n as f64;
    Ok(Following {
        windows: n,
        own: own / n_f,
        shuffled: shuffled / n_f,
        groove_own: groove_own / n_f,
        groove_shuffled: groove_shuffled / n_f,
        structure_own: structure_own / n_f,
        structure_shuffled: structure_shuffled / n_f,
    })
}

/// One bar: music features and the tercile (0 slow, 1, 2 fast) of the dance's mean joint
/// speed among the bars of its window.
struct Bar {
    features: Vec<f64>,
    class: usize,
}

/// Bars of `BEATS_PER_BAR` beats of every window. A song's loudness level says nothing about
/// the energy of its moves (a quiet song still has its loud parts); what matters is where a
/// bar stands within its song, so loudness and timbre are standardised within the window.
fn bars(windows: &[&Window]) -> Result<Vec<Bar>, DataError> {
    let mut out = Vec::new();
    for w in windows {
        let speed = mean_speed(&w.motion()?);
        let beats = w.beat_frames();
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for bar in beats.windows(BEATS_PER_BAR + 1).step_by(BEATS_PER_BAR) {
            let (a, b) = (bar[0], bar[BEATS_PER_BAR]);
            let frames = (b - a) as f64;
            let mean_of =
                |k: usize| w.mfcc[a..b].iter().map(|m| f64::from(m[k])).sum::<f64>() / frames;
            let mut features: Vec<f64> = (0..FEATURE_MFCCS).map(mean_of).collect();
            features.push(frames / BEATS_PER_BAR as f64);
            rows.push((features, speed[a..b].iter().sum::<f64>() / frames));
        }
        if rows.len() < 2 {
            continue;
        }
        // Standardise the MFCCs over the window's bars; the beat interval stays absolute.
        for k in 0..FEATURE_MFCCS {
            let n = rows.len() as f64;
            let mean = rows.iter().map(|r| r.0[k]).sum::<f64>() / n;
            let sd = (rows.iter().map(|r| (r.0[k] - mean).powi(2)).sum::<f64>() / n).sqrt();
            for r in &mut rows {
                r.0[k] = (r.0[k] - mean) / sd.max(1e-9);
            }
        }
        // Like the loudness, the energy is ranked within its window: the choreography matches
        // ranks, and a style pool's overall speed is not the music's doing.
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_by(|&i, &j| rows[i].1.total_cmp(&rows[j].1));
        let mut class = vec![0; rows.len()];
        for (rank, &i) in order.iter().enumerate() {
            class[i] = rank * 3 / rows.len();
        }
        let mut previous = None;
        for ((mut features, _), class) in rows.into_iter().zip(class) {
            let loud = features[0];
            features.insert(1, loud - previous.unwrap_or(loud));
            previous = Some(loud);
            out.push(Bar { features, class });
        }
    }
    Ok(out)
}

fn classify(train: &[&Window], test: &[&Window]) -> Result<Option<BarClassifier>, DataError> {
    const CLASSES: usize = 3;
    let examples = |bars: Vec<Bar>| -> Vec<(Vec<f64>, usize)> {
        bars.into_iter().map(|b| (b.features, b.class)).collect()
    };
    let (train, test) = (examples(bars(train)?), examples(bars(test)?));
    if train.len() < 3 * CLASSES {
        return Ok(None);
    }
    Ok(
        nearest_centroid(&train, &test, CLASSES).map(|(accuracy, chance)| BarClassifier {
            train_bars: train.len(),
            test_bars: test.len(),
            accuracy,
            chance,
        }),
    )
}

/// Window-level music features for the style probe: the broad timbre (MFCC 1-2, absolute: a
/// song's sound, not where a bar stands in it) and the log beat interval.
fn style_features(w: &Window) -> Option<Vec<f64>> {
    let n = w.mfcc.len();
    let beats = w.beat_frames();
    if n == 0 || beats.len() < 2 {
        return None;
    }
    let mean = |k: usize| w.mfcc.iter().map(|m| f64::from(m[k])).sum::<f64>() / n as f64;
    let interval = (beats[beats.len() - 1] - beats[0]) as f64 / (beats.len() - 1) as f64;
    Some(vec![mean(1), mean(2), interval.ln()])
}

/// Music -> style (move pool) on held-out songs, by a nearest-centroid classifier on
/// [`style_features`] trained on the training windows.
fn classify_styles(train: &[&Window], test: &[&Window]) -> Option<StyleProbe> {
    let styles: Vec<&str> = train
        .iter()
        .map(|w| w.style.as_str())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let examples = |ws: &[&Window]| -> Vec<(Vec<f64>, usize)> {
        ws.iter()
            .filter_map(|w| {
                let class = styles.iter().position(|s| *s == w.style)?;
                Some((style_features(w)?, class))
            })
            .collect()
    };
    let (train_x, test_x) = (examples(train), examples(test));
    if styles.len() < 2 || train_x.len() < 3 * styles.len() {
        return None;
    }
    let (accuracy, chance) = nearest_centroid(&train_x, &test_x, styles.len())?;
    Some(StyleProbe {
        styles: styles.len(),
        train_windows: train_x.len(),
        test_windows: test_x.len(),
        accuracy,
        chance,
    })
}

/// Accuracy and chance (the held-out share of its most common class) of a nearest-centroid
/// classifier on features standardised over `train`; `None` without held-out examples.
fn nearest_centroid(
    train: &[(Vec<f64>, usize)],
    test: &[(Vec<f64>, usize)],
    classes: usize,
) -> Option<(f64, f64)> {
    let dims = train.first()?.0.len();
    if test.is_empty() {
        return None;
    }
    let mut mean = vec![0.0; dims];
    let mut sd = vec![0.0; dims];
    for (f, _) in train {
        for (m, v) in mean.iter_mut().zip(f) {
            *m += v / train.len() as f64;
        }
    }
    for (f, _) in train {
        for ((s, v), m) in sd.iter_mut().zip(f).zip(&mean) {
            *s += (v - m) * (v - m) / train.len() as f64;
        }
    }
    let z = |f: &[f64]| -> Vec<f64> {
        f.iter()
            .zip(&mean)
            .zip(&sd)
            .map(|((v, m), s)| (v - m) / s.sqrt().max(1e-9))
            .collect()
    };
    let mut centroids = vec![vec![0.0; dims]; classes];
    let mut counts = vec![0usize; classes];
    for (f, c) in train {
        counts[*c] += 1;
        for (o, v) in centroids[*c].iter_mut().zip(z(f)) {
            *o += v;
        }
    }
    for (c, n) in centroids.iter_mut().zip(&counts) {
        c.iter_mut().for_each(|v| *v /= (*n).max(1) as f64);
    }
    let mut correct = 0usize;
    let mut test_counts = vec![0usize; classes];
    for (f, truth) in test {
        let x = z(f);
        let dist = |c: &Vec<f64>| {
            c.iter()
                .zip(&x)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        };
        let predicted = (0..classes)
            .filter(|&i| counts[i] > 0)
            .min_by(|&i, &j| dist(&centroids[i]).total_cmp(&dist(&centroids[j])))
            .unwrap_or(0);
        test_counts[*truth] += 1;
        correct += usize::from(predicted == *truth);
    }
    let most = test_counts.iter().copied().max().unwrap_or(0);
    Some((
        correct as f64 / test.len() as f64,
        most as f64 / test.len() as f64,
    ))
}

impl fmt::Display for Ceiling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, s) in [("train", &self.train), ("held-out", &self.test)] {
            writeln!(
                f,
                "energy following, {name} ({} windows): r = {:.3} with own music, {:.3} with shuffled music (gap {:.3})",
                s.windows,
                s.own,
                s.shuffled,
                s.own - s.shuffled
            )?;
            writeln!(
                f,
                "groove alignment, {name}: {:.3} with own beats, {:.3} with shuffled beats (gap {:.3})",
                s.groove_own,
                s.groove_shuffled,
                s.groove_own - s.groove_shuffled
            )?;
            writeln!(
                f,
                "structure following, {name}: {:.3} with own music, {:.3} with shuffled music (gap {:.3})",
                s.structure_own,
                s.structure_shuffled,
                s.structure_own - s.structure_shuffled
            )?;
        }
        match &self.classifier {
            Some(c) => writeln!(
                f,
                "bar music -> energy class, held-out songs: accuracy {:.3} vs chance {:.3} ({} training bars, {} held-out bars)",
                c.accuracy, c.chance, c.train_bars, c.test_bars
            )?,
            None => writeln!(f, "bar classifier: too few bars")?,
        }
        match &self.styles {
            Some(c) => writeln!(
                f,
                "window music -> style ({} styles), held-out songs: accuracy {:.3} vs chance {:.3} ({} training windows, {} held-out windows)",
                c.styles, c.accuracy, c.chance, c.train_windows, c.test_windows
            )?,
            None => writeln!(f, "style probe: fewer than two styles or too few windows")?,
        }
        match &self.next_frame {
            Some(p) => writeln!(
                f,
                "next-frame probe, held-out songs: its own music adds {:.4} nats per coordinate ({:.4} vertical) to a linear prediction from the last {} poses over another song's music, {:.1} % of the residual variance ({} frames)",
                p.gain,
                p.vertical_gain,
                next_frame_probe::HISTORY + 1,
                100.0 * p.variance_explained,
                p.frames
            ),
            None => writeln!(f, "next-frame probe: too few frames"),
        }
    }
}
