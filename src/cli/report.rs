//! `zoo report`: Table 1, steps to 90% of the expert and the learning curves of a results folder.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Args)]
pub struct ReportArgs {
    /// The results folder `zoo experiment` wrote.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// Where report.md, curves.png and curves.svg go (default: the results folder).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: ReportArgs) -> Result<ExitCode> {
    let out = args.out.unwrap_or_else(|| args.results.clone());
    anyhow::ensure!(
        args.results.is_dir(),
        "{} is not a results folder: pass the one `zoo experiment --results` wrote",
        args.results.display()
    );
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for path in zoo::experiment::report::write_report(&args.results, &out)? {
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
