//! Python against zoo: the numpy recipe of docs/http.md gives the same actions as the library,
//! on-policy and off-policy
//! (tests/fixtures/act_numpy.py), and Python's `urllib` gets a readable 413 for an oversized body.
//!
//! These need a Python with numpy and safetensors, named by ZOO_PYTHON when the tests are
//! built; `make test` provides one. Built without it, they are ignored (never counted as
//! passed); built with it, a Python that is missing or lacks the packages fails them.

mod common;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use zoo::eval::Actor;
use zoo::model::load_policy;

/// The Python that `make test` named; a test that needs it fails if it cannot run it.
fn python() -> String {
    let python = std::env::var("ZOO_PYTHON").expect("ZOO_PYTHON names the Python these tests run (make test sets it)");
    let ok = Command::new(&python).args(["-c", "import numpy, safetensors"]).status();
    assert!(
        ok.as_ref().is_ok_and(|s| s.success()),
        "ZOO_PYTHON={python} cannot import numpy and safetensors ({ok:?}); run `make test`, which builds .venv-interop"
    );
    python
}

#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with numpy and safetensors (make test sets it)")]
fn numpy_recipe_reproduces_the_policy() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = root.join("tests/fixtures/act_numpy.py");
    let obs: Vec<Vec<f64>> = (0..6).map(|r| (0..11).map(|j| ((r * 11 + j) as f64 * 0.7).sin()).collect()).collect();
    // The expert (constant log-std, epsilon floor) and a BGAIL checkpoint (state-dependent
    // log-std, baselines' floor).
    let dir = std::env::temp_dir().join(format!("zoo-interop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let demos =
        zoo::imitation::Demonstrations::load(&root.join("checkpoints/experts/hopper-demos.safetensors")).unwrap();
    let mut config = zoo::preset::preset("Hopper-v5").imitation_config(zoo::imitation::trainer::Algo::Bgail);
    config.batch = 100;
    config.n_envs = 2;
    // The baselines floor, so that the recipe's reading of norm_floor is checked too.
    config.agent.norm_floor = zoo::nn::StdFloor::Baselines;
    let mut t = zoo::imitation::trainer::Trainer::new(zoo::envs::task_by_name("hopper").unwrap(), &demos, config, 1, 1)
        .unwrap();
    t.iterate().unwrap();
    let bgail = dir.join("bgail.safetensors");
    t.checkpoint().unwrap().save(&bgail).unwrap();
    // An off-policy imitator (SAC actor, tanh squash, absorbing indicator) after some updates.
    let mut sac_config = zoo::preset::preset("Hopper-v5").offpolicy_config(zoo::imitation::trainer::Algo::GailSac);
    sac_config.sac.hidden = vec![16, 16];
    sac_config.sac.learning_starts = 100;
    sac_config.sac.batch = 16;
    sac_config.disc_batch = 16;
    sac_config.steps_per_iteration = 150;
    let mut off = zoo::imitation::offpolicy::OffPolicyTrainer::new(
        zoo::envs::task_by_name("hopper").unwrap(),
        Some(&demos),
        sac_config,
        2,
        None,
    )
    .unwrap();
    zoo::run::Training::iterate(&mut off).unwrap();
    let sac = dir.join("gail-sac.safetensors");
    off.checkpoint().unwrap().save(&sac).unwrap();
    for checkpoint in [root.join("checkpoints/experts/hopper.safetensors"), bgail, sac] {
        let mut child = Command::new(&python)
            .arg(&script)
            .arg(&checkpoint)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
        child.stdin.take().unwrap().write_all(serde_json::to_string(&obs).unwrap().as_bytes()).unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let numpy: Vec<Vec<f64>> = serde_json::from_slice(&out.stdout).unwrap();
        let (_, actor, _) = load_policy(&checkpoint).unwrap();
        assert_eq!(numpy.len(), obs.len(), "{}: numpy gave {} rows", checkpoint.display(), numpy.len());
        for (row, got) in obs.iter().zip(&numpy) {
            let expected = actor.act(row, None).unwrap();
            assert_eq!(
                got.len(),
                expected.len(),
                "{}: numpy's action has {} elements",
                checkpoint.display(),
                got.len()
            );
            for (a, b) in got.iter().zip(&expected) {
                assert!((a - b).abs() < 1e-9, "{}: numpy {a} vs zoo {b}", checkpoint.display());
            }
        }
    }
}

/// What Python's `urllib` sees when it POSTs a 60 MB body to /act: urllib sends the whole body
/// before it reads the reply.
const URLLIB_POST: &str = r#"
import json, sys, urllib.error, urllib.request
url = sys.argv[1]
request = urllib.request.Request(url + "/act", data=b" " * (60 << 20), headers={"Content-Type": "application/json"})
try:
    urllib.request.urlopen(request, timeout=60)
    print(json.dumps({"status": 200}))
except urllib.error.HTTPError as e:
    print(json.dumps({"status": e.code, "body": json.loads(e.read())}))
with urllib.request.urlopen(url + "/healthz", timeout=10) as r:
    print(json.dumps({"healthz": r.status}))
"#;

#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with numpy and safetensors (make test sets it)")]
fn python_urllib_gets_a_413_json_error_for_a_60_mb_body() {
    let python = python();
    let dir = common::fresh_dir("interop", "oversized");
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(root.join("checkpoints/experts/hopper.safetensors"), dir.join("hopper-expert.safetensors")).unwrap();
    let url = common::start_server(&dir, 4 << 20);
    let out = Command::new(&python).args(["-c", URLLIB_POST, &url]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "urllib failed: {}{}", stdout, String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert_eq!(lines[0]["status"], 413, "{stdout}");
    assert!(lines[0]["body"]["error"].as_str().unwrap().contains("too large"), "{stdout}");
    assert_eq!(lines[1]["healthz"], 200, "the server stays up: {stdout}");
}

/// clients/python/zoo_reward.py on Gymnasium's own Hopper-v5, single and vectorised, against a
/// real `zoo serve`: every wrapped reward equals the library's predictive reward for the same
/// pair minus α·std, recomputed here from the checkpoint, and the vector wrapper scores no pair
/// for the step that only resets a finished sub-env.
#[test]
#[cfg_attr(
    not(zoo_python),
    ignore = "needs ZOO_PYTHON, a Python with numpy, safetensors and gymnasium (make test sets it)"
)]
fn gymnasium_wrapper_rewards_with_the_predictive_cost() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = common::fresh_dir("interop", "wrapper");
    std::fs::create_dir_all(&dir).unwrap();
    let demos =
        zoo::imitation::Demonstrations::load(&root.join("checkpoints/experts/hopper-demos.safetensors")).unwrap();
    let mut config = zoo::preset::preset("Hopper-v5").imitation_config(zoo::imitation::trainer::Algo::Bgail);
    (config.batch, config.n_envs, config.disc.particles) = (200, 2, 3);
    let mut t = zoo::imitation::trainer::Trainer::new(zoo::envs::task_by_name("hopper").unwrap(), &demos, config, 2, 1)
        .unwrap();
    t.iterate().unwrap();
    let checkpoint = dir.join("hopper-bgail.safetensors");
    t.checkpoint().unwrap().save(&checkpoint).unwrap();
    let disc = zoo::model::LoadedModel::load(&checkpoint).unwrap().disc.expect("a BGAIL checkpoint has particles");
    let url = common::start_server(&dir, 4 << 20);
    let alpha = 0.5;
    let script = root.join("tests/fixtures/zoo_reward_check.py");
    let out = Command::new(&python).arg(&script).args([&url, "hopper-bgail", &alpha.to_string()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for kind in ["single", "vector"] {
        let steps = got[kind].as_array().unwrap();
        assert!(steps.len() >= 40, "{kind}: {} steps", steps.len());
        let rows = |key: &str| -> Vec<f64> {
            steps.iter().flat_map(|s| s[key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap())).collect()
        };
        let cost = disc.predictive_cost(&rows("obs"), &rows("action")).unwrap();
        for (i, s) in steps.iter().enumerate() {
            let expected = -cost.cost[i] - alpha * cost.std[i];
            let reward = s["reward"].as_f64().unwrap();
            assert!((reward - expected).abs() < 1e-9, "{kind} step {i}: wrapper {reward} vs zoo {expected}");
        }
        assert!(cost.std.iter().any(|&s| s > 0.0), "three particles disagree somewhere");
    }
    assert!(got["unscored"].as_u64().unwrap() >= 1, "a sub-env finished an episode and was reset: {got}");
}

/// Datasets written by Minari's own `DataCollector` on Gymnasium's Hopper-v5 import as zoo
/// demonstrations: the pairs and episode ends equal what the collector saw, `zoo train --demos`
/// trains on one, and a dataset of another env, of a non-v5 env, with ragged lengths or with no
/// episodes is refused with a clear error.
#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with minari (make test sets it)")]
fn minari_datasets_import_as_demonstrations() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = common::fresh_dir("interop", "minari");
    let out = Command::new(&python).arg(root.join("tests/fixtures/minari_datasets.py")).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let made: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let path = |k: &str| std::path::PathBuf::from(made[k].as_str().unwrap());
    let demos = zoo::imitation::Demonstrations::load_for(&path("good"), "Hopper-v5").unwrap();
    let seen = made["seen"].as_array().unwrap();
    assert_eq!(demos.episode_lengths.len(), seen.len());
    let (mut obs, mut actions, mut ends) = (Vec::new(), Vec::new(), Vec::new());
    for (e, episode) in seen.iter().enumerate() {
        let pairs = episode["pairs"].as_array().unwrap();
        assert_eq!(demos.episode_lengths[e], pairs.len());
        for p in pairs {
            obs.extend(p[0].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()));
            actions.extend(p[1].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()));
        }
        ends.push(episode["terminated"].as_bool().unwrap());
    }
    assert_eq!(demos.obs, obs, "observations");
    assert_eq!(demos.actions, actions, "actions");
    assert_eq!(demos.episode_terminated.as_deref(), Some(&ends[..]));
    assert!(ends.contains(&true) && ends.contains(&false), "both kinds of episode end: {ends:?}");

    let run = dir.join("run");
    let good = path("good");
    let args = ["train", "--algo", "gail", "--iters", "2", "--batch", "200", "--demos", good.to_str().unwrap()];
    let (code, _, stderr) = common::zoo(&[&args[..], &["--out", run.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{stderr}");

    for (dataset, env, needle) in [
        ("walker", "Hopper-v5", "is a Minari dataset of Walker2d-v5, but training is on Hopper-v5"),
        ("v4", "Hopper-v5", "was recorded on Hopper-v4; zoo's tasks are Hopper-v5"),
        ("ragged", "Hopper-v5", "episode_1 is ragged: 31 observations, 29 actions"),
        ("empty", "Hopper-v5", "holds no episode_<i> groups"),
    ] {
        let err = zoo::imitation::Demonstrations::load_for(&path(dataset), env).unwrap_err();
        assert!(zoo::error_text(&err).contains(needle), "{dataset}: {}", zoo::error_text(&err));
    }
}

/// zoo's shipped Hopper demonstrations round-trip through Minari: `zoo demos convert` writes a
/// dataset that `minari.load_dataset` reads with every observation and reward exact (rewards
/// summing to each episode's recorded return), actions at f32, and each episode's end where
/// zoo recorded it; converting that dataset back gives the same pairs.
#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with minari (make test sets it)")]
fn shipped_demonstrations_round_trip_through_minari() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = common::fresh_dir("interop", "minari-export");
    let shipped = root.join("checkpoints/experts/hopper-demos.safetensors");
    let id = "mujoco/hopper/zoo-expert-v0";
    let dataset = dir.join(id);
    let convert = |from: &Path, to: &Path, extra: &[&str]| {
        common::zoo(&[&["demos", "convert", from.to_str().unwrap(), to.to_str().unwrap()][..], extra].concat())
    };
    let (code, _, stderr) = convert(&shipped, &dataset, &["--dataset-id", id]);
    assert_eq!(code, 0, "{stderr}");

    let out =
        Command::new(&python).arg(root.join("tests/fixtures/minari_readback.py")).arg(&dir).arg(id).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let demos = zoo::imitation::Demonstrations::load(&shipped).unwrap();
    let episodes = got["episodes"].as_array().unwrap();
    assert_eq!(got["env_id"], "Hopper-v5");
    assert_eq!((got["action_dtype"].as_str(), got["observation_dtype"].as_str()), (Some("float32"), Some("float64")));
    assert_eq!(got["total_episodes"].as_u64(), Some(demos.episode_lengths.len() as u64));
    assert_eq!(got["total_steps"].as_u64(), Some(demos.len() as u64));
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        let rows = v.as_array().unwrap();
        rows.iter()
            .flat_map(|r| {
                r.as_array()
                    .map_or_else(|| vec![r.as_f64().unwrap()], |r| r.iter().map(|x| x.as_f64().unwrap()).collect())
            })
            .collect()
    };
    let flags =
        |v: &serde_json::Value| -> Vec<bool> { v.as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect() };
    let (od, ad) = (demos.obs_dim, demos.act_dim);
    for (e, range) in demos.trajectories().into_iter().enumerate() {
        let episode = &episodes[e];
        let t = range.len();
        let observations = floats(&episode["observations"]);
        assert_eq!(observations.len(), (t + 1) * od, "episode {e}: T+1 observations");
        assert_eq!(observations[..t * od], demos.obs[range.start * od..range.end * od], "episode {e}: observations");
        let actions = floats(&episode["actions"]);
        let as_f32: Vec<f64> =
            demos.actions[range.start * ad..range.end * ad].iter().map(|&a| f64::from(a as f32)).collect();
        assert_eq!(actions, as_f32, "episode {e}: actions at f32");
        let rewards = floats(&episode["rewards"]);
        assert_eq!(rewards.len(), t);
        assert_eq!(
            rewards.iter().sum::<f64>(),
            demos.episode_returns[e],
            "episode {e}: rewards sum to the recorded return"
        );
        let (terminations, truncations) = (flags(&episode["terminations"]), flags(&episode["truncations"]));
        let last = |flag: bool| (0..t).map(|i| flag && i + 1 == t).collect::<Vec<_>>();
        // The shipped file predates stored episode ends: each ends where its length says, and
        // an episode shorter than the time limit ended by a fall.
        let fell = t < 1000;
        assert_eq!((terminations, truncations), (last(fell), last(!fell)), "episode {e}: its end");
    }

    let back = dir.join("back.safetensors");
    let (code, _, stderr) = convert(&dataset, &back, &[]);
    assert_eq!(code, 0, "{stderr}");
    let back = zoo::imitation::Demonstrations::load(&back).unwrap();
    assert_eq!(back.obs, demos.obs);
    assert_eq!(back.actions, demos.actions.iter().map(|&a| f64::from(a as f32)).collect::<Vec<_>>());
    assert_eq!(
        (back.episode_lengths, back.episode_returns),
        (demos.episode_lengths.clone(), demos.episode_returns.clone())
    );

    for (args, needle) in [
        (vec!["--dataset-id", "mujoco/hopper/other-v0"], "does not end with the dataset id mujoco/hopper/other-v0"),
        (vec!["--dataset-id", "zoo-expert"], "is not a Minari dataset id"),
    ] {
        let (code, _, stderr) = convert(&shipped, &dir.join("mujoco/hopper/new-v0"), &args);
        assert_ne!(code, 0);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let (code, _, stderr) = convert(&shipped, &dataset, &["--dataset-id", id]);
    assert!(code != 0 && stderr.contains("already exists"), "{stderr}");
}

/// Schemathesis, a schema-driven fuzzer, with all of its checks (no 5xx, every response and
/// status on the contract, schema-valid requests accepted and invalid ones refused), against
/// `zoo serve`: on api/openapi.yaml as it stands, and on the contract narrowed to the served
/// model's widths and bounds, which reaches the handlers (tests/fixtures/fuzz_serve.py).
#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with schemathesis (make test sets it)")]
fn schemathesis_finds_nothing_against_zoo_serve_and_its_contract() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = common::fresh_dir("interop", "fuzz");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root.join("checkpoints/hopper-bgail.safetensors"), dir.join("hopper-bgail.safetensors")).unwrap();
    let (mut server, addr) = common::start_serve_process(&dir);
    let out = Command::new(&python)
        .arg(root.join("tests/fixtures/fuzz_serve.py"))
        .args([&format!("http://{addr}"), "200", "20261216"])
        .output()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "schemathesis found something:\n{text}\n{}", String::from_utf8_lossy(&out.stderr));
    let narrowed = text.split("=== narrowed").nth(1).expect("the narrowed run");
    assert!(narrowed.contains("passed") && !narrowed.contains("Missing test data"), "{narrowed}");
}

/// TensorBoard's own reader (`EventAccumulator`) sees every scalar of `metrics.csv` for every
/// iteration exactly once, at its `env_steps`, equal to the CSV (to f32's precision, TensorBoard's
/// scalars' type), and the run's config as text: after `zoo train --iters 30`, rows written
/// past the last checkpoint by a run then killed, and a resume to 60.
#[test]
#[cfg_attr(not(zoo_python), ignore = "needs ZOO_PYTHON, a Python with tensorboard (make test sets it)")]
fn tensorboard_reads_every_metrics_row_once_across_a_resume() {
    let python = python();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = common::fresh_dir("interop", "tensorboard");
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--algo", "gail", "--batch", "200", "--out", run.to_str().unwrap()];
        args.extend_from_slice(extra);
        let (code, _, stderr) = common::zoo(&args);
        assert_eq!(code, 0, "{stderr}");
    };
    train(&["--iters", "30"]);
    // A run killed after its checkpoint at 30 had written rows 31–33 (resume drops them).
    let mut csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    for i in 31..34 {
        csv.push_str(&format!("{i},{},1,1,1,1,1,1,1,1,1,NaN\n", i * 200));
    }
    std::fs::write(run.join("metrics.csv"), csv).unwrap();
    train(&["--resume", "--iters", "60"]);
    let out = Command::new(&python).arg(root.join("tests/fixtures/tensorboard_read.py")).arg(&run).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 60);
    let step = header.iter().position(|h| *h == "env_steps").unwrap();
    let mut checked = 0;
    for (c, name) in header.iter().enumerate().filter(|(c, _)| *c != step) {
        let expected: Vec<(f64, f64)> = rows.iter().filter(|r| r[c].is_finite()).map(|r| (r[step], r[c])).collect();
        let series = read["scalars"][*name].as_array().unwrap_or_else(|| panic!("no {name} in TensorBoard"));
        assert_eq!(series.len(), expected.len(), "{name}: {} points for {} rows", series.len(), expected.len());
        for (point, (s, v)) in series.iter().zip(&expected) {
            let (got_step, got) = (point[0].as_f64().unwrap(), point[1].as_f64().unwrap());
            assert_eq!(got_step, *s, "{name}");
            assert!((got - v).abs() <= 1e-6 * v.abs().max(1.0), "{name} at {s}: {got} vs {v}");
            checked += 1;
        }
    }
    assert!(checked > 500, "{checked}");
    let config = read["text"]["config"][0].as_str().unwrap();
    assert!(config.contains("\"algo\": \"gail\"") && config.contains("\"batch\": 200"), "{config}");
    // One event file: the resume rewrote it.
    let files = std::fs::read_dir(&run)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("events.out.tfevents."))
        .count();
    assert_eq!(files, 1);
}
