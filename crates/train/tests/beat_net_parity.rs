//! The burn-free beat network (`choreo_audio::beat_net`) computes what the burn model trained
//! here computes, from the exported weight file.

use choreo_audio::beat_input::N_INPUTS;
use choreo_audio::beat_net::BeatNet;
use choreo_audio::features::beat_input;
use choreo_audio::synth::click_song;
use choreo_train::beat_net::{BeatExample, BeatNetConfig, train_beat_net, widen};

#[test]
fn exported_weights_run_the_same_without_burn() {
    let input = beat_input(&click_song(128.0, 20.0)).unwrap();
    let frames = input.num_frames;
    let beats: Vec<usize> = (0..)
        .map(|k| (k as f64 * 6000.0 / 128.0).round() as usize)
        .take_while(|&f| f < frames)
        .collect();
    let song = BeatExample {
        input: input.values.clone(),
        beats: widen(&beats, frames),
        downbeats: widen(
            &beats.iter().copied().step_by(4).collect::<Vec<_>>(),
            frames,
        ),
    };
    let cfg = BeatNetConfig {
        channels: 8,
        blocks: 4,
        steps: 40,
        batch_size: 2,
        crop: 400,
        ..BeatNetConfig::default()
    };
    let weights = train_beat_net(&cfg, N_INPUTS, &[&song], &mut |_| {}).unwrap();
    let path = std::path::Path::new("beats.safetensors");
    let bytes = weights.to_safetensors(path).unwrap();
    let net = BeatNet::from_safetensors("beats.safetensors", &bytes).unwrap();
    assert_eq!(net.parameters(), weights.parameters());
    let (beat_ref, down_ref) = weights.forward_reference(&input.values).unwrap();
    let act = net.activation(&input);
    let worst = |a: &[f32], b: &[f32]| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max)
    };
    assert!(
        worst(&act.beat, &beat_ref) < 1e-5,
        "beat {}",
        worst(&act.beat, &beat_ref)
    );
    assert!(
        worst(&act.downbeat, &down_ref) < 1e-5,
        "downbeat {}",
        worst(&act.downbeat, &down_ref)
    );
    // A weight file with a tensor of the wrong shape is refused with its name.
    let mut broken = weights.clone();
    broken.tensors[2].1 = [1, broken.tensors[2].1[0] * broken.tensors[2].1[1]];
    let bytes = broken.to_safetensors(path).unwrap();
    let Err(e) = BeatNet::from_safetensors("broken.safetensors", &bytes) else {
        panic!("a mis-shaped conv0.weight was accepted");
    };
    assert!(
        e.to_string().contains("broken.safetensors") && e.to_string().contains("conv0.weight"),
        "{e}"
    );
}
