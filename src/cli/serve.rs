//! `zoo serve`: the checkpoints of a folder over HTTP.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Args)]
pub struct ServeArgs {
    /// The folder whose checkpoints are served: DIR/<name>.safetensors and DIR/<name>/last.safetensors.
    #[arg(long, default_value = "checkpoints")]
    checkpoints: PathBuf,
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Largest request body in bytes.
    #[arg(long, default_value_t = 4 << 20)]
    body_limit: usize,
}

pub fn run(args: ServeArgs) -> Result<ExitCode> {
    let registry = std::sync::Arc::new(zoo::server::Registry::open(&args.checkpoints)?);
    for m in registry.list() {
        println!("serving {} ({} {}, K = {})", m.name, m.env, m.algorithm, m.particles);
    }
    let config = zoo::server::ServerConfig { addr: args.addr, body_limit: args.body_limit, ..Default::default() };
    let runtime = tokio::runtime::Runtime::new()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .with_context(|| format!("cannot listen on {}", config.addr))?;
        println!("listening on http://{}", listener.local_addr()?);
        zoo::server::serve_until(registry, config, listener, zoo::server::stop_signal()).await?;
        // stdout may be gone by now (a closed pipe); the exit status says it all.
        let _ = writeln!(std::io::stdout(), "stopped");
        anyhow::Ok(())
    })?;
    Ok(ExitCode::SUCCESS)
}
