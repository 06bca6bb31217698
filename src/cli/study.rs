//! `granshear study accuracy|stability|cost`: the speed–accuracy chart and the stability map
//! (docs/accuracy/REPORT.md).
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use granshear::study::{self, cost::CostCfg, report, AccuracyCfg, StabilityCfg};

#[derive(Subcommand)]
pub enum StudyCmd {
    /// Error of G', G'', P against wall time per cycle for each integrator, and e(dt).
    Accuracy(StudyArgs),
    /// Largest stable dt per integrator by bisection, against the bound.
    Stability(StudyArgs),
    /// G' against N and omega beside the Hessian G_lr, skin against time, FIRE against damped preparation.
    Cost(StudyArgs),
    /// Rewrite REPORT.md and the figures from the JSON results already in the folder.
    Report {
        #[arg(long, default_value = "docs/accuracy")]
        out: PathBuf,
    },
}

#[derive(Args)]
pub struct StudyArgs {
    /// The small version (seconds to a minute) instead of the full study (hours).
    #[arg(long)]
    pub small: bool,
    /// Where REPORT.md, the JSON results and figures/ go.
    #[arg(long, default_value = "docs/accuracy")]
    pub out: PathBuf,
    /// Override the number of grains (8 to 100000).
    #[arg(long)]
    pub n: Option<usize>,
    /// Override the packing fractions (comma list, each in 0.5..0.9).
    #[arg(long, value_delimiter = ',')]
    pub phi: Option<Vec<f64>>,
    /// Override the contact exponents (comma list of 1 and 1.5).
    #[arg(long, value_delimiter = ',')]
    pub delta: Option<Vec<f64>>,
    /// Accuracy: override the time steps (comma list, each in 0.001..1).
    #[arg(long, value_delimiter = ',')]
    pub dt: Option<Vec<f64>>,
    /// Accuracy: override the angular frequency ω τ (1e-5..1).
    #[arg(long)]
    pub omega: Option<f64>,
    /// Accuracy: leave out LAMMPS itself (the fourth method; needs the pinned LAMMPS).
    #[arg(long)]
    pub no_lammps: bool,
    /// Accuracy: packings per (Delta, phi) at the plastic amplitude gamma0 = 0.1 (0 to 100; 0 skips it).
    #[arg(long)]
    pub plastic_seeds: Option<u64>,
    /// Accuracy: override the time steps at the plastic amplitude (comma list, each in 0.001..1).
    #[arg(long, value_delimiter = ',')]
    pub plastic_dt: Option<Vec<f64>>,
    /// Accuracy: only these packing fractions at the plastic amplitude (default: all of --phi).
    #[arg(long, value_delimiter = ',')]
    pub plastic_phi: Option<Vec<f64>>,
    /// Accuracy: only these contact exponents at the plastic amplitude (default: all of --delta).
    #[arg(long, value_delimiter = ',')]
    pub plastic_delta: Option<Vec<f64>>,
    /// Accuracy and stability: runs at a time (1 to 16; default 2 for the full study, 1 for
    /// --small). An interrupted accuracy study resumes from OUT/accuracy.partial.jsonl.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Accuracy: only these methods (comma list of sllod, lammps, trapezoid, LAMMPS; default
    /// all four). The trapezoid runs a reference needs are made anyway.
    #[arg(long, value_delimiter = ',')]
    pub methods: Option<Vec<String>>,
    /// Accuracy: the Δt of the plastic reference, the trapezoid (0.001..1; default half the
    /// smallest --plastic-dt).
    #[arg(long)]
    pub plastic_ref_dt: Option<f64>,
    /// Stability: override the dashpot coefficients (comma list, each in 0.001..1000).
    #[arg(long, value_delimiter = ',')]
    pub eta: Option<Vec<f64>>,
    /// Stability: override the steps of the at-rest test (10 to 10000000).
    #[arg(long)]
    pub steps: Option<u64>,
}

fn check(name: &str, v: &[f64], lo: f64, hi: f64) -> Result<()> {
    for &x in v {
        if !(x.is_finite() && (lo..=hi).contains(&x)) {
            bail!("--{name} {x}: allowed range {lo}..{hi}");
        }
    }
    Ok(())
}

fn validate(a: &StudyArgs) -> Result<()> {
    if let Some(n) = a.n {
        if !(8..=100_000).contains(&n) {
            bail!("--n {n}: allowed range 8..100000");
        }
    }
    check("phi", a.phi.as_deref().unwrap_or(&[]), 0.5, 0.9)?;
    check("dt", a.dt.as_deref().unwrap_or(&[]), 0.001, 1.0)?;
    check(
        "plastic-phi",
        a.plastic_phi.as_deref().unwrap_or(&[]),
        0.5,
        0.9,
    )?;
    for &d in a.plastic_delta.as_deref().unwrap_or(&[]) {
        if d != 1.0 && d != 1.5 {
            bail!("--plastic-delta {d}: allowed values 1 and 1.5");
        }
    }
    check(
        "plastic-dt",
        a.plastic_dt.as_deref().unwrap_or(&[]),
        0.001,
        1.0,
    )?;
    if let Some(s) = a.plastic_seeds {
        if s > 100 {
            bail!("--plastic-seeds {s}: allowed range 0..100");
        }
    }
    check("omega", a.omega.as_slice(), 1e-5, 1.0)?;
    check("eta", a.eta.as_deref().unwrap_or(&[]), 0.001, 1000.0)?;
    for &d in a.delta.as_deref().unwrap_or(&[]) {
        if d != 1.0 && d != 1.5 {
            bail!("--delta {d}: allowed values 1 and 1.5");
        }
    }
    if let Some(j) = a.jobs {
        if !(1..=16).contains(&j) {
            bail!("--jobs {j}: allowed range 1..16");
        }
    }
    for m in a.methods.as_deref().unwrap_or(&[]) {
        let known = study::METHODS
            .iter()
            .map(|&k| study::method_name(k))
            .chain([study::LAMMPS]);
        if !known.clone().any(|k| k == m) {
            let list: Vec<_> = known.collect();
            bail!("--methods {m}: allowed values {}", list.join(", "));
        }
        if m == study::LAMMPS && a.no_lammps {
            bail!("--methods {m} contradicts --no-lammps");
        }
    }
    check("plastic-ref-dt", a.plastic_ref_dt.as_slice(), 0.001, 1.0)?;
    if let Some(s) = a.steps {
        if !(10..=10_000_000).contains(&s) {
            bail!("--steps {s}: allowed range 10..10000000");
        }
    }
    Ok(())
}

pub fn run(c: StudyCmd) -> Result<()> {
    let log = &mut |l: String| eprintln!("{l}");
    let out = match c {
        StudyCmd::Accuracy(a) => {
            validate(&a)?;
            let mut cfg = if a.small {
                AccuracyCfg::small()
            } else {
                AccuracyCfg::full()
            };
            cfg.n = a.n.unwrap_or(cfg.n);
            cfg.phis = a.phi.clone().unwrap_or(cfg.phis);
            cfg.laws = a.delta.clone().unwrap_or(cfg.laws);
            cfg.dts = a.dt.clone().unwrap_or(cfg.dts);
            cfg.omega = a.omega.unwrap_or(cfg.omega);
            cfg.lammps &= !a.no_lammps;
            cfg.plastic_seeds = a.plastic_seeds.unwrap_or(cfg.plastic_seeds);
            cfg.plastic_dts = a.plastic_dt.clone().unwrap_or(cfg.plastic_dts);
            cfg.plastic_phis = a.plastic_phi.clone().unwrap_or_default();
            cfg.plastic_laws = a.plastic_delta.clone().unwrap_or_default();
            cfg.jobs = a.jobs.unwrap_or(cfg.jobs);
            cfg.methods = a.methods.clone().unwrap_or_default();
            cfg.plastic_ref_dt = a.plastic_ref_dt.or(cfg.plastic_ref_dt);
            std::fs::create_dir_all(&a.out)
                .with_context(|| format!("creating {}", a.out.display()))?;
            let ckpt = a.out.join("accuracy.partial.jsonl");
            let r = granshear::md::par::on_pool(|| study::accuracy(&cfg, Some(&ckpt), log))
                .context("accuracy study")?;
            report::save(&a.out, "accuracy.json", &r)?;
            let _ = std::fs::remove_file(&ckpt);
            a.out
        }
        StudyCmd::Stability(a) => {
            validate(&a)?;
            let mut cfg = if a.small {
                StabilityCfg::small()
            } else {
                StabilityCfg::full()
            };
            cfg.n = a.n.unwrap_or(cfg.n);
            cfg.phis = a.phi.clone().unwrap_or(cfg.phis);
            cfg.laws = a.delta.clone().unwrap_or(cfg.laws);
            cfg.etas = a.eta.clone().unwrap_or(cfg.etas);
            cfg.steps = a.steps.unwrap_or(cfg.steps);
            cfg.jobs = a.jobs.unwrap_or(cfg.jobs);
            let r = granshear::md::par::on_pool(|| study::stability(&cfg, log))
                .context("stability study")?;
            report::save(&a.out, "stability.json", &r)?;
            a.out
        }
        StudyCmd::Cost(a) => {
            validate(&a)?;
            let mut cfg = if a.small {
                CostCfg::small()
            } else {
                CostCfg::full()
            };
            cfg.n = a.n.unwrap_or(cfg.n);
            if let Some(p) = a.phi.as_deref() {
                cfg.phi = p[0];
            }
            if let Some(d) = a.delta.as_deref() {
                cfg.delta = d[0];
            }
            cfg.omega = a.omega.unwrap_or(cfg.omega);
            let r = granshear::md::par::on_pool(|| study::cost::cost(&cfg, log))
                .context("cost study")?;
            report::save(&a.out, "cost.json", &r)?;
            a.out
        }
        StudyCmd::Report { out } => out,
    };
    report::write_report(&out, &command_line())?;
    println!("wrote {}", out.join("REPORT.md").display());
    Ok(())
}

/// The command as typed (for the report header).
fn command_line() -> String {
    let mut args = std::env::args();
    args.next();
    std::iter::once("granshear".to_string())
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ")
}
