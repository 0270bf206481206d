//! The live page at `/` in a real browser (headless Chromium, which the set-up installs;
//! `CHOREO_CHROMIUM` names another): opened with the sample song, joining it 2 s in, it
//! connects to `/v1/live`, receives every frame of the dance without a gap, plays the song
//! from where the dance joined it, and draws dancers that move, in view, with their heads
//! where the frames put them. The test drives the browser over the DevTools
//! protocol, so the page runs in real time against the real server.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use choreo::{Dancer, ModelSource, Precision};
use choreo_server::{Limits, Server};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

async fn start() -> (SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let dancer = Dancer::load(&ModelSource::Default, Precision::F32).unwrap();
    let server = Server::start(dancer, Limits::default()).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(choreo_server::serve(listener, server, async {
        let _ = stopped.await;
    }));
    (addr, stop)
}

/// Chromium on `url`, and the DevTools WebSocket address it printed.
fn chromium(url: &str, profile: &std::path::Path) -> (Child, String) {
    let bin = std::env::var("CHOREO_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    let mut child = Command::new(bin)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-dev-shm-usage",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--autoplay-policy=no-user-gesture-required",
            "--mute-audio",
            "--remote-debugging-port=0",
            "--window-size=1280,720",
            url,
        ])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("chromium runs (the set-up installs it; CHOREO_CHROMIUM names another)");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(at) = line.find("ws://") {
                let _ = tx.send(line[at..].trim().to_string());
            }
        }
    });
    let ws = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("chromium printed its DevTools address");
    (child, ws)
}

/// A DevTools protocol connection: one command at a time, its result.
struct DevTools {
    ws: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    next: u64,
}

impl DevTools {
    async fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.next += 1;
        let mut msg = json!({ "id": self.next, "method": method, "params": params });
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .await
            .unwrap();
        loop {
            let Some(Ok(Message::Text(t))) = self.ws.next().await else {
                panic!("the DevTools connection closed");
            };
            let reply: Value = serde_json::from_str(t.as_str()).unwrap();
            if reply["id"] == json!(self.next) {
                assert!(reply.get("error").is_none(), "{method}: {reply}");
                return reply["result"].clone();
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_live_page_connects_and_its_dancers_move() {
    let (addr, _stop) = start().await;
    let profile = tempfile::tempdir().unwrap();
    let url = format!("http://{addr}/?song=sample&dancers=3&seconds=4&from=2");
    let (mut browser, devtools) = chromium(&url, profile.path());
    let (ws, _) = tokio_tungstenite::connect_async(&devtools).await.unwrap();
    let mut dt = DevTools { ws, next: 0 };

    // The page's target, then its state until the dance has ended.
    let started = Instant::now();
    let session = loop {
        let targets = dt.call(None, "Target.getTargets", json!({})).await;
        let page = targets["targetInfos"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| {
                t["type"] == "page" && t["url"].as_str().unwrap_or("").contains(&addr.to_string())
            })
            .cloned();
        if let Some(page) = page {
            let attached = dt
                .call(
                    None,
                    "Target.attachToTarget",
                    json!({ "targetId": page["targetId"], "flatten": true }),
                )
                .await;
            break attached["sessionId"].as_str().unwrap().to_string();
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no page target"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let expression = "JSON.stringify(window.choreo ? window.choreo.state() : null)";
    let state = loop {
        let r = dt
            .call(
                Some(&session),
                "Runtime.evaluate",
                json!({ "expression": expression, "returnByValue": true }),
            )
            .await;
        let state: Value =
            serde_json::from_str(r["result"]["value"].as_str().unwrap_or("null")).unwrap();
        if state["ended"] == json!(true) || !state["error"].is_null() {
            break state;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the dance did not end: {state}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    };
    eprintln!("the page saw: {state}");
    let _ = browser.kill();
    let _ = browser.wait();

    assert!(state["error"].is_null(), "{state}");
    assert_eq!(state["errors"], json!([]), "{state}");
    assert_eq!(state["connected"], json!(true), "{state}");
    assert_eq!(state["dancers"], json!(3), "{state}");
    // 4 s at 24 fps, every frame, none skipped.
    assert_eq!(state["expected"], json!(96), "{state}");
    assert_eq!(state["frames"], json!(96), "{state}");
    assert_eq!(state["gaps"], json!(0), "{state}");
    // The song plays where the dance joined it, 2 s in.
    let audio = state["audio_time"].as_f64().unwrap();
    assert!(audio >= 2.0, "the page's song is at {audio} s: {state}");
    // The dancers moved (some joint by more than 10 cm over the dance) and stay in view.
    let moved = state["moved"].as_f64().unwrap();
    assert!(moved > 0.1, "the joints moved at most {moved} m: {state}");
    let inside = state["inside"].as_f64().unwrap();
    assert!(inside > 0.99, "{inside} of the joints in view: {state}");
    // Each head is drawn where its joint projects (skin colour, whatever the lighting).
    let skin = |c: &Value| {
        let c: Vec<i64> = c
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        c[0] > 140 && c[0] > c[1] && c[1] > c[2] && c[0] - c[1] < 70
    };
    let heads = state["heads"].as_array().unwrap();
    assert_eq!(heads.len(), 3, "{state}");
    assert!(heads.iter().all(skin), "head pixels {heads:?}");
}
