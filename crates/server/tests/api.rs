//! The server end to end on the shipped model and the bundled song: routes answer as the
//! OpenAPI document says, a dance comes back byte for byte as the library makes it, bad
//! requests get JSON errors naming the problem, and the queue, cancellation, rate limit and
//! shutdown behave.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::connect_info::ConnectInfo;
use axum::http::{HeaderMap, Request, StatusCode};
use choreo::{DanceOptions, Dancer, ModelSource, Precision};
use choreo_server::{Limits, Server};
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

fn song_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac")
}

fn dancer() -> Dancer {
    Dancer::load(&ModelSource::Default, Precision::F32).unwrap()
}

fn server(limits: Limits) -> Server {
    Server::start(dancer(), limits).unwrap()
}

const BOUNDARY: &str = "choreo-test-boundary-7c1f";

/// A multipart body: `(name, file name, bytes)` per field.
fn multipart(fields: &[(&str, Option<&str>, &[u8])]) -> Vec<u8> {
    let mut body = Vec::new();
    for (name, file, bytes) in fields {
        body.extend_from_slice(format!("--{BOUNDARY}\r\n").as_bytes());
        match file {
            Some(f) => body.extend_from_slice(
                format!(
                    "Content-Disposition: form-data; name=\"{name}\"; filename=\"{f}\"\r\n\
                     Content-Type: application/octet-stream\r\n\r\n"
                )
                .as_bytes(),
            ),
            None => body.extend_from_slice(
                format!("Content-Disposition: form-data; name=\"{name}\"\r\n\r\n").as_bytes(),
            ),
        }
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{BOUNDARY}--\r\n").as_bytes());
    body
}

fn upload(query: &str, body: Vec<u8>) -> Request<Body> {
    Request::post(format!("/v1/dances?{query}"))
        .header(
            "content-type",
            format!("multipart/form-data; boundary={BOUNDARY}"),
        )
        .body(Body::from(body))
        .unwrap()
}

fn song_upload(query: &str) -> Request<Body> {
    let song = std::fs::read(song_path()).unwrap();
    upload(query, multipart(&[("music", Some("song.flac"), &song)]))
}

struct Answer {
    status: StatusCode,
    headers: HeaderMap,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    /// The error body's code, checking its shape.
    fn error_code(&self) -> String {
        let v = self.json();
        assert!(
            v["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty()),
            "{v}"
        );
        v["error"]["code"].as_str().unwrap().to_string()
    }

    fn message(&self) -> String {
        self.json()["error"]["message"]
            .as_str()
            .unwrap()
            .to_string()
    }
}

async fn call(server: &Server, request: Request<Body>) -> Answer {
    let response = server.router().oneshot(request).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let body = response
        .into_body()
        .collect()
        .await
        .unwrap()
        .to_bytes()
        .to_vec();
    Answer {
        status,
        headers,
        body,
    }
}

async fn get(server: &Server, uri: &str) -> Answer {
    call(server, Request::get(uri).body(Body::empty()).unwrap()).await
}

/// Polls a job until it is finished; its last status.
async fn finished(server: &Server, id: &str) -> Value {
    let start = Instant::now();
    loop {
        let job = get(server, &format!("/v1/dances/{id}")).await.json();
        if ["done", "failed", "cancelled"].contains(&job["status"].as_str().unwrap()) {
            return job;
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "job never finished: {job}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_song_is_danced_and_each_dancer_comes_back_as_the_library_makes_it() {
    let server = server(Limits::default());
    let queued = call(
        &server,
        song_upload("dancers=2&seconds=4&seed=3&format=bvh"),
    )
    .await;
    assert_eq!(queued.status, StatusCode::ACCEPTED);
    let id = queued.json()["id"].as_str().unwrap().to_string();
    assert_eq!(id.len(), 32);
    assert_eq!(
        queued.headers["location"],
        format!("/v1/dances/{id}").as_str()
    );

    let job = finished(&server, &id).await;
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["frames"], 96);
    assert_eq!(job["progress"], 1.0);
    let results = job["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    assert_eq!(results[1]["file"], "dance_02.bvh");

    // The same dance made by the library directly.
    let dancer = dancer();
    let song = dancer
        .analyze_with(&song_path(), dancer.beat_tracker(), Some(4.0), &mut |_| {})
        .unwrap();
    let opts = DanceOptions {
        dancers: 2,
        seed: 3,
        seconds: Some(4.0),
        music_guidance: dancer.sampling().music_guidance,
        ..DanceOptions::default()
    };
    let names = ["a.bvh", "b.bvh"].map(PathBuf::from);
    let expected = dancer
        .dance(&song.features, &opts, &mut |_, _| {})
        .unwrap()
        .to_bytes(&names, &Default::default())
        .unwrap();
    for d in 1..=2 {
        let file = get(&server, &format!("/v1/dances/{id}/result?dancer={d}")).await;
        assert_eq!(file.status, StatusCode::OK);
        assert_eq!(
            file.headers["content-disposition"],
            format!("attachment; filename=\"dance_0{d}.bvh\"").as_str()
        );
        assert_eq!(
            file.body,
            expected[d - 1],
            "dancer {d} differs from the library's"
        );
        assert_eq!(results[d - 1]["bytes"], file.body.len());
    }
    let third = get(&server, &format!("/v1/dances/{id}/result?dancer=3")).await;
    assert_eq!(third.status, StatusCode::NOT_FOUND);
    assert_eq!(third.error_code(), "no_such_dancer");

    let metrics = String::from_utf8(get(&server, "/metrics").await.body).unwrap();
    assert!(
        metrics.contains("choreo_jobs_finished_total{outcome=\"done\"} 1"),
        "{metrics}"
    );
    assert!(
        metrics.contains("choreo_dancer_frames_total 192"),
        "{metrics}"
    );
    assert!(
        metrics.contains("# TYPE choreo_jobs_queued gauge"),
        "{metrics}"
    );

    // A finished job deleted is gone, its results with it.
    let deleted = call(
        &server,
        Request::delete(format!("/v1/dances/{id}"))
            .body(Body::empty())
            .unwrap(),
    )
    .await;
    assert_eq!(deleted.json()["deleted"], true);
    assert_eq!(
        get(&server, &format!("/v1/dances/{id}")).await.status,
        StatusCode::NOT_FOUND
    );
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_documented_route_answers_and_no_other_is_routed() {
    let server = server(Limits::default());
    let doc = get(&server, "/openapi.json").await.json();
    assert_eq!(doc["openapi"], "3.1.0");
    let mut documented: Vec<(String, String)> = doc["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(path, item)| {
            item.as_object()
                .unwrap()
                .keys()
                .map(|m| (m.clone(), path.clone()))
                .collect::<Vec<_>>()
        })
        .collect();
    let mut routed: Vec<(String, String)> = choreo_server::openapi::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    documented.sort();
    routed.sort();
    assert_eq!(documented, routed);

    for (method, path) in &routed {
        let uri = path.replace("{id}", "0123");
        let request = Request::builder()
            .method(method.to_uppercase().as_str())
            .uri(&uri)
            .body(Body::empty())
            .unwrap();
        let answer = call(&server, request).await;
        let documented_codes = doc["paths"][path][method]["responses"].as_object().unwrap();
        assert!(
            documented_codes.contains_key(answer.status.as_str()),
            "{method} {uri} answered {}, which the document does not list",
            answer.status
        );
        if !answer.status.is_success() {
            let code = answer.error_code();
            assert!(
                code != "no_such_route" && code != "method_not_allowed",
                "{method} {uri}"
            );
        }
    }
    let unknown = get(&server, "/v1/nope").await;
    assert_eq!(unknown.status, StatusCode::NOT_FOUND);
    assert_eq!(unknown.error_code(), "no_such_route");
    let wrong = call(
        &server,
        Request::put("/healthz").body(Body::empty()).unwrap(),
    )
    .await;
    assert_eq!(wrong.status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(wrong.error_code(), "method_not_allowed");
    let health = get(&server, "/healthz").await.json();
    assert_eq!(health["status"], "ok");
    assert_eq!(health["precision"], "f32");
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_json_errors_that_name_the_problem() {
    let server = server(Limits {
        max_upload_bytes: 4096,
        max_dancers: 4,
        ..Limits::default()
    });
    let bad =
        |query: &str, fields: &[(&str, Option<&str>, &[u8])]| upload(query, multipart(fields));
    let tiny: &[u8] = b"RIFF....WAVEfmt ";

    let cases: Vec<(Request<Body>, StatusCode, &str, &str)> = vec![
        (
            bad("", &[("seed", None, b"1")]),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "`music`",
        ),
        (
            bad("", &[("music", Some("s.wav"), b"")]),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "empty",
        ),
        (
            bad("dancers=5", &[("music", Some("s.wav"), tiny)]),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "`dancers`",
        ),
        (
            bad("colour=red", &[("music", Some("s.wav"), tiny)]),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "`colour`",
        ),
        (
            bad("format=mp4", &[("music", Some("s.wav"), tiny)]),
            StatusCode::BAD_REQUEST,
            "unsupported_format",
            "`mp4`",
        ),
        (
            bad(
                "",
                &[("music", Some("s.wav"), tiny), ("seconds", None, b"-3")],
            ),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "`seconds`",
        ),
        (
            bad(
                "seed=1",
                &[("music", Some("s.wav"), tiny), ("seed", None, b"2")],
            ),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "twice",
        ),
        (
            bad(
                "",
                &[
                    ("music", Some("s.wav"), tiny),
                    ("extra", Some("x.bin"), b"x"),
                ],
            ),
            StatusCode::BAD_REQUEST,
            "bad_request",
            "`extra`",
        ),
        (
            bad("", &[("music", Some("s.wav"), &[0u8; 5000])]),
            StatusCode::PAYLOAD_TOO_LARGE,
            "too_large",
            "4096",
        ),
        (
            Request::post("/v1/dances")
                .header("content-type", "application/json")
                .body(Body::from("{}"))
                .unwrap(),
            StatusCode::BAD_REQUEST,
            "bad_upload",
            "multipart/form-data",
        ),
        (
            Request::post("/v1/dances")
                .header(
                    "content-type",
                    format!("multipart/form-data; boundary={BOUNDARY}"),
                )
                .body(Body::from(format!(
                    "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"music\"\r\n\r\nabc"
                )))
                .unwrap(),
            StatusCode::BAD_REQUEST,
            "bad_upload",
            "upload",
        ),
    ];
    for (request, status, code, says) in cases {
        let what = format!("{} {}", request.method(), request.uri());
        let answer = call(&server, request).await;
        assert_eq!(
            answer.status,
            status,
            "{what}: {}",
            String::from_utf8_lossy(&answer.body)
        );
        assert_eq!(answer.error_code(), code, "{what}");
        assert!(
            answer.message().contains(says),
            "{what}: {}",
            answer.message()
        );
    }
    assert_eq!(
        get(&server, "/v1/dances/feed").await.error_code(),
        "no_such_job"
    );
    assert_eq!(
        get(&server, "/v1/dances/feed/result?page=2")
            .await
            .error_code(),
        "bad_request"
    );

    // Bytes that are no song: accepted (only the worker decodes), then failed with a message
    // about the upload that does not reveal where the server keeps it.
    let junk = vec![7u8; 3000];
    let queued = call(&server, bad("", &[("music", Some("s.mp3"), &junk)])).await;
    assert_eq!(queued.status, StatusCode::ACCEPTED);
    let id = queued.json()["id"].as_str().unwrap().to_string();
    let job = finished(&server, &id).await;
    assert_eq!(job["status"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(
        error.contains("the upload") && !error.contains("choreo-upload-"),
        "{error}"
    );
    let cause = error.strip_prefix("reading the song (the upload): ");
    assert!(cause.is_some_and(|c| !c.is_empty()), "{error}");
    let result = get(&server, &format!("/v1/dances/{id}/result")).await;
    assert_eq!(result.status, StatusCode::GONE);
    assert_eq!(result.error_code(), "no_result");
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_refuses_with_retry_after_and_deleting_cancels_at_once() {
    let server = server(Limits {
        max_queued: 1,
        ..Limits::default()
    });
    let submit = |q: &'static str| {
        let server = server.clone();
        async move { call(&server, song_upload(q)).await }
    };
    // A long job keeps the worker busy; one more fills the queue.
    let long = submit("dancers=16").await;
    assert_eq!(long.status, StatusCode::ACCEPTED);
    let long = long.json()["id"].as_str().unwrap().to_string();
    let start = Instant::now();
    while get(&server, &format!("/v1/dances/{long}")).await.json()["status"] == "queued" {
        assert!(start.elapsed() < Duration::from_secs(60));
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let waiting = submit("seconds=2").await;
    assert_eq!(waiting.status, StatusCode::ACCEPTED);
    let waiting = waiting.json()["id"].as_str().unwrap().to_string();
    let refused = submit("seconds=2").await;
    assert_eq!(refused.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(refused.error_code(), "queue_full");
    assert_eq!(refused.headers["retry-after"], "5");

    let not_ready = get(&server, &format!("/v1/dances/{long}/result")).await;
    assert_eq!(not_ready.status, StatusCode::CONFLICT);
    assert_eq!(not_ready.error_code(), "not_ready");

    for id in [&waiting, &long] {
        let deleted = call(
            &server,
            Request::delete(format!("/v1/dances/{id}"))
                .body(Body::empty())
                .unwrap(),
        )
        .await;
        assert_eq!(deleted.status, StatusCode::OK);
        assert_eq!(deleted.json()["status"], "cancelled");
    }
    // The running job stops at its next frame, not when its dance would have ended.
    let stopped = Instant::now();
    let job = finished(&server, &long).await;
    assert_eq!(job["status"], "cancelled");
    while get(&server, "/healthz").await.json()["running"] != 0 {
        assert!(
            stopped.elapsed() < Duration::from_secs(20),
            "the worker did not stop"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let gone = get(&server, &format!("/v1/dances/{long}/result")).await;
    assert_eq!(gone.status, StatusCode::GONE);
    let metrics = String::from_utf8(get(&server, "/metrics").await.body).unwrap();
    assert!(
        metrics.contains("choreo_jobs_finished_total{outcome=\"cancelled\"} 2"),
        "{metrics}"
    );
    assert!(
        metrics.contains("choreo_requests_refused_total{reason=\"queue_full\"} 1"),
        "{metrics}"
    );
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_client_has_its_own_submission_budget() {
    let server = server(Limits {
        submissions_per_minute: 2,
        ..Limits::default()
    });
    let from = |ip: [u8; 4]| {
        let mut request = upload("seconds=1", multipart(&[("seed", None, b"1")]));
        request
            .extensions_mut()
            .insert(ConnectInfo(SocketAddr::from((ip, 4000))));
        request
    };
    // The budget is spent by the request, even one refused for its content.
    for _ in 0..2 {
        assert_eq!(
            call(&server, from([10, 0, 0, 1])).await.status,
            StatusCode::BAD_REQUEST
        );
    }
    let limited = call(&server, from([10, 0, 0, 1])).await;
    assert_eq!(limited.status, StatusCode::TOO_MANY_REQUESTS);
    assert_eq!(limited.error_code(), "rate_limited");
    let wait: u64 = limited.headers["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=30).contains(&wait), "{wait}");
    assert_eq!(
        call(&server, from([10, 0, 0, 2])).await.status,
        StatusCode::BAD_REQUEST
    );
    server.shut_down();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serves_on_a_socket_and_shuts_down_cancelling_what_is_left() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let server = server(Limits::default());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(choreo_server::serve(listener, server.clone(), async {
        let _ = stopped.await;
    }));

    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut reply = String::new();
    stream.read_to_string(&mut reply).await.unwrap();
    assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");
    assert!(reply.contains("\"status\":\"ok\""), "{reply}");

    // A job left running when the server stops is cancelled, and serve returns.
    let job = call(&server, song_upload("dancers=16")).await.json();
    let id = job["id"].as_str().unwrap().to_string();
    stop.send(()).unwrap();
    tokio::time::timeout(Duration::from_secs(30), serving)
        .await
        .expect("serve did not return after the shutdown signal")
        .unwrap()
        .unwrap();
    let job = get(&server, &format!("/v1/dances/{id}")).await.json();
    assert_eq!(job["status"], "cancelled", "{job}");
    assert!(
        job["error"].as_str().unwrap().contains("shut down"),
        "{job}"
    );
    assert!(tokio::net::TcpStream::connect(addr).await.is_err());
}

/// Writes `head` (and `body`) on a fresh connection to `addr`; the whole reply.
async fn raw(addr: SocketAddr, head: &str, body: &[u8]) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply).await.unwrap();
    String::from_utf8_lossy(&reply).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_uploads_time_out_and_dropped_or_concurrent_connections_harm_nothing() {
    use tokio::io::AsyncWriteExt;
    let server = server(Limits {
        request_timeout: Duration::from_millis(500),
        submissions_per_minute: 1000,
        ..Limits::default()
    });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(choreo_server::serve(listener, server.clone(), async {
        let _ = stopped.await;
    }));
    let head = |length: usize| {
        format!(
            "POST /v1/dances HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Type: \
             multipart/form-data; boundary={BOUNDARY}\r\nContent-Length: {length}\r\n\r\n"
        )
    };
    let part = format!(
        "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"music\"; filename=\"a.wav\"\r\n\r\nRIFF"
    );

    // Half an upload, then nothing: a JSON 408 once the limit has passed.
    let started = Instant::now();
    let reply = raw(addr, &head(100_000), part.as_bytes()).await;
    assert!(reply.starts_with("HTTP/1.1 408"), "{reply}");
    assert!(reply.contains("\"code\":\"timeout\""), "{reply}");
    assert!(started.elapsed() < Duration::from_secs(10));

    // Half an upload, then the client is gone.
    for _ in 0..5 {
        let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
        stream.write_all(head(100_000).as_bytes()).await.unwrap();
        stream.write_all(part.as_bytes()).await.unwrap();
        drop(stream);
    }

    // Fifty clients at once, each asking for its health or sending a bad job: all answered.
    let clients: Vec<_> = (0..50)
        .map(|k| {
            tokio::spawn(async move {
                if k % 2 == 0 {
                    raw(
                        addr,
                        "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                        b"",
                    )
                    .await
                } else {
                    let body = multipart(&[("seed", None, b"1")]);
                    raw(addr, &head(body.len()), &body).await
                }
            })
        })
        .collect();
    for (k, client) in clients.into_iter().enumerate() {
        let reply = client.await.unwrap();
        let expected = if k % 2 == 0 {
            "HTTP/1.1 200"
        } else {
            "HTTP/1.1 400"
        };
        assert!(reply.starts_with(expected), "client {k}: {reply}");
    }
    let metrics = String::from_utf8(get(&server, "/metrics").await.body).unwrap();
    assert!(
        metrics.contains("choreo_jobs_submitted_total 0"),
        "{metrics}"
    );
    stop.send(()).unwrap();
    tokio::time::timeout(Duration::from_secs(30), serving)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
}
