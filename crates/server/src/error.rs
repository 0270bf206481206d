//! The server's own failures ([`ServeError`]) and the JSON errors its routes answer with
//! ([`ApiError`]).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Why the server could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The worker thread could not be started.
    #[error("starting the dance worker: {0}")]
    Worker(std::io::Error),
    /// Accepting or serving connections failed.
    #[error("serving: {0}")]
    Serve(std::io::Error),
    /// A load generator's client failed.
    #[error("load generator: {0}")]
    Load(String),
}

/// An error answer: a status code and `{"error": {"code": CODE, "message": MESSAGE}}`, where
/// CODE is a stable word a client can branch on and MESSAGE says what was wrong, naming the
/// parameter or field.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    /// Seconds after which a retry may succeed (queue full, rate limit).
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status,
            code,
            message: message.into(),
            retry_after_s: None,
        }
    }

    /// 400: a parameter or field of the request is wrong.
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }

    /// 404: no such job (never was, or expired, or deleted).
    pub fn no_job(id: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "no_such_job",
            format!("no dance job `{id}` (finished jobs are kept for a limited time)"),
        )
    }

    pub fn retry_after(mut self, seconds: u64) -> Self {
        self.retry_after_s = Some(seconds);
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::json!({
            "error": { "code": self.code, "message": self.message }
        });
        let mut response = (self.status, axum::Json(body)).into_response();
        if let Some(s) = self.retry_after_s {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response
    }
}

/// An error about a client's song on one line, its cause included, naming the song
/// "(the upload)" where it would show where the server keeps it.
pub fn upload_error(error: &(dyn std::error::Error + 'static), song: &std::path::Path) -> String {
    choreo::one_line(error).replace(&song.display().to_string(), "(the upload)")
}

impl From<axum::extract::multipart::MultipartError> for ApiError {
    fn from(e: axum::extract::multipart::MultipartError) -> Self {
        let status = e.status();
        let code = if status == StatusCode::PAYLOAD_TOO_LARGE {
            "too_large"
        } else {
            "bad_upload"
        };
        Self::new(
            status,
            code,
            format!("reading the upload: {}", e.body_text()),
        )
    }
}
