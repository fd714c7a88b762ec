//! `zoo demos`: demonstrations recorded from a checkpoint, or rebuilt from their recipe.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use zoo::imitation::Demonstrations;
use zoo::imitation::recipe::{Recipe, content_sha256, recipe_path};

#[derive(Args)]
#[command(group(clap::ArgGroup::new("from").required(true).args(["checkpoint", "recipe"])))]
pub struct DemosArgs {
    /// The expert to record.
    #[arg(long, requires = "out")]
    checkpoint: Option<PathBuf>,
    /// Rebuild the demonstrations a recipe (`<name>.recipe.toml`) describes, checking their
    /// sha256; they go beside it as `<name>.safetensors` unless --out says otherwise.
    #[arg(long, conflicts_with_all = ["episodes", "seed", "stochastic", "complete_only", "write_recipe"])]
    recipe: Option<PathBuf>,
    #[arg(long, default_value_t = 25)]
    episodes: usize,
    /// Episode j starts from reset(seed + j).
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Sample actions instead of taking the mean.
    #[arg(long)]
    stochastic: bool,
    /// Keep only episodes that run to the time limit (drop falls), trying further seeds.
    #[arg(long)]
    complete_only: bool,
    /// Also write `<out>.recipe.toml`, which rebuilds the file bit for bit (for demonstrations
    /// too large to ship).
    #[arg(long)]
    write_recipe: bool,
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: DemosArgs) -> Result<ExitCode> {
    let (demos, out) = match (&args.recipe, &args.checkpoint) {
        (Some(recipe_file), _) => {
            let recipe = Recipe::load(recipe_file)?;
            let name = recipe_file.to_string_lossy();
            let default =
                PathBuf::from(name.strip_suffix(".recipe.toml").unwrap_or(&name).to_string() + ".safetensors");
            let out = args.out.clone().unwrap_or(default);
            let demos = recipe.rebuild(&out)?;
            println!("rebuilt from {}: sha256 {} as recorded", recipe_file.display(), recipe.sha256);
            (demos, out)
        }
        (None, Some(checkpoint)) => {
            let out = args.out.clone().context("--out is needed with --checkpoint")?;
            let (task, actor, _) = zoo::model::load_policy(checkpoint)?;
            let demos =
                Demonstrations::record(task, &actor, args.episodes, args.seed, args.stochastic, args.complete_only)?;
            let recipe = Recipe {
                checkpoint: checkpoint.clone(),
                episodes: args.episodes,
                seed: args.seed,
                stochastic: args.stochastic,
                complete_only: args.complete_only,
                sha256: String::new(),
            };
            demos.save(&out, &recipe.source(), args.seed)?;
            if args.write_recipe {
                let stored = Demonstrations::load(&out)?;
                let recipe = Recipe { sha256: content_sha256(&stored), ..recipe };
                recipe.save(&recipe_path(&out))?;
                println!("recipe: {} (sha256 {})", recipe_path(&out).display(), recipe.sha256);
            }
            (demos, out)
        }
        (None, None) => unreachable!("clap requires --checkpoint or --recipe"),
    };
    let (mean, n) = (demos.mean_return(), demos.episode_returns.len() as f64);
    let std = (demos.episode_returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    println!(
        "{}: {} trajectories, {} pairs, return {mean:.2} ± {std:.2} -> {}",
        demos.env,
        demos.episode_lengths.len(),
        demos.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
