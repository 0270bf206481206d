//! Counters for `/metrics`, written in Prometheus' text exposition format.

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use crate::live::{LATENESS_BUCKETS_MS, LiveMetrics};

/// What the job store holds now.
pub struct StoreGauges {
    pub queued: usize,
    pub running: usize,
    pub result_bytes: usize,
}

#[derive(Default)]
pub struct Metrics {
    pub submitted: AtomicU64,
    pub done: AtomicU64,
    pub failed: AtomicU64,
    pub cancelled: AtomicU64,
    /// Requests refused, by reason.
    pub refused_queue_full: AtomicU64,
    pub refused_rate: AtomicU64,
    /// Frames made, all dancers together.
    pub dancer_frames: AtomicU64,
    /// Seconds the worker spent on finished jobs, in microseconds.
    pub busy_us: AtomicU64,
    /// Dancer-frames per second of the last finished job, as f64 bits.
    last_fps_bits: AtomicU64,
}

impl Metrics {
    pub fn record_done(&self, dancer_frames: u64, took: Duration) {
        self.done.fetch_add(1, Ordering::Relaxed);
        self.dancer_frames
            .fetch_add(dancer_frames, Ordering::Relaxed);
        self.busy_us
            .fetch_add(took.as_micros() as u64, Ordering::Relaxed);
        let fps = dancer_frames as f64 / took.as_secs_f64().max(1e-9);
        self.last_fps_bits.store(fps.to_bits(), Ordering::Relaxed);
    }

    /// The exposition text, with the job store's gauges and the live side's counters.
    pub fn render(&self, store: &StoreGauges, live: &LiveMetrics) -> String {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        let mut out = String::new();
        let mut metric = |name: &str, kind: &str, help: &str, samples: &[(&str, f64)]| {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} {kind}");
            for (labels, value) in samples {
                let _ = writeln!(out, "{name}{labels} {value}");
            }
        };
        metric(
            "choreo_jobs_queued",
            "gauge",
            "Dance jobs waiting for the worker.",
            &[("", store.queued as f64)],
        );
        metric(
            "choreo_jobs_running",
            "gauge",
            "Dance jobs being analysed or danced.",
            &[("", store.running as f64)],
        );
        metric(
            "choreo_jobs_submitted_total",
            "counter",
            "Dance jobs accepted.",
            &[("", get(&self.submitted) as f64)],
        );
        metric(
            "choreo_jobs_finished_total",
            "counter",
            "Dance jobs finished, by outcome.",
            &[
                ("{outcome=\"done\"}", get(&self.done) as f64),
                ("{outcome=\"failed\"}", get(&self.failed) as f64),
                ("{outcome=\"cancelled\"}", get(&self.cancelled) as f64),
            ],
        );
        metric(
            "choreo_requests_refused_total",
            "counter",
            "Job submissions refused, by reason.",
            &[
                (
                    "{reason=\"queue_full\"}",
                    get(&self.refused_queue_full) as f64,
                ),
                ("{reason=\"rate_limited\"}", get(&self.refused_rate) as f64),
            ],
        );
        metric(
            "choreo_dancer_frames_total",
            "counter",
            "Frames danced, all dancers together.",
            &[("", get(&self.dancer_frames) as f64)],
        );
        metric(
            "choreo_worker_busy_seconds_total",
            "counter",
            "Seconds the worker spent on finished jobs (analysis, sampling, writing).",
            &[("", get(&self.busy_us) as f64 / 1e6)],
        );
        metric(
            "choreo_last_job_frames_per_second",
            "gauge",
            "Dancer-frames per second of the last finished job, analysis included.",
            &[("", f64::from_bits(get(&self.last_fps_bits)))],
        );
        metric(
            "choreo_result_bytes",
            "gauge",
            "Bytes of finished results kept in memory.",
            &[("", store.result_bytes as f64)],
        );
        metric(
            "choreo_live_sessions",
            "gauge",
            "Live WebSocket connections.",
            &[("", get(&live.sessions) as f64)],
        );
        metric(
            "choreo_live_dancers",
            "gauge",
            "Live dancers streaming, all connections together.",
            &[("", get(&live.dancers) as f64)],
        );
        metric(
            "choreo_live_frames_sent_total",
            "counter",
            "Live frames handed to their connections.",
            &[("", get(&live.frames_sent) as f64)],
        );
        metric(
            "choreo_live_frames_dropped_total",
            "counter",
            "Live frames dropped because their client read too slowly.",
            &[("", get(&live.frames_dropped) as f64)],
        );
        // The lateness histogram: cumulative buckets, as Prometheus wants them.
        let mut samples: Vec<(String, f64)> = Vec::new();
        let mut total = 0u64;
        for (k, bound) in LATENESS_BUCKETS_MS.iter().enumerate() {
            total += get(&live.lateness[k]);
            samples.push((format!("_bucket{{le=\"{}\"}}", bound / 1e3), total as f64));
        }
        total += get(&live.lateness[LATENESS_BUCKETS_MS.len()]);
        samples.push(("_bucket{le=\"+Inf\"}".into(), total as f64));
        samples.push(("_sum".into(), get(&live.lateness_sum_us) as f64 / 1e6));
        samples.push(("_count".into(), total as f64));
        let borrowed: Vec<(&str, f64)> = samples.iter().map(|(l, v)| (l.as_str(), *v)).collect();
        metric(
            "choreo_live_frame_lateness_seconds",
            "histogram",
            "How late each live frame was handed to its connection, against its due time.",
            &borrowed,
        );
        out
    }
}
