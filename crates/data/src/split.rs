//! The song-level train/test split: every window of a song is on the same side, so no music
//! (and no dance made for it) leaks from training into evaluation.

use crate::corpus::Split;
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// Assigns each song to [`Split::Train`] or [`Split::Test`], stratified by `group` (e.g. the music
/// source, so electronic tracks and MIDI songs both appear in the held-out set).
///
/// Within each group the songs are shuffled by `seed` and `round(test_fraction * n)` of them
/// (at least one when the group has two or more songs) go to the test side. `songs` are
/// `(name, group)` pairs; the result is in the same order. Deterministic for a seed and
/// independent of the order of the input.
pub fn assign(songs: &[(String, String)], test_fraction: f64, seed: u64) -> Vec<Split> {
    let mut out = vec![Split::Train; songs.len()];
    let mut groups: Vec<&str> = songs.iter().map(|(_, g)| g.as_str()).collect();
    groups.sort_unstable();
    groups.dedup();
    let fraction = if test_fraction.is_finite() {
        test_fraction.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for (g, group) in groups.iter().enumerate() {
        // Sort by name first so the shuffle does not depend on the caller's order.
        let mut members: Vec<usize> = (0..songs.len()).filter(|&i| songs[i].1 == *group).collect();
        members.sort_by(|&a, &b| songs[a].0.cmp(&songs[b].0));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            seed ^ (g as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        members.shuffle(&mut rng);
        let n = members.len();
        let mut test = (fraction * n as f64).round() as usize;
        if n >= 2 && fraction > 0.0 {
            test = test.clamp(1, n - 1);
        }
        for &i in members.iter().take(test) {
            out[i] = Split::Test;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn songs() -> Vec<(String, String)> {
        let mut s: Vec<(String, String)> = (0..17)
            .map(|i| (format!("nexuiz_{i:02}"), "nexuiz".to_string()))
            .collect();
        s.extend((0..31).map(|i| (format!("openmsx_{i:02}"), "openmsx".to_string())));
        s
    }

    #[test]
    fn twenty_percent_of_each_group_is_held_out() {
        let s = songs();
        let split = assign(&s, 0.2, 42);
        let test_in = |g: &str| {
            s.iter()
                .zip(&split)
                .filter(|((_, grp), sp)| grp == g && **sp == Split::Test)
                .count()
        };
        assert_eq!(test_in("nexuiz"), 3); // round(3.4)
        assert_eq!(test_in("openmsx"), 6); // round(6.2)
    }

    #[test]
    fn deterministic_order_independent_and_seed_dependent() {
        let s = songs();
        let a = assign(&s, 0.2, 1);
        let mut rev = s.clone();
        rev.reverse();
        let mut b = assign(&rev, 0.2, 1);
        b.reverse();
        assert_eq!(a, b);
        assert_eq!(a, assign(&s, 0.2, 1));
        assert_ne!(a, assign(&s, 0.2, 2));
    }

    #[test]
    fn tiny_groups_keep_a_training_song() {
        let s = vec![
            ("x".to_string(), "g".to_string()),
            ("y".to_string(), "g".to_string()),
        ];
        let split = assign(&s, 0.9, 0);
        assert_eq!(split.iter().filter(|&&x| x == Split::Test).count(), 1);
        assert_eq!(assign(&s[..1], 0.2, 0), vec![Split::Train]);
        assert_eq!(assign(&s, f64::NAN, 0), vec![Split::Train; 2]);
    }
}
