//! The real server on an ephemeral port, talked to over HTTP.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::start_server as start;
use serde_json::{Value, json};
use zoo::envs::task_by_name;
use zoo::eval::{Actor, evaluate};
use zoo::imitation::Demonstrations;
use zoo::imitation::trainer::{Algo, Trainer};
use zoo::model::load_policy;
use zoo::server::client::{HttpActor, HttpClient};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A folder with the Hopper expert, one-iteration GAIL (K = 1) and BGAIL (K = 3) runs, and a
/// demonstrations file (which is not a servable checkpoint).
fn model_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zoo-server-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root().join("checkpoints/experts/hopper.safetensors"), dir.join("hopper-expert.safetensors"))
        .unwrap();
    std::fs::copy(root().join("checkpoints/experts/hopper-demos.safetensors"), dir.join("hopper-demos.safetensors"))
        .unwrap();
    let demos = Demonstrations::load(&root().join("checkpoints/experts/hopper-demos.safetensors")).unwrap();
    let task = task_by_name("hopper").unwrap();
    for (algo, k, file) in [(Algo::Gail, 1, "hopper-gail"), (Algo::Bgail, 3, "hopper-bgail")] {
        let mut config = zoo::preset::preset("Hopper-v5").imitation_config(algo);
        config.disc.particles = k;
        config.batch = 200;
        config.n_envs = 2;
        config.disc.updates = 1;
        let mut t = Trainer::new(task, &demos, config, 5, 1).unwrap();
        t.iterate().unwrap();
        let run = dir.join(file);
        std::fs::create_dir_all(&run).unwrap();
        t.checkpoint().unwrap().save(&run.join("last.safetensors")).unwrap();
    }
    dir
}

fn obs_batch(rows: usize) -> Vec<Vec<f64>> {
    (0..rows)
        .map(|r| {
            (0..11)
                .map(|j| {
                    ((r * 11 + j) as f64 * 0.37).sin() * if j == 0 { 0.1 } else { 1.0 } + if j == 0 { 1.2 } else { 0.0 }
                })
                .collect()
        })
        .collect()
}

#[test]
fn act_equals_the_library_policy() {
    let dir = model_dir("act");
    let url = start(&dir, 1 << 20);
    let mut c = HttpClient::new(&url).unwrap();
    let (_, actor, _) = load_policy(&dir.join("hopper-expert.safetensors")).unwrap();
    let obs = obs_batch(5);
    let (status, reply) = c.post_json("/act", &json!({"model": "hopper-expert", "obs": obs})).unwrap();
    assert_eq!(status, 200, "{reply}");
    for (row, got) in obs.iter().zip(reply["actions"].as_array().unwrap()) {
        let expected = actor.act(row, None).unwrap();
        let got: Vec<f64> = got.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(got, expected, "the served action must equal the library's exactly");
    }
    // A single vector is a batch of one.
    let (status, reply) = c.post_json("/act", &json!({"model": "hopper-expert", "obs": obs[0]})).unwrap();
    assert_eq!(status, 200);
    assert_eq!(reply["actions"].as_array().unwrap().len(), 1);
    // Stochastic actions differ from the mean.
    let (_, noisy) =
        c.post_json("/act", &json!({"model": "hopper-gail", "obs": obs[0], "deterministic": false})).unwrap();
    let (_, mean) = c.post_json("/act", &json!({"model": "hopper-gail", "obs": obs[0]})).unwrap();
    assert_ne!(noisy["actions"], mean["actions"]);
}

#[test]
fn cost_equals_the_library_predictive_cost() {
    let dir = model_dir("cost");
    let url = start(&dir, 1 << 20);
    let mut c = HttpClient::new(&url).unwrap();
    let obs = obs_batch(4);
    let actions: Vec<Vec<f64>> = (0..4).map(|r| (0..3).map(|j| ((r + j) as f64 * 0.3).sin() * 0.9).collect()).collect();
    for (name, k) in [("hopper-bgail", 3), ("hopper-gail", 1)] {
        let (status, reply) = c.post_json("/cost", &json!({"model": name, "obs": obs, "actions": actions})).unwrap();
        assert_eq!(status, 200, "{reply}");
        let ckpt = zoo::checkpoint::Checkpoint::load(&dir.join(name).join("last.safetensors")).unwrap();
        let config: zoo::imitation::trainer::ImitationConfig =
            serde_json::from_str(ckpt.meta("config").unwrap()).unwrap();
        let disc =
            zoo::imitation::Discriminator::read_from(&ckpt, name, config.disc, (11, 3), candle_core::DType::F64, false)
                .unwrap();
        let expected = disc.predictive_cost(&obs.concat(), &actions.concat()).unwrap();
        let nums = |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        assert_eq!(nums(&reply["cost"]), expected.cost);
        assert_eq!(nums(&reply["reward"]), expected.reward());
        assert_eq!(nums(&reply["std"]), expected.std);
        let particles = reply["particles"].as_array().unwrap();
        assert!(particles.iter().all(|p| p.as_array().unwrap().len() == k));
        if k == 1 {
            assert!(expected.std.iter().all(|&s| s == 0.0) && nums(&reply["std"]).iter().all(|&s| s == 0.0));
        } else {
            assert!(expected.std.iter().any(|&s| s > 0.0));
        }
    }
}

#[test]
fn bad_requests_get_4xx_json_errors_and_the_server_keeps_serving() {
    let dir = model_dir("bad");
    let url = start(&dir, 4096);
    let mut c = HttpClient::new(&url).unwrap();
    let good_obs = obs_batch(1)[0].clone();
    let cases: Vec<(&str, &str, String, u16, &str)> = vec![
        ("POST", "/act", "{not json".into(), 400, "malformed JSON"),
        ("POST", "/act", "".into(), 400, "malformed JSON"),
        ("POST", "/act", json!({"obs": good_obs}).to_string(), 400, "missing field `model`"),
        ("POST", "/act", json!({"model": "hopper-expert"}).to_string(), 400, "missing field `obs`"),
        ("POST", "/act", json!({"model": 3, "obs": good_obs}).to_string(), 400, "invalid type"),
        ("POST", "/act", json!({"model": "hopper-expert", "obs": "x"}).to_string(), 400, "must be an array"),
        ("POST", "/act", json!({"model": "hopper-expert", "obs": [1.0, 2.0]}).to_string(), 400, "expected 11"),
        (
            "POST",
            "/act",
            json!({"model": "hopper-expert", "obs": [good_obs, [1.0]]}).to_string(),
            400,
            "obs[1] has 1 elements",
        ),
        ("POST", "/act", json!({"model": "hopper-expert", "obs": []}).to_string(), 400, "empty"),
        ("POST", "/act", json!({"model": "hopper-expert", "obs": [[]]}).to_string(), 400, "expected 11"),
        (
            "POST",
            "/act",
            json!({"model": "hopper-expert", "obs": [good_obs, "a"]}).to_string(),
            400,
            "obs[1] must be an array",
        ),
        (
            "POST",
            "/act",
            format!("{{\"model\":\"hopper-expert\",\"obs\":[NaN,{}]}}", "1,".repeat(9) + "1"),
            400,
            "malformed JSON",
        ),
        ("POST", "/act", format!("{{\"model\":\"hopper-expert\",\"obs\":[1e400,{}]}}", "1,".repeat(9) + "1"), 400, ""),
        (
            "POST",
            "/act",
            json!({"model": "hopper-expert", "obs": [1e7, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]}).to_string(),
            400,
            "out of range",
        ),
        (
            "POST",
            "/act",
            json!({"model": "hopper-expert", "obs": good_obs, "extra": 1}).to_string(),
            400,
            "unknown field",
        ),
        ("POST", "/act", json!({"model": "nope", "obs": good_obs}).to_string(), 404, "unknown model"),
        ("POST", "/act", json!({"model": "../hopper-expert", "obs": good_obs}).to_string(), 400, "invalid model name"),
        ("POST", "/act", json!({"model": "hopper-gail/last", "obs": good_obs}).to_string(), 400, "invalid model name"),
        ("POST", "/act", json!({"model": "x", "obs": vec![good_obs.clone(); 200]}).to_string(), 413, "too large"),
        (
            "POST",
            "/cost",
            json!({"model": "hopper-expert", "obs": good_obs, "actions": [0.0, 0.0, 0.0]}).to_string(),
            400,
            "no discriminator",
        ),
        (
            "POST",
            "/cost",
            json!({"model": "hopper-gail", "obs": good_obs, "actions": [0.0, 0.0]}).to_string(),
            400,
            "expected 3",
        ),
        (
            "POST",
            "/cost",
            json!({"model": "hopper-gail", "obs": good_obs, "actions": [0.0, 2.0, 0.0]}).to_string(),
            400,
            "outside the action bounds",
        ),
        (
            "POST",
            "/cost",
            json!({"model": "hopper-gail", "obs": [good_obs, good_obs], "actions": [0.0, 0.0, 0.0]}).to_string(),
            400,
            "2 rows but actions has 1",
        ),
        ("GET", "/act", String::new(), 405, "method not allowed"),
        ("POST", "/models", "{}".into(), 405, "method not allowed"),
        ("GET", "/nowhere", String::new(), 404, "no such route"),
    ];
    for (method, path, body, status, needle) in cases {
        let (got, reply) = c.request(method, path, body.as_bytes()).unwrap();
        let reply: Value =
            serde_json::from_slice(&reply).unwrap_or_else(|_| panic!("{method} {path} {body}: non-JSON reply"));
        let error = reply["error"].as_str().unwrap_or_else(|| panic!("{method} {path}: no error field in {reply}"));
        assert_eq!(got, status, "{method} {path} {body}: {error}");
        assert!(error.contains(needle), "{method} {path} {body}: {error:?} lacks {needle:?}");
    }
    let (status, _) = c.get_json("/healthz").unwrap();
    assert_eq!(status, 200, "the server keeps serving after bad requests");
}

/// A client that writes a whole 60 MB body before it reads (as Python's urllib and requests do)
/// gets the 413 JSON error, not a reset connection, and the server keeps serving.
#[test]
fn an_oversized_body_sent_whole_gets_a_readable_413() {
    use std::io::{Read, Write};
    let dir = model_dir("oversized");
    let url = start(&dir, 1 << 20);
    let addr = url.trim_start_matches("http://").to_string();
    let body = vec![b' '; 60 << 20];
    for _ in 0..2 {
        let mut stream = std::net::TcpStream::connect(&addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let head = format!(
            "POST /act HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        );
        stream.write_all(head.as_bytes()).unwrap();
        stream.write_all(&body).expect("the server reads the whole body before it answers");
        let mut reply = String::new();
        stream.read_to_string(&mut reply).unwrap();
        assert!(reply.starts_with("HTTP/1.1 413"), "{}", &reply[..reply.len().min(200)]);
        let json: Value = serde_json::from_str(reply.split("\r\n\r\n").nth(1).unwrap()).unwrap();
        assert!(json["error"].as_str().unwrap().contains("too large"), "{json}");
    }
    // A client that asks to continue first is refused without sending its body.
    let mut stream = std::net::TcpStream::connect(&addr).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let head =
        format!("POST /act HTTP/1.1\r\nHost: {addr}\r\nContent-Length: {}\r\nExpect: 100-continue\r\n\r\n", body.len());
    stream.write_all(head.as_bytes()).unwrap();
    let mut reply = String::new();
    stream.read_to_string(&mut reply).unwrap();
    assert!(reply.starts_with("HTTP/1.1 413"), "{reply}");
    let (status, _) = HttpClient::new(&url).unwrap().get_json("/healthz").unwrap();
    assert_eq!(status, 200);
}

#[test]
fn a_concurrent_burst_is_all_answered() {
    let dir = model_dir("burst");
    let url = start(&dir, 1 << 20);
    let obs = obs_batch(1)[0].clone();
    let handles: Vec<_> = (0..8)
        .map(|t| {
            let (url, obs) = (url.clone(), obs.clone());
            std::thread::spawn(move || {
                let mut c = HttpClient::new(&url).unwrap();
                (0..50)
                    .filter(|i| {
                        let body = if (t + i) % 2 == 0 {
                            json!({"model": "hopper-expert", "obs": obs})
                        } else {
                            json!({"model": "hopper-bgail", "obs": obs, "actions": [0.1, 0.2, 0.3]})
                        };
                        let path = if (t + i) % 2 == 0 { "/act" } else { "/cost" };
                        c.post_json(path, &body).map(|(s, _)| s == 200).unwrap_or(false)
                    })
                    .count()
            })
        })
        .collect();
    let answered: usize = handles.into_iter().map(|h| h.join().unwrap()).sum();
    assert_eq!(answered, 400);
}

#[test]
fn models_lists_checkpoints_and_picks_up_new_ones() {
    let dir = model_dir("models");
    let url = start(&dir, 1 << 20);
    let mut c = HttpClient::new(&url).unwrap();
    let (status, reply) = c.get_json("/models").unwrap();
    assert_eq!(status, 200);
    let names: Vec<&str> = reply["models"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["hopper-bgail", "hopper-expert", "hopper-gail"], "the demonstrations file is not a model");
    let bgail = &reply["models"][0];
    assert_eq!(bgail["env"], "Hopper-v5");
    assert_eq!(bgail["algorithm"], "bgail");
    assert_eq!(bgail["particles"], 3);
    assert_eq!(bgail["iteration"], 1);
    assert_eq!(bgail["env_steps"], 200);
    // A checkpoint copied in while serving appears without a restart, and one removed goes away.
    std::fs::copy(dir.join("hopper-expert.safetensors"), dir.join("hopper-copy.safetensors")).unwrap();
    std::fs::remove_dir_all(dir.join("hopper-gail")).unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        let (_, reply) = c.get_json("/models").unwrap();
        let names: Vec<String> =
            reply["models"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap().to_string()).collect();
        if names == ["hopper-bgail", "hopper-copy", "hopper-expert"] {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "listing never updated: {names:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn evaluation_over_http_equals_evaluating_the_file() {
    let dir = model_dir("eval");
    let url = start(&dir, 1 << 20);
    let task = task_by_name("hopper").unwrap();
    let (_, actor, _) = load_policy(&dir.join("hopper-gail").join("last.safetensors")).unwrap();
    let direct = evaluate(task, &actor, 4, 123, false, 2).unwrap();
    let remote = evaluate(task, &HttpActor::new(&url, "hopper-gail").unwrap(), 4, 123, false, 2).unwrap();
    assert_eq!(direct.returns, remote.returns);
    assert_eq!(direct.mean, remote.mean);
}

// ---- the OpenAPI contract --------------------------------------------------------------------

fn yaml_to_json(y: &yaml_rust2::Yaml) -> Value {
    use yaml_rust2::Yaml;
    match y {
        Yaml::Real(s) => json!(s.parse::<f64>().unwrap()),
        Yaml::Integer(i) => json!(i),
        Yaml::String(s) => json!(s),
        Yaml::Boolean(b) => json!(b),
        Yaml::Array(a) => Value::Array(a.iter().map(yaml_to_json).collect()),
        Yaml::Hash(h) => {
            Value::Object(h.iter().map(|(k, v)| (k.as_str().unwrap().to_string(), yaml_to_json(v))).collect())
        }
        _ => Value::Null,
    }
}

fn spec() -> Value {
    let text = std::fs::read_to_string(root().join("api/openapi.yaml")).unwrap();
    yaml_to_json(&yaml_rust2::YamlLoader::load_from_str(&text).unwrap()[0])
}

/// Checks `value` against the subset of JSON Schema the spec uses.
fn validate(spec: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.rsplit('/').next().unwrap();
        return validate(spec, &spec["components"]["schemas"][name], value, at);
    }
    if let Some(options) = schema["oneOf"].as_array() {
        let ok = options.iter().filter(|o| validate(spec, o, value, at).is_ok()).count();
        return if ok >= 1 { Ok(()) } else { Err(format!("{at}: matches none of oneOf")) };
    }
    if value.is_null() && schema["nullable"] == true {
        return Ok(());
    }
    match schema["type"].as_str() {
        Some("object") => {
            let obj = value.as_object().ok_or(format!("{at}: not an object"))?;
            for r in schema["required"].as_array().into_iter().flatten() {
                let r = r.as_str().unwrap();
                if !obj.contains_key(r) {
                    return Err(format!("{at}: missing {r}"));
                }
            }
            for (k, v) in obj {
                match schema["properties"].get(k) {
                    Some(p) => validate(spec, p, v, &format!("{at}.{k}"))?,
                    None if schema["additionalProperties"] == false => return Err(format!("{at}: unexpected {k}")),
                    None => {}
                }
            }
        }
        Some("array") => {
            let arr = value.as_array().ok_or(format!("{at}: not an array"))?;
            if let Some(min) = schema["minItems"].as_u64()
                && (arr.len() as u64) < min
            {
                return Err(format!("{at}: fewer than {min} items"));
            }
            for (i, v) in arr.iter().enumerate() {
                validate(spec, &schema["items"], v, &format!("{at}[{i}]"))?;
            }
        }
        Some("number") if !value.is_number() => return Err(format!("{at}: not a number")),
        Some("integer") if !value.is_u64() && !value.is_i64() => return Err(format!("{at}: not an integer")),
        Some("string") => {
            let s = value.as_str().ok_or(format!("{at}: not a string"))?;
            if let Some(e) = schema["enum"].as_array()
                && !e.iter().any(|x| x == s)
            {
                return Err(format!("{at}: {s} not in enum"));
            }
        }
        Some("boolean") if !value.is_boolean() => return Err(format!("{at}: not a boolean")),
        _ => {}
    }
    Ok(())
}

#[test]
fn routes_and_responses_follow_the_openapi_spec() {
    let spec = spec();
    let mut documented: Vec<(String, String)> = spec["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(path, ops)| ops.as_object().unwrap().keys().map(move |m| (m.clone(), path.clone())))
        .collect();
    let mut served: Vec<(String, String)> =
        zoo::server::ROUTES.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
    documented.sort();
    served.sort();
    assert_eq!(documented, served);

    let dir = model_dir("spec");
    let url = start(&dir, 1 << 20);
    let mut c = HttpClient::new(&url).unwrap();
    let obs = obs_batch(2);
    let schema = |path: &str, method: &str, status: &str| -> Value {
        let r = &spec["paths"][path][method]["responses"][status];
        match r["$ref"].as_str() {
            Some(name) => spec["components"]["responses"][name.rsplit('/').next().unwrap()]["content"]["application/json"]["schema"].clone(),
            None => r["content"]["application/json"]["schema"].clone(),
        }
    };
    let request_schema =
        |path: &str| spec["paths"][path]["post"]["requestBody"]["content"]["application/json"]["schema"].clone();
    let act = json!({"model": "hopper-bgail", "obs": obs});
    let cost = json!({"model": "hopper-bgail", "obs": obs, "actions": [[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]]});
    validate(&spec, &request_schema("/act"), &act, "act request").unwrap();
    validate(&spec, &request_schema("/cost"), &cost, "cost request").unwrap();
    for (method, path, body, status) in [
        ("post", "/act", Some(act), "200"),
        ("post", "/cost", Some(cost), "200"),
        ("get", "/models", None, "200"),
        ("get", "/healthz", None, "200"),
        ("post", "/act", Some(json!({"model": "missing", "obs": obs})), "404"),
        ("post", "/cost", Some(json!({"model": "hopper-bgail", "obs": []})), "400"),
    ] {
        let (got, reply) = match body {
            Some(b) => c.post_json(path, &b).unwrap(),
            None => c.get_json(path).unwrap(),
        };
        assert_eq!(got.to_string(), status, "{method} {path}: {reply}");
        validate(&spec, &schema(path, method, status), &reply, &format!("{method} {path} {status}")).unwrap();
    }
}
