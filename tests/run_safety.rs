//! Runs under schedulers and mistakes, with the real binary: one writer per run folder, a clean
//! stop on SIGTERM, no cell outliving its grid, and `zoo serve` draining on SIGTERM.

mod common;

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn zoo_cmd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_zoo"));
    c.args(args).current_dir(env!("CARGO_MANIFEST_DIR")).stdin(Stdio::null());
    c
}

fn spawn_quiet(args: &[&str]) -> Child {
    zoo_cmd(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("start zoo")
}

fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill on a process this test started.
    assert_eq!(unsafe { libc::kill(pid as libc::pid_t, sig) }, 0, "kill {pid}");
}

fn alive(pid: u32) -> bool {
    // A reaped or exited (zombie) process counts as gone.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
        .unwrap_or(false)
}

fn metric_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv")).map(|s| s.lines().count().saturating_sub(1)).unwrap_or(0)
}

fn wait_for(what: &str, timeout: Duration, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every file of a folder but its lock (which each locker rewrites with its own host and pid),
/// by name, with a digest of its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, u64> {
    use std::hash::{Hash, Hasher};
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name == ".lock" {
            continue;
        }
        if path.is_file() {
            let mut h = std::collections::hash_map::DefaultHasher::new();
            std::fs::read(&path).unwrap().hash(&mut h);
            files.insert(name, h.finish());
        } else if path.is_dir() {
            for (inner, digest) in snapshot(&path) {
                files.insert(format!("{name}/{inner}"), digest);
            }
        }
    }
    files
}

/// A long GAIL training on Hopper at 200 pairs per iteration, into `out`.
fn long_training(out: &Path) -> Child {
    spawn_quiet(&[
        "train",
        "--algo",
        "gail",
        "--batch",
        "200",
        "--iters",
        "100000",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The iteration a checkpoint file is at.
fn checkpoint_iteration(path: &Path) -> usize {
    zoo::checkpoint::Checkpoint::load(path).unwrap().meta("iteration").unwrap().parse().unwrap()
}

#[test]
fn a_second_trainer_on_a_folder_in_use_is_refused_at_once_and_changes_nothing() {
    let root = common::fresh_dir("safety", "busy");
    let cell = root.join("hopper/gail-s0");
    let mut first = long_training(&cell);
    // Past its first checkpoint, so that a second trainer with --resume would find one to load.
    wait_for("the first trainer's checkpoint", Duration::from_secs(120), || zoo::run::last_path(&cell).exists());
    // Frozen, the holder writes nothing while the others try.
    signal(first.id(), libc::SIGSTOP);
    let before = snapshot(&cell);
    for resume in [true, false] {
        let mut args =
            vec!["train", "--algo", "gail", "--batch", "200", "--iters", "100000", "--out", cell.to_str().unwrap()];
        if resume {
            args.push("--resume");
        }
        let start = Instant::now();
        let out = zoo_cmd(&args).output().unwrap();
        let took = start.elapsed();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(zoo::run::EXIT_BUSY as i32), "{stderr}");
        assert!(took < Duration::from_secs(1), "refused after {took:?}");
        let holder = format!("pid {} on {}", first.id(), zoo::run::hostname());
        assert!(stderr.contains(&holder) && stderr.contains("in use"), "{stderr}");
        assert_eq!(snapshot(&cell), before, "a refused trainer changed the folder");
    }
    // A grid whose cell is in use reports it busy, not failed, and leaves it alone.
    let args = grid_args(&root);
    let out = zoo_cmd(&args.iter().map(String::as_str).collect::<Vec<_>>()).output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(zoo::run::EXIT_BUSY as i32), "{stdout}{stderr}");
    assert!(stdout.contains("busy") && !stdout.contains("FAILED"), "{stdout}");
    assert_eq!(snapshot(&cell), before, "the grid changed a cell in use");
    signal(first.id(), libc::SIGCONT);
    signal(first.id(), libc::SIGKILL);
    first.wait().unwrap();
}

/// SIGTERM mid-run: the trainer ends the iteration it is in, checkpoints it, exits 143, and a
/// resume ends bit-identical to a run never stopped.
#[test]
fn sigterm_stops_a_training_at_its_checkpoint_and_it_resumes_bit_identical() {
    let stopped = common::fresh_dir("safety", "stopped");
    let mut child = long_training(&stopped);
    wait_for("rows", Duration::from_secs(60), || metric_rows(&stopped) >= 3);
    signal(child.id(), libc::SIGTERM);
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{stderr}");
    assert!(stderr.contains("stopped by SIGTERM"), "{stderr}");
    let at = metric_rows(&stopped);
    assert_eq!(checkpoint_iteration(&zoo::run::last_path(&stopped)), at, "the checkpoint is at the last row");

    let end = (at + 3).to_string();
    let resumed = zoo_cmd(&[
        "train",
        "--algo",
        "gail",
        "--batch",
        "200",
        "--iters",
        &end,
        "--out",
        stopped.to_str().unwrap(),
        "--resume",
    ])
    .output()
    .unwrap();
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    let straight = common::fresh_dir("safety", "straight");
    let out = zoo_cmd(&[
        "train",
        "--algo",
        "gail",
        "--batch",
        "200",
        "--iters",
        &end,
        "--seed",
        "3",
        "--out",
        straight.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    assert!(out.status.success());
    let (a, b) = (
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&straight)).unwrap(),
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&stopped)).unwrap(),
    );
    for (name, t) in &a.tensors {
        assert!(t == &b.tensors[name], "{name} differs after the stop and resume");
    }
    let rows = |d: &PathBuf| -> Vec<String> {
        let text = std::fs::read_to_string(d.join("metrics.csv")).unwrap();
        text.lines()
            .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 2).map(|(_, v)| v).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(rows(&straight), rows(&stopped), "rows lost or repeated");
    assert_eq!(rows(&stopped).len(), at + 4);
}

/// Two SIGTERMs a few milliseconds apart (a scheduler signalling every process of a job, and a
/// grid passing it on) are one request: the run still stops cleanly. A second signal a second
/// later ends it at once, in the middle of a long iteration.
#[test]
fn a_repeated_signal_is_one_request_and_a_later_second_one_stops_at_once() {
    use std::os::unix::process::ExitStatusExt;
    let twice = common::fresh_dir("safety", "twice");
    let mut child = long_training(&twice);
    wait_for("rows", Duration::from_secs(60), || metric_rows(&twice) >= 2);
    signal(child.id(), libc::SIGTERM);
    std::thread::sleep(Duration::from_millis(10));
    signal(child.id(), libc::SIGTERM);
    assert_eq!(child.wait().unwrap().code(), Some(128 + libc::SIGTERM));
    assert_eq!(checkpoint_iteration(&zoo::run::last_path(&twice)), metric_rows(&twice));

    // 50 000 pairs per iteration: several seconds each.
    let slow = common::fresh_dir("safety", "slow");
    let mut child =
        spawn_quiet(&["train", "--algo", "gail", "--batch", "50000", "--iters", "5", "--out", slow.to_str().unwrap()]);
    wait_for("the run to start", Duration::from_secs(60), || slow.join("metrics.csv").exists());
    signal(child.id(), libc::SIGTERM);
    std::thread::sleep(Duration::from_millis(1100));
    let start = Instant::now();
    signal(child.id(), libc::SIGTERM);
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(libc::SIGTERM), "{status:?}");
    assert!(start.elapsed() < Duration::from_millis(500), "took {:?}", start.elapsed());
    assert_eq!(metric_rows(&slow), 0, "it stopped inside the first iteration");
}

/// The `zoo train` children of a process, by their parent pid.
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .ok()
                .and_then(|s| s.rsplit(')').next()?.split_whitespace().nth(1)?.parse::<u32>().ok())
                == Some(pid)
        })
        .collect()
}

/// A one-seed Hopper grid of `algo` into `root`: `steps` env steps a cell, each evaluated over
/// `episodes` episodes.
fn grid_of(root: &Path, algo: &str, steps: &str, episodes: &str) -> Vec<String> {
    let root = root.to_str().unwrap();
    [
        "experiment",
        "--env",
        "hopper",
        "--algo",
        algo,
        "--seeds",
        "1",
        "--steps",
        steps,
        "--episodes",
        episodes,
        "--results",
        root,
    ]
    .map(String::from)
    .to_vec()
}

/// A one-cell Hopper GAIL grid into `root`, long enough to be stopped while it runs.
fn grid_args(root: &Path) -> Vec<String> {
    grid_of(root, "gail", "100000000", "1")
}

fn spawn_args(args: &[String]) -> Child {
    spawn_quiet(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn long_grid(root: &Path) -> Child {
    spawn_args(&grid_args(root))
}

#[test]
fn sigterm_to_a_grid_stops_its_cells_resumably_and_a_killed_grid_leaves_no_cell_running() {
    // The grid signalled, the grid killed, and the cell alone signalled: a grid whose cell was
    // stopped does not end as done, even when it was not itself asked to stop.
    for (sig, to_the_cell) in [(libc::SIGTERM, false), (libc::SIGKILL, false), (libc::SIGTERM, true)] {
        let root = common::fresh_dir("safety", &format!("grid-{sig}-{to_the_cell}"));
        let cell = root.join("hopper/gail-s0");
        let mut grid = long_grid(&root);
        wait_for("the cell's rows", Duration::from_secs(120), || metric_rows(&cell) >= 2);
        let cells = children_of(grid.id());
        assert_eq!(cells.len(), 1, "one zoo train per running cell: {cells:?}");
        signal(if to_the_cell { cells[0] } else { grid.id() }, sig);
        let status = grid.wait().unwrap();
        wait_for("the cell to end", Duration::from_secs(10), || !alive(cells[0]));
        if sig == libc::SIGTERM {
            let mut stderr = String::new();
            let _ = grid.stderr.take().unwrap().read_to_string(&mut stderr);
            assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{stderr}");
            assert!(stderr.contains("stopped by SIGTERM: 1 runs") && stderr.contains("resume"), "{stderr}");
        }
        // Stopped cleanly either way (the killed grid's cell got SIGTERM from the kernel): its
        // checkpoint is at its last row, and it has not been evaluated as done.
        assert_eq!(checkpoint_iteration(&zoo::run::last_path(&cell)), metric_rows(&cell));
        assert!(!cell.join("eval.json").exists());
    }
}

#[test]
fn sigterm_to_serve_under_load_answers_the_requests_in_flight_then_exits_0() {
    let dir = common::fresh_dir("safety", "serve");
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(root.join("checkpoints/experts/hopper.safetensors"), dir.join("hopper-expert.safetensors")).unwrap();
    let (mut server, addr) = common::start_serve_process(&dir);
    let body = serde_json::json!({"model": "hopper-expert", "obs": vec![vec![0.1; 11]; 64]}).to_string();
    let request = |body: &str| {
        format!(
            "POST /act HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        )
    };
    // Requests in flight: headers and half the body sent, the rest after the signal.
    let mut in_flight: Vec<std::net::TcpStream> = (0..4)
        .map(|_| {
            let mut s = std::net::TcpStream::connect(&addr).unwrap();
            let r = request(&body);
            s.write_all(&r.as_bytes()[..r.len() - body.len() / 2]).unwrap();
            s
        })
        .collect();
    // Load beside them: clients that keep asking until the server goes away.
    let stop_load = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let load: Vec<_> = (0..3)
        .map(|_| {
            let (addr, body, stop) = (addr.clone(), body.clone(), stop_load.clone());
            let r = request(&body);
            std::thread::spawn(move || {
                let mut answered = 0;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let Ok(mut s) = std::net::TcpStream::connect(&addr) else { break };
                    if s.write_all(r.as_bytes()).is_err() {
                        continue;
                    }
                    let mut reply = String::new();
                    if s.read_to_string(&mut reply).is_ok() && reply.starts_with("HTTP/1.1 200") {
                        answered += 1;
                    }
                }
                answered
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    signal(server.id(), libc::SIGTERM);
    std::thread::sleep(Duration::from_millis(200));
    for s in &mut in_flight {
        let r = request(&body);
        s.write_all(&r.as_bytes()[r.len() - body.len() / 2..]).unwrap();
        let mut reply = String::new();
        s.read_to_string(&mut reply).unwrap();
        assert!(reply.starts_with("HTTP/1.1 200"), "an in-flight request was dropped: {reply:?}");
        let json: serde_json::Value = serde_json::from_str(reply.split("\r\n\r\n").nth(1).unwrap()).unwrap();
        assert_eq!(json["actions"].as_array().unwrap().len(), 64);
    }
    let start = Instant::now();
    loop {
        if let Some(status) = server.try_wait().unwrap() {
            assert_eq!(status.code(), Some(0));
            break;
        }
        assert!(start.elapsed() < zoo::server::DRAIN_TIMEOUT + Duration::from_secs(2), "zoo serve did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
    stop_load.store(true, std::sync::atomic::Ordering::Relaxed);
    let answered: usize = load.into_iter().map(|h| h.join().unwrap()).sum();
    assert!(answered > 0, "the load got answers before the stop");
    assert!(std::net::TcpStream::connect(&addr).is_err(), "the server stopped listening");
}

fn train_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["train", "--algo", "gail", "--batch", "200", "--seed", "3", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    args
}

/// Forgetting `--resume` is the mistake anyone makes: it must not wipe the run. `--overwrite`
/// says it is meant, and then nothing of the old run is left beside the new one.
#[test]
fn train_without_resume_refuses_a_folder_that_holds_a_run_and_overwrite_starts_it_again() {
    let run = common::fresh_dir("safety", "wipe");
    let out = zoo_cmd(&train_args(&run, &["--iters", "30"])).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let before = snapshot(&run);
    assert!(before.contains_key("ckpt-25.safetensors") && before.contains_key("ckpt-30.safetensors"));

    let out = zoo_cmd(&train_args(&run, &["--iters", "1"])).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("already holds a run (metrics.csv with 30 rows, 3 checkpoint(s))")
            && stderr.contains("--resume")
            && stderr.contains("--overwrite"),
        "{stderr}"
    );
    assert_eq!(snapshot(&run), before, "the refused run changed the folder");

    let out = zoo_cmd(&train_args(&run, &["--iters", "1", "--overwrite"])).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let after = snapshot(&run);
    let names: Vec<&String> = after.keys().filter(|n| !n.starts_with("events.out.tfevents.")).collect();
    assert_eq!(names, ["ckpt-1.safetensors", "last.safetensors", "metrics.csv"], "{names:?}");
    // One TensorBoard file, the new run's.
    assert_eq!(after.keys().filter(|n| n.starts_with("events.out.tfevents.")).count(), 1);
    assert_eq!(metric_rows(&run), 1);
    assert_eq!(checkpoint_iteration(&zoo::run::last_path(&run)), 1);
}

/// A resumed run keeps its settings. A flag that says otherwise is refused, naming it, and
/// changes nothing; flags that agree, or none at all, continue the run.
#[test]
fn resume_refuses_flags_that_contradict_the_run_and_takes_the_rest_from_its_checkpoint() {
    let run = common::fresh_dir("safety", "contradict");
    let out = zoo_cmd(&train_args(&run, &["--iters", "2"])).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let before = snapshot(&run);
    let contradictions: [(&[&str], &str); 9] = [
        (&["--algo", "bgail"], "--algo bgail contradicts the run"),
        (&["--batch", "5000"], "--batch 5000 contradicts the run"),
        (&["--particles", "5"], "--particles 5 contradicts the run"),
        (&["--seed", "9"], "--seed 9 contradicts the run"),
        (&["--likelihood", "log-sum-exp"], "--likelihood log-sum-exp contradicts the run"),
        (&["--norm-floor", "baselines"], "--norm-floor baselines contradicts the run"),
        (&["--true-reward"], "--true-reward set contradicts the run"),
        (&["--env", "walker2d"], "--env walker2d contradicts the run"),
        (&["--trajectories", "3"], "was trained on other demonstrations"),
    ];
    for (flags, expected) in contradictions {
        let mut args = vec!["train", "--out", run.to_str().unwrap(), "--resume", "--iters", "27"];
        args.extend_from_slice(flags);
        let out = zoo_cmd(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {stderr}");
        assert!(stderr.contains(expected), "{flags:?}: {stderr}");
        assert_eq!(snapshot(&run), before, "{flags:?} changed the folder");
    }
    // Agreeing flags, then none: the run goes on as GAIL at 200 pairs, seed 3.
    let out = zoo_cmd(&train_args(&run, &["--iters", "3", "--resume"])).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = zoo_cmd(&["train", "--out", run.to_str().unwrap(), "--resume", "--iters", "4"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && stdout.contains("gail on Hopper-v5"), "{stdout}");
    assert_eq!(metric_rows(&run), 4);
    let straight = common::fresh_dir("safety", "contradict-straight");
    let out = zoo_cmd(&train_args(&straight, &["--iters", "4"])).output().unwrap();
    assert!(out.status.success());
    let (a, b) = (
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&straight)).unwrap(),
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&run)).unwrap(),
    );
    for (name, t) in &a.tensors {
        assert!(t == &b.tensors[name], "{name} differs from the run made straight");
    }
}

/// The off-policy settings are a resumed run's too: --reward, --disc-every, --updates-per-step,
/// --disc-lr and --gradient-penalty that disagree with it (0, no penalty, included) are refused, changing
/// nothing; a λ that is not a finite non-negative number is refused before a folder is made.
#[test]
fn offpolicy_resume_refuses_settings_that_contradict_the_run() {
    let run = common::fresh_dir("safety", "contradict-offpolicy");
    let dir = run.to_str().unwrap();
    // 300 steps: under the preset's learning_starts, so no update runs and it takes a moment.
    let start = ["train", "--algo", "bgail-sac", "--steps", "300", "--workers", "1", "--out", dir];
    // Each setting is given, so that the contradictions below do not hang on the presets'.
    let settings = ["--gradient-penalty", "10", "--disc-every", "2", "--reward", "logit", "--updates-per-step", "2"];
    let out = zoo_cmd(&[&start[..], &settings[..]].concat()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let before = snapshot(&run);
    let contradictions: [(&[&str], &str); 6] = [
        (&["--gradient-penalty", "5"], "--gradient-penalty 5 contradicts the run"),
        (&["--gradient-penalty", "0"], "--gradient-penalty 0 contradicts the run"),
        (&["--reward", "cost"], "--reward cost contradicts the run"),
        (&["--disc-every", "4"], "--disc-every 4 contradicts the run"),
        (&["--disc-lr", "0.01"], "--disc-lr 0.01 contradicts the run"),
        (&["--updates-per-step", "1"], "--updates-per-step 1 contradicts the run"),
    ];
    for (flags, expected) in contradictions {
        let args = [&["train", "--out", dir, "--resume", "--steps", "600"][..], flags].concat();
        let out = zoo_cmd(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {stderr}");
        assert!(stderr.contains(expected), "{flags:?}: {stderr}");
        assert_eq!(snapshot(&run), before, "{flags:?} changed the folder");
    }
    let out =
        zoo_cmd(&["train", "--out", dir, "--resume", "--steps", "600", "--gradient-penalty", "10"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for bad in ["nan", "-1", "inf"] {
        let fresh = common::fresh_dir("safety", &format!("bad-penalty-{bad}"));
        let f = fresh.to_str().unwrap();
        let flag = format!("--gradient-penalty={bad}");
        let args = ["train", "--algo", "bgail-sac", "--steps", "300", "--out", f, &flag];
        let out = zoo_cmd(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains("--gradient-penalty must be a finite"), "{bad}: {stderr}");
        assert!(!fresh.exists() || std::fs::read_dir(&fresh).unwrap().next().is_none(), "{bad} left a run behind");
    }
}

/// systemd stops a unit by killing its main process, then signalling the rest of the cgroup.
/// The cell learns of its grid's death first (the kernel's death signal), then gets SIGTERM a
/// moment later: one request, so it finishes its iteration and checkpoints it.
#[test]
fn a_cell_whose_grid_was_killed_stops_cleanly_when_sigterm_follows() {
    let root = common::fresh_dir("safety", "kill-then-term");
    let cell = root.join("hopper/gail-vanilla-s0");
    // Vanilla GAIL: 50 000 pairs, a few seconds an iteration.
    let mut grid = spawn_args(&grid_of(&root, "gail-vanilla", "100000000", "1"));
    wait_for("the cell's run to start", Duration::from_secs(120), || cell.join("metrics.csv").exists());
    std::thread::sleep(Duration::from_millis(500));
    let cells = children_of(grid.id());
    assert_eq!(cells.len(), 1, "{cells:?}");
    signal(grid.id(), libc::SIGKILL);
    grid.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    signal(cells[0], libc::SIGTERM);
    wait_for("the cell to end", Duration::from_secs(60), || !alive(cells[0]));
    let log = std::fs::read_to_string(cell.join("train.log")).unwrap();
    assert!(log.contains("stopped by the death of its grid"), "{log}");
    assert!(metric_rows(&cell) >= 1, "{log}");
    assert_eq!(checkpoint_iteration(&zoo::run::last_path(&cell)), metric_rows(&cell));
}

/// The pid of a child of `parent` whose command line has `word`, once there is one.
fn child_running(parent: u32, word: &str) -> Option<u32> {
    children_of(parent).into_iter().find(|p| {
        std::fs::read(format!("/proc/{p}/cmdline")).is_ok_and(|c| c.split(|&b| b == 0).any(|a| a == word.as_bytes()))
    })
}

/// A grid of one Hopper cell under `root`, trained, and being evaluated over `episodes`
/// episodes; returns the grid and its `zoo eval` child.
fn grid_in_its_cells_evaluation(root: &Path, episodes: &str) -> (Child, u32) {
    std::fs::create_dir_all(root.join("hopper")).unwrap();
    // The expert's evaluation is done already; the cell's is long.
    std::fs::write(root.join("hopper/expert.json"), r#"{"env":"Hopper-v5","episodes":1,"mean":3500.0,"std":0.0}"#)
        .unwrap();
    let grid = grid_cmd(root, episodes).spawn().unwrap();
    let mut eval = None;
    wait_for("the cell's evaluation", Duration::from_secs(120), || {
        eval = child_running(grid.id(), "eval");
        eval.is_some()
    });
    std::thread::sleep(Duration::from_millis(300));
    (grid, eval.unwrap())
}

fn grid_cmd(root: &Path, episodes: &str) -> Command {
    let args = grid_of(root, "gail", "1000", episodes);
    let mut c = zoo_cmd(&args.iter().map(String::as_str).collect::<Vec<_>>());
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// Running the grid again evaluates the cell it stopped in, without training it again.
fn rerun_finishes_the_cell(root: &Path) {
    let cell = root.join("hopper/gail-s0");
    assert!(!cell.join("eval.json").exists());
    let out = grid_cmd(root, "2").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cell.join("eval.json")).unwrap()).unwrap();
    assert_eq!(eval["episodes"], 2);
    assert_eq!(metric_rows(&cell), 1);
}

/// Slurm signals every process of a job, in no set order. A stop that comes while a cell is being
/// evaluated is a stop of the grid (exit 143), not a failed cell, whichever process the signal
/// reaches first (the child's death may be seen before the grid's own handler has run), and
/// running the grid again evaluates it.
#[test]
fn sigterm_during_a_cells_evaluation_stops_the_grid_and_a_rerun_finishes_the_cell() {
    for (order, child_first) in [("grid first", false), ("evaluation first", true)] {
        let root = common::fresh_dir("safety", &format!("stop-in-eval-{}", order.replace(' ', "-")));
        let (grid, eval) = grid_in_its_cells_evaluation(&root, "100000");
        if child_first {
            signal(eval, libc::SIGTERM);
            // The evaluation is dead well before the grid hears of the stop.
            std::thread::sleep(Duration::from_millis(300));
            signal(grid.id(), libc::SIGTERM);
        } else {
            signal(grid.id(), libc::SIGTERM);
            signal(eval, libc::SIGTERM);
        }
        let out = grid.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(128 + libc::SIGTERM), "{order}: {stderr}{stdout}");
        assert!(stderr.contains("stopped by SIGTERM") && !stderr.contains("failed"), "{order}: {stderr}");
        rerun_finishes_the_cell(&root);
    }
}

/// An evaluation stopped alone, with no stop of the grid, is a failed cell that says what ended
/// it; the cell's checkpoint stays, and running the grid again evaluates it.
#[test]
fn an_evaluation_killed_alone_fails_its_cell_naming_the_signal() {
    let root = common::fresh_dir("safety", "eval-killed-alone");
    let (grid, eval) = grid_in_its_cells_evaluation(&root, "100000");
    signal(eval, libc::SIGTERM);
    let out = grid.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("1 of 1 runs failed") && stderr.contains("SIGTERM"), "{stderr}");
    rerun_finishes_the_cell(&root);
}

/// Where nothing would look at a stop request (behaviour cloning, rebuilding demonstrations,
/// a grid evaluating its expert), Ctrl-C ends the command at once instead of being ignored.
#[test]
fn ctrl_c_outside_iterations_ends_the_command_at_once() {
    use std::os::unix::process::ExitStatusExt;
    let scratch = common::fresh_dir("safety", "ctrl-c");
    std::fs::create_dir_all(&scratch).unwrap();
    // A recipe of 500 episodes of the shipped expert: a rebuild of half a minute.
    let recipe = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/hopper-demos-3.recipe.toml"),
    )
    .unwrap()
    .replace("episodes = 3", "episodes = 500");
    std::fs::write(scratch.join("big.recipe.toml"), recipe).unwrap();
    let demos = scratch.join("big.safetensors");
    let (bc, rebuild) = (scratch.join("bc"), scratch.join("rebuild"));
    let grid_args = grid_of(&scratch.join("grid"), "gail", "1000", "100000");
    let cases: [(&str, Vec<&str>); 3] = [
        ("behaviour cloning", vec!["train", "--algo", "bc", "--out", bc.to_str().unwrap()]),
        ("a recipe rebuild", train_args(&rebuild, &["--demos", demos.to_str().unwrap()])),
        ("a grid's expert evaluation", grid_args.iter().map(String::as_str).collect()),
    ];
    for (what, args) in cases {
        let mut child = spawn_quiet(&args);
        std::thread::sleep(Duration::from_millis(1500));
        assert!(child.try_wait().unwrap().is_none(), "{what} ended before the signal");
        signal(child.id(), libc::SIGINT);
        let start = Instant::now();
        let status = child.wait().unwrap();
        let took = start.elapsed();
        assert!(took < Duration::from_secs(2), "{what}: ended {took:?} after Ctrl-C");
        assert!(
            status.signal() == Some(libc::SIGINT) || status.code() == Some(128 + libc::SIGINT),
            "{what}: {status:?}"
        );
    }
    assert!(!demos.exists(), "the interrupted rebuild left a file under the real name");
    assert!(!scratch.join("grid/hopper/expert.json").exists());
}

/// Every cell of a job array may find demonstrations missing at once. They all succeed, and the
/// episodes are recorded once.
#[test]
fn two_processes_rebuilding_one_recipe_both_succeed_and_it_is_recorded_once() {
    let dir = common::fresh_dir("safety", "recipe-race");
    std::fs::create_dir_all(&dir).unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/hopper-demos-3.recipe.toml");
    std::fs::copy(fixture, dir.join("h.recipe.toml")).unwrap();
    let demos = dir.join("h.safetensors");
    let runs: Vec<Child> = (0..2)
        .map(|i| {
            zoo_cmd(&train_args(&dir.join(format!("run{i}")), &["--iters", "1", "--demos", demos.to_str().unwrap()]))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut rebuilt = 0;
    for run in runs {
        let out = run.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        rebuilt += usize::from(stderr.contains("rebuilding it from"));
    }
    assert_eq!(rebuilt, 1, "the episodes were recorded {rebuilt} times");
    let loaded = zoo::imitation::Demonstrations::load(&demos).unwrap();
    assert_eq!(loaded.content_sha256(), "4044e7332d5bbab55f3ce67b7cbb6f0f2464c5187875309e8972120fc4600361");
    let mut names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, ["h.recipe.toml", "h.safetensors", "run0", "run1"], "partial files left behind");
}

/// `zoo expert` runs in the same loop as `zoo train`: stopped and resumed, it ends where a run
/// never stopped does, its envs' states and random streams included.
#[test]
fn an_expert_resumed_ends_bit_identical_to_one_never_stopped() {
    let (straight, resumed) =
        (common::fresh_dir("safety", "expert-straight"), common::fresh_dir("safety", "expert-resumed"));
    let expert = |out: &Path, steps: &str, extra: &[&str]| {
        let mut args =
            vec!["expert", "--env", "hopper", "--seed", "4", "--steps", steps, "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = zoo_cmd(&args).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    expert(&straight, "15000", &[]);
    expert(&resumed, "5000", &[]);
    expert(&resumed, "15000", &["--resume"]);
    let (a, b) = (
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&straight)).unwrap(),
        zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&resumed)).unwrap(),
    );
    assert_eq!(a.meta("iteration"), Some("3"));
    assert_eq!(a.tensors.keys().collect::<Vec<_>>(), b.tensors.keys().collect::<Vec<_>>());
    for (name, t) in &a.tensors {
        assert!(t == &b.tensors[name], "{name} differs after the resume");
    }
    let rows = |d: &Path| -> Vec<String> {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 2).map(|(_, v)| v).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(rows(&straight), rows(&resumed));
    // A seed that is not the run's is refused on resume, as for imitation.
    let out = zoo_cmd(&["expert", "--seed", "5", "--steps", "20000", "--resume", "--out", resumed.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seed 5 contradicts the run"));
}

/// A metrics.csv that lost rows the checkpoint has run through (replaced or restored under a
/// running cell) is refused on resume, naming the first missing iteration, and nothing changes:
/// resuming would leave the gap in the learning curve for good.
#[test]
fn resume_refuses_metrics_that_lack_rows_the_checkpoint_has_run() {
    let run = common::fresh_dir("safety", "metrics-gap");
    let dir = run.to_str().unwrap();
    let out = zoo_cmd(&["train", "--algo", "gail", "--iters", "12", "--workers", "1", "--out", dir]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let metrics = run.join("metrics.csv");
    let text = std::fs::read_to_string(&metrics).unwrap();
    let cut: String = text.lines().take(6).map(|l| format!("{l}\n")).collect();
    std::fs::write(&metrics, cut).unwrap();
    let before = snapshot(&run);
    let out = zoo_cmd(&["train", "--out", dir, "--resume", "--iters", "14"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("holds 5 rows for the 12 iterations") && stderr.contains("is iteration 6"), "{stderr}");
    assert_eq!(snapshot(&run), before, "the refused resume changed the folder");
}
