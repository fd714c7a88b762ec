//! `zoo render`: a policy's deterministic episodes drawn by MuJoCo's own renderer, offscreen
//! through EGL (Mesa renders it in software where there is no GPU), into an animated GIF.
//!
//! Nothing else in zoo needs EGL: the library is loaded when a renderer is made, and a machine
//! without it gets an error that names the packages to install.
//!
//! The camera follows the body as Gymnasium frames these tasks (each task's
//! `DEFAULT_CAMERA_CONFIG`: distance, look-at point, elevation, and the body it is centred on),
//! as a tracking camera. Each frame carries the step and the running return.

use std::path::Path;

use anyhow::{Context, Result, bail};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use crate::envs::{Env, MujocoEnv, Task};
use crate::eval::Actor;

/// Where the camera looks from, after Gymnasium's `DEFAULT_CAMERA_CONFIG` for the task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// The body the camera tracks (Gymnasium's `trackbodyid`; the torso where it names none).
    pub track_body: i32,
    pub distance: f64,
    pub lookat: [f64; 3],
    pub elevation: f64,
    pub azimuth: f64,
}

impl CameraView {
    /// Gymnasium v5's framing of `task` (gymnasium/envs/mujoco/<task>_v5.py), MuJoCo's default
    /// azimuth (90°) and elevation (−45°) where it sets none.
    pub fn of(task: &dyn Task) -> Self {
        let view =
            |track_body, distance, lookat, elevation| Self { track_body, distance, lookat, elevation, azimuth: 90.0 };
        match task.spec().id {
            "Hopper-v5" => view(2, 3.0, [0.0, 0.0, 1.15], -20.0),
            "Walker2d-v5" => view(2, 4.0, [0.0, 0.0, 1.15], -20.0),
            "Humanoid-v5" => view(1, 4.0, [0.0, 0.0, 2.0], -20.0),
            // HalfCheetah and Ant: distance 4.0 only.
            _ => view(1, 4.0, [0.0, 0.0, 0.0], -45.0),
        }
    }

    fn camera(&self) -> MjvCamera {
        MjvCamera {
            type_: mujoco_rs::mujoco_c::mjtCamera::mjCAMERA_TRACKING as i32,
            trackbodyid: self.track_body,
            distance: self.distance,
            lookat: self.lookat,
            elevation: self.elevation,
            azimuth: self.azimuth,
            ..MjvCamera::default()
        }
    }
}

/// What to do where EGL cannot be had.
pub const EGL_HELP: &str = "zoo render draws with MuJoCo's renderer through EGL, which this machine lacks or cannot start; \
install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri), which renders in software without a GPU";

/// An offscreen renderer of one task's states.
pub struct StateRenderer {
    renderer: MjRenderer,
    data: MjData<std::sync::Arc<MjModel>>,
    pub width: usize,
    pub height: usize,
}

impl StateRenderer {
    pub fn new(env: &MujocoEnv, width: usize, height: usize, view: CameraView) -> Result<Self> {
        let model = env.model().clone();
        let renderer = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .camera(view.camera())
            .build(&model)
            .map_err(|e| anyhow::anyhow!("{EGL_HELP} ({e})"))?;
        Ok(Self { renderer, data: MjData::new(model), width, height })
    }

    /// The RGB image (rows top to bottom) of the MuJoCo integration state `state`.
    pub fn frame(&mut self, state: &[f64]) -> Result<Vec<u8>> {
        self.data
            .set_state(state, crate::envs::mujoco_env::STATE_SPEC)
            .map_err(|e| anyhow::anyhow!("setting the render state: {e}"))?;
        self.data.forward();
        self.renderer.sync_data(&mut self.data).map_err(|e| anyhow::anyhow!("{e}"))?;
        self.renderer.render().map_err(|e| anyhow::anyhow!("{e}"))?;
        // mujoco-rs gives the rows top to bottom (it flips OpenGL's).
        Ok(self.renderer.rgb_flat().context("the renderer gave no image")?.to_vec())
    }
}

/// One episode's frames and what each was captioned with.
pub struct Episode {
    pub frames: Vec<Vec<u8>>,
    pub steps: usize,
    pub total_return: f64,
}

/// The deterministic episode of `actor` from `reset(seed)` (cut after `max_steps`, if given), a
/// frame every `stride` steps (and the last), each captioned with its step and the return so
/// far.
pub fn record_episode(
    task: &'static dyn Task,
    actor: &dyn Actor,
    renderer: &mut StateRenderer,
    seed: u64,
    stride: usize,
    max_steps: Option<usize>,
) -> Result<Episode> {
    let mut env = MujocoEnv::new(task)?;
    env.reset(Some(seed));
    let (mut frames, mut ret, mut step) = (Vec::new(), 0.0, 0);
    let snap = |env: &MujocoEnv, step: usize, ret: f64, renderer: &mut StateRenderer| -> Result<Vec<u8>> {
        let mut f = renderer.frame(&env.snapshot().mujoco_state)?;
        caption(&mut f, renderer.width, &format!("STEP {step}  RETURN {ret:.1}"));
        Ok(f)
    };
    frames.push(snap(&env, 0, 0.0, renderer)?);
    loop {
        let action = actor.act(env.obs(), None).map_err(anyhow::Error::msg)?;
        let s = env.step(&action)?;
        ret += s.reward;
        step += 1;
        let last = s.done() || max_steps.is_some_and(|m| step >= m);
        if step % stride == 0 || last {
            frames.push(snap(&env, step, ret, renderer)?);
        }
        if last {
            break;
        }
    }
    Ok(Episode { frames, steps: step, total_return: ret })
}

/// Frames side by side, padded with the shorter episode's last frame.
pub fn side_by_side(left: &[Vec<u8>], right: &[Vec<u8>], width: usize, height: usize) -> Vec<Vec<u8>> {
    let n = left.len().max(right.len());
    (0..n)
        .map(|i| {
            let (l, r) = (&left[i.min(left.len() - 1)], &right[i.min(right.len() - 1)]);
            let mut out = Vec::with_capacity(2 * l.len());
            for y in 0..height {
                out.extend_from_slice(&l[y * 3 * width..(y + 1) * 3 * width]);
                out.extend_from_slice(&r[y * 3 * width..(y + 1) * 3 * width]);
            }
            out
        })
        .collect()
}

/// Writes RGB frames as an animated GIF, each shown for `delay_cs` hundredths of a second, in a
/// palette of its own.
pub fn write_gif(path: &Path, frames: &[Vec<u8>], width: usize, height: usize, delay_cs: u16) -> Result<()> {
    if frames.is_empty() {
        bail!("no frames to write");
    }
    let partial = path.with_file_name(format!(
        ".{}.partial-{}",
        path.file_name().unwrap_or_default().to_string_lossy(),
        crate::checkpoint::unique_suffix()
    ));
    let result = (|| -> Result<()> {
        let file = std::fs::File::create(&partial).with_context(|| format!("creating {}", partial.display()))?;
        let mut encoder = gif::Encoder::new(std::io::BufWriter::new(file), width as u16, height as u16, &[])?;
        encoder.set_repeat(gif::Repeat::Infinite)?;
        for f in frames {
            let mut frame = gif::Frame::from_rgb_speed(width as u16, height as u16, f, 10);
            frame.delay = delay_cs;
            encoder.write_frame(&frame)?;
        }
        drop(encoder);
        std::fs::rename(&partial, path).with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

/// A 5×7 bitmap font for the caption: each glyph's rows, 5 bits each, high bit left.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        _ => [0; 7],
    }
}

/// Writes `text` in white on a dark band at the top-left of an RGB image, at twice the font's
/// size (once, in images narrower than 400 pixels).
pub fn caption(rgb: &mut [u8], width: usize, text: &str) {
    let scale = if width >= 400 { 2 } else { 1 };
    let (band_h, band_w) = (7 * scale + 6, (text.len() * 6 * scale + 6).min(width));
    for y in 0..band_h {
        for x in 0..band_w {
            let p = 3 * (y * width + x);
            rgb[p..p + 3].iter_mut().for_each(|v| *v /= 3);
        }
    }
    for (i, c) in text.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..5 {
                if bits & (16 >> col) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (x, y) = (3 + (i * 6 + col) * scale + dx, 3 + row * scale + dy);
                        if x < width {
                            let p = 3 * (y * width + x);
                            rgb[p..p + 3].copy_from_slice(&[255, 255, 255]);
                        }
                    }
                }
            }
        }
    }
}
