//! `choreo bench model` (owned by the TSMT issue; replaced when it lands).

#[derive(clap::Args)]
pub struct BenchArgs {}

pub fn bench(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`choreo bench model` is not built yet")
}
