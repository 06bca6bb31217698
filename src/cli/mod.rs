//! clap verbs, one file per verb family.
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod analysis;

#[derive(Parser)]
#[command(name = "granshear", version, about = "Frictionless granular matter under oscillatory shear (SLLOD / Lees-Edwards), validated against LAMMPS")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fit a table of runs: scaling collapse or jamming point.
    #[command(subcommand)]
    Fit(analysis::FitCmd),
    /// Detect stress-drop avalanches in a stress trace and fit their size distribution.
    Avalanches(analysis::AvalanchesArgs),
    /// The paper's phenomenological models.
    #[command(subcommand)]
    Model(analysis::ModelCmd),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Fit(c) => analysis::fit(c),
        Command::Avalanches(a) => analysis::avalanches(a),
        Command::Model(c) => analysis::model(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
