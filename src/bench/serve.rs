//! `zoo bench serve`: `/act` requests per second and latency percentiles on loopback, at batch 1
//! and batch 64, with several concurrent keep-alive clients against an in-process server.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use serde::Serialize;
use serde_json::json;

use crate::server::client::HttpClient;
use crate::server::{Registry, ServerConfig, serve};

#[derive(Debug, Clone, Serialize)]
pub struct ServeFigures {
    pub batch: usize,
    pub requests: usize,
    pub req_per_s: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ServeBench {
    pub bench: &'static str,
    pub env: String,
    pub clients: usize,
    pub batch_1: ServeFigures,
    pub batch_64: ServeFigures,
}

/// Serves `checkpoint` (as model `bench`) on 127.0.0.1:0 in a background runtime.
fn start(checkpoint: &Path) -> Result<(String, String, std::path::PathBuf)> {
    let dir = std::env::temp_dir().join(format!("zoo-bench-serve-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    std::fs::copy(checkpoint, dir.join("bench.safetensors"))?;
    let registry = Arc::new(Registry::open(&dir)?);
    let env = registry
        .get("bench")
        .ok_or_else(|| anyhow::anyhow!("{} is not a servable checkpoint", checkpoint.display()))?;
    let env = env.info.env.clone();
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    let addr = listener.local_addr()?;
    listener.set_nonblocking(true)?;
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().expect("tokio runtime");
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
            let config = ServerConfig { addr, ..ServerConfig::default() };
            let _ = serve(registry, config, listener).await;
        });
    });
    Ok((format!("http://{addr}"), env, dir))
}

fn run(url: &str, obs_dim: usize, batch: usize, clients: usize, seconds: f64) -> Result<ServeFigures> {
    let obs: Vec<Vec<f64>> =
        (0..batch).map(|r| (0..obs_dim).map(|j| ((r * obs_dim + j) as f64).sin() * 0.1).collect()).collect();
    let body = json!({ "model": "bench", "obs": obs }).to_string();
    let handles: Vec<_> = (0..clients)
        .map(|_| {
            let (url, body) = (url.to_string(), body.clone());
            std::thread::spawn(move || -> Result<Vec<f64>> {
                let mut client = HttpClient::new(&url)?;
                let mut latencies = Vec::new();
                let end = Instant::now() + Duration::from_secs_f64(seconds);
                while Instant::now() < end {
                    let start = Instant::now();
                    let (status, _) = client.request("POST", "/act", body.as_bytes())?;
                    anyhow::ensure!(status == 200, "/act answered {status}");
                    latencies.push(start.elapsed().as_secs_f64());
                }
                Ok(latencies)
            })
        })
        .collect();
    let mut all = Vec::new();
    for h in handles {
        all.extend(h.join().expect("client thread")?);
    }
    all.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let pick = |q: f64| 1e3 * all[((all.len() as f64 * q) as usize).min(all.len() - 1)];
    Ok(ServeFigures {
        batch,
        requests: all.len(),
        req_per_s: all.len() as f64 / seconds,
        p50_ms: pick(0.5),
        p99_ms: pick(0.99),
    })
}

pub fn bench_serve(checkpoint: &Path, clients: usize, seconds: f64) -> Result<ServeBench> {
    let (url, env, dir) = start(checkpoint)?;
    let obs_dim = crate::envs::task_by_name(&env)?.spec().obs_dim;
    // Let the server come up and warm the connection path.
    run(&url, obs_dim, 1, 1, 0.2)?;
    let batch_1 = run(&url, obs_dim, 1, clients, seconds)?;
    let batch_64 = run(&url, obs_dim, 64, clients, seconds)?;
    let _ = std::fs::remove_dir_all(dir);
    Ok(ServeBench { bench: "serve", env, clients, batch_1, batch_64 })
}
