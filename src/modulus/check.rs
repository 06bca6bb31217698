//! Independent measurements of the same moduli, for validation: the quasistatic finite
//! difference (affine strain, FIRE relaxation, stress difference) and the MD storage
//! modulus G′ of one oscillation cycle (paper Eq. G:def).

use crate::md::engine::DashpotVelocity;
use crate::md::engine::Engine;
use crate::md::integrate::SllodLeapfrog;
use crate::md::neighbor::NeighborError;
use crate::md::par::on_pool;
use crate::prep::fire::{fire, FireParams};
use crate::shear::cycles::{CycleAccumulator, CycleResult};
use crate::shear::observables::Stress;
use crate::shear::protocol::{Schedule, StageSpec, Waveform};

#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Neighbor(#[from] NeighborError),
    #[error("FIRE did not reach max |F| <= {tol:.1e} within {steps} steps (at {max_force:.3e})")]
    NotRelaxed {
        tol: f64,
        steps: u64,
        max_force: f64,
    },
}

/// Result of a central finite difference about the packing.
#[derive(Debug, Clone, Copy)]
pub struct FdResult {
    /// The modulus (k d0^(Δ−2)).
    pub modulus: f64,
    /// The stress (S or P) at −ε and +ε after relaxation.
    pub stress: [f64; 2],
    pub fire_steps: [u64; 2],
    pub max_force: [f64; 2],
}

/// FIRE time step of the checks (the MD step of the paper, 0.2 τ).
const FIRE_DT: f64 = 0.2;
const FIRE_MAX_STEPS: u64 = 2_000_000;

fn relax(eng: &mut Engine, force_tol: f64) -> Result<(u64, f64), CheckError> {
    let out = on_pool(|| {
        fire(
            eng,
            &FireParams::for_dt(FIRE_DT),
            force_tol,
            1e-14,
            FIRE_MAX_STEPS,
            |_, _| {},
        )
    })?;
    if !out.converged {
        return Err(CheckError::NotRelaxed {
            tol: force_tol,
            steps: out.steps,
            max_force: out.max_force,
        });
    }
    Ok((out.steps, out.max_force))
}

/// The packing strained by simple shear γ (`x += γ y`, image offset += γL) and relaxed
/// with FIRE to `force_tol`: the quasistatic state at strain γ. Its linear-response
/// modulus is the slope dS/dγ at γ, which is what the MD G′ of a cosine cycle measures
/// (the cycle oscillates about the mean strain γ₀, not about 0; docs/modulus.md).
pub fn sheared_relaxed(eng: &Engine, gamma: f64, force_tol: f64) -> Result<Engine, CheckError> {
    let mut sys = eng.sys.clone();
    sys.shear_affinely(gamma);
    sys.zero_momenta();
    let mut e = Engine::new(sys, eng.ff.clone(), eng.nl.skin);
    relax(&mut e, force_tol)?;
    Ok(e)
}

/// Quasistatic shear modulus by central difference: strain the packing affinely by ±ε
/// (`x += ±ε y`, image offset += ±εL), relax each with FIRE to `force_tol`, and return
/// `G = [S(+ε) − S(−ε)]/(2ε)` with S = −P_xy of the contacts.
pub fn quasistatic_shear(eng: &Engine, eps: f64, force_tol: f64) -> Result<FdResult, CheckError> {
    let mut s = [0.0; 2];
    let mut steps = [0; 2];
    let mut fmax = [0.0; 2];
    for (t, sign) in [-1.0, 1.0].into_iter().enumerate() {
        let g = sign * eps;
        let mut sys = eng.sys.clone();
        sys.shear_affinely(g);
        sys.zero_momenta();
        let mut e = Engine::new(sys, eng.ff.clone(), eng.nl.skin);
        (steps[t], fmax[t]) = relax(&mut e, force_tol)?;
        let pair = e.compute_forces(DashpotVelocity::Off);
        s[t] = Stress::contacts_only(pair.virial, e.sys.space.volume()).shear();
    }
    Ok(FdResult {
        modulus: (s[1] - s[0]) / (2.0 * eps),
        stress: s,
        fire_steps: steps,
        max_force: fmax,
    })
}

/// Quasistatic bulk modulus `K = −V dP/dV` by central difference: scale positions and box
/// by (1 ± ε), relax with FIRE, `K = −V₀ [P(+) − P(−)]/[V(+) − V(−)]`.
pub fn quasistatic_bulk(eng: &Engine, eps: f64, force_tol: f64) -> Result<FdResult, CheckError> {
    let v0 = eng.sys.space.volume();
    let mut p = [0.0; 2];
    let mut vol = [0.0; 2];
    let mut steps = [0; 2];
    let mut fmax = [0.0; 2];
    for (t, sign) in [-1.0, 1.0].into_iter().enumerate() {
        let s = 1.0 + sign * eps;
        let mut sys = eng.sys.clone();
        for r in &mut sys.pos {
            for c in r.iter_mut() {
                *c *= s;
            }
        }
        sys.space.l *= s;
        sys.space.offset *= s;
        sys.zero_momenta();
        let mut e = Engine::new(sys, eng.ff.clone(), eng.nl.skin);
        (steps[t], fmax[t]) = relax(&mut e, force_tol)?;
        let pair = e.compute_forces(DashpotVelocity::Off);
        vol[t] = e.sys.space.volume();
        p[t] = Stress::contacts_only(pair.virial, vol[t]).pressure();
    }
    Ok(FdResult {
        modulus: -v0 * (p[1] - p[0]) / (vol[1] - vol[0]),
        stress: p,
        fire_steps: steps,
        max_force: fmax,
    })
}

/// The MD storage and loss moduli of one cosine cycle γ(t) = γ₀(1 − cos ωt) from rest
/// (the paper's protocol, Eq. gammat), integrated by the SLLOD leapfrog with the engine's
/// dashpot, time step `dt`, from the engine's configuration at rest (γ = 0 at its current
/// image offset). The engine itself is left as it was.
pub fn md_one_cycle(
    eng: &Engine,
    gamma0: f64,
    omega: f64,
    dt: f64,
) -> Result<CycleResult, NeighborError> {
    // A fresh engine, so that γ = 0 is the configuration's current image offset.
    let mut e = Engine::new(eng.sys.clone(), eng.ff.clone(), eng.nl.skin);
    e.sys.zero_momenta();
    let sched = Schedule::new(
        dt,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0,
            omega,
            cycles: 1,
            warmup: 0,
        }],
    );
    let mut acc = CycleAccumulator::new(0, &sched.stages[0], dt);
    let mut integ = SllodLeapfrog::new();
    on_pool(|| {
        let mut res = None;
        for n in 0..sched.total_steps() {
            let o = integ.step(&mut e, &sched, n, 0.0)?;
            if let Some(c) = acc.push_obs(&o) {
                res = Some(c);
            }
        }
        Ok(res.expect("one whole cycle"))
    })
}
