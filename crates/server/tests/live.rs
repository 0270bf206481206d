//! Live dances over the WebSocket on a real socket: the frames arrive in order, at the dance's
//! frame rate, as the library's live dance makes them; refusals are JSON; a client that
//! leaves gives its seats back.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use choreo::{DanceOptions, Dancer, ModelSource, Precision};
use choreo_server::{Limits, Server};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;

fn song() -> Vec<u8> {
    std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac"))
        .unwrap()
}

async fn start(limits: Limits) -> (Server, SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let dancer = Dancer::load(&ModelSource::Default, Precision::F32).unwrap();
    let server = Server::start(dancer, limits).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(choreo_server::serve(listener, server.clone(), async {
        let _ = stopped.await;
    }));
    (server, addr, stop)
}

/// The default model in f32 and the sample song's first `seconds` as the server analyses a
/// live song.
fn analysed(seconds: f64) -> (Dancer, choreo_audio::SongFeatures) {
    let dancer = Dancer::load(&ModelSource::Default, Precision::F32).unwrap();
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac");
    let analysis = dancer
        .analyze_with(&path, dancer.beat_tracker(), Some(seconds), &mut |_| {})
        .unwrap();
    (dancer, analysis.features)
}

/// A frame message's joint coordinates (after its u32 index).
fn joint_values(frame: &[u8]) -> Vec<f32> {
    frame[4..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

fn text(m: &Message) -> Value {
    match m {
        Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("expected a text message, got {other:?}"),
    }
}

/// A plain HTTP GET; the reply's status line and body.
async fn http_get(addr: SocketAddr, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").as_bytes())
        .await
        .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).await.unwrap();
    reply
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_dance_streams_in_real_time_as_the_library_makes_it() {
    let (server, addr, _stop) = start(Limits::default()).await;
    let url = format!("ws://{addr}/v1/live?dancers=2&seconds=2&seed=5");
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    let sent = Instant::now();
    ws.send(Message::Binary(song().into())).await.unwrap();

    let start = text(&ws.next().await.unwrap().unwrap());
    assert_eq!(start["type"], "start", "{start}");
    assert_eq!(start["frames"], 48);
    assert_eq!(start["dancers"], 2);
    assert_eq!(start["fps"], 24.0);
    assert_eq!(start["joints"].as_array().unwrap().len(), 17);
    let frame_bytes = start["frame_bytes"].as_u64().unwrap() as usize;
    assert_eq!(frame_bytes, 4 + 2 * 17 * 12);

    let mut frames: Vec<(Instant, Vec<u8>)> = Vec::new();
    loop {
        match ws.next().await.unwrap().unwrap() {
            Message::Binary(b) => frames.push((Instant::now(), b.to_vec())),
            m @ Message::Text(_) => {
                assert_eq!(text(&m)["type"], "end");
                break;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(frames.len(), 48);
    let first = frames[0].0 - sent;
    assert!(
        first < Duration::from_secs(1),
        "the first frame took {first:?}"
    );
    // Paced at 24 fps: 47 frame periods between the first and the last (1.96 s).
    let span = frames[47].0 - frames[0].0;
    assert!(
        span > Duration::from_millis(1700) && span < Duration::from_millis(3500),
        "{span:?}"
    );

    // The same frames as the library's live dance of the same options.
    let (dancer, features) = analysed(2.0);
    let opts = DanceOptions {
        dancers: 2,
        seed: 5,
        seconds: Some(2.0),
        music_guidance: dancer.sampling().music_guidance,
        ..DanceOptions::default()
    };
    let mut live = dancer.live(&features, &opts).unwrap();
    let mut joints = Vec::new();
    for (f, (_, bytes)) in frames.iter().enumerate() {
        assert!(live.next_frame(&mut joints).unwrap());
        assert_eq!(bytes.len(), frame_bytes);
        assert_eq!(u32::from_le_bytes(bytes[..4].try_into().unwrap()), f as u32);
        let want: Vec<f32> = joints.iter().flatten().copied().collect();
        assert_eq!(joint_values(bytes), want, "frame {f}");
    }

    let metrics = http_get(addr, "/metrics").await;
    assert!(
        metrics.contains("choreo_live_frames_sent_total 48"),
        "{metrics}"
    );
    assert!(
        metrics.contains("choreo_live_frame_lateness_seconds_count 48"),
        "{metrics}"
    );
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_refusals_are_json_and_a_client_that_leaves_gives_its_seats_back() {
    let (server, addr, _stop) = start(Limits {
        max_live_dancers: 4,
        ..Limits::default()
    })
    .await;
    // Not a WebSocket, a parameter that does not apply, too many dancers.
    let plain = http_get(addr, "/v1/live").await;
    assert!(
        plain.starts_with("HTTP/1.1 426") && plain.contains("not_websocket"),
        "{plain}"
    );
    for (query, says) in [
        ("format=glb", "`format`"),
        ("beat_sync=false", "`beat_sync`"),
        ("dancers=5", "live dancers"),
    ] {
        let url = format!("ws://{addr}/v1/live?{query}");
        let err = tokio_tungstenite::connect_async(&url).await.unwrap_err();
        let tokio_tungstenite::tungstenite::Error::Http(response) = err else {
            panic!("{query}: {err}");
        };
        let body = String::from_utf8(response.body().clone().unwrap_or_default()).unwrap();
        assert!(body.contains(says), "{query}: {body}");
    }

    // Four dancers stream; a fifth is refused until they leave.
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/live?dancers=4"))
        .await
        .unwrap();
    ws.send(Message::Binary(song().into())).await.unwrap();
    assert_eq!(text(&ws.next().await.unwrap().unwrap())["type"], "start");
    assert!(matches!(
        ws.next().await.unwrap().unwrap(),
        Message::Binary(_)
    ));
    let refused = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/live")).await;
    assert!(refused.is_err());
    drop(ws);
    let left = Instant::now();
    loop {
        let metrics = http_get(addr, "/metrics").await;
        if metrics.contains("choreo_live_dancers 0") && metrics.contains("choreo_live_sessions 0") {
            break;
        }
        assert!(left.elapsed() < Duration::from_secs(10), "{metrics}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // A song that is no song: an error message, then the close.
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/v1/live"))
        .await
        .unwrap();
    ws.send(Message::Binary(vec![1u8; 500].into()))
        .await
        .unwrap();
    let error = text(&ws.next().await.unwrap().unwrap());
    assert_eq!(error["type"], "error", "{error}");
    assert_eq!(error["error"]["code"], "bad_song", "{error}");
    assert!(!error.to_string().contains("choreo-live-"), "{error}");
    // The message says what went wrong, not only which file.
    let message = error["error"]["message"].as_str().unwrap();
    let cause = message.strip_prefix("reading the song (the upload): ");
    assert!(cause.is_some_and(|c| !c.is_empty()), "{message}");
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_load_generator_times_every_frame_of_every_client() {
    let (server, addr, _stop) = start(Limits::default()).await;
    let step = choreo_server::load::live_load(addr, &song(), 3, 1, 1.5)
        .await
        .unwrap();
    assert_eq!((step.connections, step.dancers), (3, 3));
    assert_eq!(step.frames_expected, 3 * 36);
    assert_eq!(step.frames_received, step.frames_expected);
    assert!(step.lateness_p50_ms <= step.lateness_p99_ms);
    assert!(step.lateness_p99_ms <= step.lateness_max_ms);
    assert!(
        step.first_frame_ms > 0.0 && step.first_frame_ms < 5000.0,
        "{step:?}"
    );
    server.shut_down();
}

/// A dance that joins the song 8 s in starts there: its frames are the library's live dance to
/// the song from that frame on (the beats from then on), and a start past the song's end is
/// refused with a JSON error naming `from`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dance_joins_the_song_midway() {
    let (_server, addr, _stop) = start(Limits::default()).await;
    let url = format!("ws://{addr}/v1/live?dancers=1&seconds=1&seed=3&from=8&smooth=0");
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    ws.send(Message::Binary(song().into())).await.unwrap();
    let start = text(&ws.next().await.unwrap().unwrap());
    assert_eq!(start["frames"], 24, "{start}");
    let mut frames = Vec::new();
    loop {
        match ws.next().await.unwrap().unwrap() {
            Message::Binary(b) => frames.push(b.to_vec()),
            m @ Message::Text(_) => {
                assert_eq!(text(&m)["type"], "end");
                break;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    let (dancer, features) = analysed(9.0);
    let late = features.from_frame(8 * 24);
    assert!(!late.beat_frames.is_empty() && late.beat_frames[0] < 24);
    let opts = DanceOptions {
        dancers: 1,
        seed: 3,
        seconds: Some(1.0),
        smooth: 0.0,
        music_guidance: dancer.sampling().music_guidance,
        ..DanceOptions::default()
    };
    let mut live = dancer.live(&late, &opts).unwrap();
    let mut joints = Vec::new();
    assert_eq!(frames.len(), 24);
    for (f, bytes) in frames.iter().enumerate() {
        assert!(live.next_frame(&mut joints).unwrap());
        let want: Vec<f32> = joints.iter().flatten().copied().collect();
        assert_eq!(joint_values(bytes), want, "frame {f}");
    }
    // From the song's start the same seed dances otherwise: it hears other music.
    let mut first = dancer.live(&features, &opts).unwrap();
    let mut from_start = Vec::new();
    while first.next_frame(&mut joints).unwrap() {
        from_start.push(joints.clone());
    }
    let joined: Vec<Vec<f32>> = frames.iter().map(|b| joint_values(b)).collect();
    let from_start: Vec<Vec<f32>> = from_start
        .iter()
        .map(|j| j.iter().flatten().copied().collect())
        .collect();
    assert_ne!(joined, from_start);

    let url = format!("ws://{addr}/v1/live?dancers=1&seconds=1&from=40");
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    ws.send(Message::Binary(song().into())).await.unwrap();
    let error = text(&ws.next().await.unwrap().unwrap());
    assert_eq!(error["type"], "error", "{error}");
    let message = error["error"]["message"].as_str().unwrap();
    assert!(
        message.contains("`from`") && message.contains("32.0 s"),
        "{message}"
    );
}
