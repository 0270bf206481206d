//! The web viewer page in a real browser (headless Chromium, which `scripts/test` installs):
//! it loads offline without console errors, draws the data's joints where they project, moves
//! between t = 0 and t = 5 s, and after a scrub the audio clock and the animation frame agree.

use std::path::{Path, PathBuf};
use std::process::Command;

use choreo_motion::{Motion, io, retarget};
use choreo_render::{DancerInput, PageSong, write_page};

/// DeepMimic's dance clip looped to `seconds`, shifted `dx` metres sideways: real mocap.
fn dance(seconds: f64, dx: f32, name: &str) -> DancerInput {
    let path = choreo_testdata::path("deepmimic/humanoid3d_dance_a.txt");
    let clip = retarget::to_h36m(&io::read(&path).unwrap()).unwrap();
    let (fps, skeleton, pos) = clip.into_parts();
    let per = skeleton.len();
    let frames = (seconds * fps.get()).ceil() as usize;
    let clip_frames = pos.len() / per;
    let mut out = Vec::with_capacity(frames * per);
    for t in 0..frames {
        let f = t % clip_frames;
        out.extend(
            pos[f * per..(f + 1) * per]
                .iter()
                .map(|p| [p[0] + dx, p[1], p[2]]),
        );
    }
    DancerInput {
        path: PathBuf::from(name),
        motion: Motion::new(fps, skeleton, out).unwrap(),
    }
}

fn song() -> PageSong {
    PageSong {
        path: Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac"),
        seconds: 32.0,
    }
}

fn chromium(profile: &Path) -> Command {
    let bin = std::env::var("CHOREO_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    let mut c = Command::new(bin);
    // A fresh profile in the test's folder (no shared state, no need for a writable home), and
    // /tmp instead of a container's small /dev/shm.
    c.arg(format!("--user-data-dir={}", profile.display()))
        .arg("--disable-dev-shm-usage");
    // Software WebGL (no GPU needed), pages on disk may read their siblings, audio may play
    // without a click, and none of it reaches a speaker.
    c.args([
        "--headless=new",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--allow-file-access-from-files",
        "--autoplay-policy=no-user-gesture-required",
        "--mute-audio",
        "--hide-scrollbars",
        "--virtual-time-budget=10000",
    ]);
    c
}

fn run(mut c: Command) -> (String, String) {
    let out = c
        .output()
        .expect("chromium runs (scripts/test installs it; CHOREO_CHROMIUM names another)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A page that opens `page` in a frame, drives its `window.choreo` hooks and writes what it
/// saw into `#report` as JSON.
const HARNESS: &str = r#"<!doctype html><html><body style="margin:0">
<iframe id="f" src="dance.html" width="1280" height="720" style="border:0"></iframe>
<pre id="report">pending</pre>
<script>
const f = document.getElementById('f');
f.onload = async () => {
  const report = document.getElementById('report');
  try {
    const c = f.contentWindow.choreo;
    const audio = f.contentDocument.getElementById('song');
    const out = { loadErrors: c.errors.slice() };
    out.at5 = await c.seek(5);
    out.heads = [0, 1].map((d) => {
      const [x, y] = c.project(d, c.data.head);
      return { x, y, rgb: c.pixel(x, y), beside: c.pixel(x + 60, y) };
    });
    out.joints = [0, 1].map((d) => [2, 5, 12, 15].map((j) => {
      const [x, y] = c.project(d, j);
      return c.pixel(x, y);
    }));
    out.corner = c.pixel(3, 3);
    out.at10 = await c.seek(10);
    out.audio10 = audio.currentTime;
    f.contentDocument.getElementById('speed').value = '2';
    f.contentDocument.getElementById('speed').dispatchEvent(new Event('change'));
    out.rate = audio.playbackRate;
    out.errors = c.errors.slice();
    report.textContent = JSON.stringify(out);
  } catch (e) {
    report.textContent = JSON.stringify({ exception: String(e) + ' ' + e.stack });
  }
};
</script></body></html>"#;

fn skin(rgb: &serde_json::Value) -> bool {
    let c: Vec<i64> = rgb
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    c[0] > 140 && c[0] > c[1] && c[1] > c[2] && c[0] - c[1] < 70
}

#[test]
fn the_page_plays_the_data_in_sync_with_the_song_offline() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("dance.html");
    let dancers = [dance(12.0, 0.0, "a.bvh"), dance(12.0, 1.2, "b.bvh")];
    write_page(&dancers, Some(&song()), &page).unwrap();
    let html = std::fs::read_to_string(&page).unwrap();
    // Self-contained: nothing is fetched from anywhere.
    for remote in [
        "src=\"http",
        "src='http",
        "<link",
        "import(\"http",
        "@import",
    ] {
        assert!(!html.contains(remote), "the page refers to {remote}");
    }
    assert!(html.contains("data:audio/flac;base64,"));

    let harness = dir.path().join("harness.html");
    std::fs::write(&harness, HARNESS).unwrap();
    let mut c = chromium(&dir.path().join("profile"));
    c.arg("--window-size=1400,900")
        .arg("--enable-logging=stderr")
        .arg("--dump-dom")
        .arg(format!("file://{}", harness.display()));
    let (dom, log) = run(c);
    let start = dom.find("<pre id=\"report\">").expect("the harness ran") + 17;
    let end = start + dom[start..].find("</pre>").unwrap();
    let text = dom[start..end]
        .replace("&quot;", "\"")
        .replace("&amp;", "&");
    let r: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert!(r.get("exception").is_none(), "{r}");
    assert_eq!(r["loadErrors"], serde_json::json!([]), "{r}");
    assert_eq!(r["errors"], serde_json::json!([]), "{r}");
    assert!(!log.contains("Uncaught"), "console: {log}");

    // At 5 s the page shows frame 120, each dancer's head where its data projects, and the
    // limbs' joints on drawn body (not on the backdrop).
    assert_eq!(r["at5"]["frame"], 120, "{r}");
    let corner = &r["corner"];
    for head in r["heads"].as_array().unwrap() {
        assert!(skin(&head["rgb"]), "head pixel {head}");
        assert!(!skin(&head["beside"]), "60 px beside the head {head}");
    }
    // Knees and elbows (H36M 2, 5, 12, 15: right, left, left, right) in their side's colour:
    // orange on the right, blue on the left, whatever the lighting. Seen from the front left,
    // the second dancer's left leg hides its right knee at this moment: 7 of the 8.
    let rgb = |v: &serde_json::Value| -> Vec<i64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_i64().unwrap())
            .collect()
    };
    let orange = |c: &[i64]| c[0] > c[2] + 60;
    let blue = |c: &[i64]| c[2] > c[0] + 40;
    let mut right = 0;
    for joints in r["joints"].as_array().unwrap() {
        let j: Vec<Vec<i64>> = joints.as_array().unwrap().iter().map(rgb).collect();
        right += [orange(&j[0]), blue(&j[1]), blue(&j[2]), orange(&j[3])]
            .iter()
            .filter(|&&ok| ok)
            .count();
    }
    assert!(
        right >= 7,
        "{right} of 8 joints in their side's colour: {r}"
    );
    assert!(!skin(corner) && rgb(corner)[2] < 80, "{r}");
    // After a scrub to 10 s the audio clock and the frame agree within a frame.
    let time = r["at10"]["time"].as_f64().unwrap();
    let frame = r["at10"]["frame"].as_f64().unwrap();
    let audio = r["audio10"].as_f64().unwrap();
    assert!(
        (time - 10.0).abs() < 1e-3 && (audio - 10.0).abs() < 1e-3,
        "{r}"
    );
    assert!((frame / 24.0 - audio).abs() <= 1.0 / 24.0, "{r}");
    assert_eq!(r["rate"], 2.0, "the speed control sets the audio's rate");

    // Screenshots of the page itself opened at 0 s and at 5 s differ.
    let shot = |t: u32| {
        let png = dir.path().join(format!("shot{t}.png"));
        let mut c = chromium(&dir.path().join("profile"));
        c.arg("--window-size=1280,720")
            .arg(format!("--screenshot={}", png.display()))
            .arg(format!("file://{}#t={t}", page.display()));
        run(c);
        tiny_skia::Pixmap::load_png(&png).unwrap()
    };
    let (a, b) = (shot(0), shot(5));
    assert_eq!((a.width(), a.height()), (1280, 720));
    let changed = a
        .pixels()
        .iter()
        .zip(b.pixels())
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        changed > 2000,
        "screenshots at 0 s and 5 s differ in {changed} pixels"
    );
}

#[test]
fn pages_that_cannot_be_made_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dance.html");
    let long = dance(40.0, 0.0, "long.bvh");
    let e = write_page(std::slice::from_ref(&long), Some(&song()), &out)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sample-song.flac") && e.contains("shorter than the dance"),
        "{e}"
    );
    let short = dance(2.0, 0.0, "short.bvh");
    let odd = PageSong {
        path: dir.path().join("song.xyz"),
        seconds: 30.0,
    };
    let e = write_page(std::slice::from_ref(&short), Some(&odd), &out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("song.xyz"), "{e}");
    let missing = dir.path().join("missing").join("dance.html");
    let e = write_page(std::slice::from_ref(&short), None, &missing).unwrap_err();
    let text = format!("{e}");
    assert!(text.contains("missing"), "{text}");
    // Dancers of different skeletons.
    let cmu = DancerInput {
        path: PathBuf::from("cmu.bvh"),
        motion: io::read(&choreo_testdata::path("bvh/01_01.bvh")).unwrap(),
    };
    let e = write_page(&[short, cmu], None, &out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cmu.bvh") && e.contains("one skeleton"), "{e}");
    assert!(!out.exists(), "nothing was written");
}
