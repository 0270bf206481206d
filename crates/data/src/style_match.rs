//! Which move pool (style) a song is danced in, chosen from its music.
//!
//! Music-driven choreography picks the kind of movement from what the music sounds like
//! (ChoreoMaster 2021 matches music and dance styles; Kim et al. 2003 and Shiratori et al. 2006
//! match the motion to the music's character). Here each song is described by three numbers
//! that a listener hears at once and that 20 s of its music show the model: its tempo (log2 BPM),
//! its brightness (mean MFCC 1, the spectral tilt) and its broad spectral shape (mean MFCC 2).
//! The training songs are clustered into as many groups of about equal size as there are pools
//! (k-means on the standardised traits, seeded, each cluster holding at most its share of the
//! songs), held-out songs join the nearest cluster, and clusters go to
//! pools by energy: the cluster whose music drives least (lowest mean of standardised tempo and
//! brightness) gets the pool whose moves are slowest, and so on up. So the music says which
//! family of moves a song gets, which a random assignment does not.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::corpus::Music;

/// What [`pools_from_music`] reads of a song.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SongTraits {
    /// log2 of the tracker's tempo in BPM.
    pub log_tempo: f64,
    /// Mean MFCC 1 over the song (spectral tilt: high for a bright sound).
    pub brightness: f64,
    /// Mean MFCC 2 over the song.
    pub shape: f64,
}

impl SongTraits {
    /// The traits of an analysed song; `None` without frames or a tempo.
    pub fn of(music: &Music) -> Option<Self> {
        let n = music.mfcc.len();
        if n == 0 || !(music.tempo_bpm.is_finite() && music.tempo_bpm > 0.0) {
            return None;
        }
        let mean = |k: usize| music.mfcc.iter().map(|m| f64::from(m[k])).sum::<f64>() / n as f64;
        Some(Self {
            log_tempo: music.tempo_bpm.log2(),
            brightness: mean(1),
            shape: mean(2),
        })
    }

    fn as_array(self) -> [f64; 3] {
        [self.log_tempo, self.brightness, self.shape]
    }
}

/// k-means iterations (66 songs in 3 dimensions settle in a handful).
const ITERATIONS: usize = 100;

/// The pool index of every song. `train[i]` says whether song `i` may shape the clusters;
/// `pool_energy[p]` is the mean joint speed of pool `p`'s moves. Every song gets a pool when
/// there is at least one; with fewer training songs than pools, songs go to pools in turn.
pub fn pools_from_music(
    traits: &[SongTraits],
    train: &[bool],
    pool_energy: &[f64],
    seed: u64,
) -> Vec<usize> {
    let k = pool_energy.len();
    let fit: Vec<[f64; 3]> = traits
        .iter()
        .zip(train)
        .filter(|(_, t)| **t)
        .map(|(s, _)| s.as_array())
        .collect();
    if k == 0 {
        return vec![0; traits.len()];
    }
    if fit.len() < k {
        return (0..traits.len()).map(|i| i % k).collect();
    }
    // Standardise on the training songs so tempo and timbre weigh alike.
    let mut mean = [0.0; 3];
    let mut sd = [0.0; 3];
    for d in 0..3 {
        mean[d] = fit.iter().map(|x| x[d]).sum::<f64>() / fit.len() as f64;
        let var = fit.iter().map(|x| (x[d] - mean[d]).powi(2)).sum::<f64>() / fit.len() as f64;
        sd[d] = var.sqrt().max(1e-9);
    }
    let z = |x: [f64; 3]| -> [f64; 3] { std::array::from_fn(|d| (x[d] - mean[d]) / sd[d]) };
    let points: Vec<[f64; 3]> = fit.iter().map(|&x| z(x)).collect();
    let centroids = kmeans(&points, k, seed);
    // Clusters in order of how hard their music drives, pools in order of their energy.
    let drive = |c: &[f64; 3]| (c[0] + c[1]) / 2.0;
    let mut by_drive: Vec<usize> = (0..k).collect();
    by_drive.sort_by(|&a, &b| drive(&centroids[a]).total_cmp(&drive(&centroids[b])));
    let mut by_energy: Vec<usize> = (0..k).collect();
    by_energy.sort_by(|&a, &b| pool_energy[a].total_cmp(&pool_energy[b]));
    let mut pool_of_cluster = vec![0; k];
    for (rank, &c) in by_drive.iter().enumerate() {
        pool_of_cluster[c] = by_energy[rank];
    }
    traits
        .iter()
        .map(|s| pool_of_cluster[nearest(&centroids, &z(s.as_array()))])
        .collect()
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|d| (a[d] - b[d]).powi(2)).sum()
}

fn nearest(centroids: &[[f64; 3]], x: &[f64; 3]) -> usize {
    let mut best = 0;
    for (c, centroid) in centroids.iter().enumerate() {
        if dist2(centroid, x) < dist2(&centroids[best], x) {
            best = c;
        }
    }
    best
}

/// Each point to a centroid, nearest pairs first, no cluster taking more than its share
/// (`ceil(n / k)`), so every pool gets about as many songs: plain k-means put 41 of the 66
/// corpus songs in one cluster.
fn balanced_assignment(points: &[[f64; 3]], centroids: &[[f64; 3]]) -> Vec<usize> {
    let k = centroids.len();
    let cap = points.len().div_ceil(k);
    let mut pairs: Vec<(f64, usize, usize)> = points
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            centroids
                .iter()
                .enumerate()
                .map(move |(c, m)| (dist2(p, m), i, c))
        })
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![usize::MAX; points.len()];
    let mut count = vec![0usize; k];
    for (_, i, c) in pairs {
        if out[i] == usize::MAX && count[c] < cap {
            out[i] = c;
            count[c] += 1;
        }
    }
    out
}

/// k-means with balanced clusters ([`balanced_assignment`]) and k-means++ seeding from `seed`;
/// an emptied cluster keeps its centroid.
fn kmeans(points: &[[f64; 3]], k: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x4b4d_4541_4e53));
    let mut centroids = vec![points[rng.random_range(0..points.len())]];
    while centroids.len() < k {
        let d: Vec<f64> = points
            .iter()
            .map(|p| dist2(&centroids[nearest(&centroids, p)], p))
            .collect();
        let total: f64 = d.iter().sum();
        let next = if total > 0.0 {
            let mut u = rng.random::<f64>() * total;
            d.iter()
                .position(|&w| {
                    u -= w;
                    u <= 0.0
                })
                .unwrap_or(points.len() - 1)
        } else {
            centroids.len() % points.len()
        };
        centroids.push(points[next]);
    }
    let mut assigned = vec![usize::MAX; points.len()];
    for _ in 0..ITERATIONS {
        let next = balanced_assignment(points, &centroids);
        if next == assigned {
            break;
        }
        assigned = next;
        let mut sum = vec![[0.0; 3]; k];
        let mut count = vec![0usize; k];
        for (p, &c) in points.iter().zip(&assigned) {
            count[c] += 1;
            for d in 0..3 {
                sum[c][d] += p[d];
            }
        }
        for c in 0..k {
            if count[c] > 0 {
                centroids[c] = std::array::from_fn(|d| sum[c][d] / count[c] as f64);
            }
        }
    }
    centroids
}

#[cfg(test)]
mod tests {
    use super::*;

    fn song(bpm: f64, bright: f64) -> SongTraits {
        SongTraits {
            log_tempo: bpm.log2(),
            brightness: bright,
            shape: 0.0,
        }
    }

    #[test]
    fn slow_dark_songs_get_the_calm_pool_and_fast_bright_ones_the_lively_one() {
        // Three kinds of music, four training songs each and one held-out song each.
        let mut traits = Vec::new();
        let mut train = Vec::new();
        for (bpm, bright) in [(70.0, -20.0), (120.0, 0.0), (180.0, 20.0)] {
            for j in 0..5 {
                traits.push(song(bpm + j as f64, bright + j as f64 * 0.5));
                train.push(j < 4);
            }
        }
        // Pool 0 is the liveliest, pool 1 the calmest, pool 2 in between.
        let energy = [1.5, 0.4, 0.9];
        let pools = pools_from_music(&traits, &train, &energy, 7);
        assert_eq!(&pools[0..5], &[1; 5], "{pools:?}");
        assert_eq!(&pools[5..10], &[2; 5], "{pools:?}");
        assert_eq!(&pools[10..15], &[0; 5], "{pools:?}");
        // Deterministic, and the held-out songs (j = 4) follow the music, not the seed.
        for seed in [0, 1, 99] {
            assert_eq!(pools_from_music(&traits, &train, &energy, seed), pools);
        }
    }

    #[test]
    fn too_few_songs_take_the_pools_in_turn() {
        let traits = [song(100.0, 0.0), song(120.0, 1.0)];
        assert_eq!(
            pools_from_music(&traits, &[true, false], &[1.0, 2.0, 3.0], 0),
            vec![0, 1]
        );
        assert!(pools_from_music(&[], &[], &[1.0], 0).is_empty());
    }

    #[test]
    fn traits_need_frames_and_a_tempo() {
        let music = Music {
            mfcc: vec![[1.0; 26]; 4],
            beat_times: vec![],
            beat_frames: vec![],
            downbeat_times: vec![],
            tempo_bpm: 128.0,
        };
        let t = SongTraits::of(&music).unwrap();
        assert_eq!((t.log_tempo, t.brightness, t.shape), (7.0, 1.0, 1.0));
        assert!(
            SongTraits::of(&Music {
                tempo_bpm: f64::NAN,
                ..music.clone()
            })
            .is_none()
        );
        assert!(
            SongTraits::of(&Music {
                mfcc: vec![],
                ..music
            })
            .is_none()
        );
    }
}
