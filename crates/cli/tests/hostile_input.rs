//! Small crafted files whose numbers lie: a 1 Hz WAV, an NPZ zip bomb, an archive with a bad
//! CRC, model folders asking for a billion blocks, BVHs with 100k nested joints or a wrong
//! frame count, absurd flags. Each must end in a one-line error that names the file and the
//! field, never a panic, and no child may ever reach 1 GB of memory.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::{sample_song, text};

/// Peak resident memory allowed to any `choreo` run on these inputs (all under 10 MB).
const MAX_RSS_BYTES: i64 = 1 << 30;

/// Runs choreo in `cwd` under an 8 GB address-space limit (so a regression fails the test
/// instead of taking the machine) and checks that no child so far exceeded [`MAX_RSS_BYTES`].
fn choreo(args: &[&str], cwd: &Path) -> Output {
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(r#"ulimit -v 8000000 && exec "$0" "$@""#)
        .arg(env!("CARGO_BIN_EXE_choreo"))
        .args(args)
        .current_dir(cwd)
        .env_remove("CHOREO_MODEL")
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("choreo runs");
    // SAFETY: getrusage writes into the zeroed struct it is given and reads nothing else.
    let peak = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage);
        usage.ru_maxrss * 1024
    };
    assert!(
        peak < MAX_RSS_BYTES,
        "choreo {args:?} (or an earlier run) peaked at {} MB",
        peak >> 20
    );
    out
}

/// The run fails cleanly (exit 1, no panic) and its message contains every needle.
fn refuses(args: &[&str], cwd: &Path, needles: &[&str]) -> String {
    let out = choreo(args, cwd);
    let said = text(&out);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {said}");
    assert!(!said.contains("panicked"), "{args:?}: {said}");
    for n in needles {
        assert!(said.contains(n), "{args:?} should mention `{n}`: {said}");
    }
    said
}

/// An NPY file: a version-1 header for `descr` and `shape`, then `data`.
fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({shape}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// A zip archive of `(name, bytes)` members.
fn zip_of(path: &Path, members: &[(&str, &[u8])], method: zip::CompressionMethod) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in members {
        let opts = zip::write::FileOptions::default()
            .compression_method(method)
            .large_file(bytes.len() > u32::MAX as usize);
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// The 44-byte header of a 16-bit mono PCM WAV at `rate` Hz claiming `samples` samples.
fn wav_header(rate: u32, samples: u32) -> Vec<u8> {
    let data = samples * 2;
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes());
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * 2).to_le_bytes());
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&16u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&data.to_le_bytes());
    b
}

/// A 16-bit mono PCM WAV of `samples` zeros that claims `rate` Hz.
fn wav(path: &Path, rate: u32, samples: u32) {
    let mut b = wav_header(rate, samples);
    b.resize(b.len() + samples as usize * 2, 0);
    std::fs::write(path, b).unwrap();
}

/// A BVH of one root joint with `frames` frame lines under a header declaring `declared`.
fn bvh(path: &Path, declared: usize, frames: usize, frame_time: &str) {
    let mut s = String::from(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition \
         Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 10 0\n }\n}\nMOTION\n",
    );
    s += &format!("Frames: {declared}\nFrame Time: {frame_time}\n");
    for t in 0..frames {
        s += &format!("{t} 90 0 0 0 0\n");
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn a_wav_claiming_one_hertz_is_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    wav(&dir.path().join("slow.wav"), 1, 132_000);
    let song = "slow.wav";
    refuses(
        &["generate", song, "-o", "d.bvh"],
        dir.path(),
        &["slow.wav", "sample rate", "is 1,", "8000..=384000"],
    );
    refuses(
        &["audio", "info", song],
        dir.path(),
        &["slow.wav", "sample rate"],
    );
    assert!(!dir.path().join("d.bvh").exists());
}

#[test]
fn npy_and_npz_headers_and_archives_that_lie() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A shape whose element count overflows 64 bits (npyz alone would panic or wrap to 0).
    std::fs::write(
        d.join("huge.npy"),
        npy(
            "<f4",
            "4611686018427387904, 4611686018427387904, 3",
            &[0; 64],
        ),
    )
    .unwrap();
    refuses(
        &["motion", "info", "huge.npy"],
        d,
        &["huge.npy", "shape of `array`", "limit"],
    );
    // A shape within limits that the file is too short to hold.
    std::fs::write(d.join("short.npy"), npy("<f4", "1000, 17, 3", &[0; 400])).unwrap();
    refuses(
        &["motion", "info", "short.npy"],
        d,
        &["short.npy", "truncated"],
    );
    // A zip bomb: a 300 MB member of zeros in a file of a few hundred KB.
    let zeros = vec![0u8; 300 << 20];
    let bomb = npy("<f4", "1542000, 17, 3", &zeros);
    drop(zeros);
    zip_of(
        &d.join("bomb.npz"),
        &[("positions.npy", &bomb)],
        zip::CompressionMethod::Deflated,
    );
    drop(bomb);
    assert!(std::fs::metadata(d.join("bomb.npz")).unwrap().len() < 10 << 20);
    refuses(
        &["motion", "info", "bomb.npz"],
        d,
        &["bomb.npz", "`positions` unpacks to", "limit"],
    );
    // A stored (uncompressed) archive with one position byte flipped: the CRC must catch it.
    let floats: Vec<u8> = (0..2 * 17 * 3)
        .flat_map(|i| (i as f32 * 0.01).to_le_bytes())
        .collect();
    let good = npy("<f4", "2, 17, 3", &floats);
    zip_of(
        &d.join("ok.npz"),
        &[("positions.npy", &good)],
        zip::CompressionMethod::Stored,
    );
    let info = choreo(&["motion", "info", "ok.npz"], d);
    assert!(info.status.success(), "{}", text(&info));
    let mut bytes = std::fs::read(d.join("ok.npz")).unwrap();
    let at = bytes
        .windows(4)
        .position(|w| w == (20.0f32 * 0.01).to_le_bytes())
        .unwrap();
    bytes[at + 3] ^= 0x40;
    std::fs::write(d.join("crc.npz"), bytes).unwrap();
    refuses(
        &["motion", "info", "crc.npz"],
        d,
        &["crc.npz", "`positions`", "CRC"],
    );
}

/// A model-folder case: its name, the file and JSON field changed, the new value, and what
/// the refusal must say.
type Edit = (
    &'static str,
    &'static str,
    &'static [&'static str],
    serde_json::Value,
    &'static [&'static str],
);

#[test]
fn model_folders_asking_for_absurd_sizes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
    let song = sample_song();
    let song = song.to_str().unwrap();
    let cases: [Edit; 3] = [
        (
            "blocks",
            "config.json",
            &["pose", "n_blocks"],
            1_000_000_000u64.into(),
            &["config.json", "pose.n_blocks is 1000000000", "limit of 64"],
        ),
        (
            "window",
            "config.json",
            &["window"],
            1_000_000_000_000u64.into(),
            &["config.json", "window is 1000000000000"],
        ),
        (
            "fps",
            "preprocessing.json",
            &["fps"],
            1e9.into(),
            &["preprocessing.json", "fps is 1000000000", "1..=240"],
        ),
    ];
    for (name, file, field, value, needles) in cases {
        let model = dir.path().join(name);
        std::fs::create_dir(&model).unwrap();
        for f in ["config.json", "preprocessing.json", "weights.safetensors"] {
            std::fs::copy(shipped.join(f), model.join(f)).unwrap();
        }
        let path = model.join(file);
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut slot = &mut json;
        for key in field {
            slot = &mut slot[*key];
        }
        *slot = value;
        std::fs::write(&path, json.to_string()).unwrap();
        let m = model.to_str().unwrap();
        refuses(
            &["generate", song, "-o", "d.bvh", "--model", m],
            dir.path(),
            needles,
        );
    }
}

#[test]
fn bvh_files_that_lie_about_joints_frames_or_time() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 100k nested joints (0.8 MB): refused at the joint limit, not written out quadratically.
    let mut s = String::from(
        "HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 1..100_000 {
        s += &format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n");
    }
    s += "End Site\n{\nOFFSET 0 1 0\n}\n";
    s += &"}\n".repeat(100_000);
    s += "MOTION\nFrames: 0\nFrame Time: 0.04\n";
    std::fs::write(d.join("deep.bvh"), s).unwrap();
    refuses(
        &["motion", "convert", "deep.bvh", "deep2.bvh"],
        d,
        &["deep.bvh", "more than 1024 joints"],
    );
    assert!(!d.join("deep2.bvh").exists());
    bvh(&d.join("frames.bvh"), 10, 2752, "0.008333");
    refuses(
        &["motion", "info", "frames.bvh"],
        d,
        &[
            "frames.bvh",
            "`Frames: 10` but the file has 2752 frame lines",
        ],
    );
    bvh(&d.join("time.bvh"), 3, 3, "1e300");
    let said = refuses(
        &["motion", "convert", "time.bvh", "t.npz", "--fps", "24"],
        d,
        &["time.bvh", "Frame Time 1e300 s is outside"],
    );
    assert_eq!(said.matches("Frame Time").count(), 1, "said once: {said}");
    // A megabyte-long bad number is quoted by its first characters only.
    let mut long = std::fs::read_to_string(d.join("time.bvh")).unwrap();
    long = long.replace("1e300", "0.04").replacen(
        "0 90 0 0 0 0\n",
        &("9x".repeat(1 << 19) + " 0 0 0 0 0\n"),
        1,
    );
    std::fs::write(d.join("long.bvh"), long).unwrap();
    let said = refuses(&["motion", "info", "long.bvh"], d, &["long.bvh", "9x9x"]);
    assert!(said.len() < 1000, "{} bytes of message", said.len());
    // 1100 frames at 0.5 fps span 2198 s: at 1000 fps that is 2.2 M frames, over the limit.
    bvh(&d.join("slow.bvh"), 1100, 1100, "2");
    refuses(
        &["motion", "convert", "slow.bvh", "fast.npz", "--fps", "1000"],
        d,
        &["1000 fps", "resampled frame count is 2198001", "2000000"],
    );
    refuses(
        &["motion", "convert", "slow.bvh", "fast.npz", "--fps", "1e9"],
        d,
        &["--fps", "1000000000 fps is outside 0.5..=1000"],
    );
    assert!(!d.join("fast.npz").exists() && !d.join("t.npz").exists());
}

#[test]
fn flags_that_would_run_forever_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let song = sample_song();
    let s = song.to_str().unwrap();
    refuses(
        &["generate", s, "-o", "d.bvh", "--bone-redraws", "4000000000"],
        dir.path(),
        &["bone redraws", "at most 64", "4000000000"],
    );
    refuses(
        &[
            "generate",
            s,
            "-o",
            "d.bvh",
            "--dancers",
            "64",
            "--seconds",
            "3600",
        ],
        dir.path(),
        &["seconds", "at most 28800"],
    );
}

/// `--seconds` decodes only what it dances plus a margin: a 1 MB file whose header claims
/// 3 hours (cut after 60 s) dances 5 s without reaching the cut, and warns about it only when
/// the whole song is asked for.
#[test]
fn a_short_dance_reads_only_the_start_of_a_long_song() {
    let dir = tempfile::tempdir().unwrap();
    let rate = 8000u32;
    let mut b = wav_header(rate, 3 * 3600 * rate);
    // 60 s of a 120 BPM kick over a quiet tone.
    for i in 0..60 * rate {
        let t = f64::from(i) / f64::from(rate);
        let ph = t % 0.5;
        let kick = (-ph * 30.0).exp() * (2.0 * std::f64::consts::PI * 60.0 * ph).sin();
        let tone = 0.1 * (2.0 * std::f64::consts::PI * 440.0 * t).sin();
        b.extend_from_slice(&(((0.6 * kick + tone) * 32767.0) as i16).to_le_bytes());
    }
    std::fs::write(dir.path().join("long.wav"), b).unwrap();
    let short = choreo(
        &["generate", "long.wav", "-o", "short.bvh", "--seconds", "5"],
        dir.path(),
    );
    let said = text(&short);
    assert!(short.status.success(), "{said}");
    assert!(!said.contains("truncated"), "{said}");
    let whole = choreo(&["generate", "long.wav", "-o", "whole.bvh"], dir.path());
    let said = text(&whole);
    assert!(whole.status.success(), "{said}");
    assert!(
        said.contains("long.wav ends mid-stream (truncated?)"),
        "{said}"
    );
}

/// A multi-dancer write onto a disk that fills part-way (a 4 KB-page tmpfs with room for
/// the old files, the first new dancer and one page more) fails with a clear error, leaves
/// every old file as it was and no temporary. The tmpfs lives in a private mount namespace
/// (`unshare -rm`), so the checks run inside it and their results are copied out.
#[test]
fn a_disk_that_fills_mid_way_keeps_the_old_dancers() {
    if !std::process::Command::new("unshare")
        .args(["-rm", "true"])
        .status()
        .is_ok_and(|s| s.success())
    {
        eprintln!("skipped: this machine gives no mount namespace (unshare -rm) for a small disk");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    let song = song.to_str().unwrap();
    let names: Vec<String> = (1..=4).map(|k| format!("d_{k:02}.npz")).collect();
    let run = |seed: &str| {
        let args = [
            "generate",
            song,
            "-o",
            "d.npz",
            "--dancers",
            "4",
            "--seconds",
            "4",
        ];
        let o = choreo(&[&args[..], &["--seed", seed]].concat(), d);
        assert!(o.status.success(), "{}", text(&o));
        names
            .iter()
            .map(|n| std::fs::read(d.join(n)).unwrap())
            .collect::<Vec<_>>()
    };
    let new = run("2");
    let old = run("1");
    assert_ne!(old, new);
    let pages = |b: &Vec<u8>| b.len().div_ceil(4096);
    let room = old.iter().map(pages).sum::<usize>() + pages(&new[0]) + 1;
    assert!(
        pages(&new[1]) > 1,
        "the second dancer must not fit in one page"
    );
    std::fs::create_dir(d.join("disk")).unwrap();
    std::fs::create_dir(d.join("after")).unwrap();
    let script = format!(
        r#"set -e
mount -t tmpfs -o size={bytes} tmpfs disk
cp d_0*.npz disk/
cd disk
set +e
"$0" generate "$1" -o d.npz --dancers 4 --seconds 4 --seed 2 >../said 2>&1
echo $? >../status
cp -a . ../after/"#,
        bytes = room * 4096
    );
    let o = std::process::Command::new("unshare")
        .args(["-rm", "sh", "-c", &script])
        .arg(env!("CARGO_BIN_EXE_choreo"))
        .arg(song)
        .current_dir(d)
        .env_remove("CHOREO_MODEL")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let said = std::fs::read_to_string(d.join("said")).unwrap();
    let status = std::fs::read_to_string(d.join("status")).unwrap();
    assert_eq!(status.trim(), "1", "{said}");
    assert!(
        !said.contains("panicked") && !said.contains("drop failed"),
        "{said}"
    );
    // It ran out at the second dancer, after the first one's temporary was written.
    assert!(
        said.contains("d_02.npz") && said.contains("No space left on device"),
        "{said}"
    );
    let after = d.join("after");
    for (name, bytes) in names.iter().zip(&old) {
        assert_eq!(
            &std::fs::read(after.join(name)).unwrap(),
            bytes,
            "{name} changed"
        );
    }
    assert_eq!(temporaries(&after), Vec::<PathBuf>::new());
    assert_eq!(std::fs::read_dir(&after).unwrap().count(), 4);
}

/// The `.choreo-*` temporaries in `dir`.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(".choreo-"))
        })
        .collect()
}

/// Starts `choreo render` of a 20 s dance and returns it once its temporary video exists.
fn render_until_its_temporary_appears(dir: &Path) -> std::process::Child {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(["render", "d.bvh", "-o", "d.mp4"])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while temporaries(dir).is_empty() {
        assert!(child.try_wait().unwrap().is_none(), "render ended first");
        assert!(started.elapsed().as_secs() < 120, "no temporary appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child
}

#[test]
fn killed_runs_leave_no_temporaries_behind() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    let make_dance = &[
        "generate",
        song.to_str().unwrap(),
        "-o",
        "d.bvh",
        "--seconds",
        "20",
    ];
    assert!(choreo(make_dance, d).status.success());
    // SIGTERM (as from `kill` or a service manager): the handler removes the temporary.
    let child = render_until_its_temporary_appears(d);
    let term = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let status = child.wait_with_output().unwrap().status;
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert_eq!(temporaries(d), Vec::<PathBuf>::new());
    assert!(!d.join("d.mp4").exists());
    // SIGKILL cannot be caught: the temporary stays until the next run in that folder.
    let mut child = render_until_its_temporary_appears(d);
    child.kill().unwrap();
    child.wait().unwrap();
    // Its orphaned ffmpeg sees the end of its input and exits; give it a moment.
    std::thread::sleep(std::time::Duration::from_secs(2));
    assert_eq!(temporaries(d).len(), 1);
    assert!(choreo(make_dance, d).status.success());
    assert_eq!(temporaries(d), Vec::<PathBuf>::new());
}
