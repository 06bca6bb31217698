//! Speed against accuracy, and where each integrator fails (issue 12).
//!
//! **Accuracy.** One FIRE packing per (law, φ); for each integrator and Δt a run of one
//! warm-up and one measured cycle at the elastic amplitude; the relative error of G′, G″
//! and the mean pressure P of the measured cycle against a common Δt → 0 reference (the
//! trapezoidal scheme at the smallest Δt of the list halved: all three schemes converge to
//! the same limit), against the measured wall time per cycle. Beside it the two-grain
//! restitution e(Δt) of each scheme (Hooke, η = 1, v0 = 0.1; phase average and band over
//! the step phase at which contact begins), against e^(−π).
//!
//! **Stability.** For each scheme the largest Δt at which a packing at rest, given a small
//! random kick, stays at rest: kinetic energy after `steps` steps finite and at most 10×
//! its start; bisection to 2 %. Beside it the bound of `modulus::stability` from the
//! packing's ω²_max and γ_max: `γΔt < 2`, `ω²Δt² + 2γΔt < 4` for the lagged schemes, and
//! `ω²Δt² < 4` for the time-centred one.

pub mod cost;
pub mod lammps;
pub mod plastic;
pub mod report;
pub mod runs;
pub mod sheared;
pub mod two_grain;

pub use plastic::PlasticPoint;
pub use two_grain::{Creep, Restitution};

use std::collections::HashMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::md::contact::Normal;
use crate::md::engine::Engine;
use crate::md::forces::ForceField;
use crate::md::integrate::{
    AtRest, LammpsVerlet, SllodLeapfrog, Stepper, StrainPath, TrapezoidLeapfrog,
};
use crate::prep::{random_system, relax};
use crate::run::scene::{IntegratorKind, Preparation};
use crate::shear::cycles::CycleAccumulator;
use crate::shear::protocol::{Schedule, StageSpec, Waveform};

thread_local! {
    /// Mean CG iterations per step of the last trapezoid run of `measure_cycle`.
    static CG_PER_STEP: std::cell::Cell<f64> = const { std::cell::Cell::new(0.0) };
}

/// Mean CG iterations per step of the last trapezoid run of [`measure_cycle`] on this
/// thread (0 after another method).
pub fn last_cg_per_step() -> f64 {
    CG_PER_STEP.with(|c| c.get())
}

/// A number that JSON wrote as null (serde_json writes NaN, a failed run's value, so) read
/// back as NaN.
pub(crate) fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`null_as_nan`] for each of three numbers.
pub(crate) fn nulls_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    Ok(<[Option<f64>; 3]>::deserialize(d)?.map(|x| x.unwrap_or(f64::NAN)))
}

/// The default four-species mix of the scenes.
const MIX: [f64; 4] = [0.7, 0.8, 0.9, 1.0];

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("preparing the packing: {0}")]
    Prep(String),
    #[error("neighbour list: {0}")]
    Neighbor(#[from] crate::md::neighbor::NeighborError),
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("reading {path}: {msg}")]
    Parse { path: String, msg: String },
    #[error("LAMMPS: {0}")]
    Lammps(String),
}

pub const METHODS: [IntegratorKind; 3] = [
    IntegratorKind::Sllod,
    IntegratorKind::Lammps,
    IntegratorKind::Trapezoid,
];

pub fn method_name(m: IntegratorKind) -> &'static str {
    match m {
        IntegratorKind::Sllod => "sllod",
        IntegratorKind::Lammps => "lammps",
        IntegratorKind::Trapezoid => "trapezoid",
    }
}

/// The integrator of method `m`, with `eng` put in the momentum frame it steps in.
pub(crate) fn stepper(m: IntegratorKind, eng: &mut Engine, sched: &impl StrainPath) -> Stepper {
    let st = match m {
        IntegratorKind::Sllod => Stepper::Sllod(SllodLeapfrog::new()),
        IntegratorKind::Lammps => Stepper::Lammps(LammpsVerlet::new(true)),
        IntegratorKind::Trapezoid => Stepper::Trapezoid(TrapezoidLeapfrog::new()),
    };
    if let Stepper::Lammps(_) = st {
        LammpsVerlet::to_lab_frame(eng, sched);
    }
    st
}

/// The accuracy study's parameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AccuracyCfg {
    pub n: usize,
    pub phis: Vec<f64>,
    pub laws: Vec<f64>,
    pub omega: f64,
    pub gamma0: f64,
    pub dts: Vec<f64>,
    pub seed: u64,
    /// Also run the pinned LAMMPS on each packing and Δt (the fourth method, [`LAMMPS`]).
    #[serde(default)]
    pub lammps: bool,
    /// The plastic amplitude (γ0 = 0.1): its time steps, and packings per (Δ, φ) (0: skip).
    #[serde(default)]
    pub plastic_gamma0: f64,
    #[serde(default)]
    pub plastic_dts: Vec<f64>,
    #[serde(default)]
    pub plastic_seeds: u64,
    /// The (Δ, φ) of the plastic runs (empty: all of `laws` × `phis`).
    #[serde(default)]
    pub plastic_laws: Vec<f64>,
    #[serde(default)]
    pub plastic_phis: Vec<f64>,
    /// The elastic amplitude's Δt → 0 reference.
    #[serde(default)]
    pub reference: Reference,
    /// Runs at a time (each on one core at N = 1000: `runs.rs`).
    #[serde(default = "one")]
    pub jobs: usize,
    /// Only these methods, by their chart names ([`method_name`], [`LAMMPS`]; empty: all
    /// four). The trapezoid runs a reference needs are made whatever this says; a focused
    /// study (one cell, many seeds) leaves out what it does not ask about.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub methods: Vec<String>,
    /// The plastic reference's Δt (None: half the smallest plastic Δt).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plastic_ref_dt: Option<f64>,
}

fn one() -> usize {
    1
}

/// The method name of LAMMPS itself on the charts (granshear's `lammps` integrator is
/// LAMMPS' step order inside granshear).
pub const LAMMPS: &str = "LAMMPS";

impl AccuracyCfg {
    /// The full study: N = 1000, ωτ = 1e-3, Δt from 0.01 to 0.5 (past the lagged
    /// schemes' limit, inside the trapezoid's), all four methods on Δ ∈ {1, 3/2} ×
    /// φ ∈ {0.66, 0.70}; at the plastic amplitude 8 packings per (Δ, φ) at the paper's
    /// Δt = 0.2 against the trapezoid at 0.1. The elastic reference is Richardson's (no
    /// extra run) and the runs go two at a time: 97 min (5836 s) on this machine's two cores,
    /// within the 2 hours (more plastic Δt would not be: each adds ~40 min).
    pub fn full() -> Self {
        Self {
            n: 1000,
            phis: vec![0.66, 0.70],
            laws: vec![1.0, 1.5],
            omega: 1e-3,
            gamma0: 1e-4,
            dts: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.5],
            seed: 1,
            lammps: true,
            plastic_gamma0: 0.1,
            plastic_dts: vec![0.2],
            plastic_seeds: 8,
            plastic_laws: Vec::new(),
            plastic_phis: Vec::new(),
            reference: Reference::Richardson,
            jobs: 2,
            methods: Vec::new(),
            plastic_ref_dt: None,
        }
    }
    /// The version the test suite runs (well under 2 minutes).
    pub fn small() -> Self {
        Self {
            n: 128,
            phis: vec![0.70],
            laws: vec![1.0],
            omega: 0.05,
            gamma0: 1e-4,
            dts: vec![0.025, 0.05, 0.1, 0.2],
            seed: 1,
            lammps: true,
            plastic_gamma0: 0.1,
            plastic_dts: vec![0.05, 0.2],
            plastic_seeds: 3,
            plastic_laws: Vec::new(),
            plastic_phis: Vec::new(),
            reference: Reference::HalfStep,
            jobs: 1,
            methods: Vec::new(),
            plastic_ref_dt: None,
        }
    }
}

/// One run of the accuracy study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AccuracyPoint {
    pub method: String,
    pub delta: f64,
    pub phi: f64,
    pub dt: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub g_storage: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub g_loss: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub pressure: f64,
    /// Relative errors against the reference (NaN for a failed run).
    #[serde(deserialize_with = "null_as_nan")]
    pub err_g_storage: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub err_g_loss: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub err_pressure: f64,
    /// Wall time of one cycle (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub wall_per_cycle: f64,
    pub finite: bool,
    /// Mean CG iterations per step (trapezoid only, else 0).
    #[serde(default)]
    pub cg_per_step: f64,
}

impl AccuracyPoint {
    /// A run's point: (G′, G″, P, wall per cycle) against the reference (G′, G″, P).
    fn new(
        method: &str,
        (delta, phi, dt): (f64, f64, f64),
        (g_storage, g_loss, pressure, wall_per_cycle): (f64, f64, f64, f64),
        (rg1, rg2, rp): (f64, f64, f64),
        cg_per_step: f64,
    ) -> Self {
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        Self {
            method: method.into(),
            delta,
            phi,
            dt,
            g_storage,
            g_loss,
            pressure,
            err_g_storage: rel(g_storage, rg1),
            err_g_loss: rel(g_loss, rg2),
            err_pressure: rel(pressure, rp),
            wall_per_cycle,
            finite: g_storage.is_finite(),
            cg_per_step,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AccuracyResult {
    pub cfg: AccuracyCfg,
    pub reference_dt: f64,
    /// How the elastic reference was made, when not the trapezoid at `reference_dt`.
    #[serde(default)]
    pub reference: String,
    pub points: Vec<AccuracyPoint>,
    pub restitution: Vec<Restitution>,
    /// Hertz (η = 1, v0 = 10) restitution per scheme and Δt, and its converged value.
    #[serde(default)]
    pub hertz_restitution: Vec<Restitution>,
    #[serde(default)]
    pub hertz_reference: f64,
    /// A stuck Hertz pair (v0 = 1) per scheme at Δt = 0.2 and 0.05: the overlap decay.
    #[serde(default)]
    pub creep: Vec<Creep>,
    /// The plastic amplitude: the reference means per (Δ, φ), then every (method, Δt).
    #[serde(default)]
    pub plastic_reference: Vec<PlasticPoint>,
    #[serde(default)]
    pub plastic: Vec<PlasticPoint>,
    pub wall_s: f64,
    /// Commit, versions, CPU and threads of the run (`report::provenance`).
    #[serde(default)]
    pub provenance: String,
    /// LAMMPS' runs left the trace's unused contact count out of the timed loop
    /// (`lammps::STUDY_HOOK`). Absent means yes: every study since the hook (ff9f288)
    /// has it; the one older study kept, docs/accuracy/omega_2e-2, says false.
    #[serde(default = "yes")]
    pub lammps_hook: bool,
}

fn yes() -> bool {
    true
}

/// A FIRE-relaxed packing (k = 1, η = `eta`).
pub fn packing(n: usize, phi: f64, delta: f64, eta: f64, seed: u64) -> Result<Engine, StudyError> {
    Ok(packing_by(n, phi, delta, eta, seed, crate::prep::Relaxer::Fire)?.0)
}

/// A packing relaxed by `how` from the random placement of `seed` (k = 1, η = `eta`;
/// damped relaxation with the scenes' drag 0.01), and the relaxation's report.
pub fn packing_by(
    n: usize,
    phi: f64,
    delta: f64,
    eta: f64,
    seed: u64,
    how: crate::prep::Relaxer,
) -> Result<(Engine, crate::prep::PrepReport), StudyError> {
    let law =
        Normal::from_delta(delta).ok_or_else(|| StudyError::Prep(format!("Delta {delta}")))?;
    let sys = random_system(n, phi, &MIX, seed);
    let mut eng = Engine::new(sys, ForceField::paper(law, 1.0, eta), 0.2);
    let prep = Preparation {
        drag: if matches!(how, crate::prep::Relaxer::Damped) {
            0.01
        } else {
            0.0
        },
        ..Preparation::default()
    };
    let rep =
        relax(&mut eng, how, &prep, 0.2, |_, _| {}).map_err(|e| StudyError::Prep(e.to_string()))?;
    Ok((eng, rep))
}

/// (G′, G″, P of the measured cycle, wall seconds per cycle) of one warm-up + one measured
/// cosine cycle; NaN when the run blows up.
pub fn measure_cycle(
    packed: &Engine,
    m: IntegratorKind,
    dt: f64,
    gamma0: f64,
    omega: f64,
) -> Result<(f64, f64, f64, f64), StudyError> {
    measure_cycles(packed, m, dt, gamma0, omega).map(|(a, b, c, d, _)| (a, b, c, d))
}

/// [`measure_cycle`] and the neighbour-list builds per cycle.
pub fn measure_cycles(
    packed: &Engine,
    m: IntegratorKind,
    dt: f64,
    gamma0: f64,
    omega: f64,
) -> Result<(f64, f64, f64, f64, f64), StudyError> {
    CG_PER_STEP.with(|c| c.set(0.0));
    let mut eng = packed.clone();
    let builds0 = eng.nl.builds;
    let sched = Schedule::new(
        dt,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0,
            omega,
            cycles: 2,
            warmup: 0,
        }],
    );
    let mut st = stepper(m, &mut eng, &sched);
    let mut acc = CycleAccumulator::new(0, &sched.stages[0], dt);
    let mut last = None;
    let t0 = Instant::now();
    for n in 0..sched.total_steps() {
        let o = st.step(&mut eng, &sched, n)?;
        if !o.pair.virial[3].is_finite() || o.pair.max_overlap > 0.5 {
            return Ok((
                f64::NAN,
                f64::NAN,
                f64::NAN,
                t0.elapsed().as_secs_f64() / 2.0,
                f64::NAN,
            ));
        }
        if let Some(c) = acc.push_obs(&o) {
            last = Some(c);
        }
    }
    let wall = t0.elapsed().as_secs_f64() / 2.0;
    if let Stepper::Trapezoid(t) = &st {
        CG_PER_STEP.with(|c| c.set(t.mean_cg_iterations()));
    }
    let builds = (eng.nl.builds - builds0) as f64 / 2.0;
    Ok(match last {
        Some(c) => (c.g_storage, c.g_loss, c.p_mean, wall, builds),
        None => (f64::NAN, f64::NAN, f64::NAN, wall, builds),
    })
}

/// The Δt → 0 reference of the elastic amplitude (the plastic one is always the
/// trapezoidal scheme at its smallest Δt halved).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// An extra trapezoid run at the smallest Δt of the list halved.
    #[default]
    HalfStep,
    /// Richardson extrapolation (order 2, the scheme's order on a persistent contact) of
    /// the trapezoid runs at the two smallest Δt of the list: no extra run, which at
    /// ωτ = 1e-3 saves the most expensive run of each packing.
    Richardson,
}

/// `x1 + (x1 − x2)/((h2/h1)² − 1)`: the order-2 extrapolation to Δt = 0 of `x1` at `h1`
/// and `x2` at `h2 > h1`.
pub fn richardson(x1: f64, h1: f64, x2: f64, h2: f64) -> f64 {
    x1 + (x1 - x2) / ((h2 / h1).powi(2) - 1.0)
}

fn key(kind: &str, m: runs::Method, delta: f64, phi: f64, seed: u64, dt: f64) -> String {
    format!("{kind} {} d{delta} phi{phi} s{seed} dt{dt}", m.name())
}

/// Run the accuracy study; `log` gets one line per run. With `checkpoint`, every finished
/// run is appended to that file and a rerun of the same configuration skips them.
pub fn accuracy(
    cfg: &AccuracyCfg,
    checkpoint: Option<&std::path::Path>,
    log: &mut dyn FnMut(String),
) -> Result<AccuracyResult, StudyError> {
    use runs::{Method, Packing, Task};
    let t0 = Instant::now();
    let smallest = cfg.dts.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut sorted_dts = cfg.dts.clone();
    sorted_dts.sort_by(f64::total_cmp);
    sorted_dts.dedup();
    let reference = if cfg.reference == Reference::Richardson && sorted_dts.len() >= 2 {
        Reference::Richardson
    } else {
        Reference::HalfStep
    };
    let dt_ref = match reference {
        Reference::HalfStep => smallest / 2.0,
        Reference::Richardson => smallest,
    };
    let wanted = |name: &str| cfg.methods.is_empty() || cfg.methods.iter().any(|m| m == name);
    // LAMMPS is looked up before the first run, so that a missing one fails at once.
    let lmp = if cfg.lammps && wanted(LAMMPS) {
        Some(crate::lammps::deck::find_lmp().map_err(|e| StudyError::Lammps(e.to_string()))?)
    } else {
        None
    };
    let work = std::env::temp_dir().join(format!("granshear-study-{}", std::process::id()));
    let or = |v: &Vec<f64>, all: &Vec<f64>| if v.is_empty() { all.clone() } else { v.clone() };
    let plastic_cells: Vec<(f64, f64)> = if cfg.plastic_seeds > 0 {
        or(&cfg.plastic_laws, &cfg.laws)
            .iter()
            .flat_map(|&d| {
                or(&cfg.plastic_phis, &cfg.phis)
                    .into_iter()
                    .map(move |p| (d, p))
            })
            .collect()
    } else {
        Vec::new()
    };
    let plastic_ref_dt = cfg.plastic_ref_dt.unwrap_or(
        cfg.plastic_dts
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
            / 2.0,
    );
    let seeds = cfg.seed..cfg.seed + cfg.plastic_seeds;

    // The packings: (Δ, φ, seed), the elastic ones first; a plastic seed equal to the
    // elastic seed shares its packing.
    let mut specs: Vec<(f64, f64, u64)> = Vec::new();
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            specs.push((delta, phi, cfg.seed));
        }
    }
    for &(delta, phi) in &plastic_cells {
        for seed in seeds.clone() {
            if !specs.contains(&(delta, phi, seed)) {
                specs.push((delta, phi, seed));
            }
        }
    }
    let index = |d: f64, p: f64, s: u64| specs.iter().position(|x| *x == (d, p, s)).unwrap();
    let mut tasks = Vec::new();
    let mut push = |kind: &str, m: Method, (d, p, s): (f64, f64, u64), dt: f64, g0: f64| {
        tasks.push(Task {
            packing: index(d, p, s),
            method: m,
            dt,
            gamma0: g0,
            omega: cfg.omega,
            key: key(kind, m, d, p, s, dt),
        });
    };
    let mut methods: Vec<Method> = METHODS
        .iter()
        .map(|&m| Method::Gran(m))
        .filter(|m| wanted(m.name()))
        .collect();
    if lmp.is_some() {
        methods.push(Method::Lammps);
    }
    let trap = Method::Gran(IntegratorKind::Trapezoid);
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            let cell = (delta, phi, cfg.seed);
            if reference == Reference::HalfStep {
                push("reference", trap, cell, dt_ref, cfg.gamma0);
            }
            for &m in &methods {
                for &dt in &cfg.dts {
                    push("elastic", m, cell, dt, cfg.gamma0);
                }
            }
            if reference == Reference::Richardson && !methods.contains(&trap) {
                for &dt in &sorted_dts[..2] {
                    push("elastic", trap, cell, dt, cfg.gamma0);
                }
            }
        }
    }
    for &(delta, phi) in &plastic_cells {
        for seed in seeds.clone() {
            let cell = (delta, phi, seed);
            push(
                "plastic_reference",
                trap,
                cell,
                plastic_ref_dt,
                cfg.plastic_gamma0,
            );
            for &m in &methods {
                for &dt in &cfg.plastic_dts {
                    push("plastic", m, cell, dt, cfg.plastic_gamma0);
                }
            }
        }
    }
    // The checkpoint belongs to a configuration; the number of jobs does not change results.
    let header = serde_json::to_string(&AccuracyCfg {
        jobs: 1,
        ..cfg.clone()
    })
    .expect("serialisable");
    let done = checkpoint.map_or_else(HashMap::new, |p| runs::load_checkpoint(p, &header));
    let needed: std::collections::HashSet<usize> = tasks
        .iter()
        .filter(|t| !done.contains_key(&t.key))
        .map(|t| t.packing)
        .collect();
    log(format!(
        "{} packings (N = {}), {} needed by runs still to do",
        specs.len(),
        cfg.n,
        needed.len()
    ));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.jobs.max(1))
        .build()
        .map_err(|e| StudyError::Prep(format!("thread pool: {e}")))?;
    let engines: Vec<Option<Engine>> = pool.install(|| {
        use rayon::prelude::*;
        specs
            .par_iter()
            .enumerate()
            .with_max_len(1)
            .map(|(k, &(d, p, s))| {
                if needed.contains(&k) {
                    packing(cfg.n, p, d, 1.0, s).map(Some)
                } else {
                    Ok(None)
                }
            })
            .collect::<Result<Vec<_>, _>>()
    })?;
    let mut packings = Vec::new();
    for (k, e) in engines.into_iter().enumerate() {
        let (d, p, s) = specs[k];
        let lp = match (&lmp, &e) {
            (Some(_), Some(eng)) => {
                let law =
                    Normal::from_delta(d).ok_or_else(|| StudyError::Prep(format!("Delta {d}")))?;
                Some(lammps::LammpsPacking::write(
                    eng,
                    law,
                    1.0,
                    &work.join(format!("d{d}_phi{p}_s{s}")),
                )?)
            }
            _ => None,
        };
        packings.push(Packing { eng: e, lammps: lp });
    }
    let path = checkpoint.map(|p| p.to_path_buf());
    let res = runs::run_tasks(
        &tasks,
        &packings,
        lmp.as_deref(),
        cfg.jobs,
        path.as_ref().map(|p| (p, header.as_str())),
        done,
        log,
    )?;
    if cfg.lammps {
        let _ = std::fs::remove_dir_all(&work);
    }
    let get = |kind: &str, m: Method, cell: (f64, f64, u64), dt: f64| {
        res[&key(kind, m, cell.0, cell.1, cell.2, dt)]
    };

    let mut points = Vec::new();
    let mut reference_note = String::new();
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            let cell = (delta, phi, cfg.seed);
            let (rg1, rg2, rp) = match reference {
                Reference::HalfStep => {
                    let o = get("reference", trap, cell, dt_ref);
                    (o.g_storage, o.g_loss, o.pressure)
                }
                Reference::Richardson => {
                    let (h1, h2) = (sorted_dts[0], sorted_dts[1]);
                    let (a, b) = (
                        get("elastic", trap, cell, h1),
                        get("elastic", trap, cell, h2),
                    );
                    (
                        richardson(a.g_storage, h1, b.g_storage, h2),
                        richardson(a.g_loss, h1, b.g_loss, h2),
                        richardson(a.pressure, h1, b.pressure, h2),
                    )
                }
            };
            log(format!(
                "Delta {delta} phi {phi}: reference G' {rg1:.9e} G'' {rg2:.9e} P {rp:.9e}"
            ));
            for &m in &methods {
                for &dt in &cfg.dts {
                    let o = get("elastic", m, cell, dt);
                    points.push(AccuracyPoint::new(
                        m.name(),
                        (delta, phi, dt),
                        o.tuple(),
                        (rg1, rg2, rp),
                        o.cg_per_step,
                    ));
                }
            }
        }
    }
    if reference == Reference::Richardson {
        reference_note = format!(
            "Richardson extrapolation (order 2) of the trapezoidal scheme at Δt = {} and {}",
            sorted_dts[0], sorted_dts[1]
        );
    }
    let (mut plastic_reference, mut plastic) = (Vec::new(), Vec::new());
    for &(delta, phi) in &plastic_cells {
        let over = |kind: &str, m: Method, dt: f64| -> Vec<(f64, f64, f64, f64)> {
            seeds
                .clone()
                .map(|s| get(kind, m, (delta, phi, s), dt).tuple())
                .collect()
        };
        let r = plastic::summarise(
            "trapezoid",
            (delta, phi, plastic_ref_dt),
            &over("plastic_reference", trap, plastic_ref_dt),
            None,
        );
        for &m in &methods {
            for &dt in &cfg.plastic_dts {
                let p = plastic::summarise(
                    m.name(),
                    (delta, phi, dt),
                    &over("plastic", m, dt),
                    Some(&r),
                );
                log(format!(
                    "  plastic Delta {delta} phi {phi} {} dt {}: G' {:.5e} +- {:.1e} (err {:.2e}, floor {:.2e}), {} seeds",
                    p.method, p.dt, p.g_storage.mean, p.g_storage.se, p.err[0], p.floor[0], p.seeds
                ));
                plastic.push(p);
            }
        }
        plastic_reference.push(r);
    }
    let mut rest = Vec::new();
    let mut hertz = Vec::new();
    let mut creep = Vec::new();
    for m in METHODS {
        for dt in [0.3, 0.25, 0.2, 0.1, 0.05, 0.025] {
            rest.push(two_grain::restitution(m, dt, 40)?);
            hertz.push(two_grain::hertz_restitution(m, dt, 20)?);
        }
        for dt in [0.2, 0.05] {
            creep.push(two_grain::hertz_creep(m, dt, 1.0, 400.0)?);
        }
    }
    let hertz_reference = two_grain::hertz_reference()?;
    log(format!(
        "two grains: Hertz v0 = {} converged e = {hertz_reference:.6}",
        two_grain::HERTZ_V0
    ));
    Ok(AccuracyResult {
        cfg: cfg.clone(),
        reference_dt: dt_ref,
        reference: reference_note,
        points,
        restitution: rest,
        hertz_restitution: hertz,
        hertz_reference,
        creep,
        plastic_reference,
        plastic,
        wall_s: t0.elapsed().as_secs_f64(),
        provenance: report::provenance(),
        lammps_hook: true,
    })
}

/// The stability study's parameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StabilityCfg {
    pub n: usize,
    pub phis: Vec<f64>,
    pub laws: Vec<f64>,
    pub etas: Vec<f64>,
    /// Steps of the at-rest test.
    pub steps: u64,
    pub seed: u64,
    /// The sheared criterion: one cosine cycle at this γ0 and ω through the run pipeline
    /// (its failure checks), G′ and P within `shear_tolerance` of the reference; ω = 0
    /// leaves it out.
    #[serde(default)]
    pub shear_gamma0: f64,
    #[serde(default)]
    pub shear_omega: f64,
    #[serde(default)]
    pub shear_tolerance: f64,
    /// Bisections at a time (each (Δ, φ, η, method) runs on one core at N = 1000); the
    /// results do not depend on it.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub jobs: usize,
}

fn is_one(j: &usize) -> bool {
    *j == 1
}

impl StabilityCfg {
    /// The grid (Δ ∈ {1, 3/2}, φ ∈ {0.64, 0.66, 0.70}, η ∈ {0.1, 1, 10}) with its
    /// 1e5 steps at rest, at N = 256 (2717 s on this machine's two cores): at N = 1000 it
    /// would take 1.5 h or more (measured: 14 of its 54 bisections in 29 min, partly beside
    /// a CI run; the trapezoid's at 5–7 min each), which with the accuracy study's 97 min is
    /// far over the 2 hours.
    pub fn full() -> Self {
        Self {
            n: 256,
            phis: vec![0.64, 0.66, 0.70],
            laws: vec![1.0, 1.5],
            etas: vec![0.1, 1.0, 10.0],
            steps: 100_000,
            seed: 1,
            shear_gamma0: 0.1,
            shear_omega: 1e-2,
            shear_tolerance: 0.05,
            jobs: 2,
        }
    }
    pub fn small() -> Self {
        Self {
            n: 128,
            phis: vec![0.70],
            laws: vec![1.0],
            etas: vec![0.1, 1.0, 10.0],
            steps: 2000,
            seed: 1,
            shear_gamma0: 0.1,
            shear_omega: 0.05,
            shear_tolerance: 0.05,
            jobs: 1,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StabilityPoint {
    pub method: String,
    pub delta: f64,
    pub phi: f64,
    pub eta: f64,
    pub w2_max: f64,
    pub gamma_max: f64,
    /// The bound of the module docs for this scheme.
    pub dt_bound: f64,
    /// Largest stable Δt found (bisection to 2 %), and the smallest unstable one.
    pub dt_stable: f64,
    pub dt_unstable: f64,
    /// The sheared criterion (NaN when not run): largest Δt whose shear run completed
    /// with G′ and P within the tolerance, the smallest that did not, and why it did not.
    #[serde(default = "nan")]
    pub dt_sheared: f64,
    #[serde(default = "nan")]
    pub dt_sheared_fail: f64,
    #[serde(default)]
    pub sheared_fail_reason: String,
    /// The failure flags alone (completes, whatever G′ and P): largest passing, smallest
    /// failing, and why.
    #[serde(default = "nan")]
    pub dt_completes: f64,
    #[serde(default = "nan")]
    pub dt_completes_fail: f64,
    #[serde(default)]
    pub completes_fail_reason: String,
}

fn nan() -> f64 {
    f64::NAN
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StabilityResult {
    pub cfg: StabilityCfg,
    pub points: Vec<StabilityPoint>,
    pub wall_s: f64,
    /// Commit, versions, CPU and threads of the run (`report::provenance`).
    #[serde(default)]
    pub provenance: String,
}

/// Whether `packed` (with its kick) stays at rest under scheme `m` at `dt` for `steps`.
pub fn stays_at_rest(
    packed: &Engine,
    m: IntegratorKind,
    dt: f64,
    steps: u64,
) -> Result<bool, StudyError> {
    let mut eng = packed.clone();
    let ke0 = eng
        .sys
        .mom
        .iter()
        .map(|p| p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        .sum::<f64>();
    let sched = AtRest { dt };
    let mut st = stepper(m, &mut eng, &sched);
    for n in 0..steps {
        let o = st.step(&mut eng, &sched, n)?;
        if !o.kinetic_energy().is_finite() || o.pair.max_overlap > 0.3 {
            return Ok(false);
        }
    }
    let ke = eng
        .sys
        .mom
        .iter()
        .map(|p| p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        .sum::<f64>();
    Ok(ke.is_finite() && ke <= 10.0 * ke0)
}

/// The largest Δt at which the packing stays at rest, bracketed to 2 %: (stable, unstable).
pub fn largest_stable_dt(
    packed: &Engine,
    m: IntegratorKind,
    guess: f64,
    steps: u64,
) -> Result<(f64, f64), StudyError> {
    bisect(guess, |dt| stays_at_rest(packed, m, dt, steps))
}

/// Bracket the largest Δt that passes `ok` to 2 %, from `guess` (×1.25 steps outwards,
/// then bisection): (passing, failing).
pub fn bisect(
    guess: f64,
    mut ok: impl FnMut(f64) -> Result<bool, StudyError>,
) -> Result<(f64, f64), StudyError> {
    let (mut lo, mut hi) = (guess, guess);
    if ok(guess)? {
        loop {
            hi *= 1.25;
            if hi > 20.0 || !ok(hi)? {
                break;
            }
            lo = hi;
        }
    } else {
        loop {
            lo /= 1.25;
            if lo < 1e-4 || ok(lo)? {
                break;
            }
            hi = lo;
        }
    }
    while (hi - lo) / lo > 0.02 {
        let mid = 0.5 * (lo + hi);
        if ok(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok((lo, hi))
}

/// Run the stability study.
pub fn stability(
    cfg: &StabilityCfg,
    log: &mut dyn FnMut(String),
) -> Result<StabilityResult, StudyError> {
    let t0 = Instant::now();
    let jobs = cfg.jobs.max(1);
    let mut specs = Vec::new();
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            for &eta in &cfg.etas {
                specs.push((delta, phi, eta));
            }
        }
    }
    // Each (Δ, φ, η): its packing at rest (kicked), the sheared criterion's reference from
    // the packing before the kick, and its extreme rates. Then every (cell, method)
    // bisection is an independent task; both lists run `jobs` at a time, and the results
    // do not depend on how many (each task starts from its own copy of its packing).
    struct Cell {
        packed: Engine,
        sheared: Option<sheared::Sheared>,
        w2: f64,
        g: f64,
    }
    let make_cell = |&(delta, phi, eta): &(f64, f64, f64)| -> Result<Cell, StudyError> {
        let mut packed = packing(cfg.n, phi, delta, eta, cfg.seed)?;
        let sheared = if cfg.shear_omega > 0.0 {
            Some(sheared::Sheared::new(
                &packed,
                delta,
                eta,
                cfg.shear_gamma0,
                cfg.shear_omega,
                cfg.shear_tolerance,
                &std::env::temp_dir().join(format!(
                    "granshear-sheared-{}-d{delta}-phi{phi}-eta{eta}",
                    std::process::id()
                )),
            )?)
        } else {
            None
        };
        // A small deterministic kick (zero net momentum is not needed: the test only asks
        // whether the kinetic energy grows).
        for (i, p) in packed.sys.mom.iter_mut().enumerate() {
            let t = i as f64;
            *p = [
                1e-4 * (1.3 * t + 0.1).sin(),
                1e-4 * (2.1 * t + 0.7).cos(),
                1e-4 * (0.7 * t + 1.9).sin(),
            ];
        }
        let (w2, g) = crate::modulus::stability::extreme_rates(&packed)?;
        Ok(Cell {
            packed,
            sheared,
            w2,
            g,
        })
    };
    let mut cells: Vec<Option<Cell>> = specs.iter().map(|_| None).collect();
    runs::par_queue(&specs, jobs, make_cell, |k, c| {
        let c = c?;
        let (delta, phi, eta) = specs[k];
        if let Some(sh) = &c.sheared {
            log(format!(
                "Delta {delta} phi {phi} eta {eta}: sheared reference (trapezoid, dt {}) G' {:.6e} P {:.6e}",
                sheared::REFERENCE_DT, sh.reference.0, sh.reference.1
            ));
        }
        cells[k] = Some(c);
        Ok(())
    })?;
    let cells: Vec<Cell> = cells
        .into_iter()
        .map(|c| c.expect("every cell ran"))
        .collect();
    let tasks: Vec<(usize, IntegratorKind)> = (0..specs.len())
        .flat_map(|k| METHODS.map(|m| (k, m)))
        .collect();
    let point = |&(k, m): &(usize, IntegratorKind)| -> Result<StabilityPoint, StudyError> {
        let ((delta, phi, eta), c) = (specs[k], &cells[k]);
        let (w2, g) = (c.w2, c.g);
        let centred = m == IntegratorKind::Trapezoid;
        let bound = crate::modulus::stability::dt_from_rates(w2, if centred { 0.0 } else { g })
            .unwrap_or(f64::NAN);
        let (s, u) = largest_stable_dt(&c.packed, m, bound, cfg.steps)?;
        let none = || (f64::NAN, f64::NAN, String::new());
        let (cs, cu, cwhy) = match &c.sheared {
            Some(sh) => sh.largest(m, s, false)?,
            None => none(),
        };
        let (ss, su, why) = match &c.sheared {
            Some(sh) => sh.largest(m, cs.min(s), true)?,
            None => none(),
        };
        Ok(StabilityPoint {
            method: method_name(m).into(),
            delta,
            phi,
            eta,
            w2_max: w2,
            gamma_max: g,
            dt_bound: bound,
            dt_stable: s,
            dt_unstable: u,
            dt_sheared: ss,
            dt_sheared_fail: su,
            sheared_fail_reason: why,
            dt_completes: cs,
            dt_completes_fail: cu,
            completes_fail_reason: cwhy,
        })
    };
    let mut found: Vec<Option<StabilityPoint>> = tasks.iter().map(|_| None).collect();
    let total = tasks.len();
    let mut n_done = 0;
    runs::par_queue(&tasks, jobs, point, |t, p| {
        let p = p?;
        n_done += 1;
        log(format!(
            "[{n_done}/{total}, {:.0} s] Delta {} phi {} eta {} {}: stable dt {:.4} (unstable {:.4}), bound {:.4} (w2_max {:.3}, gamma_max {:.3})",
            t0.elapsed().as_secs_f64(),
            p.delta, p.phi, p.eta, p.method, p.dt_stable, p.dt_unstable, p.dt_bound, p.w2_max, p.gamma_max
        ));
        if p.dt_sheared.is_finite() {
            log(format!(
                "  sheared (gamma0 {}): completes up to dt {:.4} (fails at {:.4}: {}); within {:.0} % up to {:.4} (fails at {:.4}: {})",
                cfg.shear_gamma0,
                p.dt_completes,
                p.dt_completes_fail,
                p.completes_fail_reason,
                100.0 * cfg.shear_tolerance,
                p.dt_sheared,
                p.dt_sheared_fail,
                p.sheared_fail_reason
            ));
        }
        found[t] = Some(p);
        Ok(())
    })?;
    let points: Vec<StabilityPoint> = found
        .into_iter()
        .map(|p| p.expect("every task ran"))
        .collect();
    Ok(StabilityResult {
        cfg: cfg.clone(),
        points,
        wall_s: t0.elapsed().as_secs_f64(),
        provenance: report::provenance(),
    })
}
