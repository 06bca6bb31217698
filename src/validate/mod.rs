//! The cross-validation harness (`granshear validate`): for each case one prepared
//! configuration is run by LAMMPS (the deck) and by granshear, and the traces, pressure and
//! moduli are compared. See validation/REPORT.md for the cases, targets and results.
//!
//! Per case (law × protocol × amplitude × N):
//! - **LAMMPS-order mode** (`integrator = "lammps"`) against LAMMPS at Δt = 0.2, same data
//!   file, same skin: targets at small amplitude max|ΔS|/max|S| ≤ 1e-6, |ΔP|/P ≤ 1e-8,
//!   |ΔG′|/G′ ≤ 1e-6; at large amplitude, over ≥ 8 seeds, the mean of the paired G′
//!   differences within 3 standard errors of zero (or every difference at round-off, when
//!   the trajectories never part), and the step at which the traces part is reported.
//! - **SLLOD mode** (granshear's own leapfrog) against LAMMPS at Δt = 0.2, 0.1, 0.05
//!   (small amplitude): the difference must shrink at the order derived in the report.

pub mod reference;
pub mod report;
pub mod two_grain;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::io::data::write_data;
use crate::io::trace::read_table;
use crate::lammps::analyze::analyze;
use crate::lammps::deck::{lammps_version, write_deck};
use crate::lammps::{
    coeffs_include, find_lmp, read_lammps_trace, run_lmp, DeckParams, LammpsError,
};
use crate::md::contact::{ContactModel, ContactSpec, Normal};
use crate::run::scene::{
    IntegratorKind, NeighborCfg, OutputCfg, PrepMethod, Preparation, Scene, Species, StageCfg,
};
use crate::run::{self, RunError};
use crate::shear::protocol::{Schedule, StageSpec, Waveform};

#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    #[error(transparent)]
    Lammps(#[from] LammpsError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error("{0}")]
    Other(String),
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Neighbour skin of both codes (LAMMPS' fastest here, docs/lammps.md); the LAMMPS-order
/// mode takes LAMMPS' re-neighbouring decisions, which depend on it.
pub const SKIN: f64 = 0.1;
pub const OMEGA: f64 = 1e-2;
pub const DTS: [f64; 3] = [0.2, 0.1, 0.05];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Amplitude {
    Small,
    Large,
    /// The two-grain collision of the two-grain stage (N = 2, no shear to speak of).
    TwoGrain,
}

#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub name: String,
    /// The contact model and its coefficients, run identically by both codes.
    pub contact: ContactSpec,
    pub protocol: Waveform,
    pub phi: f64,
    pub gamma0: f64,
    /// Angular frequency ω [1/τ] ([`OMEGA`] except in the smaller reference cases).
    pub omega: f64,
    pub n: usize,
    pub kind: Amplitude,
    pub seeds: Vec<u64>,
    /// Also run the SLLOD mode at the three time steps.
    pub convergence: bool,
}

/// The prefix of a case name: the paper's laws by their normal name (`hooke_…`, as the
/// report has always named them), any other model as `NORMAL-DAMPING` with '/' → '-'.
pub fn model_label(spec: &ContactSpec) -> String {
    if spec == &ContactSpec::paper(spec.model.normal, 1.0, 1.0) {
        spec.model.normal.name().to_string()
    } else {
        spec.model.to_string().replace('/', "-")
    }
}

/// The paper's law of a normal model: k = 1, η = 1, velocity damping.
fn paper(law: Normal) -> ContactSpec {
    ContactSpec::paper(law, 1.0, 1.0)
}

/// The cases of `--quick` (the CI set) or `--full`.
pub fn cases(full: bool) -> Vec<Case> {
    let mut v = Vec::new();
    let sizes: &[usize] = if full { &[256, 1000] } else { &[256] };
    let small = [(0.66, 1e-5), (0.70, 1e-4)];
    for &n in sizes {
        for law in [Normal::Hooke, Normal::Hertz] {
            for protocol in [Waveform::Cosine, Waveform::Sine] {
                for &(phi, g0) in &small {
                    v.push(Case {
                        name: format!(
                            "{}_{}_phi{phi}_g{g0:e}_n{n}",
                            model_label(&paper(law)),
                            protocol.name()
                        ),
                        contact: paper(law),
                        protocol,
                        phi,
                        gamma0: g0,
                        omega: OMEGA,
                        n,
                        kind: Amplitude::Small,
                        seeds: vec![1],
                        convergence: n == 256,
                    });
                }
            }
        }
    }
    let large: Vec<(Normal, Waveform, f64, usize)> = if full {
        let mut l = Vec::new();
        for &n in sizes {
            for law in [Normal::Hooke, Normal::Hertz] {
                for protocol in [Waveform::Cosine, Waveform::Sine] {
                    for g0 in [1e-2, 1e-1] {
                        l.push((law, protocol, g0, n));
                    }
                }
            }
        }
        l
    } else {
        vec![(Normal::Hooke, Waveform::Cosine, 1e-2, 256)]
    };
    for (law, protocol, g0, n) in large {
        v.push(Case {
            name: format!(
                "{}_{}_phi0.66_g{g0:e}_n{n}",
                model_label(&paper(law)),
                protocol.name()
            ),
            contact: paper(law),
            protocol,
            phi: 0.66,
            gamma0: g0,
            omega: OMEGA,
            n,
            kind: Amplitude::Large,
            seeds: (1..=8).collect(),
            convergence: false,
        });
    }
    v
}

/// The cases of `--model NORMAL/DAMPING` (registry default coefficients): a small
/// amplitude (γ₀ = 1e-5, φ = 0.66, cosine, one seed) and a large one (γ₀ = 1e-2, 8
/// seeds), N = 256, in the LAMMPS-order mode and the SLLOD mode at Δt = 0.2. A model with
/// no LAMMPS equivalent is an error (its registry entry says so).
pub fn model_cases(model: ContactModel) -> Result<Vec<Case>, ValidateError> {
    if !model.in_lammps() {
        return Err(LammpsError::NoEquivalent {
            model: model.to_string(),
        }
        .into());
    }
    let contact = ContactSpec::with_defaults(model);
    let label = model_label(&contact);
    let mk = |g0: f64, kind: Amplitude, seeds: Vec<u64>| Case {
        name: format!("{label}_cosine_phi0.66_g{g0:e}_n256"),
        contact: contact.clone(),
        protocol: Waveform::Cosine,
        phi: 0.66,
        gamma0: g0,
        omega: OMEGA,
        n: 256,
        kind,
        seeds,
        convergence: false,
    };
    Ok(vec![
        mk(1e-5, Amplitude::Small, vec![1]),
        mk(1e-2, Amplitude::Large, (1..=8).collect()),
    ])
}

/// Comparison of one granshear trace with one LAMMPS trace.
#[derive(Debug, Clone, Serialize)]
pub struct Diff {
    pub steps: usize,
    /// max |ΔS| / max |S|.
    pub ds_rel: f64,
    /// max |ΔS| / (max S − min S): the same difference against the oscillating part.
    pub ds_rel_range: f64,
    /// max |ΔP| / |P|.
    pub dp_rel: f64,
    /// Mean |ΔS| over the cycle, over the range of S, and mean |ΔP| over the mean P: the
    /// norms whose convergence in Δt is measured. These are time integrals (L1 norms) of
    /// the difference. Pointwise maxima cannot converge: the dashpot force switches on and
    /// off at δ = 0, so the stress jumps at every contact event and the two codes' event
    /// times differ by O(Δt): near an event the difference is the size of the jump however
    /// small Δt is. A jump that lasts O(Δt) adds O(Δt) to an L1 norm (first order, like
    /// the rest) but O(√Δt) to an RMS norm, so L1 is the norm that shows the order.
    pub ds_mean_range: f64,
    pub dp_mean_rel: f64,
    pub g_storage_lammps: f64,
    pub g_storage_granshear: f64,
    pub dg_storage_rel: f64,
    pub g_loss_lammps: f64,
    pub g_loss_granshear: f64,
    pub dg_loss_rel: f64,
    /// First step at which |ΔS| > 1e-6 max|S| (None: never).
    pub first_part: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub lammps_mode: Diff,
    /// SLLOD mode against LAMMPS at each of `DTS` (convergence cases), or at 0.2 only.
    pub sllod: Vec<(f64, Diff)>,
    /// Same case with the SLLOD body force left out of both codes (first small case only).
    pub no_body_force: Option<NoBodyForce>,
}

#[derive(Debug, Clone, Serialize)]
pub struct NoBodyForce {
    /// LAMMPS without `fix addforce` against LAMMPS with it: relative change of G′ and max ΔS.
    pub lammps_dg_rel: f64,
    pub lammps_ds_rel: f64,
    /// granshear's LAMMPS-order mode without the body force against LAMMPS without it.
    pub mode_vs_lammps: Diff,
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: Case,
    pub seeds: Vec<SeedResult>,
    pub wall_s: f64,
}

impl CaseResult {
    /// (granshear, LAMMPS) G′ of the LAMMPS-order mode per seed, and their paired statistics.
    pub fn paired_g_storage(&self) -> (Vec<(f64, f64)>, Paired) {
        let v: Vec<(f64, f64)> = self
            .seeds
            .iter()
            .map(|s| {
                (
                    s.lammps_mode.g_storage_granshear,
                    s.lammps_mode.g_storage_lammps,
                )
            })
            .collect();
        let p = paired(&v);
        (v, p)
    }
}

pub struct Options {
    pub full: bool,
    /// Where REPORT.md, results.json and figures/ go.
    pub out: PathBuf,
    /// Scratch folder for packings and traces.
    pub work: PathBuf,
    pub lmp: PathBuf,
    /// Only cases whose name contains this.
    pub filter: Option<String>,
    /// Run the cases of this model (`model_cases`) instead of the paper's set.
    pub model: Option<ContactModel>,
}

impl Options {
    /// Creates both folders; paths are made absolute, since LAMMPS runs in its own
    /// working directory.
    pub fn new(full: bool, out: PathBuf, work: PathBuf) -> Result<Self, ValidateError> {
        let lmp = find_lmp()?;
        let abs = |p: PathBuf| -> Result<PathBuf, ValidateError> {
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
            std::fs::canonicalize(&p).map_err(io_err(&p))
        };
        Ok(Self {
            full,
            out: abs(out)?,
            work: abs(work)?,
            lmp,
            filter: None,
            model: None,
        })
    }
}

#[derive(Debug, Clone)]
pub struct Traces {
    pub t: Vec<f64>,
    pub s: Vec<f64>,
    pub p: Vec<f64>,
    /// Kinetic energy (peculiar) [k d0^(1+Δ)].
    pub ke: Vec<f64>,
}

pub(crate) fn io_err(p: &Path) -> impl FnOnce(std::io::Error) -> ValidateError + '_ {
    move |source| ValidateError::Io {
        path: p.display().to_string(),
        source,
    }
}

pub(crate) fn base_scene(case: &Case, seed: u64) -> Scene {
    let mut s = Scene {
        name: format!("{}_s{seed}", case.name),
        n: Some(case.n as u64),
        phi: Some(case.phi),
        delta: None,
        k: None,
        eta: None,
        contact: None,
        dt: 0.2,
        seed,
        integrator: IntegratorKind::Sllod,
        lammps_body_force: true,
        species: Species::default(),
        preparation: Preparation::default(),
        stages: vec![StageCfg {
            protocol: case.protocol,
            gamma0: case.gamma0,
            omega: case.omega,
            cycles: 1,
            warmup: 0,
        }],
        output: OutputCfg {
            sample_every: 1,
            plots: false,
            ..OutputCfg::default()
        },
        neighbor: NeighborCfg {
            skin: SKIN,
            sort: true,
        },
        failure: Default::default(),
    };
    s.set_contact(&case.contact);
    s
}

/// A granshear run of the case from `data` at time step `dt`: traces, G′, G″.
pub(crate) fn granshear_run(
    case: &Case,
    data: &Path,
    dt: f64,
    integrator: IntegratorKind,
    body_force: bool,
    dir: &Path,
) -> Result<(Traces, f64, f64), ValidateError> {
    let mut s = base_scene(case, 0);
    s.name = "run".into();
    s.n = None;
    s.phi = None;
    s.dt = dt;
    s.integrator = integrator;
    s.lammps_body_force = body_force;
    s.preparation = Preparation {
        method: PrepMethod::File,
        file: Some(data.to_path_buf()),
        ..Preparation::default()
    };
    let s = s
        .validate()
        .map_err(|e| ValidateError::Other(e.to_string()))?;
    let sum = run::run(&s, dir, &mut |_| {})?;
    let tab = read_table(&dir.join("trace.csv")).map_err(ValidateError::Other)?;
    let get = |c: &str| {
        tab.col(c)
            .ok_or_else(|| ValidateError::Other(format!("trace.csv lacks {c}")))
    };
    let tr = Traces {
        t: get("t")?,
        s: get("S")?,
        p: get("P")?,
        ke: get("KE")?,
    };
    Ok((tr, sum.stages[0].g_storage, sum.stages[0].g_loss))
}

/// A LAMMPS run of the case from `data` at time step `dt`: traces, G′, G″ (from the
/// whole trace, every step).
pub(crate) fn lammps_run(
    case: &Case,
    data: &Path,
    coeffs: &Path,
    dt: f64,
    body_force: bool,
    dir: &Path,
    lmp: &Path,
) -> Result<(Traces, f64, f64), ValidateError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let (deck, hook) = write_deck(dir)?;
    let params = deck_params(case, data, coeffs, dt, body_force, dir, hook);
    run_lmp(lmp, dir, &params, &deck, &dir.join("log.lammps"))?;
    let tr = read_lammps_trace(&params.out)?;
    // The first G′ of a two-grain case is meaningless (γ₀ ≈ 0): it is only kept.
    let (gs, gl) = match analyze(&tr, None) {
        Ok(an) => (an.stage.g_storage, an.stage.g_loss),
        Err(_) if case.kind == Amplitude::TwoGrain => (f64::NAN, f64::NAN),
        Err(e) => return Err(ValidateError::Other(e.to_string())),
    };
    let traces = Traces {
        t: tr.rows.iter().map(|r| r.t).collect(),
        s: tr.rows.iter().map(|r| r.s).collect(),
        p: tr.rows.iter().map(|r| r.p).collect(),
        ke: tr.rows.iter().map(|r| r.ke).collect(),
    };
    Ok((traces, gs, gl))
}

/// Every `-var` of the case's deck run in `dir` (trace `dir/trace.txt`, every step).
pub(crate) fn deck_params(
    case: &Case,
    data: &Path,
    coeffs: &Path,
    dt: f64,
    body_force: bool,
    dir: &Path,
    hook: PathBuf,
) -> DeckParams {
    let sched = Schedule::new(
        dt,
        &[StageSpec {
            waveform: case.protocol,
            gamma0: case.gamma0,
            omega: case.omega,
            cycles: 1,
            warmup: 0,
        }],
    );
    let st = &sched.stages[0];
    DeckParams {
        data: data.to_path_buf(),
        model: case.contact.model,
        coeffs: coeffs.to_path_buf(),
        gamma0: case.gamma0,
        omega: st.omega,
        steps: sched.total_steps(),
        protocol: case.protocol,
        dt,
        every: 1,
        out: dir.join("trace.txt"),
        skin: SKIN,
        sllod_force: body_force,
        ramp: true,
        flip: false,
        hook,
        dump_every: 0,
        dump: dir.join("snap.dump"),
        final_data: None,
    }
}

/// Compare granshear (`g`) against LAMMPS (`l`) over the steps both have (LAMMPS writes
/// one more, its step `total`).
pub fn diff(g: &(Traces, f64, f64), l: &(Traces, f64, f64)) -> Diff {
    let n = g.0.s.len().min(l.0.s.len());
    let smax = l.0.s[..n].iter().fold(0.0f64, |a, &v| a.max(v.abs()));
    let (smin_v, smax_v) = l.0.s[..n]
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (mut ds, mut dp) = (0.0f64, 0.0f64);
    let (mut s1, mut p1, mut pm) = (0.0f64, 0.0f64, 0.0f64);
    let mut first = None;
    for k in 0..n {
        let d = (g.0.s[k] - l.0.s[k]).abs();
        let e = (g.0.p[k] - l.0.p[k]).abs();
        ds = ds.max(d);
        dp = dp.max(e / l.0.p[k].abs());
        s1 += d;
        p1 += e;
        pm += l.0.p[k].abs();
        if first.is_none() && d > 1e-6 * smax {
            first = Some(k as u64);
        }
    }
    Diff {
        steps: n,
        ds_rel: ds / smax,
        ds_rel_range: ds / (smax_v - smin_v),
        dp_rel: dp,
        ds_mean_range: s1 / n as f64 / (smax_v - smin_v),
        dp_mean_rel: p1 / pm,
        g_storage_lammps: l.1,
        g_storage_granshear: g.1,
        dg_storage_rel: ((g.1 - l.1) / l.1).abs(),
        g_loss_lammps: l.2,
        g_loss_granshear: g.2,
        dg_loss_rel: ((g.2 - l.2) / l.2).abs(),
        first_part: first,
    }
}

/// Run every case (progress lines go to `log`).
pub fn run_all(
    opts: &Options,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<CaseResult>, ValidateError> {
    std::fs::create_dir_all(&opts.work).map_err(io_err(&opts.work))?;
    let mut results = Vec::new();
    let mut ablation_done = opts.model.is_some();
    let list = match opts.model {
        Some(m) => model_cases(m)?,
        None => cases(opts.full),
    };
    for case in list {
        if let Some(f) = &opts.filter {
            if !case.name.contains(f.as_str()) {
                continue;
            }
        }
        let t0 = Instant::now();
        let mut seeds = Vec::new();
        for &seed in &case.seeds {
            let dir = opts.work.join(&case.name).join(format!("seed{seed}"));
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            // One packing, relaxed by granshear (FIRE), shared by every run of the seed.
            let scene = base_scene(&case, seed)
                .validate()
                .map_err(|e| ValidateError::Other(e.to_string()))?;
            let (eng, _rep) = run::prepare(&scene, &mut |_| {})?;
            let data = dir.join("packing.data");
            write_data(
                &data,
                &eng.sys,
                None,
                &format!("validation packing {} seed {seed}", case.name),
            )
            .map_err(io_err(&data))?;
            let coeffs = dir.join("coeffs.in");
            crate::io::atomic::write_string_atomic(
                &coeffs,
                &coeffs_include(&case.contact, &eng.sys.species_diameters)?,
            )
            .map_err(io_err(&coeffs))?;
            let lam = lammps_run(
                &case,
                &data,
                &coeffs,
                0.2,
                true,
                &dir.join("lammps_dt0.2"),
                &opts.lmp,
            )?;
            let mode = granshear_run(
                &case,
                &data,
                0.2,
                IntegratorKind::Lammps,
                true,
                &dir.join("lammps_mode"),
            )?;
            let lammps_mode = diff(&mode, &lam);
            let dts: &[f64] = if case.convergence { &DTS } else { &DTS[..1] };
            let mut sllod = Vec::new();
            for &dt in dts {
                let l = if dt == 0.2 {
                    None
                } else {
                    Some(lammps_run(
                        &case,
                        &data,
                        &coeffs,
                        dt,
                        true,
                        &dir.join(format!("lammps_dt{dt}")),
                        &opts.lmp,
                    )?)
                };
                let g = granshear_run(
                    &case,
                    &data,
                    dt,
                    IntegratorKind::Sllod,
                    true,
                    &dir.join(format!("sllod_dt{dt}")),
                )?;
                sllod.push((dt, diff(&g, l.as_ref().unwrap_or(&lam))));
            }
            let no_body_force = if !ablation_done && case.kind == Amplitude::Small {
                ablation_done = true;
                let l0 = lammps_run(
                    &case,
                    &data,
                    &coeffs,
                    0.2,
                    false,
                    &dir.join("lammps_nobody"),
                    &opts.lmp,
                )?;
                let g0 = granshear_run(
                    &case,
                    &data,
                    0.2,
                    IntegratorKind::Lammps,
                    false,
                    &dir.join("lammps_mode_nobody"),
                )?;
                let d = diff(&l0, &lam);
                Some(NoBodyForce {
                    lammps_dg_rel: d.dg_storage_rel,
                    lammps_ds_rel: d.ds_rel_range,
                    mode_vs_lammps: diff(&g0, &l0),
                })
            } else {
                None
            };
            if seed == case.seeds[0] {
                // Pictures second: a figure that fails is logged, the numbers stand.
                if let Err(e) = report::overlay(
                    // A model run rewrites one section of the report: its pictures stay
                    // in the scratch folder.
                    &if opts.model.is_some() {
                        opts.work.join("figures")
                    } else {
                        opts.out.join("figures")
                    }
                    .join(format!("{}.png", case.name)),
                    &case,
                    &mode.0,
                    &lam.0,
                ) {
                    log(&format!("warning: figure not drawn: {e}"));
                }
            }
            log(&format!(
                "{} seed {seed}: LAMMPS-order |dS|/max|S| {:.2e}, |dP|/P {:.2e}, |dG'|/G' {:.2e}; SLLOD dt=0.2 |dG'|/G' {:.2e}",
                case.name, lammps_mode.ds_rel, lammps_mode.dp_rel, lammps_mode.dg_storage_rel, sllod[0].1.dg_storage_rel
            ));
            seeds.push(SeedResult {
                seed,
                lammps_mode,
                sllod,
                no_body_force,
            });
        }
        results.push(CaseResult {
            case,
            seeds,
            wall_s: t0.elapsed().as_secs_f64(),
        });
    }
    Ok(results)
}

/// Statistics of the paired G′ differences of a large-amplitude case.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Paired {
    pub n: usize,
    pub mean: f64,
    pub se: f64,
    /// Largest |ΔG′|/G′ over the seeds.
    pub max_rel: f64,
    /// Whether every difference is round-off (max |ΔG′|/G′ ≤ [`ROUND_OFF`]).
    pub round_off: bool,
    pub pass: bool,
}

/// Largest |ΔG′|/G′ that counts as round-off in the paired test.
pub const ROUND_OFF: f64 = 1e-9;

pub fn paired(values: &[(f64, f64)]) -> Paired {
    // values: (granshear, lammps) per seed
    let d: Vec<f64> = values.iter().map(|(g, l)| g - l).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0).max(1.0);
    let se = (var / n as f64).sqrt();
    let max_rel = values
        .iter()
        .map(|(g, l)| ((g - l) / l).abs())
        .fold(0.0, f64::max);
    // When the trajectories never part, every difference is round-off and the t-test on
    // round-off is meaningless: then the codes agree outright.
    let round_off = max_rel <= ROUND_OFF;
    let pass = n >= 8 && (mean.abs() <= 3.0 * se || round_off);
    Paired {
        n,
        mean,
        se,
        max_rel,
        round_off,
        pass,
    }
}

pub fn versions(opts: &Options) -> (String, String) {
    (
        lammps_version(&opts.lmp),
        crate::run::ENGINE_VERSION.to_string(),
    )
}
