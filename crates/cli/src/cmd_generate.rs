//! `choreo generate` (owned by its issue; replaced when that lands).

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`choreo generate` is not built yet")
}
