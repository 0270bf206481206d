//! The songs live clients sent last, analysed once each: at a virtual event many clients
//! stream dancers to the same song, and its analysis (decoding, loudness, MFCC, beats) costs
//! far more than a frame. A song is known by the SHA-256 of its bytes and the seconds asked
//! for; clients that send it while it is being analysed wait for that one analysis.

use std::collections::VecDeque;
use std::future::Future;
use std::sync::{Arc, Mutex};

use choreo_audio::SongFeatures;
use sha2::{Digest, Sha256};
use tokio::sync::OnceCell;

/// Songs kept (a 10-minute song's features take about 2 MB).
pub const SONGS_KEPT: usize = 8;

/// An analysis: the song's features, or the message of why it failed.
pub type Analysis = Result<Arc<SongFeatures>, String>;

type Key = ([u8; 32], Option<u64>);

/// The last [`SONGS_KEPT`] songs' analyses, newest last.
#[derive(Default)]
pub struct SongCache {
    songs: Mutex<VecDeque<(Key, Arc<OnceCell<Analysis>>)>>,
}

impl SongCache {
    /// The analysis of `song` cut to `seconds`: the one kept, the one under way, or a new one
    /// made by `analyse`.
    pub async fn analysis<F>(
        &self,
        song: &[u8],
        seconds: Option<f64>,
        analyse: impl FnOnce() -> F,
    ) -> Analysis
    where
        F: Future<Output = Analysis>,
    {
        let key: Key = (Sha256::digest(song).into(), seconds.map(f64::to_bits));
        let cell = {
            let mut songs = self
                .songs
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let cell = match songs.iter().position(|(k, _)| *k == key) {
                Some(i) => songs.remove(i).map(|(_, c)| c),
                None => None,
            }
            .unwrap_or_default();
            songs.push_back((key, Arc::clone(&cell)));
            while songs.len() > SONGS_KEPT {
                songs.pop_front();
            }
            cell
        };
        cell.get_or_init(analyse).await.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn features(frames: usize) -> Analysis {
        Ok(Arc::new(SongFeatures {
            fps: 24.0,
            num_frames: frames,
            mfcc: vec![[0.0; choreo_audio::features::N_MFCC]; frames],
            mfcc_delta: vec![[0.0; choreo_audio::features::N_MFCC]; frames],
            onset: vec![0.0; frames],
            tempo_bpm: 0.0,
            beat_times: Vec::new(),
            beat_frames: Vec::new(),
            downbeat_times: Vec::new(),
        }))
    }

    #[tokio::test]
    async fn a_song_is_analysed_once_while_it_is_kept() {
        let cache = Arc::new(SongCache::default());
        let runs = Arc::new(AtomicUsize::new(0));
        let analyse = |frames: usize| {
            let runs = Arc::clone(&runs);
            move || async move {
                runs.fetch_add(1, Ordering::SeqCst);
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
                features(frames)
            }
        };
        // Four clients send the same song at once: one analysis.
        let same: Vec<_> = (0..4)
            .map(|_| {
                let (cache, analyse) = (Arc::clone(&cache), analyse(5));
                tokio::spawn(async move { cache.analysis(b"song", Some(2.0), analyse).await })
            })
            .collect();
        for c in same {
            assert_eq!(c.await.unwrap().unwrap().num_frames, 5);
        }
        assert_eq!(runs.load(Ordering::SeqCst), 1);
        // Other seconds or other bytes are other analyses.
        cache.analysis(b"song", None, analyse(6)).await.unwrap();
        cache
            .analysis(b"song!", Some(2.0), analyse(7))
            .await
            .unwrap();
        assert_eq!(runs.load(Ordering::SeqCst), 3);
        // Past SONGS_KEPT other songs the first is forgotten.
        for i in 0..SONGS_KEPT {
            cache
                .analysis(format!("other {i}").as_bytes(), None, analyse(1))
                .await
                .unwrap();
        }
        let again = cache.analysis(b"song", Some(2.0), analyse(9)).await;
        assert_eq!(again.unwrap().num_frames, 9);
        // A failure is kept too: the same bytes fail the same way.
        let bad = || async { Err::<Arc<SongFeatures>, _>("not a song".to_string()) };
        assert!(cache.analysis(b"junk", None, bad).await.is_err());
        assert!(cache.analysis(b"junk", None, analyse(1)).await.is_err());
    }
}
