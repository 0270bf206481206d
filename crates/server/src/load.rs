//! A load generator for the live stream: many WebSocket clients on loopback at once, each
//! timing the frames it receives against the dance's frame clock. `choreo bench serve` runs a
//! ladder of loads with it to find how many live dancers a machine sustains.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;

/// What one load step measured, every client together.
#[derive(Clone, Debug)]
pub struct LoadStep {
    pub connections: usize,
    pub dancers: usize,
    /// Frames the clients should have received, and did.
    pub frames_expected: usize,
    pub frames_received: usize,
    /// Lateness of each frame's arrival against its client's clock (the first frame's arrival
    /// plus index / fps), in ms.
    pub lateness_p50_ms: f64,
    pub lateness_p99_ms: f64,
    pub lateness_max_ms: f64,
    /// The slowest client's wait from sending its song to its first frame, ms.
    pub first_frame_ms: f64,
}

impl LoadStep {
    /// Every frame arrived and 99 % of them within one frame period.
    pub fn sustained(&self, fps: f64) -> bool {
        self.frames_received == self.frames_expected && self.lateness_p99_ms < 1e3 / fps
    }
}

struct ClientRun {
    expected: usize,
    arrivals: Vec<(u32, Instant)>,
    first_frame: Duration,
    fps: f64,
}

/// `connections` clients at once on `addr`, each streaming `dancers_per_connection` dancers to
/// `song` for `seconds`; every client gives up after `seconds` + 30 s.
pub async fn live_load(
    addr: SocketAddr,
    song: &[u8],
    connections: usize,
    dancers_per_connection: usize,
    seconds: f64,
) -> Result<LoadStep, String> {
    let url =
        format!("ws://{addr}/v1/live?dancers={dancers_per_connection}&seconds={seconds}&smooth=0");
    let deadline = Duration::from_secs_f64(seconds + 30.0);
    let clients: Vec<_> = (0..connections)
        .map(|_| {
            let (url, song) = (url.clone(), song.to_vec());
            tokio::spawn(async move {
                tokio::time::timeout(deadline, client(&url, song))
                    .await
                    .map_err(|_| "a client timed out".to_string())?
            })
        })
        .collect();
    let mut runs = Vec::new();
    for c in clients {
        runs.push(c.await.map_err(|e| e.to_string())??);
    }
    let mut lateness: Vec<f64> = Vec::new();
    let (mut expected, mut received, mut first) = (0, 0, 0f64);
    for run in &runs {
        expected += run.expected;
        received += run.arrivals.len();
        first = first.max(run.first_frame.as_secs_f64() * 1e3);
        if let Some(&(i0, t0)) = run.arrivals.first() {
            for &(i, t) in &run.arrivals {
                let due = t0 + Duration::from_secs_f64(f64::from(i - i0) / run.fps);
                lateness.push(t.saturating_duration_since(due).as_secs_f64() * 1e3);
            }
        }
    }
    lateness.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        lateness
            .get(((lateness.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    Ok(LoadStep {
        connections,
        dancers: connections * dancers_per_connection,
        frames_expected: expected,
        frames_received: received,
        lateness_p50_ms: quantile(0.5),
        lateness_p99_ms: quantile(0.99),
        lateness_max_ms: lateness.last().copied().unwrap_or(f64::NAN),
        first_frame_ms: first,
    })
}

async fn client(url: &str, song: Vec<u8>) -> Result<ClientRun, String> {
    let (mut ws, _) = tokio_tungstenite::connect_async(url)
        .await
        .map_err(|e| format!("connecting: {e}"))?;
    let sent = Instant::now();
    ws.send(Message::Binary(song.into()))
        .await
        .map_err(|e| format!("sending the song: {e}"))?;
    let mut run = ClientRun {
        expected: 0,
        arrivals: Vec::new(),
        first_frame: Duration::ZERO,
        fps: 24.0,
    };
    while let Some(message) = ws.next().await {
        match message.map_err(|e| format!("receiving: {e}"))? {
            Message::Binary(b) if b.len() >= 4 => {
                let now = Instant::now();
                if run.arrivals.is_empty() {
                    run.first_frame = now - sent;
                }
                let index = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                run.arrivals.push((index, now));
            }
            Message::Text(t) => {
                let v: serde_json::Value =
                    serde_json::from_str(t.as_str()).map_err(|e| e.to_string())?;
                match v["type"].as_str() {
                    Some("start") => {
                        run.expected = v["frames"].as_u64().unwrap_or(0) as usize;
                        run.fps = v["fps"].as_f64().unwrap_or(24.0);
                    }
                    Some("end") => break,
                    _ => return Err(format!("the server said {v}")),
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    Ok(run)
}

/// Serves `server` on a loopback port and raises the load step by step (1, 2, 3, 4, 6, 8, 12,
/// ... connections of `per_connection` dancers, up to `max_dancers`), each step streaming
/// `seconds` of `song`, until a step is not sustained ([`LoadStep::sustained`]). `report`
/// sees every step; returns the most dancers sustained (0 when not even the first was).
pub fn ladder(
    server: crate::Server,
    song: &[u8],
    per_connection: usize,
    seconds: f64,
    max_dancers: usize,
    report: &mut dyn FnMut(&LoadStep),
) -> Result<usize, crate::ServeError> {
    crate::runtime()?.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .map_err(crate::ServeError::Serve)?;
        let addr = listener.local_addr().map_err(crate::ServeError::Serve)?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let serving = tokio::spawn(crate::serve(listener, server, async {
            let _ = stopped.await;
        }));
        let mut best = 0;
        let mut connections = 1usize;
        while connections * per_connection <= max_dancers {
            let step = live_load(addr, song, connections, per_connection, seconds)
                .await
                .map_err(crate::ServeError::Load)?;
            report(&step);
            if !step.sustained(24.0) {
                break;
            }
            best = step.dancers;
            // 1, 2, 3, 4, 6, 8, 12, 16, ...: steps of a half or a third.
            connections = match connections {
                1..=3 => connections + 1,
                c if c.is_power_of_two() => c + c / 2,
                c => c / 3 * 4,
            };
        }
        let _ = stop.send(());
        let _ = serving.await;
        Ok(best)
    })
}
