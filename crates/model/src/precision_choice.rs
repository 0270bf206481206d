//! `--precision auto`: the fastest number format for this CPU whose quality gates pass for
//! this model.
//!
//! Speed is decided by a fixed rule per instruction-set tier ([`speed_order`]), from the
//! figures `choreo bench model` measured on each tier, never by timing at run time: a timing
//! would make the same command pick different formats, and so sample different dances, from
//! one run to the next. Quality is measured on the model itself ([`check_quality`]): a short
//! dance sampled in f32 is decoded again in the candidate format, and the candidate is taken
//! only if its next-frame distributions stay within [`QUALITY_GATES`] of f32's.

use crate::cpu::{CpuReport, SimdTier, cpu_report};
use crate::{Checkpoint, GenerateRequest, ModelError, Precision, Sampler, Sequence, TsmtConfig};

/// The largest mean KL divergence from f32 (nats per coordinate) and the smallest share of
/// coordinates whose most likely bin agrees with f32's, for each reduced format. The shipped
/// model's precision test holds its formats to the same gates.
pub const QUALITY_GATES: [(Precision, f64, f64); 2] =
    [(Precision::F16, 1e-4, 0.99), (Precision::Int8, 2e-3, 0.9)];

/// Frames of the dance [`check_quality`] compares on (the first one is the seed frame).
pub const CHECK_FRAMES: usize = 97;

/// What `--precision` asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrecisionPolicy {
    /// This format, whatever the CPU.
    Fixed(Precision),
    /// The fastest format for this CPU and `dancers` sampled together that passes the gates.
    Auto { dancers: usize },
}

impl From<Precision> for PrecisionPolicy {
    fn from(p: Precision) -> Self {
        PrecisionPolicy::Fixed(p)
    }
}

/// The format chosen, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct PrecisionChoice {
    pub precision: Precision,
    /// One line for the user: the tier, and each faster candidate's gate figures.
    pub reason: String,
}

/// The formats to try, fastest first, for a decode step of `cfg` with `dancers` sampled
/// together on a CPU of `cpu`'s tier. The rule, from `choreo bench model` on each tier (paper
/// and shipped sizes, one and 64 dancers, every format):
/// - AMX int8 tiles or AVX-512 VNNI: int8, then f16, then f32;
/// - AVX-512 without VNNI: f16 (its conversion is one instruction), then f32;
/// - AVX2 + FMA: int8, f16, f32. The int8 kernels (`vpmaddubsw`) and the int8 cache read a
///   quarter of f32's bytes: on a 2-core AVX2 EPYC the paper-size model samples one dancer in
///   0.35 ms per frame against f32's 1.2, and 64 dancers at 4,900 frames/s against 3,000; the
///   shipped model is faster in int8 and f16 too;
/// - NEON with the dot-product extension: int8, then f32 (f16 converts by the portable code
///   there); by the AVX2 figures' reasoning, not yet measured on an Arm machine;
/// - the portable kernels: f32 only, since their int8 sums and f16 conversions are slower
///   than f32 (int8 seven times slower for one dancer of the paper-size model).
///
/// `cfg` and `dancers` do not change the order on any tier measured so far; they are part of
/// the rule so a tier where they do can say so.
pub fn speed_order(cpu: &CpuReport, cfg: &TsmtConfig, dancers: usize) -> Vec<Precision> {
    use Precision::*;
    let _ = (cfg, dancers);
    let has = |f: &str| cpu.features.contains(&f);
    match cpu.active {
        SimdTier::Avx512 if has("amx-int8") || has("avx512vnni") => vec![Int8, F16, F32],
        SimdTier::Avx512 => vec![F16, F32],
        SimdTier::Avx2 if has("f16c") => vec![Int8, F16, F32],
        SimdTier::Avx2 => vec![Int8, F32],
        SimdTier::Neon if has("dotprod") => vec![Int8, F32],
        SimdTier::Neon | SimdTier::Portable => vec![F32],
    }
}

/// Chooses the format for `ck` under `policy`: a fixed format as is, `Auto` by
/// [`speed_order`] and [`check_quality`]'s [`QUALITY_GATES`].
pub fn choose(ck: &Checkpoint, policy: PrecisionPolicy) -> Result<PrecisionChoice, ModelError> {
    match policy {
        PrecisionPolicy::Fixed(precision) => Ok(PrecisionChoice {
            precision,
            reason: "asked for".into(),
        }),
        PrecisionPolicy::Auto { dancers } => {
            let cpu = cpu_report();
            let order = speed_order(cpu, &ck.config, dancers.max(1));
            let mut choice = choose_among(ck, &order, &QUALITY_GATES)?;
            choice.reason = format!("{} kernels; {}", cpu.active.name(), choice.reason);
            Ok(choice)
        }
    }
}

/// The first of `order` whose gate passes (f32 needs none; a format without a gate in `gates`
/// is skipped), f32 if none does.
fn choose_among(
    ck: &Checkpoint,
    order: &[Precision],
    gates: &[(Precision, f64, f64)],
) -> Result<PrecisionChoice, ModelError> {
    let mut notes = Vec::new();
    let mut reference: Option<(Sequence, Vec<Vec<f32>>)> = None;
    for &precision in order {
        if precision == Precision::F32 {
            break;
        }
        let Some(&(_, max_kl, min_same)) = gates.iter().find(|g| g.0 == precision) else {
            continue;
        };
        if reference.is_none() {
            reference = Some(check_sequence(ck)?);
        }
        let Some((seq, want)) = reference.as_ref() else {
            unreachable!("the reference was just made")
        };
        match check_quality(ck, precision, seq, want) {
            Ok((kl, same)) => {
                let figures = format!(
                    "{precision:?}: KL from f32 {kl:.1e} nats (gate {max_kl:.0e}), argmax \
                     agreement {:.1} % (gate {:.0} %)",
                    100.0 * same,
                    100.0 * min_same
                );
                if kl <= max_kl && same >= min_same {
                    notes.push(figures);
                    return Ok(PrecisionChoice {
                        precision,
                        reason: notes.join("; "),
                    });
                }
                notes.push(format!("{figures}, failed"));
            }
            // f16 refuses weights beyond its range: not a candidate for this model.
            Err(ModelError::Input(why)) => notes.push(format!("{precision:?} refused: {why}")),
            Err(e) => return Err(e),
        }
    }
    notes.push("F32".into());
    Ok(PrecisionChoice {
        precision: Precision::F32,
        reason: notes.join("; "),
    })
}

/// [`agreement`] of `precision`'s teacher-forced logits on `seq` with f32's (`want`).
pub fn check_quality(
    ck: &Checkpoint,
    precision: Precision,
    seq: &Sequence,
    want: &[Vec<f32>],
) -> Result<(f64, f64), ModelError> {
    let got = Sampler::with_precision(ck, precision)?.teacher_forced_logits(seq)?;
    Ok(agreement(want, &got, ck.config.n_bins))
}

/// A dance of [`CHECK_FRAMES`] frames sampled in f32 from the model's own seed frame, to
/// music that exercises every input (normalised MFCC that wander over about one standard
/// deviation, a beat every half second), and f32's teacher-forced logits on it.
fn check_sequence(ck: &Checkpoint) -> Result<(Sequence, Vec<Vec<f32>>), ModelError> {
    let cfg = &ck.config;
    let frames = CHECK_FRAMES;
    let heard = frames + cfg.audio_lookahead;
    let mfcc: Vec<f32> = (0..heard * cfg.mfcc_dims)
        .map(|i| {
            let (f, d) = ((i / cfg.mfcc_dims) as f32, (i % cfg.mfcc_dims) as f32);
            (f * (0.11 + 0.037 * d) + d).sin() * (1.0 + 0.3 * (f * 0.05).cos())
        })
        .collect();
    let beats: Vec<bool> = (0..heard).map(|f| f % 12 == 0).collect();
    let reference = Sampler::with_precision(ck, Precision::F32)?;
    let request = GenerateRequest {
        seed_tokens: vec![(cfg.n_bins / 2) as u16; cfg.pose_dims],
        mfcc: mfcc.clone(),
        beats: beats.clone(),
        frames,
        dancers: 1,
        temperature: 0.7,
        top_k: None,
        top_p: None,
        seed: 1,
        bones: None,
    };
    let tokens = reference.generate(&request, &mut |_| {})?.remove(0);
    let seq = Sequence {
        tokens,
        mfcc: mfcc[..frames * cfg.mfcc_dims].to_vec(),
        beats: beats[..frames].to_vec(),
    };
    let logits = reference.teacher_forced_logits(&seq)?;
    Ok((seq, logits))
}

/// Mean KL divergence (nats) of `other`'s per-coordinate softmax from `reference`'s, and the
/// share of coordinates whose most likely bin agrees (rows of `bins` logits).
pub fn agreement(reference: &[Vec<f32>], other: &[Vec<f32>], bins: usize) -> (f64, f64) {
    let softmax = |l: &[f32]| {
        let max = l.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        let e: Vec<f64> = l.iter().map(|&v| f64::from(v - max).exp()).collect();
        let sum: f64 = e.iter().sum();
        e.into_iter().map(|v| v / sum).collect::<Vec<f64>>()
    };
    let (mut kl, mut same, mut rows) = (0.0, 0usize, 0usize);
    for (a, b) in reference.iter().zip(other) {
        for (ra, rb) in a.chunks_exact(bins).zip(b.chunks_exact(bins)) {
            let (pa, pb) = (softmax(ra), softmax(rb));
            kl += pa
                .iter()
                .zip(&pb)
                .filter(|(p, _)| **p > 0.0)
                .map(|(p, q)| p * (p / q.max(1e-300)).ln())
                .sum::<f64>();
            let arg = |p: &[f64]| (0..p.len()).max_by(|&i, &j| p[i].total_cmp(&p[j]));
            same += usize::from(arg(&pa) == arg(&pb));
            rows += 1;
        }
    }
    if rows == 0 {
        return (0.0, 1.0);
    }
    (kl / rows as f64, same as f64 / rows as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;

    fn report(active: SimdTier, features: &[&'static str]) -> CpuReport {
        CpuReport {
            features: features.to_vec(),
            detected: active,
            active,
            ignored_env: None,
        }
    }

    #[test]
    fn the_rule_follows_the_tier() {
        use Precision::*;
        let paper = TsmtConfig::paper();
        let order =
            |tier, features: &[&'static str]| speed_order(&report(tier, features), &paper, 1);
        assert_eq!(order(SimdTier::Portable, &[]), [F32]);
        assert_eq!(
            order(SimdTier::Avx2, &["avx2", "fma", "f16c"]),
            [Int8, F16, F32]
        );
        assert_eq!(order(SimdTier::Avx2, &["avx2", "fma"]), [Int8, F32]);
        assert_eq!(order(SimdTier::Neon, &["neon"]), [F32]);
        assert_eq!(order(SimdTier::Neon, &["neon", "dotprod"]), [Int8, F32]);
        assert_eq!(order(SimdTier::Avx512, &["avx512f"]), [F16, F32]);
        let amx = ["avx512f", "avx512vnni", "amx-int8"];
        assert_eq!(order(SimdTier::Avx512, &amx), [Int8, F16, F32]);
        // The order ends in f32, which needs no gate.
        for tier in [
            SimdTier::Portable,
            SimdTier::Neon,
            SimdTier::Avx2,
            SimdTier::Avx512,
        ] {
            assert_eq!(order(tier, &amx).last(), Some(&F32));
        }
    }

    #[test]
    fn a_format_is_taken_only_through_its_gate() {
        use Precision::*;
        let cfg = TsmtConfig {
            window: 32,
            ..TsmtConfig::tiny()
        };
        let ck = Checkpoint::new(
            cfg.clone(),
            serde_json::json!({}),
            Layout::new(&cfg).init(3),
        )
        .unwrap();
        let fixed = choose(&ck, Int8.into()).unwrap();
        assert_eq!(fixed.precision, Int8);
        // The shipped gates pass for this model in int8: the reason carries the figures.
        let open = choose_among(&ck, &[Int8, F16, F32], &QUALITY_GATES).unwrap();
        assert_eq!(open.precision, Int8, "{}", open.reason);
        assert!(open.reason.contains("Int8: KL from f32"), "{}", open.reason);
        // Gates no reduced format can pass: both are tried, both fail, f32 is left.
        let shut = [(F16, -1.0, 1.0), (Int8, -1.0, 1.0)];
        let closed = choose_among(&ck, &[Int8, F16, F32], &shut).unwrap();
        assert_eq!(closed.precision, F32, "{}", closed.reason);
        assert_eq!(
            closed.reason.matches("failed").count(),
            2,
            "{}",
            closed.reason
        );
        // The figures are real: f32 agrees with itself exactly, int8 only nearly.
        let (seq, want) = check_sequence(&ck).unwrap();
        assert_eq!(agreement(&want, &want, cfg.n_bins), (0.0, 1.0));
        let (kl, same) = check_quality(&ck, Int8, &seq, &want).unwrap();
        assert!(kl > 0.0 && kl < 2e-3 && same > 0.9, "{kl} {same}");
    }
}
