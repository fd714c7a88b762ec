//! `zoo eval`: a checkpoint's policy over N episodes, from its file, a folder of runs, or a
//! running `zoo serve`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::print_json;
use zoo::envs;

#[derive(Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["checkpoint", "runs", "server"])))]
pub struct EvalArgs {
    /// One checkpoint to evaluate.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Several run folders: each one's last.safetensors is evaluated, and the median run
    /// (the 3rd best of 5, as in the paper's Table 1) is reported.
    #[arg(long, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// A `zoo serve` to ask for actions (http://host:port); needs --model.
    #[arg(long, requires = "model")]
    server: Option<String>,
    /// The served model's name (see GET /models).
    #[arg(long, requires = "server")]
    model: Option<String>,
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Episode j starts from reset(seed + j).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample actions instead of taking the mean.
    #[arg(long)]
    stochastic: bool,
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Print the result as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> Result<ExitCode> {
    if args.server.is_some() {
        over_http(args)
    } else if !args.runs.is_empty() {
        over_runs(args)
    } else {
        one_file(args)
    }
}

/// Steps the env here and asks the server for each action.
fn over_http(args: EvalArgs) -> Result<ExitCode> {
    let (url, name) = (args.server.unwrap(), args.model.expect("clap requires --model with --server"));
    anyhow::ensure!(!args.stochastic, "evaluation over HTTP uses the server's mean actions; drop --stochastic");
    let mut client = zoo::server::client::HttpClient::new(&url)?;
    let (_, listing) = client.get_json("/models")?;
    let env = listing["models"]
        .as_array()
        .and_then(|ms| ms.iter().find(|m| m["name"] == name.as_str()))
        .and_then(|m| m["env"].as_str())
        .with_context(|| format!("{url} serves no model {name:?}"))?
        .to_string();
    let task = envs::task_by_name(&env)?;
    let actor = zoo::server::client::HttpActor::new(&url, &name)?;
    let r =
        zoo::eval::evaluate(task, &actor, args.episodes, args.seed, false, args.workers).map_err(anyhow::Error::msg)?;
    println!(
        "{} ({name} over HTTP): {} episodes, return {:.2} ± {:.2} (min {:.2}, max {:.2}), mean length {:.1}",
        r.env, r.episodes, r.mean, r.std, r.min, r.max, r.mean_length
    );
    print_json(args.json, &r)?;
    Ok(ExitCode::SUCCESS)
}

/// Every run of a folder, and their aggregate over seeds.
fn over_runs(args: EvalArgs) -> Result<ExitCode> {
    let mut rows = Vec::new();
    for dir in &args.runs {
        let path = dir.join("last.safetensors");
        let (task, actor, _) = zoo::model::load_policy(&path)?;
        let r = zoo::eval::evaluate(task, &actor, args.episodes, args.seed, args.stochastic, args.workers)
            .map_err(anyhow::Error::msg)?;
        println!("{}: {:.2} ± {:.2} over {} episodes", dir.display(), r.mean, r.std, r.episodes);
        rows.push((dir.display().to_string(), r));
    }
    let (rank, dir, r) = zoo::eval::median_run(&rows);
    println!(
        "{} best of {} runs ({dir}): {:.2} ± {:.2} over {} episodes",
        zoo::eval::ordinal(rank),
        rows.len(),
        r.mean,
        r.std,
        r.episodes
    );
    if args.json {
        let runs: Vec<_> =
            rows.iter().map(|(d, r)| serde_json::json!({"run": d, "mean": r.mean, "std": r.std})).collect();
        println!(
            "{}",
            serde_json::json!({"env": r.env, "episodes": r.episodes, "runs": runs, "rank": rank, "run": dir, "mean": r.mean, "std": r.std})
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn one_file(args: EvalArgs) -> Result<ExitCode> {
    let checkpoint = args.checkpoint.expect("clap requires --checkpoint or --runs");
    let (task, actor, _) = zoo::model::load_policy(&checkpoint)?;
    let r = zoo::eval::evaluate(task, &actor, args.episodes, args.seed, args.stochastic, args.workers)
        .map_err(anyhow::Error::msg)?;
    println!(
        "{}: {} episodes, return {:.2} ± {:.2} (min {:.2}, max {:.2}), mean length {:.1}",
        r.env, r.episodes, r.mean, r.std, r.min, r.max, r.mean_length
    );
    print_json(args.json, &r)?;
    Ok(ExitCode::SUCCESS)
}
