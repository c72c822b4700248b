//! `hil ident`: identification of the rigs' models, from measured records (`--data`) or from
//! a rig's simulated bench (`friction`).

pub mod data;
pub mod friction;
mod report;

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct IdentArgs {
    #[command(subcommand)]
    command: Option<IdentCommand>,
    #[command(flatten)]
    data: data::DataArgs,
}

#[derive(clap::Subcommand, Debug)]
pub enum IdentCommand {
    /// The load simulator's friction identification (seed 000 §3) on its simulated bench:
    /// static parameters per direction and the pre-slip parameters, by differential evolution.
    Friction(friction::FrictionArgs),
}

pub fn ident(args: &IdentArgs) -> anyhow::Result<()> {
    match &args.command {
        Some(IdentCommand::Friction(f)) => friction::friction(f),
        None => data::ident_data(&args.data),
    }
}
