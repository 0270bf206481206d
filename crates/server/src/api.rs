//! The routes: parse, check, hand to the job store, answer in JSON.

use std::io::Write;
use std::net::{IpAddr, SocketAddr};

use axum::extract::connect_info::ConnectInfo;
use axum::extract::multipart::MultipartRejection;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{DefaultBodyLimit, FromRequestParts, Multipart, Path, RawQuery, State};
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{Value, json};

use crate::Server;
use crate::error::ApiError;
use crate::jobs::{Job, JobStatus, file_names};
use crate::params;

pub fn router(server: Server) -> Router {
    let limits = &server.shared.limits;
    // The multipart reader counts the body itself; the hard limit only adds room for the
    // part headers, so an oversized song is refused by our own JSON answer.
    let body_limit = limits.max_upload_bytes.saturating_add(64 << 10);
    let timeout = limits.request_timeout;
    Router::new()
        .route("/v1/dances", post(submit))
        .route("/v1/dances/{id}", get(status).delete(delete))
        .route("/v1/dances/{id}/result", get(result))
        .route("/v1/live", get(live))
        .route("/healthz", get(health))
        .route("/metrics", get(metrics))
        .route("/openapi.json", get(openapi))
        .route("/", get(page))
        .route("/v1/sample-song", get(sample_song))
        .fallback(no_route)
        .method_not_allowed_fallback(wrong_method)
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn(move |request, next| {
            within(timeout, request, next)
        }))
        .with_state(server)
}

/// Answers 408 (in JSON, as every error) when a request, reading its upload included, takes
/// longer than `limit`: a client trickling bytes cannot hold a connection and a temporary
/// file forever.
async fn within(
    limit: std::time::Duration,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    match tokio::time::timeout(limit, next.run(request)).await {
        Ok(response) => response,
        Err(_) => ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "timeout",
            format!(
                "the request took longer than this server's {} s",
                limit.as_secs_f64()
            ),
        )
        .into_response(),
    }
}

/// The client's IP address, when the server runs with connection info (tests may not).
pub struct ClientAddr(Option<IpAddr>);

impl<S: Send + Sync> FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientAddr(
            parts
                .extensions
                .get::<ConnectInfo<SocketAddr>>()
                .map(|c| c.0.ip()),
        ))
    }
}

/// Song extensions kept on the temporary upload (a hint for the decoder; nothing else of the
/// client's file name reaches the file system).
const SONG_EXTENSIONS: [&str; 11] = [
    "mp3", "flac", "ogg", "oga", "opus", "wav", "m4a", "aac", "mp4", "webm", "mka",
];

async fn submit(
    State(server): State<Server>,
    ClientAddr(client): ClientAddr,
    RawQuery(query): RawQuery,
    multipart: Result<Multipart, MultipartRejection>,
) -> Result<Response, ApiError> {
    let shared = &server.shared;
    rate_limit(&server, client)?;
    let mut multipart = multipart.map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad_upload",
            format!(
                "{}: send the song as multipart/form-data in a field named `music`",
                e.body_text()
            ),
        )
    })?;
    let mut pairs = query_pairs(query.as_deref());
    let max = shared.limits.max_upload_bytes;
    let mut song: Option<(tempfile::TempPath, usize)> = None;
    while let Some(mut field) = multipart.next_field().await? {
        let name = field.name().unwrap_or_default().to_string();
        if name == "music" {
            if song.is_some() {
                return Err(ApiError::bad_request("field `music` is given twice"));
            }
            let ext = field
                .file_name()
                .and_then(|f| f.rsplit_once('.'))
                .map(|(_, e)| e.to_ascii_lowercase())
                .filter(|e| SONG_EXTENSIONS.contains(&e.as_str()));
            let mut builder = tempfile::Builder::new();
            builder.prefix("choreo-upload-");
            let suffix = ext.map(|e| format!(".{e}"));
            if let Some(s) = &suffix {
                builder.suffix(s);
            }
            let mut file = builder.tempfile().map_err(server_error)?;
            let mut bytes = 0usize;
            while let Some(chunk) = field.chunk().await? {
                bytes += chunk.len();
                if bytes > max {
                    return Err(too_large(max));
                }
                file.write_all(&chunk).map_err(server_error)?;
            }
            file.flush().map_err(server_error)?;
            song = Some((file.into_temp_path(), bytes));
        } else if field.file_name().is_some() {
            return Err(ApiError::bad_request(format!(
                "field `{name}` is a file: the song goes in `music`, parameters are text fields"
            )));
        } else {
            let mut value = Vec::new();
            while let Some(chunk) = field.chunk().await? {
                value.extend_from_slice(&chunk);
                if value.len() > 256 {
                    return Err(ApiError::bad_request(format!(
                        "field `{name}` is longer than 256 bytes"
                    )));
                }
            }
            let value = String::from_utf8(value)
                .map_err(|_| ApiError::bad_request(format!("field `{name}` is not UTF-8 text")))?;
            pairs.push((name, value));
        }
    }
    let (song, bytes) =
        song.ok_or_else(|| ApiError::bad_request("no song: upload it in a field named `music`"))?;
    if bytes == 0 {
        return Err(ApiError::bad_request("field `music` is empty"));
    }
    let spec = params::parse(&pairs, &shared.limits, shared.guidance)?;
    let id = shared.submit(spec, song).map_err(|queued| {
        shared
            .metrics
            .refused_queue_full
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "queue_full",
            format!("{queued} jobs are waiting, this server's limit: try again shortly"),
        )
        .retry_after(5)
    })?;
    let body = {
        let state = shared.state();
        state.jobs.get(&id).map(|j| describe(&id, j))
    };
    let mut response = (StatusCode::ACCEPTED, Json(body.unwrap_or(Value::Null))).into_response();
    if let Ok(location) = HeaderValue::from_str(&format!("/v1/dances/{id}")) {
        response.headers_mut().insert(header::LOCATION, location);
    }
    Ok(response)
}

/// The query string's parameters, decoded, in order.
fn query_pairs(query: Option<&str>) -> Vec<(String, String)> {
    query
        .map(|q| form_urlencoded::parse(q.as_bytes()).into_owned().collect())
        .unwrap_or_default()
}

/// Takes one submission from `client`'s budget.
fn rate_limit(server: &Server, client: Option<IpAddr>) -> Result<(), ApiError> {
    let shared = &server.shared;
    if let Some(ip) = client
        && let Err(wait) = shared.rate.take(ip)
    {
        shared
            .metrics
            .refused_rate
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        return Err(ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "rate_limited",
            format!(
                "this client may start {} dances a minute",
                shared.limits.submissions_per_minute
            ),
        )
        .retry_after(wait));
    }
    Ok(())
}

/// Live dancers held by one connection, given back when it ends.
struct LiveSeats {
    metrics: std::sync::Arc<crate::live::LiveMetrics>,
    dancers: u64,
}

impl LiveSeats {
    /// Reserves `dancers` live dancers and a session, unless that would pass `max` dancers.
    fn take(
        metrics: &std::sync::Arc<crate::live::LiveMetrics>,
        dancers: u64,
        max: u64,
    ) -> Option<LiveSeats> {
        use std::sync::atomic::Ordering::Relaxed;
        metrics
            .dancers
            .fetch_update(Relaxed, Relaxed, |live| {
                (live + dancers <= max).then_some(live + dancers)
            })
            .ok()?;
        metrics.sessions.fetch_add(1, Relaxed);
        Some(LiveSeats {
            metrics: std::sync::Arc::clone(metrics),
            dancers,
        })
    }
}

impl Drop for LiveSeats {
    fn drop(&mut self) {
        self.metrics
            .dancers
            .fetch_sub(self.dancers, std::sync::atomic::Ordering::Relaxed);
        self.metrics
            .sessions
            .fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
    }
}

async fn live(
    State(server): State<Server>,
    ClientAddr(client): ClientAddr,
    RawQuery(query): RawQuery,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    rate_limit(&server, client)?;
    let ws = ws.map_err(|e| {
        ApiError::new(
            StatusCode::UPGRADE_REQUIRED,
            "not_websocket",
            format!("{}: /v1/live is a WebSocket", e.body_text()),
        )
    })?;
    let shared = &server.shared;
    let pairs = query_pairs(query.as_deref());
    if let Some((k, _)) = pairs
        .iter()
        .find(|(k, _)| ["format", "beat_sync", "path"].contains(&k.as_str()))
    {
        return Err(ApiError::bad_request(format!(
            "parameter `{k}` does not apply to live dances: their frames are sent as they are \
             sampled, in the one binary format /openapi.json describes, without the retiming \
             and the path that need the whole dance"
        )));
    }
    let spec = params::parse(&pairs, &shared.limits, shared.guidance)?;
    let max = shared.limits.max_live_dancers as u64;
    let seats = LiveSeats::take(&shared.live_metrics, spec.options.dancers as u64, max)
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "live_full",
                format!(
                    "{} live dancers are streaming and this server's limit is {max}",
                    shared
                        .live_metrics
                        .dancers
                        .load(std::sync::atomic::Ordering::Relaxed)
                ),
            )
            .retry_after(5)
        })?;
    let max_bytes = shared.limits.max_upload_bytes;
    Ok(ws
        .max_message_size(max_bytes)
        .max_frame_size(max_bytes)
        .on_upgrade(move |socket| live_session(server, spec, socket, seats)))
}

/// One live connection: the song in, the dance out frame by frame.
async fn live_session(
    server: Server,
    spec: params::JobSpec,
    mut socket: WebSocket,
    seats: LiveSeats,
) {
    let shared = &server.shared;
    let fail = |code: &str, message: String| {
        Message::Text(
            json!({ "type": "error", "error": { "code": code, "message": message } })
                .to_string()
                .into(),
        )
    };
    let song = match tokio::time::timeout(shared.limits.request_timeout, socket.recv()).await {
        Ok(Some(Ok(Message::Binary(bytes)))) if !bytes.is_empty() => bytes,
        Ok(Some(Ok(Message::Close(_)) | Err(_)) | None) => return,
        Ok(Some(Ok(_))) => {
            let _ = socket
                .send(fail(
                    "bad_request",
                    "send the song file as one binary message".into(),
                ))
                .await;
            return;
        }
        Err(_) => {
            let _ = socket
                .send(fail("timeout", "no song arrived in time".into()))
                .await;
            return;
        }
    };
    let seconds = spec.analysed_seconds();
    let analyse = || {
        let dancer = std::sync::Arc::clone(&shared.dancer);
        let song = song.clone();
        async move {
            tokio::task::spawn_blocking(move || analyse_song(&dancer, &song, seconds))
                .await
                .unwrap_or_else(|e| Err(format!("the analysis stopped: {e}")))
        }
    };
    let analysed = shared.songs.analysis(&song, seconds, analyse).await;
    // A dance that joins the song midway starts where `from` says.
    let features = match analysed.and_then(|f| spec.joined_song(&f)) {
        Ok(f) => f,
        Err(message) => {
            let _ = socket.send(fail("bad_song", message)).await;
            return;
        }
    };
    let (tx, mut rx) = tokio::sync::mpsc::channel(crate::live::CLIENT_QUEUE);
    let added = shared.live.add(crate::live::NewDance {
        features,
        options: spec.options.clone(),
        out: tx,
    });
    if !added {
        let _ = socket
            .send(fail("shutting_down", "the server is shutting down".into()))
            .await;
        return;
    }
    loop {
        tokio::select! {
            out = rx.recv() => {
                let message = match out {
                    Some(crate::live::Out::Start { frames, dancers, fps }) => Message::Text(
                        json!({
                            "type": "start",
                            "fps": fps,
                            "frames": frames,
                            "dancers": dancers,
                            "joints": choreo_motion::h36m::NAMES,
                            "frame_bytes": crate::live::frame_bytes(dancers),
                        })
                        .to_string()
                        .into(),
                    ),
                    Some(crate::live::Out::Frame(bytes)) => Message::Binary(bytes.into()),
                    Some(crate::live::Out::End) => {
                        let _ = socket
                            .send(Message::Text(json!({ "type": "end" }).to_string().into()))
                            .await;
                        let _ = socket.send(Message::Close(None)).await;
                        break;
                    }
                    Some(crate::live::Out::Error(message)) => {
                        let _ = socket.send(fail("live", message)).await;
                        break;
                    }
                    None => break,
                };
                if socket.send(message).await.is_err() {
                    break;
                }
            }
            incoming = socket.recv() => {
                if matches!(incoming, None | Some(Err(_)) | Some(Ok(Message::Close(_)))) {
                    break;
                }
            }
        }
    }
    drop(seats);
}

async fn status(
    State(server): State<Server>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let state = server.shared.state();
    let job = state.jobs.get(&id).ok_or_else(|| ApiError::no_job(&id))?;
    Ok(Json(describe(&id, job)))
}

async fn delete(
    State(server): State<Server>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let before = server
        .shared
        .delete(&id)
        .ok_or_else(|| ApiError::no_job(&id))?;
    let deleted = before.finished();
    Ok(Json(json!({
        "id": id,
        "status": if deleted { before } else { JobStatus::Cancelled },
        "deleted": deleted,
    })))
}

async fn result(
    State(server): State<Server>,
    Path(id): Path<String>,
    RawQuery(query): RawQuery,
) -> Result<Response, ApiError> {
    let mut dancer = 1usize;
    for (name, value) in query_pairs(query.as_deref()) {
        match name.as_str() {
            "dancer" => {
                dancer = value.parse().map_err(|_| {
                    ApiError::bad_request(format!(
                        "parameter `dancer`: `{value}` is not a whole number"
                    ))
                })?;
            }
            other => {
                return Err(ApiError::bad_request(format!(
                    "unknown parameter `{other}`: the only one is `dancer`"
                )));
            }
        }
    }
    let state = server.shared.state();
    let job = state.jobs.get(&id).ok_or_else(|| ApiError::no_job(&id))?;
    match job.status {
        JobStatus::Done => {}
        JobStatus::Queued | JobStatus::Analysing | JobStatus::Dancing => {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "not_ready",
                format!("job `{id}` is {:?}; its result is not ready", job.status).to_lowercase(),
            )
            .retry_after(1));
        }
        JobStatus::Failed | JobStatus::Cancelled => {
            let why = job.error.as_deref().unwrap_or("it was cancelled");
            return Err(ApiError::new(
                StatusCode::GONE,
                "no_result",
                format!("job `{id}` has no result: {why}"),
            ));
        }
    }
    let n = job.results.len();
    let bytes = dancer
        .checked_sub(1)
        .and_then(|d| job.results.get(d))
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                "no_such_dancer",
                format!("job `{id}` has dancers 1 to {n}, not {dancer}"),
            )
        })?;
    let name = file_names(&job.spec)[dancer - 1].display().to_string();
    let mut response = bytes.clone().into_response();
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(job.spec.format.media_type()),
    );
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        headers.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(response)
}

/// The song the project ships (`assets/sample-song.flac`), for the live page's sample song.
const SAMPLE_SONG: &[u8] = include_bytes!("../../../assets/sample-song.flac");

async fn page(State(server): State<Server>) -> Response {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        server.shared.page.clone(),
    )
        .into_response()
}

async fn sample_song() -> Response {
    ([(header::CONTENT_TYPE, "audio/flac")], SAMPLE_SONG).into_response()
}

async fn health(State(server): State<Server>) -> Json<Value> {
    let shared = &server.shared;
    let state = shared.state();
    Json(json!({
        "status": "ok",
        "precision": shared.precision,
        "music_guidance": shared.guidance,
        "queued": state.queued(),
        "running": state.running(),
    }))
}

async fn metrics(State(server): State<Server>) -> Response {
    let text = {
        let store = {
            let state = server.shared.state();
            crate::metrics::StoreGauges {
                queued: state.queued(),
                running: state.running(),
                result_bytes: state.result_bytes(),
            }
        };
        server
            .shared
            .metrics
            .render(&store, &server.shared.live_metrics)
    };
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
        )],
        text,
    )
        .into_response()
}

async fn openapi(State(server): State<Server>) -> Json<Value> {
    Json(crate::openapi::document(&server.shared.limits))
}

async fn no_route() -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        "no_such_route",
        "no such route: /openapi.json lists them",
    )
}

async fn wrong_method() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "this route does not take that method: /openapi.json lists them",
    )
}

/// A job as `GET /v1/dances/{id}` describes it.
fn describe(id: &str, job: &Job) -> Value {
    let o = &job.spec.options;
    let results: Vec<Value> = if job.status == JobStatus::Done {
        file_names(&job.spec)
            .iter()
            .zip(&job.results)
            .enumerate()
            .map(|(d, (name, bytes))| {
                json!({
                    "dancer": d + 1,
                    "file": name.display().to_string(),
                    "bytes": bytes.len(),
                    "url": format!("/v1/dances/{id}/result?dancer={}", d + 1),
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    json!({
        "id": id,
        "status": job.status,
        "progress": (job.progress() * 1000.0).round() / 1000.0,
        "age_s": (job.age_s() * 10.0).round() / 10.0,
        "params": {
            "seconds": o.seconds,
            "dancers": o.dancers,
            "seed": o.seed,
            "temperature": o.temperature,
            "format": job.spec.format.ext(),
            "music_guidance": o.music_guidance,
            "beat_sync": o.beat_sync,
            "path": match o.path { choreo::PathMode::Anchored => "anchored", choreo::PathMode::Fixed => "fixed" },
            "smooth": o.smooth,
        },
        "frames": job.frames,
        "error": job.error,
        "note": job.note,
        "results": results,
    })
}

fn too_large(max: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "too_large",
        format!("the upload is larger than this server's {max} bytes"),
    )
}

fn server_error(e: std::io::Error) -> ApiError {
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "storage",
        format!("storing the upload: {e}"),
    )
}

/// A live song's features (cut to `seconds`), or why it is not a song.
fn analyse_song(
    dancer: &choreo::Dancer,
    song: &[u8],
    seconds: Option<f64>,
) -> crate::song_cache::Analysis {
    let mut file = tempfile::Builder::new()
        .prefix("choreo-live-")
        .tempfile()
        .map_err(|e| format!("storing the song: {e}"))?;
    file.write_all(song)
        .and_then(|()| file.flush())
        .map_err(|e| format!("storing the song: {e}"))?;
    let path = file.into_temp_path();
    dancer
        .analyze_with(&path, dancer.beat_tracker(), seconds, &mut |_| {})
        .map(|a| std::sync::Arc::new(a.features))
        .map_err(|e| crate::error::upload_error(&e, &path))
}
