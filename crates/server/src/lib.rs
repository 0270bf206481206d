//! `choreo serve`: dances made to uploaded songs, over HTTP.
//!
//! A client uploads a song (`POST /v1/dances`, multipart), gets a job id back at once, follows
//! the job (`GET /v1/dances/{id}`) and downloads each dancer's file when it is done
//! (`GET /v1/dances/{id}/result?dancer=K`). One worker thread makes the dances in order, so a
//! queue of jobs never oversubscribes the cores the sampler already uses; the HTTP side only
//! parses, queues and answers. Live clients (`GET /v1/live`, a WebSocket) send a song and get
//! the dance frame by frame at 24 fps while it is sampled, every live dance stepped by one
//! scheduler thread ([`live`]). `/openapi.json` documents every route (a test
//! keeps it true), `/metrics` speaks Prometheus' text format, and every error is a JSON body
//! `{"error": {"code", "message"}}` with its status code.
//!
//! - [`Limits`]: what one request, one client and the whole server may ask for;
//! - [`Server`]: the loaded model and its job store, [`Server::router`] the routes;
//! - [`serve`]: runs the server on a listener until a shutdown signal, then cancels what is
//!   left and stops the worker;
//! - [`load`]: a loopback load generator for the live stream (`choreo bench serve`).

#![forbid(unsafe_code)]

mod api;
mod error;
mod jobs;
pub mod live;
pub mod load;
mod metrics;
pub mod openapi;
mod params;
mod rate;
mod song_cache;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

pub use error::ServeError;
pub use jobs::JobStatus;

use choreo::Dancer;

/// What one request, one client and the whole server may ask for. Every number a request
/// carries is checked against these before anything is allocated from it.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Bytes of one upload (the whole multipart body).
    pub max_upload_bytes: usize,
    /// Seconds of music danced per job: longer songs are danced for their first this many
    /// seconds (the job's status says so), and a request asking for more is refused.
    pub max_seconds: f64,
    /// Dancers in one job.
    pub max_dancers: usize,
    /// Jobs waiting for the worker; a full queue answers 503 with `Retry-After`.
    pub max_queued: usize,
    /// Finished jobs kept with their results; the oldest go first.
    pub max_kept: usize,
    /// Bytes of results kept in memory, all jobs together; the oldest go first.
    pub max_result_bytes: usize,
    /// How long a finished job's results are kept.
    pub keep_results: Duration,
    /// Jobs one client (by IP address) may submit per minute.
    pub submissions_per_minute: u32,
    /// How long a request (reading its upload included) may take before it is answered 408;
    /// also how long a live client has to send its song.
    pub request_timeout: Duration,
    /// Live dancers streaming at once, all connections together; more are refused with 503.
    pub max_live_dancers: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_upload_bytes: 64 << 20,
            max_seconds: 600.0,
            max_dancers: 64,
            max_queued: 16,
            max_kept: 256,
            max_result_bytes: 1 << 30,
            keep_results: Duration::from_secs(3600),
            submissions_per_minute: 30,
            request_timeout: Duration::from_secs(120),
            max_live_dancers: 256,
        }
    }
}

/// A loaded model, its job store and worker: what the routes share.
#[derive(Clone)]
pub struct Server {
    shared: Arc<jobs::Shared>,
}

impl Server {
    /// Starts the worker thread that will make every job's dances with `dancer`.
    pub fn start(dancer: Dancer, limits: Limits) -> Result<Server, ServeError> {
        Ok(Server {
            shared: jobs::Shared::start(dancer, limits)?,
        })
    }

    /// Every route, documented in [`openapi::document`].
    pub fn router(&self) -> axum::Router {
        api::router(self.clone())
    }

    /// Stops taking jobs, cancels the queued ones and the one being danced, and waits for the
    /// worker to stop. Idempotent.
    pub fn shut_down(&self) {
        self.shared.shut_down();
    }
}

/// Serves `server` on `listener` until `shutdown` completes (e.g. [`shutdown_signal`]), then
/// lets open requests finish, cancels the jobs left and stops the worker.
pub async fn serve(
    listener: tokio::net::TcpListener,
    server: Server,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let app = server
        .router()
        .into_make_service_with_connect_info::<SocketAddr>();
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(ServeError::Serve);
    let worker = server.clone();
    // Joining the worker blocks: not on the runtime's own threads.
    let _ = tokio::task::spawn_blocking(move || worker.shut_down()).await;
    served
}

/// [`serve`] on its own runtime until Ctrl-C or SIGTERM: what `choreo serve` runs on a
/// listener it bound (and printed) itself.
pub fn run(listener: std::net::TcpListener, server: Server) -> Result<(), ServeError> {
    runtime()?.block_on(async move {
        listener.set_nonblocking(true).map_err(ServeError::Serve)?;
        let listener = tokio::net::TcpListener::from_std(listener).map_err(ServeError::Serve)?;
        serve(listener, server, shutdown_signal()).await
    })
}

/// The runtime the server's requests run on: two threads answer them, the dancing happens
/// on the job worker, the live scheduler and the sampler's pool.
fn runtime() -> Result<tokio::runtime::Runtime, ServeError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(ServeError::Serve)
}

/// Completes on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut term) => {
                term.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = interrupt => {}
        () = terminate => {}
    }
}
