//! Time stepping. Two integrators share the engine and the force kernel and differ only
//! in the velocity they hand to the dashpot and in how momenta are updated:
//!
//! - [`SllodLeapfrog`] (`sllod.rs`): granshear's own SLLOD leapfrog (Eqs. SLLOD:1–2) on
//!   peculiar momenta, the default;
//! - [`LammpsVerlet`] (`lammps.rs`): LAMMPS' velocity Verlet with `fix deform … remap v` and
//!   the SLLOD body force of `fix addforce`, step for step in LAMMPS' own order, on lab-frame
//!   momenta, so that a trajectory can be compared with LAMMPS to round-off;
//! - [`TrapezoidLeapfrog`] (`trapezoid.rs`): the SLLOD leapfrog with a time-centred
//!   dashpot, one sparse SPD solve per step (second order in the damping, stable for
//!   `ωΔt < 2` whatever the damping rate).

mod lammps;
mod sllod;
mod trapezoid;

pub use lammps::LammpsVerlet;
pub use sllod::SllodLeapfrog;
pub use trapezoid::TrapezoidLeapfrog;

use crate::md::engine::Engine;
use crate::md::forces::PairSums;
use crate::md::neighbor::NeighborError;
use crate::md::system::MomentumFrame;

/// The imposed strain as the integrators see it: γ at a (fractional) step index with its
/// first two time derivatives, `[γ, γ̇, γ̈]`. The shear protocols implement it
/// (`shear::protocol::Schedule`); [`AtRest`] is the unsheared box of a relaxation. Keeping
/// it a trait lets the MD core step any strain path without knowing about scenes.
pub trait StrainPath {
    fn dt(&self) -> f64;
    fn eval(&self, step: f64) -> [f64; 3];
    fn strain(&self, step: f64) -> f64 {
        self.eval(step)[0]
    }
    fn rate(&self, step: f64) -> f64 {
        self.eval(step)[1]
    }
}

/// Add the tensor `a ⊗ b` to the first six entries of `k` in the order of
/// [`StepObs::kinetic`] and `PairSums::virial` (xx, yy, zz, xy, xz, yz), each entry one
/// product and one add, as the integrators' chunk sums have always formed them (same bits).
#[inline(always)]
fn add_outer<const N: usize>(k: &mut [f64; N], a: &[f64; 3], b: &[f64; 3]) {
    const { assert!(N >= 6) };
    k[0] += a[0] * b[0];
    k[1] += a[1] * b[1];
    k[2] += a[2] * b[2];
    k[3] += a[0] * b[1];
    k[4] += a[0] * b[2];
    k[5] += a[1] * b[2];
}

/// No strain at all (relaxation in a fixed box).
#[derive(Debug, Clone, Copy)]
pub struct AtRest {
    pub dt: f64,
}

impl StrainPath for AtRest {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn eval(&self, _step: f64) -> [f64; 3] {
        [0.0; 3]
    }
}

/// Everything observed at one force-evaluation time t_n (raw sums; the stress formulas
/// are in `shear::observables`).
#[derive(Debug, Clone, Copy, Default)]
pub struct StepObs {
    pub step: u64,
    pub t: f64,
    pub gamma: f64,
    pub gamma_dot: f64,
    pub pair: PairSums,
    /// Kinetic tensor `Σ p_a p_b / m` of peculiar momenta at t_n (xx, yy, zz, xy, xz, yz).
    pub kinetic: [f64; 6],
    pub volume: f64,
    pub n: usize,
}

impl StepObs {
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * (self.kinetic[0] + self.kinetic[1] + self.kinetic[2])
    }
    /// Mean contact number counting every touching pair, `2 N_c / N`.
    pub fn z_all(&self) -> f64 {
        2.0 * self.pair.contacts as f64 / self.n as f64
    }
}

/// The integrator a run uses (scene key `integrator`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum Stepper {
    Sllod(SllodLeapfrog),
    Lammps(LammpsVerlet),
    Trapezoid(TrapezoidLeapfrog),
}

impl Stepper {
    /// Observables at t_n; afterwards the engine is ready for step n + 1.
    pub fn step(
        &mut self,
        eng: &mut Engine,
        sched: &impl StrainPath,
        n: u64,
    ) -> Result<StepObs, NeighborError> {
        // Each integrator reads the momenta in its own frame (checked once per step).
        let want = match self {
            Self::Lammps(_) => MomentumFrame::Lab,
            _ => MomentumFrame::Peculiar,
        };
        assert_eq!(
            eng.sys.frame, want,
            "momenta in the wrong frame for this integrator"
        );
        match self {
            Self::Sllod(s) => s.step(eng, sched, n, 0.0),
            Self::Lammps(s) => s.step(eng, sched, n),
            Self::Trapezoid(s) => s.step(eng, sched, n),
        }
    }

    /// The time step the engine's state describes after `step(n)`: the leapfrog has
    /// drifted to n + 1, LAMMPS' Verlet ends at n.
    pub fn state_step(&self, n: u64) -> u64 {
        match self {
            Self::Sllod(_) | Self::Trapezoid(_) => n + 1,
            Self::Lammps(_) => n,
        }
    }

    /// Lab-frame velocities of the engine's current state after `done` steps.
    pub fn lab_velocities(
        &self,
        eng: &Engine,
        sched: &impl StrainPath,
        done: u64,
    ) -> Vec<[f64; 3]> {
        let inv_m = 1.0 / eng.sys.mass;
        match eng.sys.frame {
            MomentumFrame::Peculiar => {
                // Peculiar momenta at the half step after the last drift: add γ̇_{n+1/2} y.
                let rate = if done > 0 {
                    (sched.strain(done as f64) - sched.strain(done as f64 - 1.0)) / sched.dt()
                } else {
                    sched.rate(0.0)
                };
                eng.sys
                    .mom
                    .iter()
                    .zip(&eng.sys.pos)
                    .map(|(p, r)| [p[0] * inv_m + rate * r[1], p[1] * inv_m, p[2] * inv_m])
                    .collect()
            }
            MomentumFrame::Lab => eng
                .sys
                .mom
                .iter()
                .map(|p| [p[0] * inv_m, p[1] * inv_m, p[2] * inv_m])
                .collect(),
        }
    }
}
