//! The sliding-window policy: which frames the model sees when it predicts frame t, and how
//! many positions one pass encodes.
//!
//! The model was trained on windows of `window` frames with positions from 0. At frame t the
//! context starts at [`window_start`]: 0 until the window is full, then it jumps forward by
//! `window - keep` frames, keeping the last `keep = window / 2` frames ([`keep_frames`]), whose
//! keys and values are recomputed at their new positions. The context therefore always holds
//! between `keep` and `window` frames (10-20 s at 24 fps), so there is no cliff at 20 s, and the
//! cost of the re-encoding is spread over `window - keep` frames.
//!
//! Known positions (the kept frames after a slide, the seed frames) are encoded in passes of up
//! to [`CHUNK`] positions ([`pass_len`]): one GEMM over `n * CHUNK` rows per weight matrix, with
//! causal attention inside the pass, so the weights are read once per pass rather than once per
//! position. These are pure functions of frame indices, kept apart from the decoder so the
//! sampler and the tests can state the policy without running a model.

/// Positions a stream encodes in one pass when several are known in advance (re-encoding after
/// the window slides, the seed frames). 32 rows per dancer make the products GEMMs that reuse
/// each weight 32 times while keeping the scratch buffers small (a few MiB for 64 dancers).
pub(super) const CHUNK: usize = 32;

/// First frame of the context used to predict frame `t` (see the module docs).
pub(crate) fn window_start(t: usize, window: usize, keep: usize) -> usize {
    if t < window {
        return 0;
    }
    let stride = window - keep;
    ((t - window) / stride + 1) * stride
}

/// Frames kept when the window slides.
pub(crate) fn keep_frames(window: usize) -> usize {
    (window / 2).max(1)
}

/// Positions to encode in the next pass when `remaining` are due: up to [`CHUNK`] at once,
/// but the last one alone, so that its output (the head's input) is one row per dancer (see
/// [`Decoder::step`](super::decoder::Decoder::step)).
pub(super) fn pass_len(remaining: usize) -> usize {
    if remaining <= 1 {
        1
    } else {
        (remaining - 1).min(CHUNK)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pass_len_encodes_the_newest_position_alone() {
        assert_eq!(pass_len(1), 1);
        assert_eq!(pass_len(2), 1);
        assert_eq!(pass_len(8), 7);
        assert_eq!(pass_len(1000), CHUNK);
    }

    #[test]
    fn window_start_keeps_between_keep_and_window_frames() {
        let (w, keep) = (8, 4);
        let mut prev = 0;
        for t in 0..100 {
            let s = window_start(t, w, keep);
            assert!(
                t - s < w,
                "audio position {} out of the window at t={t}",
                t - s
            );
            if t >= w {
                assert!(t - s >= keep, "t={t} s={s}");
            }
            assert!(s >= prev);
            prev = s;
        }
        assert_eq!(window_start(7, w, keep), 0);
        assert_eq!(window_start(8, w, keep), 4);
        assert_eq!(window_start(11, w, keep), 4);
        assert_eq!(window_start(12, w, keep), 8);
    }
}
