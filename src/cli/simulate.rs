//! `coteach simulate`: bots through the real HTTP API (being built: see issue 7).

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// How many simulated participants.
    #[arg(long, default_value_t = 40)]
    pub participants: usize,
    /// Seed of every random choice the bots make.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(_args: SimulateArgs) -> anyhow::Result<()> {
    anyhow::bail!("simulate is not built yet")
}
