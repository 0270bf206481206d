//! `choreo train` (owned by the corpus/default-model issue; replaced when it lands).

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`choreo train` is not built yet")
}
