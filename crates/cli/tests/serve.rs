//! `choreo serve` as a user runs it: it says where it listens, makes a dance that a plain
//! HTTP client uploads and downloads, and stops cleanly on SIGTERM.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{choreo, sample_song, text};

/// One HTTP/1.1 request on a fresh connection; the status line's code and the body.
fn http(addr: &str, head: &str, body: &[u8]) -> (u16, Vec<u8>) {
    let mut stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    stream.write_all(head.as_bytes()).unwrap();
    stream.write_all(body).unwrap();
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply).unwrap();
    let split = reply.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let status = String::from_utf8_lossy(&reply[9..12]).parse().unwrap();
    (status, reply[split + 4..].to_vec())
}

fn json(body: &[u8]) -> serde_json::Value {
    serde_json::from_slice(body)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(body)))
}

#[test]
fn serve_dances_an_upload_over_http_and_stops_on_sigterm() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(["serve", "--addr", "127.0.0.1:0", "--precision", "f32"])
        .env_remove("CHOREO_MODEL")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();

    let song = std::fs::read(sample_song()).unwrap();
    let boundary = "serve-test-boundary";
    let mut body = format!(
        "--{boundary}\r\nContent-Disposition: form-data; name=\"music\"; filename=\"song.flac\"\r\n\r\n"
    )
    .into_bytes();
    body.extend_from_slice(&song);
    body.extend_from_slice(format!("\r\n--{boundary}--\r\n").as_bytes());
    let head = format!(
        "POST /v1/dances?seconds=3&format=json HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\
         Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    let (status, reply) = http(&addr, &head, &body);
    assert_eq!(status, 202, "{}", String::from_utf8_lossy(&reply));
    let id = json(&reply)["id"].as_str().unwrap().to_string();

    let get = |path: &str| {
        http(
            &addr,
            &format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"),
            b"",
        )
    };
    let start = Instant::now();
    loop {
        let job = json(&get(&format!("/v1/dances/{id}")).1);
        if job["status"] == "done" {
            break;
        }
        assert!(job["status"] != "failed", "{job}");
        assert!(start.elapsed() < Duration::from_secs(120), "{job}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let (status, dance) = get(&format!("/v1/dances/{id}/result"));
    assert_eq!(status, 200);
    let dance = json(&dance);
    assert_eq!(dance["fps"], 24.0, "{}", &dance.to_string()[..200]);

    // SAFETY: kill only sends a signal to our own child process.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "serve ignored SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    assert!(status.success(), "exit {status:?}");
    assert!(rest.contains("stopped"), "{rest}");
}

#[test]
fn serve_refuses_an_address_it_cannot_listen_on() {
    let dir = tempfile::tempdir().unwrap();
    let o = choreo(&["serve", "--addr", "not-an-address"], dir.path());
    assert!(!o.status.success());
    assert!(text(&o).contains("--addr not-an-address"), "{}", text(&o));
}
