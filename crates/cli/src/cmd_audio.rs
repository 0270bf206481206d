//! `choreo audio ...` and `choreo bench audio` (owned by the audio issue; replaced when it lands).

#[derive(clap::Subcommand)]
pub enum Command {}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {}
}

#[derive(clap::Args)]
pub struct BenchArgs {}

pub fn bench(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`choreo bench audio` is not built yet")
}
