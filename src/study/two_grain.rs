//! Two grains head-on: the restitution coefficient e(Δt) of each scheme, and, for Hertz
//! below its separation threshold, the decay of the overlap the dashpot cannot undo.
//!
//! **Hooke** (η = 1, v0 = 0.1): the exact e = exp(−π η/√(4 m_eff k − η²)) = e^(−π) for
//! m_eff = 1/2; each collision's e depends on where in a step the contact begins, so 40
//! onset phases spread over one step give the mean and the band.
//!
//! **Hertz** (force k δ^(3/2) + η δ̇, the paper's Eq. (force) with Δ = 3/2): the damping
//! does not scale with the spring, so a slow collision never separates: the grains stick
//! and the overlap creeps out overdamped, η δ̇ = −k δ^(3/2), i.e.
//! d(δ^(−1/2))/dt = k/(2η) and δ(t) → (2η/(k t))². Above an impact speed of about
//! 4.4 d0/τ (η = 1; the threshold grows as η⁵) the grains do separate; at v0 = 10 the
//! converged e is about 0.059. Such an impact overlaps by about 3 d0, so the Hertz grains
//! here have diameter 10 (in a box of 40): the paper's force does not depend on the
//! diameter, only the geometry must keep the centres from crossing.

use serde::{Deserialize, Serialize};

use super::{method_name, stepper, StudyError};
use crate::md::contact::Normal;
use crate::md::engine::Engine;
use crate::md::forces::ForceField;
use crate::md::integrate::AtRest;
use crate::md::space::LeBox;
use crate::md::system::{MomentumFrame, System};
use crate::run::scene::IntegratorKind;

/// Two grains of diameter `d` approaching head-on at relative speed v0 from `gap` apart.
fn two_grains(law: Normal, d: f64, eta: f64, gap: f64, v0: f64) -> Engine {
    let l = 4.0 * d.max(2.5);
    let c = l / 2.0;
    let sys = System {
        space: LeBox::new(l),
        pos: vec![
            [c - 0.5 * d - gap / 2.0, c, c],
            [c + 0.5 * d + gap / 2.0, c, c],
        ],
        mom: vec![[0.5 * v0, 0.0, 0.0], [-0.5 * v0, 0.0, 0.0]],
        frame: MomentumFrame::Peculiar,
        diam: vec![d, d],
        species: vec![0, 0],
        species_diameters: vec![d],
        mass: 1.0,
    };
    Engine::new(sys, ForceField::paper(law, 1.0, eta), 0.2)
}

/// Two-grain restitution of one scheme at one Δt: the mean and band over onset phases.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Restitution {
    pub method: String,
    pub dt: f64,
    /// Over the phases whose grains separated (NaN if none did).
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    /// Phases whose grains were still touching at the end (Hertz at large Δt: the lagged
    /// dashpot took so much energy that the pair stuck).
    #[serde(default)]
    pub stuck: usize,
}

/// e after one collision (NaN if the grains are still touching after `t_max`).
fn one_collision(
    m: IntegratorKind,
    law: Normal,
    d: f64,
    v0: f64,
    dt: f64,
    gap: f64,
    t_max: f64,
) -> Result<f64, StudyError> {
    let mut eng = two_grains(law, d, 1.0, gap, v0);
    let sched = AtRest { dt };
    let mut st = stepper(m, &mut eng, &sched);
    let mut touched = false;
    let max = ((gap / v0 + t_max) / dt) as u64;
    for n in 0..max {
        let o = st.step(&mut eng, &sched, n)?;
        if o.pair.contacts > 0 {
            touched = true;
        } else if touched {
            return Ok((eng.sys.mom[1][0] - eng.sys.mom[0][0]) / eng.sys.mass / v0);
        }
    }
    Ok(f64::NAN)
}

fn over_phases(
    m: IntegratorKind,
    dt: f64,
    phases: usize,
    v0: f64,
    e: impl Fn(f64) -> Result<f64, StudyError>,
) -> Result<Restitution, StudyError> {
    let mut es = Vec::with_capacity(phases);
    for k in 0..phases {
        es.push(e(0.01 + v0 * dt * (k as f64 + 0.5) / phases as f64)?);
    }
    let sep: Vec<f64> = es.iter().cloned().filter(|e| e.is_finite()).collect();
    let (min, max) = if sep.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (
            sep.iter().cloned().fold(f64::INFINITY, f64::min),
            sep.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    Ok(Restitution {
        method: method_name(m).into(),
        dt,
        mean: sep.iter().sum::<f64>() / sep.len() as f64,
        min,
        max,
        stuck: phases - sep.len(),
    })
}

/// Hooke restitution (η = 1, v0 = 0.1, d = 1) over `phases` onset phases spread over one step.
pub fn restitution(m: IntegratorKind, dt: f64, phases: usize) -> Result<Restitution, StudyError> {
    over_phases(m, dt, phases, 0.1, |gap| {
        one_collision(m, Normal::Hooke, 1.0, 0.1, dt, gap, 20.0)
    })
}

/// The impact speed of the Hertz chart [d0/τ].
pub const HERTZ_V0: f64 = 10.0;

/// Hertz restitution (η = 1, v0 = [`HERTZ_V0`], d = 10) over `phases` onset phases.
pub fn hertz_restitution(
    m: IntegratorKind,
    dt: f64,
    phases: usize,
) -> Result<Restitution, StudyError> {
    over_phases(m, dt, phases, HERTZ_V0, |gap| {
        one_collision(m, Normal::Hertz, 10.0, HERTZ_V0, dt, gap, 40.0)
    })
}

/// The converged Hertz e at v0 = [`HERTZ_V0`]: the trapezoidal scheme (second order in the
/// phase average) at Δt = 1e-3, averaged over 8 phases.
pub fn hertz_reference() -> Result<f64, StudyError> {
    Ok(hertz_restitution(IntegratorKind::Trapezoid, 1e-3, 8)?.mean)
}

/// Overlap decay of a Hertz pair that sticks (v0 below the threshold).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Creep {
    pub method: String,
    pub dt: f64,
    pub v0: f64,
    /// (t, δ) samples, logarithmically spaced in t.
    pub samples: Vec<(f64, f64)>,
    /// Least-squares slope of δ^(−1/2) against t over the last half of the run, and its
    /// ratio to the overdamped k/(2η).
    pub slope: f64,
    pub slope_ratio: f64,
}

/// The stuck Hertz pair (η = 1, d = 1, impact speed `v0` < 4.4) followed for `t_end` τ.
pub fn hertz_creep(m: IntegratorKind, dt: f64, v0: f64, t_end: f64) -> Result<Creep, StudyError> {
    let eta = 1.0;
    let mut eng = two_grains(Normal::Hertz, 1.0, eta, 0.01, v0);
    let sched = AtRest { dt };
    let mut st = stepper(m, &mut eng, &sched);
    let steps = (t_end / dt).round() as u64;
    let mut samples = Vec::new();
    let mut next = 1.0;
    let (mut sx, mut sy, mut sxx, mut sxy, mut cnt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for n in 0..steps {
        let o = st.step(&mut eng, &sched, n)?;
        let d = o.pair.max_overlap;
        if !d.is_finite() {
            break;
        }
        let t = o.t;
        if t >= next && d > 0.0 {
            samples.push((t, d));
            next *= 1.1;
        }
        if t >= 0.5 * t_end && d > 0.0 {
            let y = d.powf(-0.5);
            sx += t;
            sy += y;
            sxx += t * t;
            sxy += t * y;
            cnt += 1.0;
        }
    }
    let slope = (cnt * sxy - sx * sy) / (cnt * sxx - sx * sx);
    Ok(Creep {
        method: method_name(m).into(),
        dt,
        v0,
        samples,
        slope,
        slope_ratio: slope / (1.0 / (2.0 * eta)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// m_eff δ̈ = −k δ^(3/2) − η δ̇ (m_eff = 1/2, k = η = 1) from δ = 0, δ̇ = v0 by RK4 at
    /// h = 1e-5: e = −δ̇/v0 where δ returns to 0.
    fn hertz_e_rk4(v0: f64) -> f64 {
        let f = |d: f64, v: f64| (-(d.max(0.0)).powf(1.5) - v) / 0.5;
        let (mut d, mut v, h) = (0.0f64, v0, 1e-5);
        loop {
            let (k1d, k1v) = (v, f(d, v));
            let (k2d, k2v) = (v + 0.5 * h * k1v, f(d + 0.5 * h * k1d, v + 0.5 * h * k1v));
            let (k3d, k3v) = (v + 0.5 * h * k2v, f(d + 0.5 * h * k2d, v + 0.5 * h * k2v));
            let (k4d, k4v) = (v + h * k3v, f(d + h * k3d, v + h * k3v));
            let dn = d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
            let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            if dn < 0.0 {
                // Linear interpolation of δ̇ to the crossing.
                let s = d / (d - dn);
                return -(v + s * (vn - v)) / v0;
            }
            (d, v) = (dn, vn);
        }
    }

    /// The engine's converged Hertz e at v0 = 10 against an independent RK4 solution of the
    /// pair's ODE: measured |Δe| = 2.5e-6 (engine 0.0594543, ODE 0.0594568).
    #[test]
    fn hertz_reference_matches_the_ode() {
        let ode = hertz_e_rk4(HERTZ_V0);
        let e = hertz_reference().unwrap();
        eprintln!("Hertz e: engine {e:.9}, ODE {ode:.9}");
        assert!((e - ode).abs() < 2.5e-4, "engine {e}, ODE {ode}");
    }

    /// The stuck pair follows the overdamped law d(δ^(−1/2))/dt = k/(2η): measured ratio
    /// 1.0045 (sllod, Δt = 0.1, fit over t = 200 … 400); the 4.5e-3 left is the pair's
    /// inertia, which decays as 1/t, so the bound is 1e-2, not 100× a round-off.
    #[test]
    fn creep_follows_the_overdamped_law() {
        let c = hertz_creep(IntegratorKind::Sllod, 0.1, 1.0, 400.0).unwrap();
        assert!((c.slope_ratio - 1.0).abs() < 1e-2, "{}", c.slope_ratio);
        assert!(c
            .samples
            .windows(2)
            .all(|w| w[1].1 < w[0].1 || w[0].0 < 10.0));
    }
}
