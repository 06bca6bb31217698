//! CLI verbs of the analysis library (issue 4). Placeholder until the analysis lands.
use clap::{Args, Subcommand};

#[derive(Subcommand)]
pub enum FitCmd {
    /// Scaling collapse of G(phi, gamma0).
    Scaling { table: std::path::PathBuf },
    /// Jamming point from finite-size scaling of the jammed fraction.
    Jamming { table: std::path::PathBuf },
}

#[derive(Args)]
pub struct AvalanchesArgs {
    pub trace: std::path::PathBuf,
}

#[derive(Subcommand)]
pub enum ModelCmd {
    Elastoplastic,
    Meanfield,
}

pub fn fit(_c: FitCmd) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
pub fn avalanches(_a: AvalanchesArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
pub fn model(_c: ModelCmd) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
