//! `zoo env replay` from the command line: exit codes and error messages on bad trace files.

mod common;

use common::zoo;

use std::path::Path;

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/traces").join(name).display().to_string()
}

fn scratch(name: &str, contents: &str) -> String {
    let dir = std::env::temp_dir().join(format!("zoo-cli-env-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path.display().to_string()
}

#[test]
fn replay_passes_and_prints_a_line_per_field() {
    let (code, stdout, _) = zoo(&["env", "replay", "--trace", &fixture("walker2d-v5-smooth-seed3.json")]);
    assert_eq!(code, 0, "{stdout}");
    for field in ["obs0", "obs ", "reward", "info.x_velocity", "terminated", "truncated"] {
        assert!(stdout.lines().any(|l| l.starts_with(field) && l.ends_with("ok")), "{field} missing:\n{stdout}");
    }
}

#[test]
fn replay_fails_on_a_tolerance_it_cannot_meet() {
    let text = std::fs::read_to_string(fixture("hopper-v5-uniform-seed1.json")).unwrap();
    let mut trace: serde_json::Value = serde_json::from_str(&text).unwrap();
    let r = trace["rewards"][10].as_f64().unwrap();
    trace["rewards"][10] = serde_json::json!(r + 1e-4);
    let path = scratch("perturbed.json", &trace.to_string());
    let (code, stdout, _) = zoo(&["env", "replay", "--trace", &path]);
    assert_eq!(code, 1, "{stdout}");
    assert!(
        stdout.lines().any(|l| l.starts_with("reward") && l.contains("at step 10") && l.ends_with("FAIL")),
        "{stdout}"
    );
    // A looser tolerance accepts it.
    let (code, _, _) = zoo(&["env", "replay", "--trace", &path, "--tol", "1e-3"]);
    assert_eq!(code, 0);
}

#[test]
fn bad_trace_files_get_clear_errors() {
    let text = std::fs::read_to_string(fixture("hopper-v5-uniform-seed0.json")).unwrap();
    let truncated = scratch("truncated.json", &text[..text.len() / 2]);
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &truncated]);
    assert_eq!(code, 1);
    assert!(stderr.contains("not a valid trace file") && stderr.contains("EOF"), "{stderr}");

    let malformed = scratch("malformed.json", "{\"env\": \"Hopper-v5\", oops}");
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &malformed]);
    assert_eq!(code, 1);
    assert!(stderr.contains("not a valid trace file"), "{stderr}");

    let mut trace: serde_json::Value = serde_json::from_str(&text).unwrap();
    trace.as_object_mut().unwrap().remove("qvel0");
    let missing = scratch("missing.json", &trace.to_string());
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &missing]);
    assert_eq!(code, 1);
    assert!(stderr.contains("missing field `qvel0`"), "{stderr}");

    let mut trace: serde_json::Value = serde_json::from_str(&text).unwrap();
    trace["rewards"].as_array_mut().unwrap().pop();
    let short = scratch("short.json", &trace.to_string());
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &short]);
    assert_eq!(code, 1);
    assert!(stderr.contains("rewards has 299 entries but actions has 300"), "{stderr}");

    let mut trace: serde_json::Value = serde_json::from_str(&text).unwrap();
    trace["env"] = serde_json::json!("Hopper-v9");
    let unknown = scratch("unknown.json", &trace.to_string());
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &unknown]);
    assert_eq!(code, 1);
    assert!(stderr.contains("unknown environment 'Hopper-v9'") && stderr.contains("walker2d"), "{stderr}");

    let mut trace: serde_json::Value = serde_json::from_str(&text).unwrap();
    trace["actions"][4] = serde_json::json!([0.1, 0.2]);
    let wrong = scratch("wrong_action.json", &trace.to_string());
    let (code, _, stderr) = zoo(&["env", "replay", "--trace", &wrong]);
    assert_eq!(code, 1);
    assert!(stderr.contains("step 4") && stderr.contains("action has 2 elements, expected 3"), "{stderr}");

    let (code, _, stderr) = zoo(&["env", "replay", "--trace", "/nonexistent/trace.json"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("cannot read trace /nonexistent/trace.json"), "{stderr}");
    assert_eq!(stderr.matches("os error 2").count(), 1, "each cause is named once: {stderr}");
}

#[test]
fn bench_env_prints_a_json_line() {
    let (code, stdout, stderr) = zoo(&["bench", "env", "--env", "hopper", "--steps", "500", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(last["bench"], "env");
    assert_eq!(last["env"], "Hopper-v5");
    for key in ["bare_steps_per_s", "env_steps_per_s", "vec_steps_per_s", "ratio_env_to_bare"] {
        assert!(last[key].as_f64().unwrap() > 0.0, "{key}");
    }
    let (code, _, stderr) = zoo(&["bench", "env", "--env", "cartpole"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("unknown environment 'cartpole'"), "{stderr}");
}

#[test]
fn bench_svgd_prints_a_json_line() {
    let (code, stdout, stderr) = zoo(&["bench", "svgd", "--pairs", "50", "--repeats", "1", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(last["bench"], "svgd");
    assert_eq!(last["particles"], 5);
    assert!(
        last["batched_step_s"].as_f64().unwrap() > 0.0 && last["ratio_separate_to_batched"].as_f64().unwrap() > 0.0
    );
}

/// Printing into a pipe the reader has closed (`zoo env list | head -1`) ends the command as a
/// Unix tool ends, by SIGPIPE, not with a panic.
#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    use std::io::Read;
    use std::os::unix::process::ExitStatusExt;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_zoo"))
        .args(["bench", "env", "--steps", "2000", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    let status = child.wait().unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(status.signal(), Some(libc::SIGPIPE), "{status:?}");
}
