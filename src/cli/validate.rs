//! `granshear validate`: run granshear and LAMMPS on the same configurations and write
//! validation/REPORT.md.
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use granshear::md::contact::ContactModel;
use granshear::validate::{self, report, Options};

#[derive(Args)]
pub struct ValidateArgs {
    /// The CI set: N = 256, small amplitude (both laws, both protocols) with the Δt study, and one large-amplitude case over 8 seeds (default).
    #[arg(long, conflicts_with = "full")]
    pub quick: bool,
    /// Every case: N = 256 and 1000, both small and both large amplitudes.
    #[arg(long)]
    pub full: bool,
    /// Where REPORT.md, results.json and figures/ go.
    #[arg(long, default_value = "validation")]
    pub out: PathBuf,
    /// Scratch folder for packings, traces and LAMMPS logs.
    #[arg(long, default_value = "validation/work")]
    pub work: PathBuf,
    /// Only run cases whose name contains this.
    #[arg(long)]
    pub only: Option<String>,
    /// Cross-check one registered contact model, NORMAL/DAMPING (e.g. hertz/tsuji), at
    /// its registry default coefficients: a small and a large amplitude on N = 256.
    #[arg(long, value_parser = parse_model)]
    pub model: Option<ContactModel>,
}

fn parse_model(s: &str) -> Result<ContactModel, String> {
    ContactModel::parse(s).map_err(|e| e.to_string())
}

pub fn run(a: ValidateArgs) -> Result<()> {
    let mut opts = Options::new(a.full, a.out, a.work)?;
    opts.filter = a.only;
    opts.model = a.model;
    let t0 = Instant::now();
    let results =
        granshear::md::par::on_pool(|| validate::run_all(&opts, &mut |line| eprintln!("{line}")))
            .context("validation run")?;
    let (lammps, engine) = validate::versions(&opts);
    report::write(
        &opts,
        &results,
        t0.elapsed().as_secs_f64(),
        &lammps,
        &engine,
    )?;
    println!(
        "wrote {} ({} cases, {:.0} s)",
        opts.out.join("REPORT.md").display(),
        results.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
