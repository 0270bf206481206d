//! End-to-end corpus build on the real fetched data (a small, fast subset): real DeepMimic and
//! CMU clips, real nexuiz tracks, rendered openMSX MIDI and a tiled sonic-pi loop.

use choreo_data::build::{BuildConfig, ClipSource, SongSource, Sources, build, load_clip};
use choreo_data::music::MusicSource;
use choreo_data::speed_minima::{BeatParams, motion_beats};
use choreo_data::{Corpus, Split, Window};
use choreo_eval::music_following::groove_alignment;
use choreo_motion::{Fps, Motion, Skeleton};
use std::collections::HashMap;

fn sources() -> Sources {
    let clip = |p: &str| ClipSource {
        path: choreo_testdata::path(p),
    };
    let nexuiz = choreo_testdata::files("music/nexuiz", "ogg");
    let midi = choreo_testdata::files("music/openmsx", "mid");
    let soundfont = choreo_testdata::path("music/TimGM6mb.sf2");
    let mut songs: Vec<SongSource> = nexuiz
        .iter()
        .take(3)
        .map(|p| SongSource {
            source: MusicSource::File(p.clone()),
            group: "nexuiz".into(),
        })
        .collect();
    songs.extend(midi.iter().take(3).map(|m| SongSource {
        source: MusicSource::Midi {
            midi: m.clone(),
            soundfont: soundfont.clone(),
        },
        group: "openmsx".into(),
    }));
    songs.push(SongSource {
        source: MusicSource::Loop {
            path: choreo_testdata::path("loops/loop_amen_full.flac"),
            min_seconds: 30.0,
        },
        group: "loops".into(),
    });
    Sources {
        clips: vec![
            clip("deepmimic/humanoid3d_dance_a.txt"),
            clip("deepmimic/humanoid3d_dance_b.txt"),
            clip("deepmimic/humanoid3d_spin.txt"),
            clip("deepmimic/humanoid3d_punch.txt"),
            clip("deepmimic/humanoid3d_kick.txt"),
            clip("deepmimic/humanoid3d_jump.txt"),
            clip("bvh/01_01.bvh"),
        ],
        songs,
    }
}

fn small_corpus(cache: &std::path::Path) -> Corpus {
    let cfg = BuildConfig {
        seed: 11,
        max_song_seconds: Some(45.0),
        cache_dir: Some(cache.to_path_buf()),
        ..BuildConfig::default()
    };
    build(&sources(), &cfg, &mut |_| {}).expect("corpus builds from real data")
}

/// Fraction of the window's motion beats within `tol` frames of a music beat.
fn on_beat_fraction(w: &Window, beats: &[bool], tol: f64) -> (f64, usize) {
    let motion = Motion::new(
        Fps::new(24.0).unwrap(),
        Skeleton::h36m(),
        w.positions.clone(),
    )
    .unwrap();
    let detected = motion_beats(&motion, &BeatParams::default());
    let music: Vec<f64> = beats
        .iter()
        .enumerate()
        .filter(|(_, b)| **b)
        .map(|(f, _)| f as f64)
        .collect();
    let near = detected
        .iter()
        .filter(|&&f| music.iter().any(|&g| (g - f as f64).abs() <= tol))
        .count();
    (near as f64 / detected.len().max(1) as f64, detected.len())
}

#[test]
fn real_corpus_is_split_by_song_warped_within_limits_and_on_the_beat() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = small_corpus(&dir.path().join("cache"));
    let m = &corpus.manifest;
    assert_eq!(m.songs.len(), 7, "skipped: {:?}", m.skipped);
    assert!(m.minutes(None) > 4.0, "{} min", m.minutes(None));

    // Split by song: every window's split is its song's, and no song is on both sides.
    let split_of: HashMap<&str, Split> =
        m.songs.iter().map(|s| (s.name.as_str(), s.split)).collect();
    for w in corpus.all_windows() {
        assert_eq!(split_of[w.song.as_str()], w.split);
    }
    let train: Vec<&str> = corpus
        .windows(Split::Train)
        .map(|w| w.song.as_str())
        .collect();
    assert!(
        corpus
            .windows(Split::Test)
            .all(|w| !train.contains(&w.song.as_str()))
    );
    assert!(corpus.windows(Split::Test).count() > 0 && !train.is_empty());

    // Warp factors within 0.5x..2x for every placed move, and windows record them.
    for s in &m.songs {
        for p in &s.placements {
            assert!(
                p.warp_factors.iter().all(|f| (0.5..=2.0).contains(f)),
                "{p:?}"
            );
        }
    }
    assert!(
        m.windows
            .iter()
            .all(|w| w.warp_min >= 0.5 && w.warp_max <= 2.0)
    );

    // Motion beats detected again in the synthesised dance land on the song's beats far more
    // often than on another song's beats (the shuffled-music control).
    let windows: Vec<&Window> = corpus.all_windows().iter().collect();
    let (mut own, mut other, mut n) = (0.0, 0.0, 0);
    for (i, w) in windows.iter().enumerate() {
        let j = choreo_eval::shuffled_partner(i, windows.len());
        if windows[j].song == w.song {
            continue;
        }
        own += on_beat_fraction(w, &w.beats, 1.0).0;
        other += on_beat_fraction(w, &windows[j].beats, 1.0).0;
        n += 1;
    }
    let (own, other) = (own / n as f64, other / n as f64);
    eprintln!(
        "motion beats within 1 frame of a music beat: own music {own:.2}, other music {other:.2}"
    );
    // Matching the moves' energy to the music's loudness slows quiet stretches down (half
    // time, 2x warps), whose broad speed minima land within one frame of a beat less often
    // (0.6+ with timing-only choreography), and the expression pass moves the rest: accents
    // speed the body up on strong onsets and the bounce keeps the pelvis moving through the
    // beat, so a dancer lands on the beat without a dead stop (0.42 here against 0.24 with
    // another song's beats).
    assert!(
        own > 0.35 && own > other + 0.12,
        "own {own:.2} vs shuffled {other:.2}"
    );
    // What the beat shows instead: the pelvis is lowest on it (groove alignment).
    let (mut groove_own, mut groove_other) = (0.0, 0.0);
    for (i, w) in windows.iter().enumerate() {
        let partner = windows[choreo_eval::shuffled_partner(i, windows.len())];
        let motion = w.motion().unwrap();
        groove_own += groove_alignment(&motion, &w.beat_times()).unwrap();
        groove_other += groove_alignment(&motion, &partner.beat_times()).unwrap();
    }
    let (groove_own, groove_other) = (
        groove_own / windows.len() as f64,
        groove_other / windows.len() as f64,
    );
    eprintln!("groove alignment: own beats {groove_own:.3}, other beats {groove_other:.3}");
    assert!(
        groove_own > groove_other + 0.15,
        "groove {groove_own:.3} vs shuffled {groove_other:.3}"
    );

    // Saved and reloaded intact; a second build reuses the cached features and is identical.
    corpus.save(&dir.path().join("corpus")).unwrap();
    let back = Corpus::load(&dir.path().join("corpus")).unwrap();
    assert_eq!(back.all_windows(), corpus.all_windows());
    assert_eq!(back.manifest.windows.len(), corpus.manifest.windows.len());
    let again = small_corpus(&dir.path().join("cache"));
    assert_eq!(again.all_windows(), corpus.all_windows());
}

#[test]
fn real_clips_load_on_the_floor() {
    for p in ["deepmimic/humanoid3d_dance_a.txt", "bvh/01_03.bvh"] {
        let m = load_clip(&choreo_testdata::path(p)).unwrap();
        assert!(m.skeleton().is_h36m());
        let lowest = m
            .positions()
            .iter()
            .map(|q| q[1])
            .fold(f32::INFINITY, f32::min);
        assert!(
            (-0.3..0.2).contains(&lowest),
            "{p}: lowest joint at {lowest} m"
        );
    }
}

/// The ceiling before any training: in the default corpus (moves matched to the music's
/// intensity, expression on), the music predicts the dance's energy on held-out songs (a bar
/// classifier beats chance), the dance's energy follows its own music's loudness more than a
/// shuffled song's, and the pelvis is lowest on its own beats. The timing-only corpus
/// (intensity matching and expression off) is the control: there the music says little about
/// energy and nothing about the bounce.
#[test]
fn music_predicts_the_dance_energy_of_held_out_songs() {
    let dir = tempfile::tempdir().unwrap();
    let build_with = |weight: f64, expression: bool| {
        let mut cfg = BuildConfig {
            seed: 11,
            max_song_seconds: Some(45.0),
            cache_dir: Some(dir.path().join("cache")),
            ..BuildConfig::default()
        };
        cfg.choreo.intensity_weight_m = weight;
        if !expression {
            cfg.expression = None;
        }
        let corpus = build(&sources(), &cfg, &mut |_| {}).unwrap();
        choreo_data::ceiling::ceiling(&corpus).unwrap()
    };
    let timing_only = build_with(0.0, false);
    let matched = build_with(
        choreo_data::choreograph::ChoreoParams::default().intensity_weight_m,
        true,
    );
    eprintln!("timing only:\n{timing_only}intensity matched:\n{matched}");
    let clf = matched.classifier.expect("enough bars");
    assert!(
        clf.accuracy > clf.chance + 0.1,
        "held-out accuracy {:.3} vs chance {:.3}",
        clf.accuracy,
        clf.chance
    );
    for (split, f) in [("train", matched.train), ("held-out", matched.test)] {
        assert!(f.own > f.shuffled + 0.2, "{split}: {f:?}");
    }
    let gap = |c: &choreo_data::ceiling::Ceiling| c.train.own - c.train.shuffled;
    assert!(
        gap(&matched) > gap(&timing_only) + 0.1,
        "matched gap {:.3} vs timing-only {:.3}",
        gap(&matched),
        gap(&timing_only)
    );
    for (split, f) in [("train", matched.train), ("held-out", matched.test)] {
        assert!(f.groove_own > f.groove_shuffled + 0.1, "{split}: {f:?}");
    }
    // The bounce and the accents are frame-level cues only the music gives: a linear
    // next-frame probe gains from the music in the default corpus, more than in the control.
    let probe = |c: &choreo_data::ceiling::Ceiling| c.next_frame.expect("enough frames");
    assert!(
        probe(&matched).gain > 0.001 && probe(&matched).gain > probe(&timing_only).gain,
        "next-frame probe: matched {:?} vs timing-only {:?}",
        probe(&matched),
        probe(&timing_only)
    );
    let t = timing_only.test;
    assert!(
        (t.groove_own - t.groove_shuffled).abs() < 0.1,
        "timing-only held-out groove {:.3} vs shuffled {:.3}",
        t.groove_own,
        t.groove_shuffled
    );
}

/// `StyleRule::Music` on real songs: every song gets a pool, the training songs are dealt out
/// evenly, and the pools go by the music: the songs given the calmest pool (slowest moves)
/// drive less (tempo and brightness, standardised over the songs) than those given the
/// liveliest.
#[test]
fn the_music_picks_each_songs_move_pool() {
    use choreo_data::build::{StyleRule, default_pools, pool_energy};
    use choreo_data::graph::{ClipInput, LibraryParams, MoveLibrary};
    let dir = tempfile::tempdir().unwrap();
    let sources = sources();
    let cfg = BuildConfig {
        seed: 11,
        max_song_seconds: Some(45.0),
        cache_dir: Some(dir.path().join("cache")),
        styles: StyleRule::Music,
        ..BuildConfig::default()
    };
    let corpus = build(&sources, &cfg, &mut |_| {}).unwrap();
    let songs = &corpus.manifest.songs;
    assert_eq!(songs.len(), 7);
    let mut train_counts: HashMap<&str, usize> = HashMap::new();
    for s in songs.iter().filter(|s| s.split == Split::Train) {
        *train_counts.entry(s.style.as_str()).or_default() += 1;
    }
    let counts: Vec<usize> = train_counts.values().copied().collect();
    let (lo, hi) = (counts.iter().min(), counts.iter().max());
    assert!(
        counts.len() == 3 && hi.zip(lo).is_some_and(|(h, l)| h - l <= 1),
        "{train_counts:?}"
    );
    // The pools by the mean speed of their moves, as the builder ranks them.
    let clips: Vec<ClipInput> = sources
        .clips
        .iter()
        .map(|c| ClipInput {
            name: c.name(),
            style: String::new(),
            motion: load_clip(&c.path).unwrap(),
        })
        .collect();
    let library = MoveLibrary::new(&clips, &LibraryParams::default()).unwrap();
    let mut pools = default_pools();
    pools.sort_by(|a, b| pool_energy(&library, a).total_cmp(&pool_energy(&library, b)));
    // Each song's drive from its windows' music: standardised log tempo plus MFCC 1.
    let drive: Vec<(String, f64, f64)> = songs
        .iter()
        .map(|s| {
            let (sum, n) = corpus
                .windows(Split::Train)
                .chain(corpus.windows(Split::Test))
                .filter(|w| w.song == s.name)
                .flat_map(|w| w.mfcc.iter())
                .fold((0.0, 0usize), |(a, n), m| (a + f64::from(m[1]), n + 1));
            (s.style.clone(), s.tempo_bpm.log2(), sum / n.max(1) as f64)
        })
        .collect();
    let z = |pick: &dyn Fn(&(String, f64, f64)) -> f64| -> Vec<f64> {
        let v: Vec<f64> = drive.iter().map(pick).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        v.iter().map(|x| (x - m) / sd.max(1e-9)).collect()
    };
    let (tempo, bright) = (z(&|d| d.1), z(&|d| d.2));
    let mean_drive = |style: &str| {
        let d: Vec<f64> = (0..drive.len())
            .filter(|&i| drive[i].0 == style)
            .map(|i| (tempo[i] + bright[i]) / 2.0)
            .collect();
        d.iter().sum::<f64>() / d.len().max(1) as f64
    };
    let (calm, lively) = (&pools[0].name, &pools[2].name);
    assert!(
        mean_drive(calm) < mean_drive(lively),
        "{calm} {:.2} vs {lively} {:.2}",
        mean_drive(calm),
        mean_drive(lively)
    );
}
