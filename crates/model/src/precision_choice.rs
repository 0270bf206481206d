//! `--precision auto`: the fastest number format for this CPU whose quality gates pass for
//! this model.
//!
//! Speed is decided by a fixed rule per instruction-set tier ([`speed_order`]), from the
//! figures `choreo bench model` measured on each tier, never by timing at run time: a timing
//! would make the same command pick different formats, and so sample different dances, from
//! one run to the next. Quality is measured on the model itself ([`check_quality`]): a short
//! dance sampled in f32 is decoded again in the candidate format, with its music and with
//! silence, and the candidate is taken only if its next-frame distributions and the music's
//! effect on them stay within [`QUALITY_GATES`] of f32's.

use crate::cpu::{CpuReport, SimdTier, cpu_report};
use crate::{Checkpoint, GenerateRequest, ModelError, Precision, Sampler, Sequence};

/// What a reduced format must keep of f32's predictions to be taken by `auto`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QualityGate {
    pub precision: Precision,
    /// Largest mean KL divergence from f32's next-frame distributions (nats per coordinate).
    pub max_kl: f64,
    /// Smallest share of coordinates whose most likely bin is f32's.
    pub min_argmax: f64,
    /// Smallest cosine between the music's effect on the logits (with the music minus with
    /// silence) in this format and in f32 ([`music_effect_agreement`]): a format may predict
    /// nearly the same frames and still blur what the music changes, which is small.
    pub min_music: f64,
}

/// The gates of each reduced format. The shipped model's precision test holds its formats to
/// the same gates on the sample song.
pub const QUALITY_GATES: [QualityGate; 2] = [
    QualityGate {
        precision: Precision::F16,
        max_kl: 1e-4,
        min_argmax: 0.99,
        min_music: 0.99,
    },
    QualityGate {
        precision: Precision::Int8,
        max_kl: 2e-3,
        min_argmax: 0.9,
        min_music: 0.95,
    },
];

/// How closely a format follows f32 ([`check_quality`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agreement {
    /// Mean KL divergence from f32 (nats per coordinate).
    pub kl: f64,
    /// Share of coordinates whose most likely bin agrees.
    pub argmax: f64,
    /// Cosine between the music's effects on the logits.
    pub music: f64,
}

impl QualityGate {
    /// Whether `a` passes.
    pub fn passes(&self, a: &Agreement) -> bool {
        a.kl <= self.max_kl && a.argmax >= self.min_argmax && a.music >= self.min_music
    }
}

/// Frames of the dance [`check_quality`] compares on (the first one is the seed frame).
pub const CHECK_FRAMES: usize = 97;

/// What `--precision` asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrecisionPolicy {
    /// This format, whatever the CPU.
    Fixed(Precision),
    /// The fastest format for this CPU that passes the gates.
    Auto,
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

/// The formats to try, fastest first, on a CPU of `cpu`'s tier. The rule, from `choreo bench model` (paper and shipped
/// sizes, one and 64 dancers, every format) where a CPU of the tier was at hand:
/// - AMX int8 tiles or AVX-512 VNNI: int8, then f16, then f32 (measured on an AVX-512 + AMX
///   Xeon, where int8 was the fastest);
/// - AVX-512 without VNNI: f16 (its conversion is one instruction), then f32; not measured;
/// - AVX2 + FMA: int8, f16, f32. The int8 kernels (`vpmaddubsw`) and the int8 cache read a
///   quarter of f32's bytes: on a 2-core AVX2 EPYC the paper-size model samples one dancer in
///   0.35 ms per frame against f32's 1.2, and 64 dancers at 4,900 frames/s against 3,000; the
///   shipped model is faster in int8 and f16 too;
/// - NEON with the dot-product extension: int8, then f32 (f16 converts by the portable code
///   there); by the AVX2 figures' reasoning, not yet measured on an Arm machine;
/// - the portable kernels: f32 only, since their int8 sums and f16 conversions are slower
///   than f32 (int8 seven times slower for one dancer of the paper-size model).
///
/// Neither the model's size nor the number of dancers changed the order on a tier measured so
/// far, so the rule does not read them.
pub fn speed_order(cpu: &CpuReport) -> Vec<Precision> {
    use Precision::*;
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
        PrecisionPolicy::Auto => {
            let cpu = cpu_report();
            let order = speed_order(cpu);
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
    gates: &[QualityGate],
) -> Result<PrecisionChoice, ModelError> {
    let mut notes = Vec::new();
    let mut reference: Option<Reference> = None;
    for &precision in order {
        if precision == Precision::F32 {
            break;
        }
        let Some(gate) = gates.iter().find(|g| g.precision == precision) else {
            continue;
        };
        if reference.is_none() {
            reference = Some(check_sequence(ck)?);
        }
        let Some(reference) = reference.as_ref() else {
            unreachable!("the reference was just made")
        };
        match check_quality(ck, precision, reference) {
            Ok(a) => {
                let figures = format!(
                    "{precision:?}: KL from f32 {:.1e} nats (gate {:.0e}), argmax agreement \
                     {:.1} % (gate {:.0} %), music's effect cosine {:.3} (gate {})",
                    a.kl,
                    gate.max_kl,
                    100.0 * a.argmax,
                    100.0 * gate.min_argmax,
                    a.music,
                    gate.min_music
                );
                if gate.passes(&a) {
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

/// A sequence and f32's teacher-forced logits on it, with its music and with silence.
pub struct Reference {
    pub seq: Sequence,
    pub with_music: Vec<Vec<f32>>,
    pub silent: Vec<Vec<f32>>,
}

impl Reference {
    /// f32's logits on `seq` and on `seq` silenced.
    pub fn new(ck: &Checkpoint, seq: Sequence) -> Result<Reference, ModelError> {
        let f32 = Sampler::with_precision(ck, Precision::F32)?;
        Ok(Reference {
            with_music: f32.teacher_forced_logits(&seq)?,
            silent: f32.teacher_forced_logits(&silenced(&seq))?,
            seq,
        })
    }
}

/// How closely `precision` follows f32 on `reference`: [`agreement`] of the logits with the
/// music and [`music_effect_agreement`] of the music's effect.
pub fn check_quality(
    ck: &Checkpoint,
    precision: Precision,
    reference: &Reference,
) -> Result<Agreement, ModelError> {
    let sampler = Sampler::with_precision(ck, precision)?;
    let with_music = sampler.teacher_forced_logits(&reference.seq)?;
    let silent = sampler.teacher_forced_logits(&silenced(&reference.seq))?;
    let bins = ck.config.n_bins;
    let (kl, argmax) = agreement(&reference.with_music, &with_music, bins);
    let music = music_effect_agreement(
        (&reference.with_music, &reference.silent),
        (&with_music, &silent),
        bins,
    );
    Ok(Agreement { kl, argmax, music })
}

/// A dance of [`CHECK_FRAMES`] frames sampled in f32 from a mid-range pose, to music that
/// exercises every input (normalised MFCC that wander over about one standard deviation, a
/// beat every half second), as a [`Reference`].
fn check_sequence(ck: &Checkpoint) -> Result<Reference, ModelError> {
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
    Reference::new(ck, seq)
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

/// The music's effect on the logits, `with - without` per coordinate (each coordinate's row
/// centred, since a softmax ignores a constant shift), as a cosine between `reference`'s
/// effect and `other`'s: 1 where the reduced format hears the music exactly as f32 does.
pub fn music_effect_agreement(
    reference: (&[Vec<f32>], &[Vec<f32>]),
    other: (&[Vec<f32>], &[Vec<f32>]),
    bins: usize,
) -> f64 {
    let (mut dot, mut na, mut nb) = (0.0f64, 0.0f64, 0.0f64);
    let rows = |with: &[Vec<f32>], without: &[Vec<f32>]| -> Vec<f64> {
        let mut out = Vec::new();
        for (w, o) in with.iter().zip(without) {
            for (rw, ro) in w.chunks_exact(bins).zip(o.chunks_exact(bins)) {
                let d: Vec<f64> = rw.iter().zip(ro).map(|(a, b)| f64::from(a - b)).collect();
                let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
                out.extend(d.iter().map(|v| v - mean));
            }
        }
        out
    };
    let (a, b) = (rows(reference.0, reference.1), rows(other.0, other.1));
    for (x, y) in a.iter().zip(&b) {
        dot += x * y;
        na += x * x;
        nb += y * y;
    }
    if na == 0.0 || nb == 0.0 {
        return if na == nb { 1.0 } else { 0.0 };
    }
    dot / (na.sqrt() * nb.sqrt())
}

/// `seq` with its music replaced by silence: the feature mean (zero normalised MFCC) and no
/// beats, the input guidance uses for "no music".
pub fn silenced(seq: &Sequence) -> Sequence {
    Sequence {
        tokens: seq.tokens.clone(),
        mfcc: vec![0.0; seq.mfcc.len()],
        beats: vec![false; seq.beats.len()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TsmtConfig;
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
        let order = |tier, features: &[&'static str]| speed_order(&report(tier, features));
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
        let shut = QUALITY_GATES.map(|g| QualityGate { max_kl: -1.0, ..g });
        let closed = choose_among(&ck, &[Int8, F16, F32], &shut).unwrap();
        assert_eq!(closed.precision, F32, "{}", closed.reason);
        assert_eq!(
            closed.reason.matches("failed").count(),
            2,
            "{}",
            closed.reason
        );
        // The figures are real: f32 agrees with itself exactly, int8 only nearly.
        let reference = check_sequence(&ck).unwrap();
        let f32 = check_quality(&ck, F32, &reference).unwrap();
        assert_eq!((f32.kl, f32.argmax), (0.0, 1.0));
        assert!((f32.music - 1.0).abs() < 1e-9, "{f32:?}");
        let int8 = check_quality(&ck, Int8, &reference).unwrap();
        assert!(
            int8.kl > 0.0 && int8.kl < 2e-3 && int8.argmax > 0.9,
            "{int8:?}"
        );
        assert!(int8.music > 0.5 && int8.music < 1.0, "{int8:?}");
        // The music gate alone can refuse a format.
        let deaf = QUALITY_GATES.map(|g| QualityGate {
            min_music: 1.5,
            ..g
        });
        let refused = choose_among(&ck, &[Int8, F32], &deaf).unwrap();
        assert_eq!(refused.precision, F32, "{}", refused.reason);
    }
}
