//! `choreo serve`: dances over HTTP; the server is `choreo_server`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use choreo::{Dancer, ModelSource};

use crate::args::{PrecisionArg, positive};

/// Serve dances over HTTP: upload a song, get each dancer's file back.
///
/// One worker makes the dances in the order they arrive, with the model loaded once; the
/// requests only queue them. The routes (all documented at `/openapi.json`):
///
/// - `POST /v1/dances?dancers=2&seconds=30&format=glb` with the song in a multipart field
///   `music` queues a job and answers its id (202);
/// - `GET /v1/dances/{id}`: status (queued, analysing, dancing, done, failed, cancelled),
///   progress, and each dancer's result URL when done;
/// - `GET /v1/dances/{id}/result?dancer=K`: dancer K's file;
/// - `DELETE /v1/dances/{id}`: cancels a job, or frees a finished one's results;
/// - `GET /v1/live?dancers=N[&from=S]` (a WebSocket; `from` joins the song S seconds in):
///   send the song as one binary message, receive the
///   dance frame by frame at 24 fps while it is sampled (a `start` message, one binary message
///   per frame: the index as a u32, then dancers x 17 joints x 3 f32, little-endian; `end`);
/// - `GET /`: a web page that plays a live dance to a song you choose (or the sample song);
/// - `GET /healthz`, `GET /metrics` (Prometheus, with the live frames' lateness).
///
/// Every live dance of every connection is sampled in one batch per frame.
///
/// Every error is JSON: `{"error": {"code": ..., "message": ...}}`. Ctrl-C or SIGTERM stops
/// taking requests, cancels the jobs and live dances left and exits. `choreo bench serve`
/// measures how many live dancers this machine streams.
///
/// Example: `choreo serve --addr 127.0.0.1:8080`, then
/// `curl -F music=@song.mp3 'http://127.0.0.1:8080/v1/dances?dancers=2'`
#[derive(clap::Args)]
pub struct Args {
    /// Address to listen on. The default takes requests from this machine only; 0.0.0.0:8080
    /// takes them from anywhere (put it behind a proxy with TLS).
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    /// Model folder (default: the model shipped inside choreo).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The sampler's number format (see `choreo generate --help`).
    #[arg(long, value_enum, default_value_t = PrecisionArg::Auto)]
    precision: PrecisionArg,
    /// Most dancers in one job.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u16).range(1..=1024))]
    max_dancers: u16,
    /// Most seconds of music danced per job: longer songs are danced for their first this
    /// many seconds.
    #[arg(long, default_value_t = 600.0, value_parser = positive)]
    max_seconds: f64,
    /// Largest upload, MiB.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=4096))]
    max_upload_mib: u32,
    /// Jobs that may wait for the worker; more are refused with 503 and Retry-After.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    max_queued: u32,
    /// Jobs one client (IP address) may submit per minute.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    per_minute: u32,
    /// Minutes a finished job's results are kept (at most 256 jobs and 1 GiB of results are
    /// kept; the oldest go first).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    keep_minutes: u32,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let limits = choreo_server::Limits {
        max_upload_bytes: (args.max_upload_mib as usize) << 20,
        max_seconds: args.max_seconds,
        max_dancers: usize::from(args.max_dancers),
        max_queued: args.max_queued as usize,
        submissions_per_minute: args.per_minute,
        keep_results: Duration::from_secs(u64::from(args.keep_minutes) * 60),
        ..choreo_server::Limits::default()
    };
    let source = args.model.map_or(ModelSource::Default, ModelSource::Dir);
    let dancer = Dancer::load(&source, args.precision.policy())?;
    let listener = std::net::TcpListener::bind(&args.addr)
        .with_context(|| format!("--addr {}: cannot listen there", args.addr))?;
    let addr = listener.local_addr().context("reading the bound address")?;
    let precision = dancer.precision().precision;
    let server = choreo_server::Server::start(dancer, limits)?;
    println!("choreo serving on http://{addr} (sampler in {precision:?}); Ctrl-C stops it");
    choreo_server::run(listener, server)?;
    println!("stopped");
    Ok(())
}

/// Find how many live dancers this machine streams in real time.
///
/// Starts the server on a loopback port and connects WebSocket clients to `/v1/live`, each
/// streaming `--per-connection` dancers to SONG, more at every step (1, 2, 3, 4, 6, 8, 12, ...
/// connections), until 99 % of the frames no longer arrive within one frame period (42 ms at
/// 24 fps) of their clock or a frame is lost. Prints each step's lateness and the most dancers
/// sustained.
///
/// Example: `choreo bench serve assets/sample-song.flac --seconds 10`
#[derive(clap::Args)]
pub struct BenchArgs {
    /// The song every client streams (it must last at least `--seconds`).
    song: PathBuf,
    /// Seconds each step streams.
    #[arg(long, default_value_t = 10.0, value_parser = positive)]
    seconds: f64,
    /// Dancers per connection.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u16).range(1..=1024))]
    per_connection: u16,
    /// Stop the ladder at this many dancers.
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u16).range(1..=10_000))]
    max_dancers: u16,
    /// The sampler's number format.
    #[arg(long, value_enum, default_value_t = PrecisionArg::Auto)]
    precision: PrecisionArg,
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let song =
        std::fs::read(&args.song).with_context(|| format!("reading {}", args.song.display()))?;
    let dancer = Dancer::load(&ModelSource::Default, args.precision.policy())?;
    let precision = dancer.precision().precision;
    let guidance = dancer.sampling().music_guidance;
    let limits = choreo_server::Limits {
        max_live_dancers: usize::from(args.max_dancers),
        max_dancers: usize::from(args.per_connection),
        submissions_per_minute: 100_000,
        ..choreo_server::Limits::default()
    };
    let server = choreo_server::Server::start(dancer, limits)?;
    println!(
        "live dancers on {} threads, sampler in {precision:?}, music guidance {guidance}, {} per \
         connection, {} s per step",
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        args.per_connection,
        args.seconds
    );
    println!(
        "| connections | dancers | frames received | lateness p50 / p99 / max (ms) | first frame (ms) |"
    );
    println!("|---|---|---|---|---|");
    let best = choreo_server::load::ladder(
        server,
        &song,
        usize::from(args.per_connection),
        args.seconds,
        usize::from(args.max_dancers),
        &mut |s| {
            println!(
                "| {} | {} | {} / {} | {:.1} / {:.1} / {:.1} | {:.0} |",
                s.connections,
                s.dancers,
                s.frames_received,
                s.frames_expected,
                s.lateness_p50_ms,
                s.lateness_p99_ms,
                s.lateness_max_ms,
                s.first_frame_ms
            )
        },
    )?;
    println!("sustained: {best} live dancers (every frame, 99 % within 42 ms)");
    Ok(())
}
