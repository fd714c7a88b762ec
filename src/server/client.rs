//! A small blocking HTTP/1.1 client with keep-alive, enough to talk to `zoo serve`: evaluation
//! over HTTP, the serving benchmark and the tests use it.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use crate::eval::Actor;

pub struct HttpClient {
    host: String,
    stream: Option<BufReader<TcpStream>>,
}

impl HttpClient {
    /// `url` is `http://host:port` (a trailing slash is fine).
    pub fn new(url: &str) -> Result<Self> {
        let host = url
            .strip_prefix("http://")
            .with_context(|| format!("server URL {url:?} must start with http://"))?
            .trim_end_matches('/')
            .to_string();
        anyhow::ensure!(!host.is_empty() && !host.contains('/'), "server URL {url:?} must be http://host:port");
        Ok(Self { host, stream: None })
    }

    fn connection(&mut self) -> Result<&mut BufReader<TcpStream>> {
        if self.stream.is_none() {
            let stream = TcpStream::connect(&self.host).with_context(|| format!("cannot connect to {}", self.host))?;
            stream.set_nodelay(true)?;
            self.stream = Some(BufReader::new(stream));
        }
        Ok(self.stream.as_mut().expect("just connected"))
    }

    /// Sends one request and returns the status and body. A keep-alive connection the server
    /// closed is reopened once.
    pub fn request(&mut self, method: &str, path: &str, body: &[u8]) -> Result<(u16, Vec<u8>)> {
        for attempt in 0..2 {
            match self.try_request(method, path, body) {
                Ok(r) => return Ok(r),
                Err(e) if attempt == 0 => {
                    self.stream = None;
                    let _ = e;
                }
                Err(e) => return Err(e),
            }
        }
        unreachable!("two attempts")
    }

    fn try_request(&mut self, method: &str, path: &str, body: &[u8]) -> Result<(u16, Vec<u8>)> {
        let host = self.host.clone();
        let conn = self.connection()?;
        let head = format!(
            "{method} {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        );
        let stream = conn.get_mut();
        stream.write_all(head.as_bytes())?;
        stream.write_all(body)?;
        let mut line = String::new();
        if conn.read_line(&mut line)? == 0 {
            bail!("the server closed the connection");
        }
        let status: u16 = line.split_whitespace().nth(1).and_then(|s| s.parse().ok()).context("bad status line")?;
        let mut length = 0usize;
        loop {
            line.clear();
            conn.read_line(&mut line)?;
            let header = line.trim_end();
            if header.is_empty() {
                break;
            }
            if let Some((k, v)) = header.split_once(':')
                && k.eq_ignore_ascii_case("content-length")
            {
                length = v.trim().parse()?;
            }
        }
        let mut body = vec![0; length];
        conn.read_exact(&mut body)?;
        Ok((status, body))
    }

    pub fn post_json(&mut self, path: &str, value: &Value) -> Result<(u16, Value)> {
        let (status, body) = self.request("POST", path, value.to_string().as_bytes())?;
        Ok((status, serde_json::from_slice(&body).with_context(|| format!("non-JSON reply from {path}"))?))
    }

    pub fn get_json(&mut self, path: &str) -> Result<(u16, Value)> {
        let (status, body) = self.request("GET", path, b"")?;
        Ok((status, serde_json::from_slice(&body).with_context(|| format!("non-JSON reply from {path}"))?))
    }
}

/// A policy served by `zoo serve`, asked at every step (mean actions only).
pub struct HttpActor {
    url: String,
    model: String,
    pool: Mutex<Vec<HttpClient>>,
}

impl HttpActor {
    pub fn new(url: &str, model: &str) -> Result<Self> {
        HttpClient::new(url)?;
        Ok(Self { url: url.to_string(), model: model.to_string(), pool: Mutex::new(Vec::new()) })
    }
}

impl Actor for HttpActor {
    fn act(&self, obs: &[f64], noise: Option<&mut ChaCha8Rng>) -> Result<Vec<f64>, String> {
        if noise.is_some() {
            return Err("evaluation over HTTP asks the server for mean actions only; drop --stochastic".into());
        }
        let pooled = self.pool.lock().expect("client pool").pop();
        let mut client = match pooled {
            Some(c) => c,
            None => HttpClient::new(&self.url).map_err(|e| e.to_string())?,
        };
        let (status, reply) = client
            .post_json("/act", &json!({ "model": self.model, "obs": obs, "deterministic": true }))
            .map_err(|e| format!("{e:#}"))?;
        self.pool.lock().expect("client pool").push(client);
        if status != 200 {
            return Err(format!("/act answered {status}: {}", reply["error"].as_str().unwrap_or("?")));
        }
        let row = reply["actions"][0].as_array().ok_or("/act reply has no actions")?;
        row.iter().map(|v| v.as_f64().ok_or_else(|| "non-numeric action".to_string())).collect()
    }
}
