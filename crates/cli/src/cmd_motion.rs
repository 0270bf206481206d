//! `choreo motion ...` (owned by its issue; replaced when that lands).

#[derive(clap::Subcommand)]
pub enum Command {}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {}
}
