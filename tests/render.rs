//! `zoo render`: MuJoCo's renderer through EGL. Its frames match MuJoCo's Python renderer on the
//! same state; the GIF decodes (with Pillow) to one frame per rendered step, frames that differ;
//! and without EGL the command stops with an error that names the packages to install.
//!
//! The rendering tests need EGL (Mesa's, in software) and a Python with mujoco and Pillow; built
//! without them they are ignored, never passed (`.ci/run` installs Debian's EGL packages).

mod common;

use std::path::Path;
use std::process::Command;

fn python() -> String {
    std::env::var("ZOO_PYTHON").expect("ZOO_PYTHON names the Python these tests run (make test sets it)")
}

#[test]
#[cfg_attr(not(all(zoo_egl, zoo_python)), ignore = "needs EGL (Debian's libegl1, libegl-mesa0) and ZOO_PYTHON")]
fn a_frame_matches_mujocos_python_renderer_on_the_same_state() {
    let task = zoo::envs::task_by_name("hopper").unwrap();
    let mut env = zoo::envs::MujocoEnv::new(task).unwrap();
    zoo::envs::Env::reset(&mut env, Some(3));
    let view = zoo::render::CameraView::of(task);
    let (w, h) = (160, 120);
    let mut renderer = zoo::render::StateRenderer::new(&env, w, h, view).unwrap();
    let frame = renderer.frame(&env.snapshot().mujoco_state).unwrap();
    assert_eq!(frame.len(), w * h * 3);
    let dir = common::fresh_dir("render", "reference");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("zoo.rgb"), &frame).unwrap();
    let spec = serde_json::json!({
        "xml": Path::new(env!("CARGO_MANIFEST_DIR")).join("models/mjcf/hopper.xml"),
        "width": w, "height": h,
        "track_body": view.track_body, "distance": view.distance, "lookat": view.lookat,
        "elevation": view.elevation, "azimuth": view.azimuth,
        "qpos": env.data().qpos(), "qvel": env.data().qvel(),
    });
    std::fs::write(dir.join("spec.json"), spec.to_string()).unwrap();
    let out = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/render_reference.py"))
        .arg(dir.join("spec.json"))
        .arg(dir.join("zoo.rgb"))
        .env("MUJOCO_GL", "egl")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("{r}");
    let (err, contrast) = (r["mean_abs_error"].as_f64().unwrap(), r["mean_abs_contrast"].as_f64().unwrap());
    assert!(contrast > 10.0, "the reference frame is nearly blank: {r}");
    assert!(err < 1.0, "zoo's frame differs from MuJoCo's Python renderer by {err} per pixel value: {r}");
}

#[test]
#[cfg_attr(not(all(zoo_egl, zoo_python)), ignore = "needs EGL (Debian's libegl1, libegl-mesa0) and ZOO_PYTHON")]
fn a_rendered_episode_is_a_gif_of_one_frame_per_rendered_step() {
    let dir = common::fresh_dir("render", "gif");
    std::fs::create_dir_all(&dir).unwrap();
    let gif = dir.join("hopper.gif");
    let (code, stdout, stderr) = common::zoo(&[
        "render",
        "--checkpoint",
        "checkpoints/hopper-bgail.safetensors",
        "--out",
        gif.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "80",
        "--stride",
        "50",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let steps: usize = stdout.split(": ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    // A frame at the reset, every 50 steps, and the last.
    let expected = 1 + steps / 50 + usize::from(!steps.is_multiple_of(50));
    let check = r#"
import json, sys
from PIL import Image, ImageChops
im = Image.open(sys.argv[1])
frames = []
for i in range(im.n_frames):
    im.seek(i)
    frames.append(im.convert("RGB"))
distinct = sum(ImageChops.difference(a, b).getbbox() is not None for a, b in zip(frames, frames[1:]))
print(json.dumps({"frames": im.n_frames, "size": list(im.size), "distinct_neighbours": distinct, "duration": im.info.get("duration")}))
"#;
    let out = Command::new(python()).args(["-c", check, gif.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["frames"], expected, "{r} for {steps} steps");
    assert_eq!(r["size"], serde_json::json!([96, 80]));
    assert_eq!(r["distinct_neighbours"], expected - 1, "{r}: frames repeat");
    // 50 steps of 8 ms: 400 ms a frame, the env's own pace.
    assert_eq!(r["duration"], 400);
}

/// Without an EGL implementation (glvnd pointed at none), `zoo render` stops with an error that
/// names the packages, and no panic.
#[test]
fn without_egl_render_names_the_packages_to_install() {
    let out = Command::new(env!("CARGO_BIN_EXE_zoo"))
        .args(["render", "--checkpoint", "checkpoints/hopper-bgail.safetensors", "--out", "/tmp/zoo-no-egl.gif"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent")
        .env("LD_LIBRARY_PATH", "/nonexistent")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.starts_with("error: ") && !stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("libegl1") && stderr.contains("libegl-mesa0"), "{stderr}");
    assert!(!Path::new("/tmp/zoo-no-egl.gif").exists());
}
