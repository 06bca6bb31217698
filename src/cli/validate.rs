//! `granshear validate`: run granshear and LAMMPS on the same configurations and write
//! validation/REPORT.md; or compare granshear with the stored LAMMPS references
//! (validation/reference/) without LAMMPS.
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use granshear::md::contact::{ContactModel, ContactSpec};
use granshear::validate::{self, reference, report, two_grain, Options};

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
    /// Cross-check a registered contact model, NORMAL/DAMPING (e.g. hertz/tsuji), or
    /// `all` (every model with a LAMMPS equivalent), at its registry default coefficients:
    /// the two-grain stage, then a small and a large amplitude on N = 256. Rewrites only
    /// the "Contact models" section of REPORT.md (and "models" in results.json).
    #[arg(long)]
    pub model: Option<String>,
    /// Compare granshear with the stored LAMMPS references (no LAMMPS needed); exit 1 when
    /// a case fails.
    #[arg(long, conflicts_with_all = ["model", "write_reference", "full"])]
    pub reference: bool,
    /// Run LAMMPS on every reference case and (re)write the references.
    #[arg(long, conflicts_with_all = ["model", "full"])]
    pub write_reference: bool,
    /// Rerun the pinned LAMMPS on the stored references' inputs and report what it does
    /// not reproduce bit for bit; exit 1 when anything differs.
    #[arg(long, conflicts_with_all = ["model", "write_reference", "full", "reference"])]
    pub reference_lammps: bool,
    /// Folder of the stored references.
    #[arg(long, default_value = "validation/reference")]
    pub reference_dir: PathBuf,
}

fn models(arg: &str) -> Result<Vec<ContactModel>> {
    if arg == "all" {
        return Ok(ContactModel::all()
            .into_iter()
            .filter(|m| m.in_lammps())
            .collect());
    }
    Ok(vec![ContactModel::parse(arg).map_err(anyhow::Error::msg)?])
}

pub fn run(a: ValidateArgs) -> Result<()> {
    if a.reference {
        return compare(&a);
    }
    if a.reference_lammps {
        return reproduce(&a);
    }
    let mut opts = Options::new(a.full, a.out.clone(), a.work.clone())?;
    opts.filter = a.only.clone();
    if a.write_reference {
        let t0 = Instant::now();
        let n = granshear::md::par::on_pool(|| {
            reference::write_references(
                &a.reference_dir,
                &opts.work.join("reference"),
                &opts.lmp,
                a.only.as_deref(),
                &mut |l| eprintln!("{l}"),
            )
        })
        .context("writing the references")?;
        let files = reference::read_references(&a.reference_dir)?;
        report::splice_section(
            &opts.out,
            "references",
            &report::references_section(&files, &a.reference_dir.display().to_string()),
        )?;
        println!(
            "wrote {n} references into {} ({:.0} s)",
            a.reference_dir.display(),
            t0.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let t0 = Instant::now();
    let (lammps, _) = validate::versions(&opts);
    if let Some(m) = &a.model {
        let list = models(m)?;
        let mut rows: std::collections::BTreeMap<String, report::ModelRow> =
            std::fs::read_to_string(opts.out.join("results.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v.get("models").cloned())
                .and_then(|v| serde_json::from_value(v).ok())
                .unwrap_or_default();
        let mut failed = Vec::new();
        for model in list {
            let t1 = Instant::now();
            opts.model = Some(model);
            let spec = ContactSpec::with_defaults(model);
            let tg = two_grain::run_stage(&spec, &opts.lmp, &opts.work.join("two_grain"))
                .with_context(|| format!("two-grain stage of {model}"))?;
            eprintln!(
                "{model} two-grain: static |df|/|f| {:.2e}, |dW|/|W| {:.2e}; collision max|dS|/max|S| {:.2e}, max|dP|/max|P| {:.2e}, max|dKE|/KE0 {:.2e}, e {:.6} (|de| {:.2e}){}",
                tg.static_check.max_rel_force,
                tg.static_check.max_rel_virial,
                tg.collision.ds_rel,
                tg.collision.dp_rel,
                tg.collision.dke_rel,
                tg.collision.e_lammps,
                tg.collision.de,
                if tg.pass { "" } else { " FAILED" }
            );
            let results = granshear::md::par::on_pool(|| {
                validate::run_all(&opts, &mut |line| eprintln!("{line}"))
            })
            .context("validation run")?;
            match report::ModelRow::new(tg, &results, &lammps, t1.elapsed().as_secs_f64()) {
                Some(row) => {
                    if !row.pass {
                        failed.push(model.to_string());
                    }
                    rows.insert(model.to_string(), row);
                }
                None => eprintln!("{model}: not every case ran (--only?): row not updated"),
            }
        }
        // Registry order in the section.
        let ordered: Vec<report::ModelRow> = ContactModel::all()
            .iter()
            .filter_map(|m| rows.get(&m.to_string()).cloned())
            .collect();
        report::merge_results(&opts.out, "models", serde_json::to_value(&rows)?)?;
        report::splice_section(
            &opts.out,
            "contact models",
            &report::models_section(&ordered),
        )?;
        println!(
            "wrote the contact-models section of {} ({} models, {:.0} s)",
            opts.out.join("REPORT.md").display(),
            ordered.len(),
            t0.elapsed().as_secs_f64()
        );
        if !failed.is_empty() {
            bail!("models that missed a target: {}", failed.join(", "));
        }
        return Ok(());
    }
    // The paper's laws: their two-grain stage first.
    let mut tgs = Vec::new();
    for law in [
        granshear::md::contact::Normal::Hooke,
        granshear::md::contact::Normal::Hertz,
    ] {
        let spec = ContactSpec::paper(law, 1.0, 1.0);
        tgs.push(
            two_grain::run_stage(&spec, &opts.lmp, &opts.work.join("two_grain"))
                .with_context(|| format!("two-grain stage of {}", spec.model))?,
        );
    }
    let results =
        granshear::md::par::on_pool(|| validate::run_all(&opts, &mut |line| eprintln!("{line}")))
            .context("validation run")?;
    let (lammps, engine) = validate::versions(&opts);
    report::write(
        &opts,
        &tgs,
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

/// `--reference`: granshear against the stored references, a table on stdout.
fn compare(a: &ValidateArgs) -> Result<()> {
    let work = a.work.join("reference_compare");
    let res = granshear::md::par::on_pool(|| {
        reference::compare_references(&a.reference_dir, &work, a.only.as_deref(), &mut |_| {})
    })?;
    println!(
        "granshear (LAMMPS-order mode) against the stored LAMMPS references in {}",
        a.reference_dir.display()
    );
    println!(
        "{:<44} {:>9} {:>5} {:>11} {:>11} {:>11} {:>11} {:>11}  result",
        "case", "kind", "seeds", "max|dS|/S", "max|dP|/P", "|dG'|/G'", "|dKE|/KE0", "|de|"
    );
    let mut failed = Vec::new();
    for r in &res {
        println!(
            "{:<44} {:>9} {:>5} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}  {}",
            r.case,
            r.kind,
            r.seeds,
            r.ds_rel,
            r.dp_rel,
            r.dg_rel,
            r.dke_rel,
            r.de,
            if r.pass {
                "pass".to_string()
            } else {
                format!("FAIL: {}", r.problems.join("; "))
            }
        );
        if !r.pass {
            failed.push(r.case.clone());
        }
    }
    if res.is_empty() {
        bail!("no reference case matched");
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} reference cases failed: {}",
            failed.len(),
            res.len(),
            failed.join(", ")
        );
    }
    println!("all {} reference cases pass", res.len());
    Ok(())
}

/// `--reference-lammps`: the pinned LAMMPS against what is stored.
fn reproduce(a: &ValidateArgs) -> Result<()> {
    let lmp = granshear::lammps::find_lmp()?;
    let work = a.work.join("reference_lammps");
    let res = reference::reproduce_references(&a.reference_dir, &work, &lmp, a.only.as_deref())?;
    let mut bad = Vec::new();
    for r in &res {
        println!(
            "{:<44} {:>6} values, {:>4} differ (max rel {:.3e}){}",
            r.case,
            r.values,
            r.differing,
            r.max_rel,
            if r.problems.is_empty() {
                String::new()
            } else {
                format!(": {}", r.problems.join("; "))
            }
        );
        if r.differing > 0 || !r.problems.is_empty() {
            bad.push(r.case.clone());
        }
    }
    if !bad.is_empty() {
        bail!(
            "LAMMPS does not reproduce {} references: {}",
            bad.len(),
            bad.join(", ")
        );
    }
    println!("LAMMPS reproduces all {} references bit for bit", res.len());
    Ok(())
}
