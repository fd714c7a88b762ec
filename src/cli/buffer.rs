//! `zoo buffer pack|unpack`: an off-policy run's replay buffer carried as the actions that made
//! it (zoo::imitation::replay_pack), to move an unfinished run to another machine.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Subcommand};
use zoo::imitation::replay_pack::{self, Packed};

#[derive(Subcommand)]
pub enum BufferCommand {
    /// Packs DIR/replay.bin, as far as DIR/last.safetensors reaches, into
    /// DIR/replay.actions.safetensors: the actor's actions and the file's sha256 (past 100 000
    /// actions, each full 100 000 in DIR/replay.actions.chunk-<i>.safetensors, left as they are
    /// by later packs).
    Pack(BufferArgs),
    /// Rebuilds DIR/replay.bin from DIR/replay.actions.safetensors by stepping the env through
    /// the run's actions again; it is kept only if its sha256 is the packed one.
    Unpack(BufferArgs),
}

#[derive(Args)]
pub struct BufferArgs {
    /// The off-policy run's folder (`zoo train --out`, or a grid's cell).
    #[arg(long)]
    run: PathBuf,
    /// Print the figures as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

pub fn run(command: BufferCommand) -> Result<ExitCode> {
    let (verb, args, packed) = match &command {
        BufferCommand::Pack(a) => ("packed", a, replay_pack::pack(&a.run)?),
        BufferCommand::Unpack(a) => ("rebuilt", a, replay_pack::unpack(&a.run)?),
    };
    let Packed { env_steps, transitions, replay_bytes, pack_bytes, replay_sha256 } = &packed;
    println!(
        "{verb} {}: {transitions} transitions of {env_steps} env steps, a {replay_bytes}-byte replay file as a \
         {pack_bytes}-byte pack (sha256 {replay_sha256})",
        args.run.display()
    );
    super::print_json(
        args.json,
        &serde_json::json!({
            "run": args.run, "env_steps": env_steps, "transitions": transitions,
            "replay_bytes": replay_bytes, "pack_bytes": pack_bytes, "replay_sha256": replay_sha256,
        }),
    )?;
    Ok(ExitCode::SUCCESS)
}
