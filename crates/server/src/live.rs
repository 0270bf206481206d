//! Live dances over a WebSocket (`GET /v1/live`): the client sends a song, the server streams
//! one message per frame at the dance's frame rate while it samples the dance.
//!
//! One scheduler thread owns every live dance of every connection, in one
//! [`choreo::LiveCrowd`]: each turn it sends the frames that are due and keeps every dance
//! [`LEAD`] frames ahead of its clock, sampling the next frame of all the dances that need one
//! in one batch, so each weight is read once per frame for every client together and a frame
//! is late only when the machine cannot sample the dancers in real time. A connection never
//! waits on another: frames go out through a bounded queue per client, and a client that
//! reads too slowly loses frames (counted in `/metrics`) instead of holding the scheduler.
//!
//! The protocol (`docs/ARCHITECTURE.md` has it too):
//! 1. `GET /v1/live?dancers=N&seconds=S&seed=K...` upgrades to a WebSocket (the parameters
//!    are those of `POST /v1/dances`, without `format`);
//! 2. the client sends the song file as one binary message;
//! 3. the server answers one text message `{"type": "start", "fps", "frames", "dancers",
//!    "joints": [names], "frame_bytes"}`, then one binary message per frame: the frame index
//!    as a little-endian u32, then `dancers x joints x 3` little-endian f32 (metres, y up,
//!    dancer by dancer, joint by joint, x y z), then `{"type": "end"}` and a close;
//! 4. any error is `{"type": "error", "error": {"code", "message"}}` and a close.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use choreo::live::JOINTS;
use choreo::{DanceOptions, Dancer, LiveId};
use choreo_audio::SongFeatures;

use crate::error::ServeError;

/// Frames each live dance is sampled ahead of its clock (half a second at 24 fps): its
/// buffer against a turn that takes longer than a frame.
pub const LEAD: usize = 12;

/// Frames a client's send queue holds before new frames are dropped for it (2 s at 24 fps).
pub const CLIENT_QUEUE: usize = 48;

/// Upper bounds (ms) of the frame lateness histogram's buckets.
pub const LATENESS_BUCKETS_MS: [f64; 8] = [1.0, 5.0, 10.0, 21.0, 42.0, 84.0, 167.0, 333.0];

/// What the scheduler sends a connection.
pub enum Out {
    Start {
        frames: usize,
        dancers: usize,
        fps: f64,
    },
    Frame(Vec<u8>),
    End,
    Error(String),
}

/// A dance for the scheduler to start.
pub struct NewDance {
    pub features: Arc<SongFeatures>,
    pub options: DanceOptions,
    pub out: tokio::sync::mpsc::Sender<Out>,
}

/// Counters of the live side, for `/metrics`.
#[derive(Default)]
pub struct LiveMetrics {
    pub sessions: AtomicU64,
    pub dancers: AtomicU64,
    pub frames_sent: AtomicU64,
    pub frames_dropped: AtomicU64,
    /// Per bucket of [`LATENESS_BUCKETS_MS`] (the last one: above them all).
    pub lateness: [AtomicU64; 9],
    pub lateness_sum_us: AtomicU64,
}

impl LiveMetrics {
    fn record_lateness(&self, late: Duration) {
        let ms = late.as_secs_f64() * 1e3;
        let bucket = LATENESS_BUCKETS_MS
            .iter()
            .position(|&b| ms <= b)
            .unwrap_or(LATENESS_BUCKETS_MS.len());
        self.lateness[bucket].fetch_add(1, Ordering::Relaxed);
        self.lateness_sum_us
            .fetch_add(late.as_micros() as u64, Ordering::Relaxed);
    }
}

/// The scheduler thread and the way in to it.
pub struct Scheduler {
    tx: Mutex<Option<Sender<NewDance>>>,
    stop: Arc<AtomicBool>,
    handle: Mutex<Option<JoinHandle<()>>>,
}

impl Scheduler {
    pub fn start(dancer: Arc<Dancer>, metrics: Arc<LiveMetrics>) -> Result<Scheduler, ServeError> {
        let (tx, rx) = std::sync::mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("choreo-live-scheduler".into())
            .spawn(move || run(&dancer, &rx, &metrics, &stopping))
            .map_err(ServeError::Worker)?;
        Ok(Scheduler {
            tx: Mutex::new(Some(tx)),
            stop,
            handle: Mutex::new(Some(handle)),
        })
    }

    /// Hands a dance to the scheduler; false when it has stopped.
    pub fn add(&self, dance: NewDance) -> bool {
        let tx = self
            .tx
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        tx.as_ref().is_some_and(|tx| tx.send(dance).is_ok())
    }

    /// Ends every live dance (each client gets an error message) and joins the thread.
    pub fn shut_down(&self) {
        self.stop.store(true, Ordering::Relaxed);
        self.tx
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        let handle = self
            .handle
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        if let Some(h) = handle {
            let _ = h.join();
        }
    }
}

/// One live dance on the scheduler.
struct Session {
    id: LiveId,
    out: tokio::sync::mpsc::Sender<Out>,
    /// Frames made and not yet due, oldest first, and the index of the first.
    ahead: VecDeque<Vec<u8>>,
    next_due: usize,
    /// When frame 0 is due: set once the first frames are made, so the sampling of the lead
    /// does not count as lateness.
    clock: Option<Instant>,
    fps: f64,
    gone: bool,
}

impl Session {
    /// When `frame` is due; None before the clock starts.
    fn due(&self, frame: usize) -> Option<Instant> {
        self.clock
            .map(|c| c + Duration::from_secs_f64(frame as f64 / self.fps))
    }
}

fn run(dancer: &Dancer, rx: &Receiver<NewDance>, metrics: &LiveMetrics, stop: &AtomicBool) {
    let mut crowd = dancer.live_crowd();
    let mut sessions: Vec<Session> = Vec::new();
    let mut joints = Vec::new();
    let mut needing = Vec::new();
    loop {
        // New dances; with none running, wait for one.
        loop {
            let next = if sessions.is_empty() {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(d) => Some(d),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => return,
                }
            } else {
                match rx.try_recv() {
                    Ok(d) => Some(d),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            };
            let Some(new) = next else { break };
            match crowd.join(&new.features, &new.options) {
                Ok(id) => {
                    let fps = dancer.fps();
                    let _ = new.out.try_send(Out::Start {
                        frames: crowd.frames(id),
                        dancers: crowd.dancers(id),
                        fps,
                    });
                    sessions.push(Session {
                        id,
                        out: new.out,
                        ahead: VecDeque::new(),
                        next_due: 0,
                        clock: None,
                        fps,
                        gone: false,
                    });
                }
                Err(e) => {
                    let _ = new.out.try_send(Out::Error(e.to_string()));
                }
            }
        }
        if stop.load(Ordering::Relaxed) {
            for s in &sessions {
                let _ = s
                    .out
                    .try_send(Out::Error("the server is shutting down".into()));
            }
            return;
        }
        if sessions.is_empty() {
            continue;
        }
        // Send what is due and keep every dance LEAD frames ahead of its clock: take the frames
        // made, then sample the next frame of all the dances still short of their lead
        // together. Frames that fall due meanwhile go out between the steps, so the lead of
        // many dances that join at once does not hold back the frames of those already
        // dancing.
        loop {
            needing.clear();
            for s in &mut sessions {
                send_due(s, metrics);
                while !s.gone && s.ahead.len() < LEAD && crowd.ready(s.id) > 0 {
                    let index = s.next_due + s.ahead.len();
                    match crowd.next_frame(s.id, &mut joints) {
                        Ok(_) => s.ahead.push_back(encode(index, &joints)),
                        Err(e) => {
                            let _ = s.out.try_send(Out::Error(e.to_string()));
                            s.gone = true;
                        }
                    }
                }
                let more = crowd.ready(s.id) == 0 && !crowd.is_over(s.id);
                if !s.gone && s.ahead.len() < LEAD && more && !s.out.is_closed() {
                    needing.push(s.id);
                }
            }
            if needing.is_empty() {
                break;
            }
            crowd.step(&needing);
        }
        for s in &mut sessions {
            if s.clock.is_none() {
                s.clock = Some(Instant::now());
            }
            if s.out.is_closed() {
                s.gone = true;
            }
            let over = crowd.is_over(s.id) && s.ahead.is_empty();
            if over && !s.gone && s.out.try_send(Out::End).is_ok() {
                s.gone = true;
            }
            if s.gone {
                crowd.leave(s.id);
            }
        }
        sessions.retain(|s| !s.gone);
        // Sleep until the next frame is due (the making above may already have passed it).
        let next = sessions
            .iter()
            .filter(|s| !s.ahead.is_empty())
            .filter_map(|s| s.due(s.next_due))
            .min();
        let now = Instant::now();
        let wait = next.map_or(Duration::from_millis(2), |t| {
            t.saturating_duration_since(now)
        });
        std::thread::sleep(wait.min(Duration::from_millis(10)));
    }
}

/// Sends a session's frames that are due; a full queue drops the frame, a closed one ends the
/// session.
fn send_due(s: &mut Session, metrics: &LiveMetrics) {
    let now = Instant::now();
    while let Some(due) = s.due(s.next_due).filter(|&d| d <= now && !s.gone) {
        let Some(frame) = s.ahead.pop_front() else {
            break;
        };
        metrics.record_lateness(now - due);
        match s.out.try_send(Out::Frame(frame)) {
            Ok(()) => metrics.frames_sent.fetch_add(1, Ordering::Relaxed),
            Err(tokio::sync::mpsc::error::TrySendError::Full(_)) => {
                metrics.frames_dropped.fetch_add(1, Ordering::Relaxed)
            }
            Err(tokio::sync::mpsc::error::TrySendError::Closed(_)) => {
                s.gone = true;
                0
            }
        };
        s.next_due += 1;
    }
}

/// A frame message: the index (u32 LE), then every dancer's joints as f32 LE.
fn encode(index: usize, joints: &[[f32; 3]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + joints.len() * 12);
    out.extend_from_slice(&(index as u32).to_le_bytes());
    for j in joints {
        for v in j {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Bytes of one frame message for `dancers`.
pub fn frame_bytes(dancers: usize) -> usize {
    4 + dancers * JOINTS * 12
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo::{ModelSource, Precision};

    /// A client that never reads loses frames once its queue is full; the client beside it
    /// gets every frame of its dance, on time.
    #[test]
    fn a_client_that_does_not_read_loses_frames_and_delays_no_one() {
        let dancer = Arc::new(Dancer::load(&ModelSource::Default, Precision::F32).unwrap());
        let song =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac");
        let features = Arc::new(dancer.analyze(&song, &mut |_| {}).unwrap().features);
        let metrics = Arc::new(LiveMetrics::default());
        let scheduler = Scheduler::start(Arc::clone(&dancer), Arc::clone(&metrics)).unwrap();
        let dance = |seconds: f64, out| NewDance {
            features: Arc::clone(&features),
            options: DanceOptions {
                seconds: Some(seconds),
                ..DanceOptions::default()
            },
            out,
        };
        let (stuck_tx, _stuck) = tokio::sync::mpsc::channel(CLIENT_QUEUE);
        let (tx, mut rx) = tokio::sync::mpsc::channel(CLIENT_QUEUE);
        assert!(scheduler.add(dance(4.0, stuck_tx)));
        assert!(scheduler.add(dance(3.0, tx)));
        let started = Instant::now();
        let mut frames = 0;
        loop {
            match rx.blocking_recv() {
                Some(Out::Start { frames: f, .. }) => assert_eq!(f, 72),
                Some(Out::Frame(bytes)) => {
                    assert_eq!(u32::from_le_bytes(bytes[..4].try_into().unwrap()), frames);
                    frames += 1;
                }
                Some(Out::End) => break,
                Some(Out::Error(e)) => panic!("{e}"),
                None => panic!("the scheduler dropped a reading client"),
            }
        }
        assert_eq!(frames, 72);
        let took = started.elapsed();
        assert!(took < Duration::from_secs(6), "{took:?}");
        // The stuck client's dance runs 4 s: 96 frames, of which its queue holds 48 (and the
        // start message).
        let dropped = Instant::now();
        while metrics.frames_dropped.load(Ordering::Relaxed) < 96 - CLIENT_QUEUE as u64 + 1 {
            assert!(
                dropped.elapsed() < Duration::from_secs(10),
                "no frames were dropped"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        scheduler.shut_down();
    }
}
