//! The sampler's reduced precisions on the shipped default model and the CC0 sample song: f16
//! and int8 must predict nearly the same next-frame distributions as f32, and hear the music
//! as f32 does. The history is a
//! dance the f32 sampler made to the song, so the model sees the inputs it sees in use. Run it
//! with `CHOREO_SIMD=portable` or `avx2` too: every kernel tier must pass.

use std::path::Path;

use choreo_data::prep::Preprocessing;
use choreo_model::precision_choice::{QUALITY_GATES, Reference, check_quality};
use choreo_model::{Checkpoint, GenerateRequest, Precision, Sampler, Sequence};

const FRAMES: usize = 480;

#[test]
fn reduced_precisions_predict_what_f32_predicts() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ck = Checkpoint::load(&root.join("models/default")).unwrap();
    let prep = Preprocessing::from_json(&ck.preprocessing).unwrap();
    let song = choreo_audio::analyze_file(&root.join("assets/sample-song.flac"), 24.0).unwrap();
    assert!(song.num_frames >= FRAMES);
    let whole: Vec<[f32; 26]> = (0..song.num_frames).map(|k| song.mfcc26(k)).collect();
    let level = choreo_data::song_cues::song_level(&whole, 24.0);
    let mut beats = song.beat_flags();
    beats.resize(FRAMES, false);
    let mfcc = prep.normalise_mfcc(&whole[..FRAMES], &level);
    let f32 = Sampler::with_precision(&ck, Precision::F32).unwrap();
    let request = GenerateRequest {
        seed_tokens: prep.seed_tokens(1),
        mfcc: mfcc.clone(),
        beats: beats.clone(),
        frames: FRAMES,
        dancers: 1,
        temperature: 0.7,
        top_k: None,
        top_p: None,
        seed: 1,
        bones: None,
    };
    let tokens = f32.generate(&request, &mut |_| {}).unwrap().remove(0);
    let seq = Sequence {
        tokens,
        mfcc,
        beats,
    };
    let reference = Reference::new(&ck, seq).unwrap();
    // The gates `--precision auto` holds every model to, here on a real song.
    for gate in QUALITY_GATES {
        let precision = gate.precision;
        let a = check_quality(&ck, precision, &reference).unwrap();
        eprintln!(
            "{precision:?}: mean KL from f32 {:.2e} nats, most likely bin agrees {:.2} %, the \
             music's effect on the logits agrees with f32's by a cosine of {:.4}",
            a.kl,
            a.argmax * 100.0,
            a.music
        );
        assert!(gate.passes(&a), "{precision:?}: {a:?} fails {gate:?}");
    }
}
