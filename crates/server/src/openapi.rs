//! The OpenAPI 3.1 document served at `/openapi.json`. The server's tests send a request to
//! every route it lists and check that each answers as documented, and that the router has no
//! route it does not list.

use serde_json::{Value, json};

use crate::Limits;

/// Every (method, path) the router serves, in the document's path syntax.
pub const ROUTES: [(&str, &str); 10] = [
    ("get", "/"),
    ("get", "/v1/sample-song"),
    ("post", "/v1/dances"),
    ("get", "/v1/live"),
    ("get", "/v1/dances/{id}"),
    ("delete", "/v1/dances/{id}"),
    ("get", "/v1/dances/{id}/result"),
    ("get", "/healthz"),
    ("get", "/metrics"),
    ("get", "/openapi.json"),
];

fn error_response(description: &str) -> Value {
    json!({
        "description": description,
        "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Error" } } }
    })
}

fn query(name: &str, schema: Value, description: &str) -> Value {
    json!({ "name": name, "in": "query", "required": false, "schema": schema, "description": description })
}

/// The document, with this server's limits in it.
pub fn document(limits: &Limits) -> Value {
    let id = json!({ "name": "id", "in": "path", "required": true, "schema": { "type": "string" },
        "description": "The job id that POST /v1/dances returned." });
    let job = json!({ "$ref": "#/components/schemas/Job" });
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "choreo serve",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Dances made to uploaded songs. Upload a song, follow the job, \
                download each dancer's file. Every error is a JSON body with a stable `code`."
        },
        "paths": {
            "/v1/dances": { "post": {
                "summary": "Queue a dance to an uploaded song",
                "parameters": [
                    query("seconds", json!({"type": "number", "exclusiveMinimum": 0, "maximum": limits.max_seconds}),
                        "Dance the first this many seconds (default: the whole song, up to the server's limit)."),
                    query("dancers", json!({"type": "integer", "minimum": 1, "maximum": limits.max_dancers, "default": 1}),
                        "Dancers sampled together, each with its own random stream."),
                    query("seed", json!({"type": "integer", "minimum": 0, "default": 0}),
                        "Seed of all randomness: the same song, model and seed give the same dance."),
                    query("temperature", json!({"type": "number", "exclusiveMinimum": 0, "maximum": 10, "default": 0.7}),
                        "Sampling temperature."),
                    query("format", json!({"type": "string", "enum": ["bvh", "npz", "json", "glb", "vrma", "vmd"], "default": "bvh"}),
                        "The result files' format."),
                    query("music_guidance", json!({"type": "number", "minimum": 0, "maximum": 10}),
                        "Classifier-free music guidance (default: the model's recommendation)."),
                    query("beat_sync", json!({"type": "boolean", "default": true}),
                        "Retime each dancer's motion beats onto the music's beats."),
                    query("path", json!({"type": "string", "enum": ["anchored", "fixed"], "default": "anchored"}),
                        "anchored: the dancers travel on their planted feet; fixed: on one spot."),
                    query("smooth", json!({"type": "number", "minimum": 0, "default": 1}),
                        "Hodrick-Prescott lambda the dance is smoothed with (0: raw samples)."),
                    query("from", json!({"type": "number", "minimum": 0, "default": 0}),
                        "Start the dance this many seconds into the song (the song's beats from there on)."),
                ],
                "requestBody": {
                    "required": true,
                    "description": "multipart/form-data: the song (any common audio format) in a \
                        file field `music`; the parameters may also be sent as text fields.",
                    "content": { "multipart/form-data": { "schema": {
                        "type": "object", "required": ["music"],
                        "properties": { "music": { "type": "string", "format": "binary",
                            "maxLength": limits.max_upload_bytes } } } } }
                },
                "responses": {
                    "202": { "description": "Queued; `Location` names the job.", "content": { "application/json": { "schema": job } } },
                    "400": error_response("A parameter or field is wrong (the message names it)."),
                    "413": error_response("The upload is larger than the server's limit."),
                    "429": error_response("This client submitted too many jobs; see Retry-After."),
                    "503": error_response("The queue is full; see Retry-After.")
                }
            }},
            "/v1/dances/{id}": {
                "get": {
                    "summary": "A job's status and progress",
                    "parameters": [id],
                    "responses": {
                        "200": { "description": "The job.", "content": { "application/json": { "schema": job } } },
                        "404": error_response("No such job, or its results expired.")
                    }
                },
                "delete": {
                    "summary": "Cancel a job, or forget a finished one and its results",
                    "parameters": [id],
                    "responses": {
                        "200": { "description": "Cancelled or deleted.", "content": { "application/json": { "schema": {
                            "type": "object", "properties": {
                                "id": { "type": "string" }, "status": { "type": "string" },
                                "deleted": { "type": "boolean" } } } } } },
                        "404": error_response("No such job.")
                    }
                }
            },
            "/v1/dances/{id}/result": { "get": {
                "summary": "One dancer's file",
                "parameters": [id, query("dancer", json!({"type": "integer", "minimum": 1, "default": 1}), "Which dancer (1-based).")],
                "responses": {
                    "200": { "description": "The file, in the job's format (Content-Disposition names it).",
                        "content": { "application/octet-stream": {}, "application/json": {}, "model/gltf-binary": {} } },
                    "404": error_response("No such job or dancer."),
                    "409": error_response("Not finished yet; see Retry-After."),
                    "410": error_response("The job failed or was cancelled (the message says why).")
                }
            }},
            "/v1/live": { "get": {
                "summary": "A live dance over a WebSocket, streamed frame by frame while it is sampled",
                "description": "Upgrade to a WebSocket with the same query parameters as POST \
                    /v1/dances (except `format`), send the song file as one binary message, and \
                    receive a text message {\"type\": \"start\", \"fps\", \"frames\", \"dancers\", \
                    \"joints\", \"frame_bytes\"}, then one binary message per frame at `fps`: the \
                    frame index (u32, little-endian), then dancers x joints x 3 f32 (little-endian; \
                    metres, y up; dancer by dancer, joint by joint, x y z), then {\"type\": \"end\"}. \
                    Errors are {\"type\": \"error\", \"error\": {\"code\", \"message\"}}. A client \
                    that reads too slowly loses frames rather than delaying anyone.",
                "parameters": [
                    query("dancers", json!({"type": "integer", "minimum": 1, "maximum": limits.max_dancers, "default": 1}), "Dancers."),
                    query("seconds", json!({"type": "number", "exclusiveMinimum": 0, "maximum": limits.max_seconds}), "Seconds danced."),
                    query("seed", json!({"type": "integer", "minimum": 0, "default": 0}), "Seed."),
                    query("temperature", json!({"type": "number", "exclusiveMinimum": 0, "maximum": 10, "default": 0.7}), "Sampling temperature."),
                    query("music_guidance", json!({"type": "number", "minimum": 0, "maximum": 10}), "Music guidance."),
                    query("smooth", json!({"type": "number", "minimum": 0, "default": 1}), "Above 0: the causal smoothing of live frames."),
                    query("from", json!({"type": "number", "minimum": 0, "default": 0}), "Join the song this many seconds in: the dance starts from a seed pose there and hears the beats from then on."),
                ],
                "responses": {
                    "101": { "description": "Switching to the WebSocket protocol." },
                    "400": error_response("A parameter is wrong."),
                    "426": error_response("Not a WebSocket request."),
                    "429": error_response("This client started too many dances; see Retry-After."),
                    "503": error_response("The server streams as many live dancers as it may; see Retry-After.")
                }
            }},
            "/healthz": { "get": {
                "summary": "Liveness, the sampler's format and the queue",
                "responses": { "200": { "description": "Serving.", "content": { "application/json": {} } } }
            }},
            "/metrics": { "get": {
                "summary": "Prometheus metrics (text exposition format)",
                "responses": { "200": { "description": "Counters and gauges.", "content": { "text/plain": {} } } }
            }},
            "/openapi.json": { "get": {
                "summary": "This document",
                "responses": { "200": { "description": "OpenAPI 3.1.", "content": { "application/json": {} } } }
            }},
            "/": { "get": {
                "summary": "The live page",
                "description": "A self-contained web page that sends a song (a file, or the sample song) to /v1/live and draws the dancers streamed back while the song plays in the browser.",
                "responses": { "200": { "description": "HTML.", "content": { "text/html": {} } } }
            }},
            "/v1/sample-song": { "get": {
                "summary": "The sample song",
                "description": "The 32-second FLAC the project ships, for trying the live page without a song at hand.",
                "responses": { "200": { "description": "FLAC audio.", "content": { "audio/flac": {} } } }
            }}
        },
        "components": { "schemas": {
            "Error": { "type": "object", "required": ["error"], "properties": { "error": {
                "type": "object", "required": ["code", "message"], "properties": {
                    "code": { "type": "string" }, "message": { "type": "string" } } } } },
            "Job": { "type": "object", "required": ["id", "status", "progress", "params", "results"], "properties": {
                "id": { "type": "string" },
                "status": { "type": "string", "enum": ["queued", "analysing", "dancing", "done", "failed", "cancelled"] },
                "progress": { "type": "number", "minimum": 0, "maximum": 1 },
                "age_s": { "type": "number" },
                "params": { "type": "object" },
                "frames": { "type": "integer" },
                "error": { "type": ["string", "null"] },
                "note": { "type": ["string", "null"] },
                "results": { "type": "array", "items": { "type": "object", "properties": {
                    "dancer": { "type": "integer" }, "file": { "type": "string" },
                    "bytes": { "type": "integer" }, "url": { "type": "string" } } } }
            }}
        }}
    })
}
