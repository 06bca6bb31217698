//! CLI verbs of the analysis library (issue 4): `fit scaling|jamming TABLE`,
//! `avalanches TRACE`, `model elastoplastic|meanfield`. Each reads CSV, writes CSV + PNG +
//! `summary.txt` into `--out DIR` (default: next to the input, or `./model-<name>` for the
//! models) and prints the summary.
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};

use granshear::analysis::{avalanche, contacts, elastoplastic, jamming, meanfield, scaling, trace};
use granshear::io::atomic::write_string_atomic;
use granshear::io::table;

#[derive(Subcommand)]
pub enum FitCmd {
    /// Scaling collapse of G(phi, gamma0), Eqs. (G_scale), (G_fit); exponent c and a + b c.
    Scaling(ScalingArgs),
    /// Jamming point from finite-size scaling of the jammed fraction (Appendix A).
    Jamming(JammingArgs),
}

#[derive(Clone, Copy, ValueEnum)]
pub enum LogBaseArg {
    /// Natural logarithm in Eq. (G_fit) (the paper's "log").
    E,
    /// Decimal logarithm.
    Ten,
}

#[derive(Args)]
pub struct ScalingArgs {
    /// Run table(s) (CSV; schema in docs/analysis.md). Several files are read one after the
    /// other, and a file of concatenated tables (`cat */runs.csv`, header repeated) is read
    /// whole.
    #[arg(required = true)]
    pub tables: Vec<PathBuf>,
    /// Output directory [default: <first table's stem>_scaling next to the first table].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// phi_J for the fixed-phi_J fit and start of the free fit. The default is the paper's
    /// Delta = 1 value; prefer the jamming point of your own packings (`fit jamming`).
    #[arg(long, default_value_t = 0.6494)]
    pub phi_j: f64,
    /// Skip the fit with phi_J free.
    #[arg(long)]
    pub fixed_only: bool,
    /// Lower end x* of the power-law fit that estimates c [default: 10 if enough points lie
    /// above it, else the upper quarter of the collapsed x; the summary says which].
    #[arg(long)]
    pub x_star: Option<f64>,
    /// Bootstrap replicates (0 = none).
    #[arg(long, default_value_t = 200)]
    pub bootstrap: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Logarithm in Eq. (G_fit).
    #[arg(long, value_enum, default_value = "e")]
    pub log_base: LogBaseArg,
    /// Weight points by g_storage_err (column required).
    #[arg(long)]
    pub weighted: bool,
    /// Use only rows with this contact exponent (required if the table mixes several).
    #[arg(long)]
    pub delta: Option<f64>,
    /// Use only rows with these system sizes N (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub n: Vec<u64>,
    /// Pool several system sizes in one collapse. Without it a table with several N is
    /// refused (choose with --n): finite-size effects would be fitted as scatter.
    #[arg(long)]
    pub pool_n: bool,
    /// Use only rows with gamma0 >= this.
    #[arg(long)]
    pub gamma0_min: Option<f64>,
    /// Use only rows with gamma0 <= this.
    #[arg(long)]
    pub gamma0_max: Option<f64>,
    /// Use only rows with (nominal) phi >= this.
    #[arg(long)]
    pub phi_min: Option<f64>,
    /// Use only rows with (nominal) phi <= this.
    #[arg(long)]
    pub phi_max: Option<f64>,
}

#[derive(Args)]
pub struct JammingArgs {
    /// Run table(s) (CSV; schema in docs/analysis.md), one row per sample with its pressure;
    /// several files, or concatenated tables, are read as one.
    #[arg(required = true)]
    pub tables: Vec<PathBuf>,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pressure threshold P_th [k d0^(Delta-2)] for "jammed".
    #[arg(long, default_value_t = 1e-6)]
    pub p_th: f64,
    /// Thresholds for the robustness scan (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "5e-7,1e-6,2e-6,5e-6,1e-5"
    )]
    pub p_th_scan: Vec<f64>,
    /// Use only rows with this contact exponent (required if the table mixes several).
    #[arg(long)]
    pub delta: Option<f64>,
    /// Use only rows with this strain amplitude (required if the table mixes several).
    #[arg(long)]
    pub gamma0: Option<f64>,
}

#[derive(Args)]
pub struct AvalanchesArgs {
    /// Stress trace CSV with columns t, gamma_dot (or gamma), S (units in brackets allowed).
    pub trace: PathBuf,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Events with size <= this are noise [k d0^(Delta-2)].
    #[arg(long, default_value_t = 0.0)]
    pub noise_floor: f64,
    /// Lower cut s0 of the fit [k d0^(Delta-2)] [default: max(noise floor, smallest event)].
    #[arg(long)]
    pub s0: Option<f64>,
    #[arg(long, default_value_t = 5)]
    pub bins_per_decade: usize,
    /// Name of the stress column [default: S].
    #[arg(long)]
    pub stress_column: Option<String>,
    /// Flip the sign of the stress column (e.g. LAMMPS pxy = -S).
    #[arg(long)]
    pub negate_stress: bool,
    /// Ignore events that start before this time [tau].
    #[arg(long)]
    pub t_min: Option<f64>,
    /// Samples of the adjacent loading branch whose slope dS/dgamma gives G_load, the
    /// loading subtracted over each event.
    #[arg(long, default_value_t = avalanche::DEFAULT_LOAD_WINDOW)]
    pub load_window: usize,
}

#[derive(Subcommand)]
pub enum ModelCmd {
    /// Elastic-plastic model, Eqs. (EP), (sigmat), (Gt2), (G3): F(x), its moment, G(gamma0).
    Elastoplastic(EpArgs),
    /// Mean-field slip model of Appendix B: simulation vs lambda_2n and n_c.
    Meanfield(MfArgs),
}

#[derive(Args)]
pub struct EpArgs {
    /// Amplitude A of rho(s) (Fig. hist: 2.0e-5); fixes s0 through the normalisation.
    #[arg(long, default_value_t = 2.0e-5, conflicts_with = "s0")]
    pub a: f64,
    /// Lower cut-off s0 [k d0^(Delta-2)]; if given, A is the normalisation instead.
    #[arg(long)]
    pub s0: Option<f64>,
    /// Characteristic stress drop s_c [k d0^(Delta-2)] (Fig. hist: 1.4e-6).
    #[arg(long, default_value_t = 1.4e-6)]
    pub s_c: f64,
    /// G0 [k d0^(Delta-2)].
    #[arg(long, default_value_t = 1.0)]
    pub g0: f64,
    /// Smallest gamma0 of the scan [default: s0/(10 G0)].
    #[arg(long)]
    pub gamma_min: Option<f64>,
    /// Largest gamma0 of the scan.
    #[arg(long, default_value_t = 1.0)]
    pub gamma_max: f64,
    #[arg(long, default_value_t = 10)]
    pub points_per_decade: usize,
    /// Tolerance on |d ln G/d ln gamma0 + 1/2| that defines the gamma0^(-1/2) window.
    #[arg(long, default_value_t = 0.02)]
    pub slope_tol: f64,
    #[arg(long, default_value = "model-elastoplastic")]
    pub out: PathBuf,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MfMode {
    /// Independent realisations of the fixed-sigma_a model.
    Realisations,
    /// Steady state with disorder in sigma_a.
    Disorder,
    Both,
}

#[derive(Args)]
pub struct MfArgs {
    /// Coupling(s) C = J/(J + K), 0 < C < 1 (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.9,0.95,0.99")]
    pub c: Vec<f64>,
    /// Number of sites N' (0 = automatic: max(1e5, 200 n_c(C))).
    #[arg(long, default_value_t = 0)]
    pub sites: usize,
    /// Avalanches per C and mode.
    #[arg(long, default_value_t = 300_000)]
    pub avalanches: usize,
    #[arg(long, value_enum, default_value = "both")]
    pub mode: MfMode,
    /// Width w of the sigma_a disorder, in units of sigma_y - sigma_a.
    #[arg(long, default_value_t = 0.1)]
    pub disorder: f64,
    /// Warm-up rotations (N' slips each) of the disorder mode.
    #[arg(long, default_value_t = 3)]
    pub warmup_rotations: u64,
    /// Smallest size in the fits.
    #[arg(long, default_value_t = 10)]
    pub n0: u64,
    #[arg(long, default_value_t = 8)]
    pub bins_per_decade: usize,
    /// Rotations over which to look for an exact cycle of the fixed-sigma_a dynamics.
    #[arg(long, default_value_t = 3)]
    pub cycle_rotations: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value = "model-meanfield")]
    pub out: PathBuf,
}

/// Contact-network breakdown (Fig. conf): `granshear contacts REFERENCE [LATER...]`.
#[derive(Args)]
pub struct ContactsArgs {
    /// Contact CSV (snapshot,gamma,i,j) or the reference LAMMPS dump (gamma = 0).
    pub reference: PathBuf,
    /// Later LAMMPS dump file(s) (all frames are used); omit with a contact CSV.
    pub later: Vec<PathBuf>,
    /// Output directory [default: <reference stem>_contacts next to the reference].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A fit ran but its result is not a measurement (degenerate, at a bound, or failed): the
/// outputs are written for inspection, the summary says why, and the exit code is 3.
#[derive(Debug)]
pub struct FitFailed(pub Vec<String>);

impl std::fmt::Display for FitFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "fit failed: {}", self.0.join("; "))
    }
}

impl std::error::Error for FitFailed {}

fn check_failures(failures: Vec<String>) -> Result<()> {
    if failures.is_empty() {
        Ok(())
    } else {
        Err(FitFailed(failures).into())
    }
}

fn read_tables(paths: &[PathBuf]) -> Result<Vec<table::RunRow>> {
    let rows = table::read_run_tables(paths)?;
    let missing = table::rows_without_nominal_phi(&rows);
    if missing > 0 {
        eprintln!(
            "note: {missing} of {} rows have no phi_nominal (older table, or a packing read from a file); their samples are grouped by the measured phi rounded to {} decimals",
            rows.len(),
            table::PHI_GROUP_DECIMALS
        );
    }
    Ok(rows)
}

fn default_out(input: &Path, suffix: &str) -> PathBuf {
    let stem = input
        .file_stem()
        .map_or("analysis".into(), |s| s.to_string_lossy().into_owned());
    input.with_file_name(format!("{stem}_{suffix}"))
}

fn prepare(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output directory {}", dir.display()))
}

fn finish(dir: &Path, summary: &str, files: &[&str]) -> Result<()> {
    let p = dir.join("summary.txt");
    write_string_atomic(&p, summary).with_context(|| format!("writing {}", p.display()))?;
    print!("{summary}");
    // A figure that was not drawn (a warning already said why) is not listed.
    let written: Vec<&str> = files
        .iter()
        .copied()
        .filter(|f| dir.join(f).exists())
        .collect();
    println!(
        "wrote {}: {}, summary.txt",
        dir.display(),
        written.join(", ")
    );
    Ok(())
}

/// Keep rows of one Δ (and one γ0 where asked); error if the table mixes values without a choice.
fn select(
    rows: Vec<table::RunRow>,
    delta: Option<f64>,
    gamma0: Option<Option<f64>>,
) -> Result<Vec<table::RunRow>> {
    let mut rows = rows;
    let deltas = table::distinct(&rows, |r| r.delta);
    match delta {
        Some(d) => rows.retain(|r| r.delta == d),
        None if deltas.len() > 1 => {
            bail!("the table mixes contact exponents delta = {deltas:?}; choose one with --delta")
        }
        None => {}
    }
    if let Some(g) = gamma0 {
        let gs = table::distinct(&rows, |r| r.gamma0);
        match g {
            Some(g) => rows.retain(|r| r.gamma0 == g),
            None if gs.len() > 1 => {
                bail!("the table mixes strain amplitudes gamma0 = {gs:?}; choose one with --gamma0")
            }
            None => {}
        }
    }
    if rows.is_empty() {
        bail!("no rows left after selecting --delta/--gamma0");
    }
    Ok(rows)
}

/// The row filters of `fit scaling` and the one-N rule.
fn filter_scaling(rows: Vec<table::RunRow>, a: &ScalingArgs) -> Result<Vec<table::RunRow>> {
    let mut rows = rows;
    let before = rows.len();
    if !a.n.is_empty() {
        rows.retain(|r| a.n.contains(&r.n));
    }
    let within = |v: f64, lo: Option<f64>, hi: Option<f64>| {
        lo.is_none_or(|l| v >= l) && hi.is_none_or(|h| v <= h)
    };
    rows.retain(|r| {
        within(r.gamma0, a.gamma0_min, a.gamma0_max) && within(r.phi_group(), a.phi_min, a.phi_max)
    });
    if rows.is_empty() {
        bail!("no rows of {before} left after --n/--gamma0-min/--gamma0-max/--phi-min/--phi-max");
    }
    let ns = table::distinct(&rows, |r| r.n as f64);
    if ns.len() > 1 && !a.pool_n {
        bail!(
            "the table mixes system sizes N = {:?}; fit one with --n N, or pool them with --pool-n",
            ns.iter().map(|&n| n as u64).collect::<Vec<_>>()
        );
    }
    Ok(rows)
}

pub fn fit(c: FitCmd) -> Result<()> {
    match c {
        FitCmd::Scaling(a) => {
            let rows = read_tables(&a.tables)?;
            let rows = select(rows, a.delta, None)?;
            let rows = filter_scaling(rows, &a)?;
            let ns = table::distinct(&rows, |r| r.n as f64);
            let o = scaling::ScalingOptions {
                phi_j: a.phi_j,
                free_phi_j: !a.fixed_only,
                base: match a.log_base {
                    LogBaseArg::E => scaling::LogBase::E,
                    LogBaseArg::Ten => scaling::LogBase::Ten,
                },
                weighted: a.weighted,
                x_star: a.x_star,
                bootstrap: a.bootstrap,
                seed: a.seed,
            };
            let label = a.tables[0].display().to_string();
            let r =
                scaling::analyse(&rows, &o).with_context(|| format!("scaling fit of {label}"))?;
            let dir = a
                .out
                .clone()
                .unwrap_or_else(|| default_out(&a.tables[0], "scaling"));
            prepare(&dir)?;
            r.write_csv(&dir)?;
            super::figure_or_warn(r.figure(&dir.join("scaling.png")));
            let mut summary = format!(
                "input: {} table(s), {} rows, N = {:?}{}\n",
                a.tables.len(),
                rows.len(),
                ns.iter().map(|&n| n as u64).collect::<Vec<_>>(),
                if ns.len() > 1 {
                    " (pooled, --pool-n)"
                } else {
                    ""
                }
            );
            summary.push_str(&r.summary());
            finish(
                &dir,
                &summary,
                &["collapse.csv", "scaling_params.csv", "scaling.png"],
            )?;
            check_failures(r.failures())
        }
        FitCmd::Jamming(a) => {
            let rows = read_tables(&a.tables)?;
            let rows = select(rows, a.delta, Some(a.gamma0))?;
            let label = a.tables[0].display().to_string();
            let fit = jamming::fit_table(&rows, a.p_th)
                .with_context(|| format!("jamming fit of {label}"))?;
            let scan = jamming::pth_scan(&rows, &a.p_th_scan);
            let dir = a
                .out
                .unwrap_or_else(|| default_out(&a.tables[0], "jamming"));
            prepare(&dir)?;
            jamming::write_cells(&dir.join("jammed_fraction.csv"), &fit)?;
            jamming::write_scan(&dir.join("pth_scan.csv"), &scan)?;
            super::figure_or_warn(jamming::figure(&dir.join("jamming.png"), &fit, &scan));
            let mut s = format!(
                "jamming point by finite-size scaling (Appendix A, Eqs. f_scale, F:eq)\n  {} cells (N, nominal phi), {} samples; P_th = {:e} k d0^(Delta-2); binomial maximum likelihood\n{}",
                fit.cells.len(),
                fit.cells.iter().map(|c| c.samples).sum::<usize>(),
                a.p_th,
                fit.fit.summary()
            );
            let mut failures = Vec::new();
            if let Some(f) = &fit.failure {
                s.push_str(&format!("  FAILED: {f}\n"));
                failures.push(format!("P_th = {:e}: {f}", a.p_th));
            }
            s.push_str("  phi_J vs P_th:\n");
            for (t, r) in &scan {
                match r {
                    Ok(f) => {
                        let (p, e) = f.fit.get("phi_j").expect("phi_j");
                        s.push_str(&format!("    P_th = {t:.1e}: phi_J = {p:.6} ± {e:.6}"));
                        if let Some(w) = &f.failure {
                            s.push_str(&format!(" FAILED: {w}"));
                        }
                        s.push('\n');
                    }
                    Err(e) => s.push_str(&format!("    P_th = {t:.1e}: FAILED: {e}\n")),
                }
            }
            match jamming::max_shift_sigma(&fit, &scan) {
                Some(m) => s.push_str(&format!(
                    "  largest shift of phi_J from the P_th = {:e} value: {m:.2} combined standard errors ({})\n",
                    a.p_th,
                    if m <= 1.0 { "stable within errors" } else { "NOT stable within errors" }
                )),
                None => s.push_str(
                    "  stability over P_th not judged: a fit of the scan failed or is degenerate\n",
                ),
            }
            finish(
                &dir,
                &s,
                &["jammed_fraction.csv", "pth_scan.csv", "jamming.png"],
            )?;
            check_failures(failures)
        }
    }
}

pub fn avalanches(a: AvalanchesArgs) -> Result<()> {
    let tr = trace::read_trace(&a.trace, a.stress_column.as_deref(), a.negate_stress)?;
    let o = avalanche::AvalancheOptions {
        noise_floor: a.noise_floor,
        s0: a.s0,
        bins_per_decade: a.bins_per_decade,
        t_min: a.t_min.unwrap_or(f64::NEG_INFINITY),
        load_window: a.load_window,
    };
    let r = avalanche::analyse(&tr, &o)
        .with_context(|| format!("avalanches in {}", a.trace.display()))?;
    let dir = a.out.unwrap_or_else(|| default_out(&a.trace, "avalanches"));
    prepare(&dir)?;
    r.write_events(&dir.join("events.csv"))?;
    r.write_histograms(&dir)?;
    super::figure_or_warn(r.figure(&dir.join("avalanches.png")));
    finish(
        &dir,
        &r.summary(),
        &["events.csv", "rho.csv", "rho_raw.csv", "avalanches.png"],
    )?;
    check_failures(r.failures())
}

pub fn model(c: ModelCmd) -> Result<()> {
    match c {
        ModelCmd::Elastoplastic(a) => {
            use elastoplastic::{EpModel, FVariant};
            let m = match a.s0 {
                Some(s0) => EpModel::new(a.g0, s0, a.s_c, FVariant::Direct)?,
                None => EpModel::from_amplitude(a.g0, a.a, a.s_c, FVariant::Direct)?,
            };
            if !(a.slope_tol > 0.0 && a.slope_tol < 1.0) {
                bail!("--slope-tol = {}: must be in (0, 1)", a.slope_tol);
            }
            let gmin = a.gamma_min.unwrap_or(m.s0 / m.g0 / 10.0);
            let r = elastoplastic::report(m, gmin, a.gamma_max, a.points_per_decade, a.slope_tol)?;
            prepare(&a.out)?;
            r.write_csv(&a.out)?;
            super::figure_or_warn(r.figure(&a.out.join("elastoplastic.png")));
            finish(
                &a.out,
                &r.summary(),
                &["f_x.csv", "g_gamma0.csv", "elastoplastic.png"],
            )
        }
        ModelCmd::Meanfield(a) => {
            let mut results = Vec::new();
            let modes: Vec<f64> = match a.mode {
                MfMode::Realisations => vec![0.0],
                MfMode::Disorder => vec![a.disorder],
                MfMode::Both => vec![0.0, a.disorder],
            };
            if a.mode != MfMode::Realisations && !(a.disorder > 0.0 && a.disorder <= 1.0) {
                bail!("--disorder = {}: must be in (0, 1]", a.disorder);
            }
            for &c in &a.c {
                for &w in &modes {
                    let o = meanfield::MfOptions {
                        sites: a.sites,
                        avalanches: a.avalanches,
                        disorder: w,
                        warmup_rotations: a.warmup_rotations,
                        n0: a.n0,
                        bins_per_decade: a.bins_per_decade,
                        seed: a.seed,
                        cycle_rotations: a.cycle_rotations,
                    };
                    results.push(
                        meanfield::run(c, &o)
                            .with_context(|| format!("mean-field model at C = {c}"))?,
                    );
                }
            }
            prepare(&a.out)?;
            meanfield::write_csv(&a.out.join("meanfield.csv"), &results)?;
            super::figure_or_warn(meanfield::figure(&a.out.join("meanfield.png"), &results));
            let mut s = String::from("mean-field slip model (Appendix B)\n");
            for r in &results {
                s.push_str(&r.summary());
            }
            finish(&a.out, &s, &["meanfield.csv", "meanfield.png"])
        }
    }
}

/// `contacts REFERENCE [LATER...]`: fraction of γ = 0 contacts broken, and a dump with the
/// per-grain flag for the last later frame (dump input).
pub fn contacts(a: ContactsArgs) -> Result<()> {
    let is_csv = a
        .reference
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    // Read and compute everything before the output folder exists: bad input leaves nothing.
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.reference, "contacts"));
    let rows = if is_csv {
        if !a.later.is_empty() {
            bail!("a contact CSV carries all snapshots; give no later files");
        }
        contacts::analyse_snapshots(&contacts::read_contact_csv(&a.reference)?)
    } else {
        let refs = contacts::read_dump(&a.reference)?;
        let mut later = Vec::new();
        for p in &a.later {
            later.extend(contacts::read_dump(p)?);
        }
        if later.is_empty() {
            later = refs[1..].to_vec();
        }
        if later.is_empty() {
            bail!("no later configuration: give a second dump or a dump with several frames");
        }
        let rows = contacts::analyse_frames(&refs[0], &later)?;
        let last = later.last().expect("later");
        prepare(&out)?;
        contacts::write_flag_dump(
            &out.join("lost_contacts.dump"),
            last,
            rows.last().expect("rows"),
        )?;
        rows
    };
    prepare(&out)?;
    contacts::write_breakdown_csv(&out.join("broken.csv"), &rows)?;
    super::figure_or_warn(contacts::figure(&out.join("contacts.png"), &rows));
    let mut s = String::from("contact-network breakdown (Fig. conf)\n");
    for b in &rows {
        s.push_str(&format!(
            "  {} gamma = {:e}: {} of {} gamma = 0 contacts broken ({:.4}), {} grains lost a contact\n",
            b.label,
            b.gamma,
            b.broken,
            b.reference_contacts,
            b.fraction_broken(),
            b.lost.len()
        ));
    }
    let mut files = vec!["broken.csv", "contacts.png"];
    if !is_csv {
        files.push("lost_contacts.dump");
    }
    finish(&out, &s, &files)
}
