//! The job store and its worker: jobs wait in a bounded queue, one worker thread dances them in
//! order with the one loaded model, and finished results stay in memory, bounded in count,
//! bytes and age.

use std::collections::{HashMap, VecDeque};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use choreo::Dancer;
use serde::Serialize;

use crate::Limits;
use crate::error::{ServeError, upload_error};
use crate::metrics::Metrics;
use crate::params::JobSpec;

/// Where a job is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting for the worker.
    Queued,
    /// Decoding the song and finding its beats.
    Analysing,
    /// Sampling the dancers.
    Dancing,
    /// Its results are ready.
    Done,
    /// It could not be danced (`error` says why).
    Failed,
    /// Deleted before it finished, or stopped by a shutdown.
    Cancelled,
}

impl JobStatus {
    pub fn finished(self) -> bool {
        matches!(
            self,
            JobStatus::Done | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

/// Progress and cancellation, shared with the worker without the store's lock.
#[derive(Default)]
struct Live {
    /// Progress in thousandths.
    permille: AtomicU32,
    cancel: AtomicBool,
}

pub struct Job {
    pub status: JobStatus,
    pub spec: JobSpec,
    song: Option<tempfile::TempPath>,
    live: Arc<Live>,
    created: Instant,
    finished: Option<Instant>,
    pub error: Option<String>,
    pub note: Option<String>,
    pub frames: usize,
    pub results: Vec<Vec<u8>>,
}

impl Job {
    pub fn progress(&self) -> f64 {
        match self.status {
            JobStatus::Done => 1.0,
            _ => f64::from(self.live.permille.load(Ordering::Relaxed)) / 1000.0,
        }
    }

    pub fn age_s(&self) -> f64 {
        self.created.elapsed().as_secs_f64()
    }

    fn result_bytes(&self) -> usize {
        self.results.iter().map(Vec::len).sum()
    }
}

#[derive(Default)]
pub struct State {
    pub jobs: HashMap<String, Job>,
    queue: VecDeque<String>,
    running: Option<String>,
    stopping: bool,
}

impl State {
    pub fn queued(&self) -> usize {
        self.queue.len()
    }

    pub fn running(&self) -> usize {
        usize::from(self.running.is_some())
    }

    pub fn result_bytes(&self) -> usize {
        self.jobs.values().map(Job::result_bytes).sum()
    }
}

pub struct Shared {
    state: Mutex<State>,
    wake: Condvar,
    pub limits: Limits,
    pub metrics: Metrics,
    pub rate: crate::rate::RateLimiter,
    /// The model's recommended music guidance and the sampler's number format.
    pub guidance: f32,
    pub precision: String,
    worker: Mutex<Option<JoinHandle<()>>>,
    /// The model, shared by the job worker, the live scheduler and the live song analysis.
    pub dancer: Arc<Dancer>,
    pub live: crate::live::Scheduler,
    /// The live songs analysed last.
    pub songs: crate::song_cache::SongCache,
    /// The live page served at `/`, made once.
    pub page: axum::body::Bytes,
    pub live_metrics: Arc<crate::live::LiveMetrics>,
}

impl Shared {
    pub fn start(dancer: Dancer, limits: Limits) -> Result<Arc<Shared>, ServeError> {
        let dancer = Arc::new(dancer);
        let live_metrics = Arc::new(crate::live::LiveMetrics::default());
        let live = crate::live::Scheduler::start(Arc::clone(&dancer), Arc::clone(&live_metrics))?;
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
            rate: crate::rate::RateLimiter::new(limits.submissions_per_minute),
            limits,
            metrics: Metrics::default(),
            guidance: dancer.sampling().music_guidance,
            precision: format!("{:?}", dancer.precision().precision).to_lowercase(),
            worker: Mutex::new(None),
            dancer: Arc::clone(&dancer),
            live,
            songs: crate::song_cache::SongCache::default(),
            page: choreo_render::live_page(&choreo_motion::Skeleton::h36m()).into(),
            live_metrics,
        });
        let worker = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("choreo-dance-worker".into())
            .spawn(move || worker.work(&dancer))
            .map_err(ServeError::Worker)?;
        *lock(&shared.worker) = Some(handle);
        Ok(shared)
    }

    /// The store, with expired results dropped.
    pub fn state(&self) -> MutexGuard<'_, State> {
        let mut state = lock(&self.state);
        let keep = self.limits.keep_results;
        state
            .jobs
            .retain(|_, j| j.finished.is_none_or(|t| t.elapsed() < keep));
        state
    }

    /// Queues a job; `Err` with the number queued when the queue is full or the server stops.
    pub fn submit(&self, spec: JobSpec, song: tempfile::TempPath) -> Result<String, usize> {
        let mut state = self.state();
        if state.stopping || state.queue.len() >= self.limits.max_queued {
            return Err(state.queue.len());
        }
        let id = new_id();
        state.jobs.insert(
            id.clone(),
            Job {
                status: JobStatus::Queued,
                spec,
                song: Some(song),
                live: Arc::default(),
                created: Instant::now(),
                finished: None,
                error: None,
                note: None,
                frames: 0,
                results: Vec::new(),
            },
        );
        state.queue.push_back(id.clone());
        self.metrics.submitted.fetch_add(1, Ordering::Relaxed);
        drop(state);
        self.wake.notify_all();
        Ok(id)
    }

    /// Cancels a job that has not finished, or forgets a finished one (freeing its results).
    /// Returns the job's status after the call, None when there is no such job.
    pub fn delete(&self, id: &str) -> Option<JobStatus> {
        let mut state = self.state();
        let job = state.jobs.get_mut(id)?;
        match job.status {
            JobStatus::Queued => {
                job.status = JobStatus::Cancelled;
                job.finished = Some(Instant::now());
                job.song = None;
                self.metrics.cancelled.fetch_add(1, Ordering::Relaxed);
                state.queue.retain(|q| q != id);
                Some(JobStatus::Cancelled)
            }
            JobStatus::Analysing | JobStatus::Dancing => {
                // The worker stops at its next frame and records the cancellation.
                job.live.cancel.store(true, Ordering::Relaxed);
                job.status = JobStatus::Cancelled;
                Some(JobStatus::Cancelled)
            }
            JobStatus::Done | JobStatus::Failed | JobStatus::Cancelled => {
                let status = job.status;
                state.jobs.remove(id);
                Some(status)
            }
        }
    }

    /// Stops taking jobs, cancels every unfinished one and joins the worker.
    pub fn shut_down(&self) {
        {
            let mut state = lock(&self.state);
            state.stopping = true;
            let queued: Vec<String> = state.queue.drain(..).collect();
            for id in queued.iter().chain(state.running.clone().iter()) {
                if let Some(job) = state.jobs.get_mut(id) {
                    job.live.cancel.store(true, Ordering::Relaxed);
                    job.status = JobStatus::Cancelled;
                    job.error = Some("the server shut down before the job finished".into());
                    job.song = None;
                    job.finished.get_or_insert_with(Instant::now);
                }
            }
        }
        self.wake.notify_all();
        if let Some(handle) = lock(&self.worker).take() {
            let _ = handle.join();
        }
        self.live.shut_down();
    }

    fn work(&self, dancer: &Dancer) {
        loop {
            let (id, spec, song, live) = {
                let mut state = lock(&self.state);
                loop {
                    if state.stopping {
                        return;
                    }
                    if let Some(id) = state.queue.pop_front() {
                        let Some(job) = state.jobs.get_mut(&id) else {
                            continue;
                        };
                        job.status = JobStatus::Analysing;
                        let taken = (job.spec.clone(), job.song.take(), Arc::clone(&job.live));
                        state.running = Some(id.clone());
                        break (id, taken.0, taken.1, taken.2);
                    }
                    state = self
                        .wake
                        .wait(state)
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                }
            };
            let started = Instant::now();
            let outcome = match song {
                Some(song) => self.dance(dancer, &id, &spec, &song, &live),
                None => Err("the uploaded song is gone".to_string()),
            };
            self.finish(&id, outcome, started.elapsed());
        }
    }

    /// Analyses and dances one job; the files' bytes, frames and a note, or why not.
    fn dance(
        &self,
        dancer: &Dancer,
        id: &str,
        spec: &JobSpec,
        song: &std::path::Path,
        live: &Live,
    ) -> Result<Danced, String> {
        let limit = self.limits.max_seconds;
        let analysis = dancer
            .analyze_with(
                song,
                dancer.beat_tracker(),
                spec.analysed_seconds(),
                &mut |f| {
                    live.permille.store((f * 200.0) as u32, Ordering::Relaxed);
                },
            )
            .map_err(|e| upload_error(&e, song))?;
        let duration_s = analysis.duration_s;
        let features = spec.joined_song(&Arc::new(analysis.features))?;
        if live.cancel.load(Ordering::Relaxed) {
            return Err(CANCELLED.into());
        }
        if let Some(job) = self.state().jobs.get_mut(id)
            && job.status == JobStatus::Analysing
        {
            job.status = JobStatus::Dancing;
        }
        let dances = dancer
            .dance_until(&features, &spec.options, &mut |done, frames| {
                let f = done as f64 / frames.max(1) as f64;
                live.permille
                    .store(200 + (f * 790.0) as u32, Ordering::Relaxed);
                if live.cancel.load(Ordering::Relaxed) {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            })
            .map_err(|e| match e {
                choreo::ChoreoError::Model(choreo_model::ModelError::Cancelled { .. }) => {
                    CANCELLED.to_string()
                }
                e => choreo::one_line(&e),
            })?;
        let names = file_names(spec);
        let results = dances
            .to_bytes(&names, &choreo_motion::io::WriteOptions::default())
            .map_err(|e| choreo::one_line(&e))?;
        let danced_s = dances.frames as f64 / dancer.fps();
        let note = (duration_s > spec.from_s + danced_s + 0.5 && !spec.seconds_asked
            && danced_s >= limit - 0.5)
            .then(|| format!("the song is longer than this server's {limit} s: its first {limit} s were danced"));
        Ok(Danced {
            frames: dances.frames,
            results,
            note,
        })
    }

    fn finish(&self, id: &str, outcome: Result<Danced, String>, took: Duration) {
        let mut state = self.state();
        state.running = None;
        let Some(job) = state.jobs.get_mut(id) else {
            return;
        };
        job.finished = Some(Instant::now());
        let cancelled = job.live.cancel.load(Ordering::Relaxed);
        match outcome {
            Ok(danced) if !cancelled => {
                let dancer_frames = (danced.frames * danced.results.len()) as u64;
                self.metrics.record_done(dancer_frames, took);
                job.status = JobStatus::Done;
                job.frames = danced.frames;
                job.results = danced.results;
                job.note = danced.note;
            }
            Err(message) if !cancelled && message != CANCELLED => {
                self.metrics.failed.fetch_add(1, Ordering::Relaxed);
                job.status = JobStatus::Failed;
                job.error = Some(message);
            }
            _ => {
                self.metrics.cancelled.fetch_add(1, Ordering::Relaxed);
                job.status = JobStatus::Cancelled;
            }
        }
        self.evict(&mut state);
    }

    /// Drops the oldest finished jobs while more are kept than the limits allow.
    fn evict(&self, state: &mut State) {
        let mut finished: Vec<(Instant, String)> = state
            .jobs
            .iter()
            .filter_map(|(id, j)| j.finished.map(|t| (t, id.clone())))
            .collect();
        finished.sort();
        let mut bytes = state.result_bytes();
        let mut kept = finished.len();
        for (_, id) in finished {
            if kept <= self.limits.max_kept && bytes <= self.limits.max_result_bytes {
                break;
            }
            if let Some(job) = state.jobs.remove(&id) {
                bytes -= job.result_bytes();
                kept -= 1;
            }
        }
    }
}

const CANCELLED: &str = "cancelled";

struct Danced {
    frames: usize,
    results: Vec<Vec<u8>>,
    note: Option<String>,
}

/// `dance.bvh` for one dancer, else `dance_01.bvh`, `dance_02.bvh`, ...: what each result is
/// offered as.
pub fn file_names(spec: &JobSpec) -> Vec<PathBuf> {
    choreo::output::numbered_names("dance", spec.format.ext(), spec.options.dancers)
        .into_iter()
        .map(PathBuf::from)
        .collect()
}

/// 128 random bits as hex: ids a client cannot guess or enumerate.
fn new_id() -> String {
    let bits: u128 = rand::random();
    format!("{bits:032x}")
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
