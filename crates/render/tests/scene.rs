//! The drawn dancers are where the data says, on real mocap (DeepMimic's dance clip retargeted
//! to H36M), and contact sheets have the asked layout.

use choreo_motion::{Motion, h36m, io, retarget};
use choreo_render::painter::palette;
use choreo_render::{DancerInput, Scene, Size, render_sheet};
use tiny_skia::Pixmap;

fn dance(name: &str) -> DancerInput {
    let path = choreo_testdata::path(&format!("deepmimic/{name}.txt"));
    let motion = retarget::to_h36m(&io::read(&path).unwrap()).unwrap();
    DancerInput { path, motion }
}

fn pixel(p: &Pixmap, x: f32, y: f32) -> [u8; 3] {
    let c = p.pixel(x as u32, y as u32).unwrap();
    [c.red(), c.green(), c.blue()]
}

fn distance(a: [u8; 3], b: [u8; 3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (f32::from(*x) - f32::from(y)).powi(2))
        .sum::<f32>()
        .sqrt()
}

/// The head colour as `painter` draws it: plain, shaded (a quarter darker) or lit (45 %
/// towards white).
fn is_head(c: [u8; 3]) -> bool {
    let h = palette::HEAD.map(f32::from);
    let shaded = h.map(|v| (v * 0.75).round() as u8);
    let lit = h.map(|v| (v + 0.45 * (255.0 - v)).round() as u8);
    [palette::HEAD, shaded, lit]
        .iter()
        .any(|&h| distance(c, h) < 12.0)
}

#[test]
fn each_dancers_head_is_drawn_where_its_data_projects() {
    // Two dancers side by side: the same clip, the second 1.5 m to the right and half a
    // second later.
    let a = dance("humanoid3d_dance_a");
    let mut b = a.clone();
    let (fps, skeleton, mut pos) = b.motion.clone().into_parts();
    let shift = (0.5 * fps.get()) as usize * skeleton.len();
    pos.rotate_left(shift);
    for p in &mut pos {
        p[0] += 1.5;
    }
    b.motion = Motion::new(fps, skeleton, pos).unwrap();
    let scene = Scene::new(&[a, b], None, Size::default()).unwrap();
    let mut pixmap = scene.pixmap().unwrap();
    let (mut hits, mut tries) = (0, 0);
    for t in (0..scene.frames()).step_by(4) {
        scene.draw(t, &mut pixmap);
        for d in 0..2 {
            let head = scene
                .camera(t)
                .project(scene.pose(d, t)[h36m::HEAD])
                .unwrap();
            assert!((0.0..1280.0).contains(&head.x) && (0.0..720.0).contains(&head.y));
            tries += 1;
            hits += usize::from(is_head(pixel(&pixmap, head.x, head.y)));
        }
    }
    // An arm may pass in front of the face now and then.
    assert!(
        hits * 10 >= tries * 9,
        "{hits} of {tries} head pixels are head-coloured"
    );
    // The background is not head-coloured.
    assert!(!is_head(pixel(&pixmap, 5.0, 5.0)));
}

#[test]
fn frames_differ_as_the_dancer_moves_and_repeat_exactly() {
    let scene = Scene::new(&[dance("humanoid3d_dance_b")], None, Size::default()).unwrap();
    let (mut first, mut later, mut again) = (
        scene.pixmap().unwrap(),
        scene.pixmap().unwrap(),
        scene.pixmap().unwrap(),
    );
    scene.draw(0, &mut first);
    scene.draw(scene.frames() / 2, &mut later);
    scene.draw(0, &mut again);
    assert_eq!(first.data(), again.data(), "drawing is deterministic");
    let changed = first
        .pixels()
        .iter()
        .zip(later.pixels())
        .filter(|(x, y)| x != y)
        .count();
    assert!(changed > 2000, "only {changed} pixels changed");
}

#[test]
fn a_contact_sheet_has_four_tiles_a_row() {
    let scene = Scene::new(
        &[dance("humanoid3d_dance_a")],
        None,
        Size::parse("640x360").unwrap(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sheet.png");
    render_sheet(&scene, 6, &out).unwrap();
    let sheet = Pixmap::load_png(&out).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (4 * 320, 2 * 180));
    // The two empty tiles of the second row stay transparent; the six drawn ones are opaque.
    assert_eq!(sheet.pixel(2 * 320 + 10, 180 + 10).unwrap().alpha(), 0);
    assert_eq!(sheet.pixel(320 + 10, 180 + 10).unwrap().alpha(), 255);
    assert!(render_sheet(&scene, 0, &out).is_err());
}

#[test]
fn settings_and_dances_that_cannot_be_drawn_are_refused_with_the_reason() {
    for bad in ["1280", "1281x720", "0x0", "99999x720", "axb"] {
        let e = Size::parse(bad).unwrap_err().to_string();
        assert!(e.contains(bad), "{e}");
    }
    let a = dance("humanoid3d_dance_a");
    let song = choreo_render::Soundtrack {
        path: "short.flac".into(),
        seconds: 0.5 * a.motion.duration_seconds(),
        beats: vec![],
    };
    let e = Scene::new(std::slice::from_ref(&a), Some(&song), Size::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("short.flac") && e.contains("shorter than the dance"),
        "{e}"
    );
    assert!(Scene::new(&[], None, Size::default()).is_err());
    let empty = DancerInput {
        path: "empty.npz".into(),
        motion: Motion::new(a.motion.fps(), a.motion.skeleton().clone(), vec![]).unwrap(),
    };
    let e = Scene::new(&[empty], None, Size::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("empty.npz") && e.contains("no frames"), "{e}");
}
