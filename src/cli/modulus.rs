//! `granshear modulus`: linear-response moduli of configurations read from LAMMPS data files.
use std::collections::HashSet;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use granshear::io::data::{read_data, write_data};
use granshear::md::contact::{ContactSpec, Normal};
use granshear::md::par::on_pool;
use granshear::modulus::{self as lr, output, ModulusParams};
use granshear::prep::fire::{fire, FireParams};

/// A normal sub-model by its registry name.
fn parse_normal(s: &str) -> Result<Normal, String> {
    Normal::from_name(s).map_err(|e| e.to_string())
}

/// `NAME=VALUE` of a normal-model coefficient.
fn parse_coeff(s: &str) -> Result<(String, f64), String> {
    let (n, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected NAME=VALUE, e.g. nu=0.3"))?;
    let v: f64 = v
        .parse()
        .map_err(|_| format!("{s:?}: {v:?} is not a number"))?;
    Ok((n.to_string(), v))
}

#[derive(Args)]
pub struct ModulusArgs {
    /// LAMMPS data files (atom_style sphere) of force-balanced packings: granshear's
    /// packing.data / final.data or LAMMPS' write_data. One CSV row per file.
    #[arg(required = true)]
    pub configs: Vec<PathBuf>,
    /// Normal contact sub-model by registry name (hooke, hertz, hertz/material, …)
    /// [default: hooke]; only its elastic part enters a static modulus.
    #[arg(long, value_parser = parse_normal)]
    pub law: Option<Normal>,
    /// Contact exponent Δ (1 or 1.5), instead of --law.
    #[arg(long, conflicts_with = "law")]
    pub delta: Option<f64>,
    /// Contact stiffness k (the first coefficient of the normal model).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub k: f64,
    /// Any other coefficient of the normal model, NAME=VALUE (e.g. --coeff nu=0.3 for
    /// hertz/material, whose first coefficient --k is then E); repeatable.
    #[arg(long, value_parser = parse_coeff)]
    pub coeff: Vec<(String, f64)>,
    /// Output folder (moduli.csv, nonaffine_<name>.lammpstrj).
    #[arg(long, default_value = "out/modulus")]
    pub out: PathBuf,
    /// FIRE-relax each configuration to --force-tol first (writes relaxed_<name>.data).
    #[arg(long)]
    pub relax: bool,
    /// Largest net force per grain allowed, in k d0^Delta.
    #[arg(long, default_value_t = 1e-12)]
    pub force_tol: f64,
    /// CG tolerance on the relative residual |Xi - H u|/|Xi|.
    #[arg(long, default_value_t = 1e-10)]
    pub cg_tol: f64,
    /// CG iteration cap [default: max(1000, 60 x backbone grains)].
    #[arg(long)]
    pub cg_max_iter: Option<usize>,
}

fn law_of(a: &ModulusArgs) -> Result<Normal> {
    match (a.law, a.delta) {
        (Some(l), _) => Ok(l),
        (None, Some(d)) => Normal::from_delta(d).with_context(|| {
            format!(
                "--delta {d}: the registered exponents are {}",
                Normal::deltas_in_words()
            )
        }),
        (None, None) => Ok(Normal::Hooke),
    }
}

/// The normal model's coefficients: --k first, then --coeff by name, registry defaults
/// for the rest (no damping: a static modulus does not see it).
fn spec_of(a: &ModulusArgs, law: Normal) -> Result<ContactSpec> {
    let info = law.info();
    let mut spec = ContactSpec::with_defaults(granshear::md::contact::ContactModel::new(
        law,
        granshear::md::contact::Damping::None,
    ));
    spec.normal_coeffs[0] = a.k;
    for (name, v) in &a.coeff {
        let i = info
            .coeffs
            .iter()
            .skip(1)
            .position(|c| c.name == name)
            .with_context(|| {
                format!(
                    "--coeff {name}={v}: {} has the coefficients {} (the first one is --k)",
                    law.name(),
                    info.coeffs
                        .iter()
                        .map(|c| c.name)
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?;
        spec.normal_coeffs[i + 1] = *v;
    }
    spec.validate("").map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(spec)
}

pub fn run(a: ModulusArgs) -> Result<()> {
    let law = law_of(&a)?;
    if !(a.k.is_finite() && a.k > 0.0) {
        bail!("--k {}: the stiffness must be a finite number > 0", a.k);
    }
    let spec = spec_of(&a, law)?;
    if !(a.force_tol.is_finite() && a.force_tol > 0.0) {
        bail!("--force-tol {}: must be a finite number > 0", a.force_tol);
    }
    if !(a.cg_tol > 0.0 && a.cg_tol < 1.0) {
        bail!("--cg-tol {}: must lie in (0, 1)", a.cg_tol);
    }
    if a.cg_max_iter == Some(0) {
        bail!("--cg-max-iter 0: need at least one iteration");
    }
    let params = ModulusParams {
        force_tol: a.force_tol,
        cg_tol: a.cg_tol,
        cg_max_iter: a.cg_max_iter,
    };
    // Compute everything before writing anything: bad input leaves no output.
    let mut names = HashSet::new();
    let mut results = Vec::new();
    for (idx, path) in a.configs.iter().enumerate() {
        let ctx = || format!("configuration {}", path.display());
        let data = read_data(path).with_context(ctx)?;
        let nsp = data.system.species_diameters.len();
        let ff = granshear::md::forces::ForceField::from_spec(&spec, nsp)?;
        let mut eng = granshear::md::engine::Engine::new(data.system, ff, 0.2);
        let relaxed = if a.relax {
            let out = on_pool(|| {
                fire(
                    &mut eng,
                    &FireParams::for_dt(0.2),
                    a.force_tol * a.k,
                    f64::INFINITY,
                    2_000_000,
                    |_, _| {},
                )
            })
            .with_context(ctx)?;
            if !out.converged {
                bail!(
                    "{}: FIRE did not reach max |F| <= {:.1e} in {} steps (at {:.3e})",
                    ctx(),
                    a.force_tol * a.k,
                    out.steps,
                    out.max_force
                );
            }
            Some(out.steps)
        } else {
            None
        };
        let (m, fields) = on_pool(|| lr::linear_response(&mut eng, &params)).with_context(ctx)?;
        let stem = path
            .file_stem()
            .map(|s| {
                s.to_string_lossy()
                    .replace(|c: char| c.is_whitespace(), "_")
            })
            .unwrap_or_else(|| "config".into());
        let name = if names.insert(stem.clone()) {
            stem
        } else {
            format!("{stem}_{}", idx + 1)
        };
        names.insert(name.clone());
        results.push((path.display().to_string(), name, m, fields, eng, relaxed));
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating output folder {}", a.out.display()))?;
    let mut failed = Vec::new();
    for (label, name, m, fields, eng, relaxed) in &results {
        let dump = a.out.join(format!("nonaffine_{name}.lammpstrj"));
        output::write_fields(&dump, &eng.sys, fields)
            .with_context(|| format!("writing {}", dump.display()))?;
        if let Some(steps) = relaxed {
            let p = a.out.join(format!("relaxed_{name}.data"));
            write_data(
                &p,
                &eng.sys,
                None,
                &format!("{label} relaxed by FIRE ({steps} steps)"),
            )
            .with_context(|| format!("writing {}", p.display()))?;
        }
        println!(
            "{label}: N = {}, phi = {:.6}, P = {:.6e}, Z = {:.4} ({} rattlers), max |F| = {:.2e}",
            m.n, m.phi, m.pressure, m.z, m.rattlers, m.max_force
        );
        println!(
            "  G_lr = {:.10e} = G_affine {:.10e} - non-affine {:.10e}; K_lr = {:.10e} (affine {:.10e})",
            m.g_lr, m.g_affine, m.g_nonaffine, m.k_lr, m.k_affine
        );
        println!(
            "  CG shear: {} iterations, residual {:.2e} (tol {:.0e}), Ritz lambda in [{:.3e}, {:.3e}]; bulk: {} iterations, residual {:.2e}",
            m.cg_shear.iterations, m.cg_shear.residual, m.cg_shear.tol, m.cg_shear.lambda_min,
            m.cg_shear.lambda_max, m.cg_bulk.iterations, m.cg_bulk.residual
        );
        if !m.cg_shear.converged || !m.cg_bulk.converged {
            failed.push(format!(
                "{label} (residual shear {:.2e}, bulk {:.2e})",
                m.cg_shear.residual, m.cg_bulk.residual
            ));
        }
    }
    let rows: Vec<(String, lr::Moduli)> = results
        .iter()
        .map(|(l, _, m, ..)| (l.clone(), m.clone()))
        .collect();
    let csv = a.out.join("moduli.csv");
    output::write_csv(&csv, &rows).with_context(|| format!("writing {}", csv.display()))?;
    println!("output in {}", a.out.display());
    if !failed.is_empty() {
        bail!(
            "CG did not reach --cg-tol {:.0e} for: {} (rows written with their residuals; raise --cg-max-iter)",
            a.cg_tol,
            failed.join(", ")
        );
    }
    Ok(())
}
