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

pub mod report;

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::md::contact::Normal;
use crate::md::engine::Engine;
use crate::md::forces::ForceField;
use crate::md::integrate::{AtRest, LammpsVerlet, SllodLeapfrog, Stepper, TrapezoidLeapfrog};
use crate::md::space::LeBox;
use crate::md::system::System;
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

fn stepper(m: IntegratorKind) -> Stepper {
    match m {
        IntegratorKind::Sllod => Stepper::Sllod(SllodLeapfrog::new()),
        IntegratorKind::Lammps => Stepper::Lammps(LammpsVerlet::new(true)),
        IntegratorKind::Trapezoid => Stepper::Trapezoid(TrapezoidLeapfrog::new()),
    }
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
}

impl AccuracyCfg {
    /// The full study (N = 1000, ωτ = 1e-3; about 2 hours here).
    pub fn full() -> Self {
        Self {
            n: 1000,
            phis: vec![0.66, 0.70],
            laws: vec![1.0, 1.5],
            omega: 1e-3,
            gamma0: 1e-4,
            dts: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.3],
            seed: 1,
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

/// Two-grain restitution of one scheme at one Δt.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Restitution {
    pub method: String,
    pub dt: f64,
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AccuracyResult {
    pub cfg: AccuracyCfg,
    pub reference_dt: f64,
    pub points: Vec<AccuracyPoint>,
    pub restitution: Vec<Restitution>,
    pub wall_s: f64,
    /// Commit, versions, CPU and threads of the run (`report::provenance`).
    #[serde(default)]
    pub provenance: String,
}

/// A FIRE-relaxed packing (k = 1, η = `eta`).
pub fn packing(n: usize, phi: f64, delta: f64, eta: f64, seed: u64) -> Result<Engine, StudyError> {
    let law =
        Normal::from_delta(delta).ok_or_else(|| StudyError::Prep(format!("Delta {delta}")))?;
    let sys = random_system(n, phi, &MIX, seed);
    let mut eng = Engine::new(sys, ForceField::paper(law, 1.0, eta), 0.2);
    relax(
        &mut eng,
        crate::prep::Relaxer::Fire,
        &Preparation::default(),
        0.2,
        |_, _| {},
    )
    .map_err(|e| StudyError::Prep(e.to_string()))?;
    Ok(eng)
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
    let mut eng = packed.clone();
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
    let mut st = stepper(m);
    if let Stepper::Lammps(_) = st {
        LammpsVerlet::to_lab_frame(&mut eng, &sched);
    }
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
    Ok(match last {
        Some(c) => (c.g_storage, c.g_loss, c.p_mean, wall),
        None => (f64::NAN, f64::NAN, f64::NAN, wall),
    })
}

/// Two grains of diameter 1 approaching head-on at relative speed v0 from `gap` apart.
fn two_grains(eta: f64, gap: f64, v0: f64) -> Engine {
    let sys = System {
        space: LeBox::new(10.0),
        pos: vec![
            [5.0 - 0.5 - gap / 2.0, 5.0, 5.0],
            [5.0 + 0.5 + gap / 2.0, 5.0, 5.0],
        ],
        mom: vec![[0.5 * v0, 0.0, 0.0], [-0.5 * v0, 0.0, 0.0]],
        frame: crate::md::system::MomentumFrame::Peculiar,
        diam: vec![1.0, 1.0],
        species: vec![0, 0],
        species_diameters: vec![1.0],
        mass: 1.0,
    };
    Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, eta), 0.2)
}

/// Hooke restitution (η = 1, v0 = 0.1) over `phases` onset phases spread over one step.
pub fn restitution(m: IntegratorKind, dt: f64, phases: usize) -> Result<Restitution, StudyError> {
    let v0 = 0.1;
    let mut es = Vec::with_capacity(phases);
    for k in 0..phases {
        let gap = 0.01 + v0 * dt * (k as f64 + 0.5) / phases as f64;
        let mut eng = two_grains(1.0, gap, v0);
        let sched = AtRest { dt };
        let mut st = stepper(m);
        if let Stepper::Lammps(_) = st {
            LammpsVerlet::to_lab_frame(&mut eng, &sched);
        }
        let mut touched = false;
        let max = ((gap / v0 + 20.0) / dt) as u64;
        let mut e = f64::NAN;
        for n in 0..max {
            let o = st.step(&mut eng, &sched, n)?;
            if o.pair.contacts > 0 {
                touched = true;
            } else if touched {
                e = (eng.sys.mom[1][0] - eng.sys.mom[0][0]) / eng.sys.mass / v0;
                break;
            }
        }
        es.push(e);
    }
    let mean = es.iter().sum::<f64>() / phases as f64;
    Ok(Restitution {
        method: method_name(m).into(),
        dt,
        mean,
        min: es.iter().cloned().fold(f64::INFINITY, f64::min),
        max: es.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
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
                    let (g1, g2, p, wall) = measure_cycle(&packed, m, dt, cfg.gamma0, cfg.omega)?;
                    let cg = CG_PER_STEP.with(|c| c.get());
                    let rel = |a: f64, b: f64| ((a - b) / b).abs();
                    let pt = AccuracyPoint {
                        method: method_name(m).into(),
                        delta,
                        phi,
                        dt,
                        g_storage: g1,
                        g_loss: g2,
                        pressure: p,
                        err_g_storage: rel(g1, rg1),
                        err_g_loss: rel(g2, rg2),
                        err_pressure: rel(p, rp),
                        wall_per_cycle: wall,
                        finite: g1.is_finite(),
                        cg_per_step: cg,
                    };
                    log(format!(
                        "  {} dt {dt}: G' {g1:.6e} ({:.2e}) G'' {g2:.6e} ({:.2e}) P {p:.6e} ({:.2e}), {wall:.3} s/cycle, CG {cg:.1}/step",
                        pt.method, pt.err_g_storage, pt.err_g_loss, pt.err_pressure
                    ));
                    points.push(pt);
                }
            }
        }
    }
    let mut rest = Vec::new();
    for m in METHODS {
        for dt in [0.3, 0.25, 0.2, 0.1, 0.05, 0.025] {
            rest.push(restitution(m, dt, 40)?);
        }
    }
    Ok(AccuracyResult {
        cfg: cfg.clone(),
        reference_dt: dt_ref,
        points,
        restitution: rest,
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
    let mut st = stepper(m);
    if let Stepper::Lammps(_) = st {
        LammpsVerlet::to_lab_frame(&mut eng, &sched);
    }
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
    let (mut lo, mut hi) = (guess, guess);
    if stays_at_rest(packed, m, guess, steps)? {
        loop {
            hi *= 1.25;
            if hi > 20.0 || !stays_at_rest(packed, m, hi, steps)? {
                break;
            }
            lo = hi;
        }
    } else {
        loop {
            lo /= 1.25;
            if lo < 1e-4 || stays_at_rest(packed, m, lo, steps)? {
                break;
            }
            hi = lo;
        }
    }
    while (hi - lo) / lo > 0.02 {
        let mid = 0.5 * (lo + hi);
        if stays_at_rest(packed, m, mid, steps)? {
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
                    log(format!(
                        "Delta {delta} phi {phi} eta {eta} {}: stable dt {s:.4} (unstable {u:.4}), bound {bound:.4} (w2_max {w2:.3}, gamma_max {g:.3})",
                        method_name(m)
                    ));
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
