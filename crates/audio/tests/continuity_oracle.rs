//! The continuity scores (CMLc, CMLt, AMLc, AMLt) equal `mir_eval.beat.continuity` on varied
//! beat lists: jitter, tempo drift, off-beat, double and half tempo, missing and extra beats, a
//! tempo change half-way, and the degenerate lists mir_eval special-cases.

use choreo_audio::beat_continuity::{PERIOD_THRESHOLD, PHASE_THRESHOLD, continuity};

/// One comparison: beat lists (s, sorted, as mir_eval requires) and thresholds.
struct Case {
    what: &'static str,
    reference: Vec<f64>,
    estimated: Vec<f64>,
    phase: f64,
    period: f64,
}

/// Deterministic uniform numbers in [0, 1) (the LCG of `pipeline.rs`).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-a, a).
    fn jitter(&mut self, a: f64) -> f64 {
        (self.next() - 0.5) * 2.0 * a
    }
}

fn random_cases() -> Vec<Case> {
    let mut rng = Rng(20240917);
    let mut cases = Vec::new();
    for k in 0..24 {
        let n = 30 + (rng.next() * 170.0) as usize;
        let period = 0.3 + 0.5 * rng.next();
        let start = 0.5 + 3.0 * rng.next();
        // Hand annotations are not perfectly regular either.
        let reference: Vec<f64> = (0..n)
            .map(|i| start + i as f64 * period + rng.jitter(0.005))
            .collect();
        let jitter = [0.02, 0.05, 0.1, 0.15][k % 4] * period;
        let on = |rng: &mut Rng, beats: &[f64]| -> Vec<f64> {
            beats.iter().map(|t| t + rng.jitter(jitter)).collect()
        };
        let midpoints: Vec<f64> = reference.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        let (what, mut reference, mut estimated) = match k % 12 {
            0 => ("jittered", reference.clone(), on(&mut rng, &reference)),
            1 => {
                // The tracker's tempo drifts 10 % slow over the song.
                let est = (0..n)
                    .map(|i| {
                        let x = i as f64;
                        start + period * (x + 0.1 * x * x / (2.0 * n as f64)) + rng.jitter(jitter)
                    })
                    .collect();
                ("tempo drift", reference, est)
            }
            2 => ("off-beat", reference.clone(), on(&mut rng, &midpoints)),
            3 => {
                let mut double = reference.clone();
                double.extend(&midpoints);
                double.sort_by(f64::total_cmp);
                ("double tempo", reference, on(&mut rng, &double))
            }
            4 => {
                let half: Vec<f64> = reference.iter().step_by(2).copied().collect();
                ("half tempo, odd beats", reference, on(&mut rng, &half))
            }
            5 => {
                let half: Vec<f64> = reference.iter().skip(1).step_by(2).copied().collect();
                ("half tempo, even beats", reference, on(&mut rng, &half))
            }
            6 => {
                let kept: Vec<f64> = reference
                    .iter()
                    .copied()
                    .filter(|_| rng.next() > 0.15)
                    .collect();
                ("missing beats", reference, on(&mut rng, &kept))
            }
            7 => {
                let mut est = on(&mut rng, &reference);
                let span = n as f64 * period;
                est.extend((0..n / 6).map(|_| start + rng.next() * span));
                ("extra beats", reference, est)
            }
            8 => {
                // The song speeds up by a quarter half-way; the tracker keeps the first tempo.
                let half = n / 2;
                let changed: Vec<f64> = (0..n)
                    .map(|i| {
                        let t = if i < half {
                            i as f64 * period
                        } else {
                            half as f64 * period + (i - half) as f64 * period / 1.25
                        };
                        start + t + rng.jitter(0.005)
                    })
                    .collect();
                let end = changed.last().copied().unwrap_or(start);
                let est: Vec<f64> = (0..)
                    .map(|i| start + i as f64 * period + rng.jitter(jitter))
                    .take_while(|t| *t <= end)
                    .collect();
                ("tempo change half-way", changed, est)
            }
            9 => {
                // Starts late and stops early: mir_eval divides by the longer list.
                let part = &reference[n / 5..n - n / 4];
                ("estimate shorter", reference.clone(), on(&mut rng, part))
            }
            10 => {
                // A constant lag close to the phase threshold.
                let lag = (0.16 + 0.03 * rng.next()) * period;
                let est = reference
                    .iter()
                    .map(|t| t + lag + rng.jitter(0.01))
                    .collect();
                ("lag near the threshold", reference, est)
            }
            _ => {
                let mut est: Vec<f64> = on(&mut rng, &reference)
                    .into_iter()
                    .filter(|_| rng.next() > 0.1)
                    .collect();
                let span = (n + 20) as f64 * period;
                est.extend((0..n / 4).map(|_| start + rng.next() * span));
                ("missing, extra and a longer estimate", reference, est)
            }
        };
        reference.sort_by(f64::total_cmp);
        estimated.sort_by(f64::total_cmp);
        let (phase, period) = if k >= 20 {
            (0.1 + 0.1 * rng.next(), 0.1 + 0.1 * rng.next())
        } else {
            (PHASE_THRESHOLD, PERIOD_THRESHOLD)
        };
        cases.push(Case {
            what,
            reference,
            estimated,
            phase,
            period,
        });
    }
    cases
}

/// The lists mir_eval special-cases: too few beats, one-beat variations, repeated beats.
fn edge_cases() -> Vec<Case> {
    let grid = |n: usize| (0..n).map(|i| 1.0 + 0.5 * i as f64).collect::<Vec<f64>>();
    let case = |what, reference, estimated| Case {
        what,
        reference,
        estimated,
        phase: PHASE_THRESHOLD,
        period: PERIOD_THRESHOLD,
    };
    vec![
        case("no estimate", grid(40), vec![]),
        case("no reference", vec![], grid(40)),
        case("one estimated beat", grid(40), vec![3.0]),
        case("one reference beat", vec![3.0], grid(40)),
        case("two reference beats", grid(2), grid(40)),
        case(
            "three reference beats",
            grid(3),
            vec![1.01, 1.52, 2.0, 2.49],
        ),
        case("two estimated beats", grid(40), vec![1.0, 1.5]),
        case(
            "repeated beats",
            vec![1.0, 1.5, 1.5, 2.0, 2.5, 2.5, 3.0],
            vec![1.0, 1.0, 1.5, 2.0, 2.0, 2.5, 3.0, 3.0],
        ),
        // Thresholds over 1 reach mir_eval's zero-interval branch (phase 1, period 0).
        Case {
            phase: 1.5,
            period: 0.5,
            ..case(
                "repeated beats, loose thresholds",
                vec![1.0, 1.0, 1.5, 2.0],
                vec![1.0, 1.0, 1.4, 2.0, 2.0],
            )
        },
    ]
}

#[test]
fn continuity_equals_mir_eval() {
    let mut cases = random_cases();
    cases.extend(edge_cases());
    let json = format!(
        "[{}]",
        cases
            .iter()
            .map(|c| format!(
                "{{\"reference\": {:?}, \"estimated\": {:?}, \"metric\": \"continuity\", \
                 \"phase_threshold\": {:?}, \"period_threshold\": {:?}}}",
                c.reference, c.estimated, c.phase, c.period
            ))
            .collect::<Vec<_>>()
            .join(",")
    );
    let text =
        choreo_testdata::oracle::run_with_stdin::<&str>("audio_mir_eval.py", &[], json.as_bytes())
            .unwrap_or_else(|e| panic!("{e}"));
    // The output is a list of [CMLc, CMLt, AMLc, AMLt] lists.
    let numbers: Vec<f64> = text
        .split(['[', ']', ','])
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .map(|v| v.parse().unwrap_or_else(|e| panic!("{v:?}: {e}\n{text}")))
        .collect();
    assert_eq!(numbers.len(), 4 * cases.len(), "{text}");
    let mut scored = 0;
    for (c, theirs) in cases.iter().zip(numbers.chunks(4)) {
        let s = continuity(&c.reference, &c.estimated, c.phase, c.period);
        let ours = [s.cmlc, s.cmlt, s.amlc, s.amlt];
        for (name, (o, t)) in ["CMLc", "CMLt", "AMLc", "AMLt"]
            .iter()
            .zip(ours.iter().zip(theirs))
        {
            assert!(
                (o - t).abs() < 1e-9,
                "{} ({} reference, {} estimated beats): {name} ours {o} mir_eval {t}",
                c.what,
                c.reference.len(),
                c.estimated.len()
            );
        }
        scored += usize::from(ours.iter().any(|v| *v > 0.0 && *v < 1.0));
    }
    // The cases must exercise the metric, not only its extremes.
    assert!(
        scored >= 10,
        "only {scored} cases score strictly between 0 and 1"
    );
}
