//! Helpers shared by the integration tests. Each test binary uses only some of them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

/// Runs the built `zoo` binary from the repository root: (exit code, stdout, stderr).
pub fn zoo(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_zoo"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run zoo");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A path under the temp folder, unique to this test process, with nothing there yet.
pub fn fresh_dir(prefix: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zoo-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Starts `zoo serve` on 127.0.0.1:0 in the background; returns its URL.
pub fn start_server(dir: &Path, body_limit: usize) -> String {
    let registry = Arc::new(zoo::server::Registry::open(dir).unwrap());
    let std_listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = std_listener.local_addr().unwrap();
    std_listener.set_nonblocking(true).unwrap();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(std_listener).unwrap();
            let config = zoo::server::ServerConfig { addr, body_limit, rescan: std::time::Duration::from_millis(100) };
            zoo::server::serve(registry, config, listener).await.unwrap();
        });
    });
    format!("http://{addr}")
}

/// Starts the `zoo serve` binary on a free loopback port, once it says it is listening; returns
/// the child and its address.
pub fn start_serve_process(dir: &Path) -> (std::process::Child, String) {
    use std::io::Read;
    use std::process::Stdio;
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let addr = format!("127.0.0.1:{port}");
    let mut child = Command::new(env!("CARGO_BIN_EXE_zoo"))
        .args(["serve", "--checkpoints", dir.to_str().unwrap(), "--addr", &addr])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut seen = String::new();
    let mut buf = [0u8; 256];
    while !seen.contains("listening on") {
        let n = stdout.read(&mut buf).unwrap();
        assert!(n > 0, "zoo serve ended early: {seen}");
        seen.push_str(&String::from_utf8_lossy(&buf[..n]));
    }
    // Keep reading what it prints, as a terminal would.
    std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
    (child, addr)
}
