//! clap verbs, one file per verb family.
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod analysis;
mod lammps;
mod modulus;
mod reproduce;
mod sim;
mod study;
mod sweep;
mod validate;

/// Pictures second: a figure that cannot be drawn is a warning on stderr, never a failed
/// verb (its data files are already written). Returns whether the figure exists.
pub(crate) fn figure_or_warn<E: std::fmt::Display>(r: Result<(), E>) -> bool {
    match r {
        Ok(()) => true,
        Err(e) => {
            eprintln!("warning: figure not drawn: {e}");
            false
        }
    }
}

#[derive(Parser)]
#[command(
    name = "granshear",
    version,
    about = "Frictionless granular matter under oscillatory shear (SLLOD / Lees-Edwards), validated against LAMMPS"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Prepare a packing and shear it through the scene's stages (built-in scene without a file).
    Run(sim::RunArgs),
    /// Prepare the packing of a scene only (writes packing.data and prepare.json).
    Prepare(sim::SceneArg),
    /// Print the box, the schedule and the expected cost of a scene.
    Info(sim::InfoArgs),
    /// LAMMPS hand-over: export a scene as data file + deck + command line.
    #[command(subcommand)]
    Lammps(lammps::LammpsCmd),
    /// Analyse a LAMMPS trace of the deck like a granshear run (G', G'', P, Z per cycle).
    Analyze(lammps::AnalyzeArgs),
    /// Run granshear and LAMMPS on the same configurations and compare (validation/REPORT.md).
    Validate(validate::ValidateArgs),
    /// Fit a table of runs: scaling collapse or jamming point.
    #[command(subcommand)]
    Fit(analysis::FitCmd),
    /// Detect stress-drop avalanches in a stress trace and fit their size distribution.
    Avalanches(analysis::AvalanchesArgs),
    /// Contact-network breakdown (Fig. conf): share of the gamma = 0 contacts broken, per snapshot.
    Contacts(analysis::ContactsArgs),
    /// The paper's phenomenological models.
    #[command(subcommand)]
    Model(analysis::ModelCmd),
    /// Compute the linear-response moduli of a configuration.
    Modulus(modulus::ModulusArgs),
    /// Many runs from a sweep file: local pool, Slurm job array, status, collect.
    Sweep(sweep::SweepArgs),
    /// Speed against accuracy and stability per integrator (docs/accuracy/REPORT.md).
    #[command(subcommand)]
    Study(study::StudyCmd),
    /// The paper end to end: a preset's sweeps, fits and REPORT.md with PNGs.
    Reproduce(reproduce::ReproduceArgs),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => sim::run(a),
        Command::Prepare(a) => sim::prepare(a),
        Command::Info(a) => sim::info(a),
        Command::Lammps(c) => lammps::lammps(c),
        Command::Analyze(a) => lammps::analyze_cmd(a),
        Command::Validate(a) => validate::run(a),
        Command::Fit(c) => analysis::fit(c),
        Command::Avalanches(a) => analysis::avalanches(a),
        Command::Model(c) => analysis::model(c),
        Command::Contacts(a) => analysis::contacts(a),
        Command::Modulus(a) => modulus::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Study(c) => study::run(c),
        Command::Reproduce(a) => reproduce::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // 3: a fit ran but is no measurement (outputs written, the summary says why);
        // 2: bad input or any other error.
        Err(e) if e.downcast_ref::<analysis::FitFailed>().is_some() => {
            eprintln!("error: {e:#}");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            // 3: the engine stopped a failing run; 130: interrupted (checkpoint written);
            // 2: everything else (bad input, I/O).
            match e.downcast_ref::<granshear::run::RunError>() {
                Some(granshear::run::RunError::Failed(_)) => ExitCode::from(3),
                Some(granshear::run::RunError::Interrupted { .. }) => ExitCode::from(130),
                _ => ExitCode::from(2),
            }
        }
    }
}
