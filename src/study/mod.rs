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
pub mod sheared;
pub mod two_grain;

pub use plastic::PlasticPoint;
pub use two_grain::{Creep, Restitution};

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
}

/// The method name of LAMMPS itself on the charts (granshear's `lammps` integrator is
/// LAMMPS' step order inside granshear).
pub const LAMMPS: &str = "LAMMPS";

impl AccuracyCfg {
    /// The full study (N = 1000, ωτ = 1e-3). Not run here: it has 20× the steps of
    /// the committed ωτ = 2e-2 study (793 s on one thread, plastic runs for one (Δ, φ)),
    /// so about 4.5 hours for its elastic part alone, over the 2-hour budget.
    pub fn full() -> Self {
        Self {
            n: 1000,
            phis: vec![0.66, 0.70],
            laws: vec![1.0, 1.5],
            omega: 1e-3,
            gamma0: 1e-4,
            dts: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.3],
            seed: 1,
            lammps: true,
            plastic_gamma0: 0.1,
            plastic_dts: vec![0.02, 0.05, 0.1, 0.2, 0.25],
            plastic_seeds: 8,
            plastic_laws: Vec::new(),
            plastic_phis: Vec::new(),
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
    pub g_storage: f64,
    pub g_loss: f64,
    pub pressure: f64,
    /// Relative errors against the reference (NaN for a failed run).
    pub err_g_storage: f64,
    pub err_g_loss: f64,
    pub err_pressure: f64,
    /// Wall time of one cycle (s).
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

/// Run the accuracy study; `log` gets one line per run.
pub fn accuracy(
    cfg: &AccuracyCfg,
    log: &mut dyn FnMut(String),
) -> Result<AccuracyResult, StudyError> {
    let t0 = Instant::now();
    let dt_ref = cfg.dts.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let mut points = Vec::new();
    // LAMMPS is looked up before the first run, so that a missing one fails at once.
    let lmp = if cfg.lammps {
        Some(crate::lammps::deck::find_lmp().map_err(|e| StudyError::Lammps(e.to_string()))?)
    } else {
        None
    };
    let work = std::env::temp_dir().join(format!("granshear-study-{}", std::process::id()));
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            let packed = packing(cfg.n, phi, delta, 1.0, cfg.seed)?;
            let (rg1, rg2, rp, _) = measure_cycle(
                &packed,
                IntegratorKind::Trapezoid,
                dt_ref,
                cfg.gamma0,
                cfg.omega,
            )?;
            log(format!(
                "Delta {delta} phi {phi}: reference (trapezoid, dt {dt_ref}) G' {rg1:.6e} G'' {rg2:.6e} P {rp:.6e}"
            ));
            for m in METHODS {
                for &dt in &cfg.dts {
                    CG_PER_STEP.with(|c| c.set(0.0));
                    let run = measure_cycle(&packed, m, dt, cfg.gamma0, cfg.omega)?;
                    let cg = CG_PER_STEP.with(|c| c.get());
                    let pt = AccuracyPoint::new(
                        method_name(m),
                        (delta, phi, dt),
                        run,
                        (rg1, rg2, rp),
                        cg,
                    );
                    let (g1, g2, p, wall) = run;
                    log(format!(
                        "  {} dt {dt}: G' {g1:.6e} ({:.2e}) G'' {g2:.6e} ({:.2e}) P {p:.6e} ({:.2e}), {wall:.3} s/cycle, CG {cg:.1}/step",
                        pt.method, pt.err_g_storage, pt.err_g_loss, pt.err_pressure
                    ));
                    points.push(pt);
                }
            }
            if let Some(lmp) = &lmp {
                let law = Normal::from_delta(delta)
                    .ok_or_else(|| StudyError::Prep(format!("Delta {delta}")))?;
                let lp = lammps::LammpsPacking::write(
                    &packed,
                    law,
                    1.0,
                    &work.join(format!("d{delta}_phi{phi}")),
                )?;
                for &dt in &cfg.dts {
                    let run = lammps::measure_cycle(&lp, lmp, dt, cfg.gamma0, cfg.omega)?;
                    let pt = AccuracyPoint::new(LAMMPS, (delta, phi, dt), run, (rg1, rg2, rp), 0.0);
                    let (g1, g2, p, wall) = run;
                    log(format!(
                        "  {LAMMPS} dt {dt}: G' {g1:.6e} ({:.2e}) G'' {g2:.6e} ({:.2e}) P {p:.6e} ({:.2e}), {wall:.3} s/cycle (loop time)",
                        pt.err_g_storage, pt.err_g_loss, pt.err_pressure
                    ));
                    points.push(pt);
                }
            }
        }
    }
    let (mut plastic_reference, mut plastic) = (Vec::new(), Vec::new());
    if cfg.plastic_seeds > 0 {
        let or = |v: &Vec<f64>, all: &Vec<f64>| if v.is_empty() { all.clone() } else { v.clone() };
        for &delta in &or(&cfg.plastic_laws, &cfg.laws) {
            for &phi in &or(&cfg.plastic_phis, &cfg.phis) {
                let (r, pts) = plastic::plastic(
                    cfg.n,
                    delta,
                    phi,
                    cfg.plastic_gamma0,
                    cfg.omega,
                    &cfg.plastic_dts,
                    cfg.seed..cfg.seed + cfg.plastic_seeds,
                    lmp.as_deref(),
                    &work,
                    log,
                )?;
                for p in &pts {
                    log(format!(
                        "  plastic {} dt {}: G' {:.5e} +- {:.1e} (err {:.2e}, floor {:.2e}), {} seeds",
                        p.method, p.dt, p.g_storage.mean, p.g_storage.se, p.err[0], p.floor[0], p.seeds
                    ));
                }
                plastic_reference.push(r);
                plastic.extend(pts);
            }
        }
    }
    if cfg.lammps {
        let _ = std::fs::remove_dir_all(&work);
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
        points,
        restitution: rest,
        hertz_restitution: hertz,
        hertz_reference,
        creep,
        plastic_reference,
        plastic,
        wall_s: t0.elapsed().as_secs_f64(),
        provenance: report::provenance(),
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
}

impl StabilityCfg {
    /// The grid (Δ ∈ {1, 3/2}, φ ∈ {0.64, 0.66, 0.70}, η ∈ {0.1, 1, 10}) at
    /// N = 1000 and 1e5 steps.
    pub fn full() -> Self {
        Self {
            n: 1000,
            phis: vec![0.64, 0.66, 0.70],
            laws: vec![1.0, 1.5],
            etas: vec![0.1, 1.0, 10.0],
            steps: 100_000,
            seed: 1,
            shear_gamma0: 0.1,
            shear_omega: 1e-2,
            shear_tolerance: 0.05,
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
    let mut points = Vec::new();
    for &delta in &cfg.laws {
        for &phi in &cfg.phis {
            for &eta in &cfg.etas {
                let mut packed = packing(cfg.n, phi, delta, eta, cfg.seed)?;
                // The sheared criterion starts from the packing at rest (before the kick).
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
                if let Some(sh) = &sheared {
                    log(format!(
                        "Delta {delta} phi {phi} eta {eta}: sheared reference (trapezoid, dt {}) G' {:.6e} P {:.6e}",
                        sheared::REFERENCE_DT, sh.reference.0, sh.reference.1
                    ));
                }
                // A small deterministic kick (zero net momentum is not needed: the test
                // only asks whether the kinetic energy grows).
                for (i, p) in packed.sys.mom.iter_mut().enumerate() {
                    let t = i as f64;
                    *p = [
                        1e-4 * (1.3 * t + 0.1).sin(),
                        1e-4 * (2.1 * t + 0.7).cos(),
                        1e-4 * (0.7 * t + 1.9).sin(),
                    ];
                }
                let (w2, g) = crate::modulus::stability::extreme_rates(&packed)?;
                for m in METHODS {
                    let centred = m == IntegratorKind::Trapezoid;
                    let bound =
                        crate::modulus::stability::dt_from_rates(w2, if centred { 0.0 } else { g })
                            .unwrap_or(f64::NAN);
                    let (s, u) = largest_stable_dt(&packed, m, bound, cfg.steps)?;
                    let none = || (f64::NAN, f64::NAN, String::new());
                    let (cs, cu, cwhy) = match &sheared {
                        Some(sh) => sh.largest(m, s, false)?,
                        None => none(),
                    };
                    let (ss, su, why) = match &sheared {
                        Some(sh) => sh.largest(m, cs.min(s), true)?,
                        None => none(),
                    };
                    log(format!(
                        "Delta {delta} phi {phi} eta {eta} {}: stable dt {s:.4} (unstable {u:.4}), bound {bound:.4} (w2_max {w2:.3}, gamma_max {g:.3})",
                        method_name(m)
                    ));
                    if ss.is_finite() {
                        log(format!(
                            "  sheared (gamma0 {}): completes up to dt {cs:.4} (fails at {cu:.4}: {cwhy}); within {:.0} % up to {ss:.4} (fails at {su:.4}: {why})",
                            cfg.shear_gamma0, 100.0 * cfg.shear_tolerance
                        ));
                    }
                    points.push(StabilityPoint {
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
                    });
                }
            }
        }
    }
    Ok(StabilityResult {
        cfg: cfg.clone(),
        points,
        wall_s: t0.elapsed().as_secs_f64(),
        provenance: report::provenance(),
    })
}
