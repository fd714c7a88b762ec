//! `zoo demos`: demonstrations recorded from a checkpoint, rebuilt from their recipe, or
//! converted between zoo's format, baselines' `.npz` and Minari datasets.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use zoo::imitation::Demonstrations;
use zoo::imitation::recipe::{Recipe, content_sha256, recipe_path};

#[derive(Args)]
#[command(group(clap::ArgGroup::new("from").required(true).args(["checkpoint", "recipe"])))]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct DemosArgs {
    #[command(subcommand)]
    command: Option<DemosCommand>,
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

#[derive(Subcommand)]
enum DemosCommand {
    /// Convert demonstrations between formats, told apart by the path: zoo's `.safetensors`,
    /// baselines' `.npz` (in only) and a Minari dataset folder (holding data/main_data.hdf5).
    Convert(ConvertArgs),
}

#[derive(Args)]
struct ConvertArgs {
    /// The demonstrations to read: `F.safetensors`, `F.npz` (needs --env) or a Minari dataset folder.
    input: PathBuf,
    /// Where to write them: `F.safetensors`, or a folder for a Minari dataset.
    output: PathBuf,
    /// The task of a `.npz` file (which does not name it).
    #[arg(long)]
    env: Option<String>,
    /// The Minari dataset id, `[namespace/]name-vN`; OUTPUT must end with its components
    /// (default: OUTPUT's last component, a dataset without namespace).
    #[arg(long)]
    dataset_id: Option<String>,
}

pub fn run(args: DemosArgs) -> Result<ExitCode> {
    if let Some(DemosCommand::Convert(convert_args)) = args.command {
        return convert(convert_args);
    }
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

fn convert(args: ConvertArgs) -> Result<ExitCode> {
    let (input, output) = (&args.input, &args.output);
    let is_npz = |p: &Path| p.extension().is_some_and(|e| e == "npz");
    let mut first_seed = None;
    let mut demos = if zoo::imitation::minari::is_dataset(input) {
        zoo::imitation::minari::load(input)?
    } else if is_npz(input) {
        let env = args.env.as_deref().context("a .npz file does not name its task; say it with --env")?;
        Demonstrations::load_for(input, env)?
    } else if input.is_dir() {
        bail!("{} is a folder but not a Minari dataset (it has no data/main_data.hdf5)", input.display());
    } else {
        first_seed = zoo::checkpoint::Checkpoint::load_as(input, zoo::imitation::demos::FORMAT)?
            .meta("seed")
            .and_then(|s| s.parse().ok());
        Demonstrations::load(input)?
    };
    if let Some(env) = &args.env {
        let wanted = zoo::envs::task_by_name(env)?.spec().id;
        if demos.env != wanted {
            bail!("{} holds demonstrations of {}, not of {wanted} (--env)", input.display(), demos.env);
        }
    }
    if is_npz(output) {
        bail!("zoo reads baselines' .npz but does not write it; write .safetensors or a Minari dataset folder");
    }
    if output.extension().is_some_and(|e| e == "safetensors") {
        demos.save(output, &format!("converted from {}", input.display()), first_seed.unwrap_or(0))?;
    } else {
        if demos.transitions.is_none() || demos.episode_terminated.is_none() {
            let seed = first_seed.context(
                "these demonstrations keep no per-step rewards and name no seed to replay them from, \
                 so they cannot become a Minari dataset",
            )?;
            demos.replay(seed).context("recovering the per-step rewards by replaying the demonstrations")?;
            println!("replayed {} trajectories to recover their per-step rewards", demos.episode_lengths.len());
        }
        let id = match &args.dataset_id {
            Some(id) => id.clone(),
            None => output.file_name().context("OUTPUT names no folder")?.to_string_lossy().into_owned(),
        };
        zoo::imitation::minari::save(&demos, output, &id)?;
        println!("Minari dataset {id}: load it with MINARI_DATASETS_PATH set to the folder that holds {id}");
    }
    println!(
        "{}: {} trajectories, {} pairs, return {:.2} -> {}",
        demos.env,
        demos.episode_lengths.len(),
        demos.len(),
        demos.mean_return(),
        output.display()
    );
    Ok(ExitCode::SUCCESS)
}
