//! `hil ident`: identification of the rigs' models.

pub mod friction;

#[derive(clap::Subcommand, Debug)]
pub enum IdentCommand {
    /// The load simulator's friction identification (seed 000 §3) on its simulated bench:
    /// static parameters per direction and the pre-slip parameters, by differential evolution.
    Friction(friction::FrictionArgs),
}

pub fn ident(command: &IdentCommand) -> anyhow::Result<()> {
    match command {
        IdentCommand::Friction(args) => friction::friction(args),
    }
}
