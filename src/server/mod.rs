//! `zoo serve`: policies (`POST /act`) and predictive costs (`POST /cost`) of the checkpoints in
//! a folder, over HTTP/1.1 with JSON bodies (contract: `api/openapi.yaml`).
//!
//! Requests are parsed and checked here; the network math runs on tokio's blocking pool, off
//! the async executor. Every error is a 4xx with `{"error": "..."}`; no input makes the server
//! panic or stop.

pub mod client;
pub mod registry;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::eval::Actor;
pub use registry::{ModelInfo, Registry, ServedModel, valid_name};

/// The routes, as `api/openapi.yaml` lists them (a test keeps the two in step).
pub const ROUTES: [(&str, &str); 4] = [("post", "/act"), ("post", "/cost"), ("get", "/models"), ("get", "/healthz")];

/// Largest batch of rows one request may carry.
pub const MAX_ROWS: usize = 4096;
/// Largest magnitude accepted for an observation element.
pub const MAX_ABS_VALUE: f64 = 1e6;

pub struct ServerConfig {
    pub addr: SocketAddr,
    /// Request bodies above this many bytes get 413.
    pub body_limit: usize,
    /// How often the checkpoint folder is rescanned.
    pub rescan: Duration,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self { addr: ([127, 0, 0, 1], 8080).into(), body_limit: 4 << 20, rescan: Duration::from_secs(1) }
    }
}

struct ApiError(StatusCode, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, axum::Json(json!({ "error": self.1 }))).into_response()
    }
}

fn bad(message: impl Into<String>) -> ApiError {
    ApiError(StatusCode::BAD_REQUEST, message.into())
}

/// The router over a registry, with its body limit.
pub fn router(registry: Arc<Registry>, body_limit: usize) -> Router {
    Router::new()
        .route("/act", post(act))
        .route("/cost", post(cost))
        .route("/models", get(models))
        .route("/healthz", get(healthz))
        .fallback(|| async {
            ApiError(StatusCode::NOT_FOUND, "no such route; see /models, /act, /cost, /healthz".into())
        })
        .method_not_allowed_fallback(|| async {
            ApiError(
                StatusCode::METHOD_NOT_ALLOWED,
                "method not allowed: /act and /cost take POST, /models and /healthz GET".into(),
            )
        })
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn_with_state(body_limit, refuse_oversized))
        .with_state(registry)
}

/// How much of an oversized body is read and thrown away before its 413, and for how long.
const DRAIN_BYTES: usize = 256 << 20;
const DRAIN_TIME: Duration = Duration::from_secs(10);

/// Bodies over the limit get a 413 JSON error that the client can read. Clients such as
/// Python's `urllib` and `requests` send the whole body before they read the reply; a server
/// that answers and closes with the body unread makes the kernel reset the connection, and such
/// a client sees a broken pipe instead of the 413. So the rest of the body is read and
/// discarded first (as nginx's lingering close does), within [`DRAIN_BYTES`] and [`DRAIN_TIME`].
/// A client that asked `Expect: 100-continue` is answered at once: it sends no body.
async fn refuse_oversized(
    State(limit): State<usize>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    use axum::http::header::{CONNECTION, CONTENT_LENGTH, EXPECT, HeaderValue};
    use http_body_util::BodyExt;
    let too_large = || {
        let mut response = ApiError(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("request body too large: the limit is {limit} bytes (see zoo serve --body-limit)"),
        )
        .into_response();
        response.headers_mut().insert(CONNECTION, HeaderValue::from_static("close"));
        response
    };
    let headers = req.headers();
    let header = |name| headers.get(name).and_then(|v: &HeaderValue| v.to_str().ok());
    let declared = header(CONTENT_LENGTH).and_then(|v| v.trim().parse::<u64>().ok());
    let expects_continue = header(EXPECT).is_some_and(|v| v.eq_ignore_ascii_case("100-continue"));
    if declared.is_some_and(|n| n > limit as u64) && expects_continue {
        return too_large();
    }
    let (parts, mut body) = req.into_parts();
    let mut kept = Vec::new();
    let mut seen = 0usize;
    let drain = async {
        while let Some(frame) = body.frame().await {
            let Ok(frame) = frame else { break };
            if let Ok(data) = frame.into_data() {
                seen += data.len();
                if seen <= limit {
                    kept.extend_from_slice(&data);
                } else if seen > DRAIN_BYTES {
                    break;
                }
            }
        }
    };
    if tokio::time::timeout(DRAIN_TIME, drain).await.is_err() || seen > limit {
        return too_large();
    }
    next.run(axum::extract::Request::from_parts(parts, axum::body::Body::from(kept))).await
}

/// Serves until the process ends, rescanning the folder for new and changed checkpoints.
pub async fn serve(
    registry: Arc<Registry>,
    config: ServerConfig,
    listener: tokio::net::TcpListener,
) -> std::io::Result<()> {
    serve_until(registry, config, listener, std::future::pending()).await
}

/// How long requests in flight at shutdown are given to finish.
pub const DRAIN_TIMEOUT: Duration = Duration::from_secs(10);

/// Serves until `shutdown` completes, then stops accepting connections and lets the requests
/// in flight finish (within [`DRAIN_TIMEOUT`]).
pub async fn serve_until(
    registry: Arc<Registry>,
    config: ServerConfig,
    listener: tokio::net::TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let watcher = registry.clone();
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(config.rescan);
        loop {
            tick.tick().await;
            let r = watcher.clone();
            if let Ok(messages) = tokio::task::spawn_blocking(move || r.rescan()).await {
                for m in messages {
                    eprintln!("zoo serve: {m}");
                }
            }
        }
    });
    let (stopping, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = axum::serve(listener, router(registry, config.body_limit)).with_graceful_shutdown(async move {
        shutdown.await;
        let _ = stopping.send(());
    });
    tokio::select! {
        result = server => result,
        () = async {
            if stopped.await.is_ok() {
                tokio::time::sleep(DRAIN_TIMEOUT).await;
            } else {
                std::future::pending::<()>().await;
            }
        } => {
            eprintln!("zoo serve: requests still open after {DRAIN_TIMEOUT:?}; closing them");
            Ok(())
        }
    }
}

/// Completes on SIGTERM or SIGINT: what `zoo serve` stops on.
pub async fn stop_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let (mut term, mut int) = match (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) {
        (Ok(t), Ok(i)) => (t, i),
        _ => return std::future::pending().await,
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
}

/// Parses a JSON body into `T`, turning every failure into a 4xx that says what was wrong.
fn parse<T: serde::de::DeserializeOwned>(body: Result<Bytes, BytesRejection>) -> Result<T, ApiError> {
    let body = body.map_err(|e| {
        let status = e.status();
        let message = if status == StatusCode::PAYLOAD_TOO_LARGE {
            "request body too large (see zoo serve --body-limit)".to_string()
        } else {
            format!("cannot read the request body: {e}")
        };
        ApiError(status, message)
    })?;
    serde_json::from_slice(&body).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => bad(format!("invalid request: {e}")),
        _ => bad(format!("malformed JSON: {e}")),
    })
}

/// One vector or a batch of them, checked to be a non-empty, rectangular batch of finite
/// numbers of the given width.
fn rows(value: &Value, what: &str, width: usize, bound: Option<(&[f64], &[f64])>) -> Result<Vec<f64>, ApiError> {
    let list = value.as_array().ok_or_else(|| bad(format!("{what} must be an array of numbers or of arrays")))?;
    let batch: Vec<&Vec<Value>> = if list.iter().all(Value::is_number) && !list.is_empty() {
        vec![list]
    } else {
        list.iter()
            .enumerate()
            .map(|(i, r)| r.as_array().ok_or_else(|| bad(format!("{what}[{i}] must be an array of numbers"))))
            .collect::<Result<_, _>>()?
    };
    if batch.is_empty() {
        return Err(bad(format!("{what} is empty; send at least one row")));
    }
    if batch.len() > MAX_ROWS {
        return Err(bad(format!("{what} has {} rows; at most {MAX_ROWS} per request", batch.len())));
    }
    let mut out = Vec::with_capacity(batch.len() * width);
    for (i, row) in batch.iter().enumerate() {
        if row.len() != width {
            return Err(bad(format!("{what}[{i}] has {} elements, expected {width}", row.len())));
        }
        for (j, v) in row.iter().enumerate() {
            let x = v.as_f64().ok_or_else(|| bad(format!("{what}[{i}][{j}] is not a number")))?;
            if !x.is_finite() || x.abs() > MAX_ABS_VALUE {
                return Err(bad(format!("{what}[{i}][{j}] = {x} is out of range (|x| ≤ {MAX_ABS_VALUE:e})")));
            }
            if let Some((low, high)) = bound
                && !(low[j]..=high[j]).contains(&x)
            {
                return Err(bad(format!(
                    "{what}[{i}][{j}] = {x} is outside the action bounds [{}, {}]",
                    low[j], high[j]
                )));
            }
            out.push(x);
        }
    }
    Ok(out)
}

fn model(registry: &Registry, name: &str) -> Result<Arc<ServedModel>, ApiError> {
    if !valid_name(name) {
        return Err(bad(format!(
            "invalid model name {name:?}: use a name from GET /models (letters, digits, '.', '_', '-')"
        )));
    }
    registry
        .get(name)
        .ok_or_else(|| ApiError(StatusCode::NOT_FOUND, format!("unknown model {name:?}; GET /models lists them")))
}

async fn blocking<T: Send + 'static>(f: impl FnOnce() -> Result<T, ApiError> + Send + 'static) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .unwrap_or_else(|e| Err(ApiError(StatusCode::INTERNAL_SERVER_ERROR, format!("computation failed: {e}"))))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ActRequest {
    model: String,
    obs: Value,
    #[serde(default = "yes")]
    deterministic: bool,
}

fn yes() -> bool {
    true
}

async fn act(State(registry): State<Arc<Registry>>, body: Result<Bytes, BytesRejection>) -> Result<Response, ApiError> {
    let req: ActRequest = parse(body)?;
    let m = model(&registry, &req.model)?;
    let obs = rows(&req.obs, "obs", m.spec.obs_dim, None)?;
    let actions = blocking(move || {
        let mut rng = (!req.deterministic).then(|| ChaCha8Rng::from_rng(&mut rand::rng()));
        let mut out = Vec::with_capacity(obs.len() / m.spec.obs_dim);
        for row in obs.chunks(m.spec.obs_dim) {
            out.push(m.actor.act(row, rng.as_mut()).map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e))?);
        }
        Ok(out)
    })
    .await?;
    Ok(axum::Json(json!({ "actions": actions })).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CostRequest {
    model: String,
    obs: Value,
    actions: Value,
}

async fn cost(
    State(registry): State<Arc<Registry>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let req: CostRequest = parse(body)?;
    let m = model(&registry, &req.model)?;
    if m.disc.is_none() {
        return Err(bad(format!("model {:?} ({}) has no discriminator, so no cost", req.model, m.info.algorithm)));
    }
    let obs = rows(&req.obs, "obs", m.spec.obs_dim, None)?;
    let actions = rows(&req.actions, "actions", m.spec.act_dim, Some((&m.action_low, &m.action_high)))?;
    if obs.len() / m.spec.obs_dim != actions.len() / m.spec.act_dim {
        return Err(bad(format!(
            "obs has {} rows but actions has {}",
            obs.len() / m.spec.obs_dim,
            actions.len() / m.spec.act_dim
        )));
    }
    let c = blocking(move || {
        let disc = m.disc.as_ref().expect("checked above");
        disc.predictive_cost(&obs, &actions).map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))
    })
    .await?;
    let particles: Vec<&[f64]> = c.particles.chunks(c.k).collect();
    Ok(axum::Json(json!({ "cost": c.cost, "reward": c.reward(), "particles": particles, "std": c.std }))
        .into_response())
}

async fn models(State(registry): State<Arc<Registry>>) -> Response {
    axum::Json(json!({ "models": registry.list() })).into_response()
}

async fn healthz(State(registry): State<Arc<Registry>>) -> Response {
    axum::Json(json!({ "status": "ok", "models": registry.list().len() })).into_response()
}
