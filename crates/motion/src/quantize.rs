//! The pose quantizer: each coordinate becomes one of `n_bins` uniform bins (the paper uses 300)
//! over a per-dimension range fitted on training data, and decodes to the bin midpoint.
//!
//! The TSMT paper treats every coordinate of the root-relative pose as a categorical token; the
//! authors' code fits one uniform range per coordinate on the training set. The quantizer is
//! serialised inside every checkpoint so generation decodes with the exact ranges used in training.
//!
//! ```
//! use choreo_motion::quantize::Quantizer;
//! let data = [0.0_f32, 10.0, 1.0, 20.0]; // two frames of two dimensions
//! let q = Quantizer::fit(&data, 2, 300, 0.05).unwrap();
//! let mut tokens = [0u16; 2];
//! q.encode(&[0.5, 15.0], &mut tokens);
//! let mut back = [0.0f32; 2];
//! q.decode(&tokens, &mut back);
//! assert!((back[0] - 0.5).abs() <= q.bin_width(0) / 2.0);
//! ```

use serde::{Deserialize, Serialize};

use crate::MotionError;

/// Smallest span a dimension is given, so a constant coordinate still gets a valid range
/// (same unit as the data, metres for poses: 1 mm).
const MIN_SPAN: f32 = 1e-3;

/// Uniform per-dimension quantizer (serialisable; see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "QuantizerRepr", into = "QuantizerRepr")]
pub struct Quantizer {
    n_bins: usize,
    /// Lower edge of bin 0, per dimension.
    lo: Vec<f32>,
    /// Upper edge of the last bin, per dimension.
    hi: Vec<f32>,
}

/// On-disk form; validated on deserialisation so a corrupt checkpoint cannot build a quantizer
/// that panics or divides by zero later.
#[derive(Serialize, Deserialize)]
struct QuantizerRepr {
    n_bins: usize,
    lo: Vec<f32>,
    hi: Vec<f32>,
}

impl TryFrom<QuantizerRepr> for Quantizer {
    type Error = MotionError;
    fn try_from(r: QuantizerRepr) -> Result<Self, MotionError> {
        Quantizer::from_ranges(r.lo, r.hi, r.n_bins)
    }
}

impl From<Quantizer> for QuantizerRepr {
    fn from(q: Quantizer) -> Self {
        Self {
            n_bins: q.n_bins,
            lo: q.lo,
            hi: q.hi,
        }
    }
}

/// Round-trip (encode then decode) error of a quantizer on some data, in the data's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoundTripError {
    /// Mean absolute error per coordinate.
    pub mean_abs: f64,
    /// Largest absolute error of any coordinate.
    pub max_abs: f64,
    /// Mean Euclidean error per 3-D point (dimensions taken in consecutive triples), when
    /// `dims` is a multiple of 3; otherwise `None`.
    pub mean_point: Option<f64>,
    /// Largest Euclidean error of any 3-D point, as above.
    pub max_point: Option<f64>,
}

impl Quantizer {
    /// Fits per-dimension ranges on frame-major `data` (`data.len() % dims == 0`): the range of
    /// dimension `d` is `[min, max]` of that dimension widened by `margin` times the span on each
    /// side (the paper's 300 bins: `n_bins = 300`; a margin such as 0.05 leaves room for poses a
    /// little beyond the training set). A constant dimension gets a span of 1 mm.
    pub fn fit(data: &[f32], dims: usize, n_bins: usize, margin: f32) -> Result<Self, MotionError> {
        if dims == 0 {
            return Err(MotionError::InvalidQuantizer(
                "dims must be positive".into(),
            ));
        }
        if data.is_empty() || !data.len().is_multiple_of(dims) {
            return Err(MotionError::ShapeMismatch {
                values: data.len(),
                joints: dims,
            });
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(MotionError::InvalidQuantizer(format!(
                "margin {margin} must be finite and non-negative"
            )));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(MotionError::InvalidQuantizer(format!(
                "non-finite value at frame {}, dimension {}",
                i / dims,
                i % dims
            )));
        }
        let mut lo = vec![f32::INFINITY; dims];
        let mut hi = vec![f32::NEG_INFINITY; dims];
        for frame in data.chunks_exact(dims) {
            for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(frame) {
                *l = l.min(v);
                *h = h.max(v);
            }
        }
        for (l, h) in lo.iter_mut().zip(hi.iter_mut()) {
            let span = *h - *l;
            if span < MIN_SPAN {
                let mid = 0.5 * (*l + *h);
                *l = mid - 0.5 * MIN_SPAN;
                *h = mid + 0.5 * MIN_SPAN;
            }
            let pad = margin * (*h - *l);
            *l -= pad;
            *h += pad;
        }
        Self::from_ranges(lo, hi, n_bins)
    }

    /// Builds a quantizer from explicit ranges (`lo[d] < hi[d]`, finite; `1 <= n_bins <= 65536`).
    pub fn from_ranges(lo: Vec<f32>, hi: Vec<f32>, n_bins: usize) -> Result<Self, MotionError> {
        if n_bins == 0 || n_bins > usize::from(u16::MAX) + 1 {
            return Err(MotionError::InvalidQuantizer(format!(
                "n_bins {n_bins} must be in 1..=65536 (tokens are u16)"
            )));
        }
        if lo.is_empty() || lo.len() != hi.len() {
            return Err(MotionError::InvalidQuantizer(format!(
                "{} lower and {} upper bounds (need the same positive number)",
                lo.len(),
                hi.len()
            )));
        }
        if let Some(d) =
            (0..lo.len()).find(|&d| !(lo[d].is_finite() && hi[d].is_finite() && lo[d] < hi[d]))
        {
            return Err(MotionError::InvalidQuantizer(format!(
                "dimension {d} has an invalid range [{}, {}]",
                lo[d], hi[d]
            )));
        }
        Ok(Self { n_bins, lo, hi })
    }

    pub fn n_bins(&self) -> usize {
        self.n_bins
    }

    pub fn dims(&self) -> usize {
        self.lo.len()
    }

    /// Range `[lo, hi]` of dimension `dim` (panics when `dim >= dims()`).
    pub fn range(&self, dim: usize) -> (f32, f32) {
        (self.lo[dim], self.hi[dim])
    }

    /// Width of one bin of dimension `dim` (data unit); the worst-case round-trip error inside
    /// the range is half of it. Panics when `dim >= dims()`.
    pub fn bin_width(&self, dim: usize) -> f32 {
        (self.hi[dim] - self.lo[dim]) / self.n_bins as f32
    }

    /// Encodes one frame (`frame.len() == out.len() == dims`; entries beyond the shortest of
    /// `frame`, `out` and `dims` are left alone).
    /// Values outside the range clamp to the first or last bin; NaN maps to bin 0.
    pub fn encode(&self, frame: &[f32], out: &mut [u16]) {
        let last = (self.n_bins - 1) as f32;
        let bins = self.n_bins as f32;
        for (((&v, o), &lo), &hi) in frame.iter().zip(out.iter_mut()).zip(&self.lo).zip(&self.hi) {
            let x = (v - lo) / (hi - lo) * bins;
            // `as` saturates and maps NaN to 0, so the cast itself is total.
            *o = x.floor().clamp(0.0, last) as u16;
        }
    }

    /// Decodes one frame of tokens to bin midpoints; tokens `>= n_bins` decode as the last bin
    /// (lengths as in [`Self::encode`]).
    pub fn decode(&self, tokens: &[u16], out: &mut [f32]) {
        let bins = self.n_bins as f32;
        for (((&t, o), &lo), &hi) in tokens
            .iter()
            .zip(out.iter_mut())
            .zip(&self.lo)
            .zip(&self.hi)
        {
            let k = usize::from(t).min(self.n_bins - 1);
            *o = lo + (k as f32 + 0.5) * (hi - lo) / bins;
        }
    }

    /// Encodes frame-major data (`data.len() % dims == 0`) to tokens.
    pub fn encode_all(&self, data: &[f32]) -> Result<Vec<u16>, MotionError> {
        let dims = self.dims();
        if !data.len().is_multiple_of(dims) {
            return Err(MotionError::ShapeMismatch {
                values: data.len(),
                joints: dims,
            });
        }
        let mut out = vec![0u16; data.len()];
        for (f, o) in data.chunks_exact(dims).zip(out.chunks_exact_mut(dims)) {
            self.encode(f, o);
        }
        Ok(out)
    }

    /// Decodes frame-major tokens (`tokens.len() % dims == 0`).
    pub fn decode_all(&self, tokens: &[u16]) -> Result<Vec<f32>, MotionError> {
        let dims = self.dims();
        if !tokens.len().is_multiple_of(dims) {
            return Err(MotionError::ShapeMismatch {
                values: tokens.len(),
                joints: dims,
            });
        }
        let mut out = vec![0f32; tokens.len()];
        for (t, o) in tokens.chunks_exact(dims).zip(out.chunks_exact_mut(dims)) {
            self.decode(t, o);
        }
        Ok(out)
    }

    /// Measures the encode-decode error on frame-major `data` (the figure to report for a
    /// fitted quantizer: for poses in metres multiply by 1000 for millimetres).
    pub fn round_trip_error(&self, data: &[f32]) -> Result<RoundTripError, MotionError> {
        let dims = self.dims();
        let decoded = self.decode_all(&self.encode_all(data)?)?;
        if data.is_empty() {
            return Err(MotionError::Empty);
        }
        let mut sum = 0.0f64;
        let mut max = 0.0f64;
        for (a, b) in data.iter().zip(&decoded) {
            let e = f64::from((a - b).abs());
            sum += e;
            max = max.max(e);
        }
        let (mean_point, max_point) = if dims.is_multiple_of(3) {
            let mut psum = 0.0f64;
            let mut pmax = 0.0f64;
            let mut n = 0usize;
            for (a, b) in data.chunks_exact(3).zip(decoded.chunks_exact(3)) {
                let e = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| f64::from(x - y).powi(2))
                    .sum::<f64>()
                    .sqrt();
                psum += e;
                pmax = pmax.max(e);
                n += 1;
            }
            (Some(psum / n as f64), Some(pmax))
        } else {
            (None, None)
        };
        Ok(RoundTripError {
            mean_abs: sum / data.len() as f64,
            max_abs: max,
            mean_point,
            max_point,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(frames: usize, dims: usize) -> Vec<f32> {
        (0..frames * dims)
            .map(|i| ((i % dims) as f32 + 1.0) * ((i / dims) as f32 * 0.37).sin())
            .collect()
    }

    #[test]
    fn fit_widens_by_margin_and_round_trip_is_within_half_a_bin() {
        let data = ramp(200, 4);
        let q = Quantizer::fit(&data, 4, 300, 0.1).unwrap();
        for d in 0..4 {
            let col: Vec<f32> = data.iter().skip(d).step_by(4).copied().collect();
            let mn = col.iter().copied().fold(f32::INFINITY, f32::min);
            let mx = col.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let (lo, hi) = q.range(d);
            assert!((lo - (mn - 0.1 * (mx - mn))).abs() < 1e-5);
            assert!((hi - (mx + 0.1 * (mx - mn))).abs() < 1e-5);
        }
        let err = q.round_trip_error(&data).unwrap();
        let half_max = (0..4).map(|d| q.bin_width(d)).fold(0.0, f32::max) / 2.0;
        assert!(err.max_abs <= f64::from(half_max) + 1e-6, "{err:?}");
        assert!(err.mean_abs > 0.0 && err.mean_abs < err.max_abs);
        assert!(err.mean_point.is_none());
    }

    #[test]
    fn encode_clamps_and_decode_gives_midpoints() {
        let q = Quantizer::from_ranges(vec![0.0], vec![3.0], 3).unwrap();
        let mut t = [0u16];
        for (v, want) in [
            (-5.0, 0),
            (0.2, 0),
            (1.5, 1),
            (2.99, 2),
            (9.0, 2),
            (f32::NAN, 0),
        ] {
            q.encode(&[v], &mut t);
            assert_eq!(t[0], want, "value {v}");
        }
        let mut out = [0f32];
        for (tok, mid) in [(0u16, 0.5f32), (1, 1.5), (2, 2.5), (999, 2.5)] {
            q.decode(&[tok], &mut out);
            assert!((out[0] - mid).abs() < 1e-6);
        }
    }

    #[test]
    fn mismatched_lengths_do_not_panic() {
        let q = Quantizer::from_ranges(vec![0.0, 0.0], vec![1.0, 1.0], 10).unwrap();
        let mut t = [7u16; 4];
        q.encode(&[0.05, 0.95, 0.5, 0.5], &mut t);
        assert_eq!(t, [0, 9, 7, 7]);
        let mut f = [0.0f32; 1];
        q.decode(&[3, 3, 3], &mut f);
        assert!((f[0] - 0.35).abs() < 1e-6);
    }

    #[test]
    fn constant_dimension_gets_a_valid_range() {
        let q = Quantizer::fit(&[2.0, 2.0, 2.0], 1, 300, 0.0).unwrap();
        let (lo, hi) = q.range(0);
        assert!(lo < 2.0 && hi > 2.0 && (hi - lo - MIN_SPAN).abs() < 1e-6);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(Quantizer::fit(&[], 3, 300, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, 2.0], 3, 300, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, f32::NAN, 2.0], 3, 300, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, 2.0, 3.0], 0, 300, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, 2.0, 3.0], 3, 0, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, 2.0, 3.0], 3, 70000, 0.0).is_err());
        assert!(Quantizer::fit(&[1.0, 2.0, 3.0], 3, 300, -1.0).is_err());
        assert!(Quantizer::from_ranges(vec![1.0], vec![1.0], 300).is_err());
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let q = Quantizer::fit(&ramp(50, 6), 6, 300, 0.05).unwrap();
        let json = serde_json::to_string(&q).unwrap();
        let back: Quantizer = serde_json::from_str(&json).unwrap();
        assert_eq!(q, back);
        let bad = r#"{"n_bins":300,"lo":[1.0],"hi":[0.0]}"#;
        assert!(serde_json::from_str::<Quantizer>(bad).is_err());
        let bad = r#"{"n_bins":0,"lo":[0.0],"hi":[1.0]}"#;
        assert!(serde_json::from_str::<Quantizer>(bad).is_err());
    }

    #[test]
    fn point_errors_for_xyz_data() {
        let data = ramp(100, 6);
        let q = Quantizer::fit(&data, 6, 300, 0.0).unwrap();
        let e = q.round_trip_error(&data).unwrap();
        let (mp, xp) = (e.mean_point.unwrap(), e.max_point.unwrap());
        assert!(mp >= e.mean_abs && xp <= e.max_abs * 3f64.sqrt() + 1e-9);
    }
}
