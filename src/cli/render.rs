//! `zoo render`: a policy's deterministic episodes as an animated GIF, drawn by MuJoCo's own
//! renderer (offscreen, through EGL).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;

use zoo::envs::MujocoEnv;
use zoo::render::{CameraView, StateRenderer, record_episode, side_by_side, write_gif};

#[derive(Args)]
pub struct RenderArgs {
    /// The policy to render (an expert's or an imitator's, on- or off-policy).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Episodes, one after another; episode j starts from reset(seed + j).
    #[arg(long, default_value_t = 1)]
    episodes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The animated GIF to write.
    #[arg(long, default_value = "render.gif")]
    out: PathBuf,
    #[arg(long, default_value_t = 480)]
    width: usize,
    #[arg(long, default_value_t = 480)]
    height: usize,
    /// A frame every N env steps (default: the fewest whose time is a whole number of GIF delay
    /// units, 1/100 s, and at least 2 of them, the shortest delay browsers show as given: 5 on
    /// Hopper and Walker2d, whose steps are 8 ms, so the GIF plays at the env's own pace).
    #[arg(long)]
    stride: Option<usize>,
    /// Another policy of the same task (an expert, say), drawn beside this one from the same
    /// reset seeds.
    #[arg(long)]
    side_by_side: Option<PathBuf>,
    /// Stop each episode after this many env steps (default: run it to its end).
    #[arg(long)]
    max_steps: Option<usize>,
    /// Zoom out (or in) from Gymnasium's framing: the camera's distance times this.
    #[arg(long, default_value_t = 1.0)]
    zoom_out: f64,
}

pub fn run(args: RenderArgs) -> Result<ExitCode> {
    if args.out.extension().is_none_or(|e| e != "gif") {
        bail!("zoo render writes animated GIFs; name the output FILE.gif (got {})", args.out.display());
    }
    anyhow::ensure!(args.episodes >= 1, "--episodes must be at least 1");
    anyhow::ensure!(args.width >= 16 && args.height >= 16, "--width and --height must be at least 16 pixels");
    let (task, actor, _) = zoo::model::load_policy(&args.checkpoint)?;
    let other = match &args.side_by_side {
        Some(path) => {
            let (other_task, other_actor, _) = zoo::model::load_policy(path)?;
            if other_task.spec().id != task.spec().id {
                bail!("{} is a policy of {}, not of {}", path.display(), other_task.spec().id, task.spec().id);
            }
            Some(other_actor)
        }
        None => None,
    };
    let env = MujocoEnv::new(task)?;
    let dt = env.dt();
    let stride = args.stride.unwrap_or_else(|| default_stride(dt));
    anyhow::ensure!(stride >= 1, "--stride must be at least 1");
    let mut view = CameraView::of(task);
    view.distance *= args.zoom_out;
    let mut renderer = StateRenderer::new(&env, args.width, args.height, view)?;
    let mut frames = Vec::new();
    let mut width = args.width;
    for j in 0..args.episodes {
        let seed = args.seed + j as u64;
        let episode = record_episode(task, &actor, &mut renderer, seed, stride, args.max_steps)?;
        println!("episode {j} (reset seed {seed}): {} steps, return {:.2}", episode.steps, episode.total_return);
        match &other {
            Some(other) => {
                let beside = record_episode(task, other, &mut renderer, seed, stride, args.max_steps)?;
                println!("  beside it: {} steps, return {:.2}", beside.steps, beside.total_return);
                frames.extend(side_by_side(&episode.frames, &beside.frames, args.width, args.height));
                width = 2 * args.width;
            }
            None => frames.extend(episode.frames),
        }
    }
    let delay_cs = (100.0 * dt * stride as f64).round().max(1.0) as u16;
    write_gif(&args.out, &frames, width, args.height, delay_cs)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "{}: {} frames of {width}×{}, one every {stride} env steps ({} ms each)",
        args.out.display(),
        frames.len(),
        args.height,
        delay_cs as usize * 10
    );
    Ok(ExitCode::SUCCESS)
}

/// The fewest env steps of `dt` seconds that make a whole number (at least 2) of hundredths of a
/// second, within a microsecond; else the fewest that make 2.
fn default_stride(dt: f64) -> usize {
    (1..=100)
        .find(|&s| {
            let cs = 100.0 * dt * s as f64;
            cs >= 1.999 && (cs - cs.round()).abs() < 1e-4
        })
        .unwrap_or_else(|| (0.02 / dt).ceil() as usize)
}
