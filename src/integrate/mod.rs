//! Time stepping. Two integrators share the engine and the force kernel and differ only
//! in the velocity they hand to the dashpot and in how momenta are updated:
//!
//! - [`SllodLeapfrog`] (`sllod.rs`): granshear's own SLLOD leapfrog (Eqs. SLLOD:1–2) on
//!   peculiar momenta, the default;
//! - [`LammpsVerlet`] (`lammps.rs`): LAMMPS' velocity Verlet with `fix deform … remap v` and
//!   the SLLOD body force of `fix addforce`, step for step in LAMMPS' own order, on lab-frame
//!   momenta, so that a trajectory can be compared with LAMMPS to round-off.

mod lammps;
mod sllod;

pub use lammps::LammpsVerlet;
pub use sllod::SllodLeapfrog;

use crate::engine::Engine;
use crate::forces::PairSums;
use crate::neighbor::NeighborError;
use crate::protocol::Schedule;

/// Everything observed at one force-evaluation time t_n.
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
    /// Pressure tensor `P_ab = V⁻¹ [Σ_{i<j} r_ij,a f_ij,b + Σ_i p_a p_b / m]`.
    pub fn pressure_tensor(&self) -> [f64; 6] {
        let mut p = [0.0; 6];
        for (c, v) in p.iter_mut().enumerate() {
            *v = (self.pair.virial[c] + self.kinetic[c]) / self.volume;
        }
        p
    }
    /// Shear stress S = −P_xy (Eq. S:calc with V = L³; LAMMPS' −pxy).
    pub fn shear_stress(&self) -> f64 {
        -(self.pair.virial[3] + self.kinetic[3]) / self.volume
    }
    /// Pressure P = tr(P)/3 (Eq. P:calc with V = L³; LAMMPS' press).
    pub fn pressure(&self) -> f64 {
        let t = self.pair.virial[0]
            + self.pair.virial[1]
            + self.pair.virial[2]
            + self.kinetic[0]
            + self.kinetic[1]
            + self.kinetic[2];
        t / (3.0 * self.volume)
    }
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * (self.kinetic[0] + self.kinetic[1] + self.kinetic[2])
    }
    /// Mean contact number counting every touching pair, `2 N_c / N`.
    pub fn z_all(&self) -> f64 {
        2.0 * self.pair.contacts as f64 / self.n as f64
    }
}

/// The integrator a run uses (scene key `integrator`).
#[derive(Debug, Clone)]
pub enum Stepper {
    Sllod(SllodLeapfrog),
    Lammps(LammpsVerlet),
}

impl Stepper {
    /// Observables at t_n; afterwards the engine is ready for step n + 1.
    pub fn step(
        &mut self,
        eng: &mut Engine,
        sched: &Schedule,
        n: u64,
    ) -> Result<StepObs, NeighborError> {
        match self {
            Self::Sllod(s) => s.step(eng, sched, n, 0.0),
            Self::Lammps(s) => s.step(eng, sched, n),
        }
    }

    /// The time step the engine's state describes after `step(n)`: the leapfrog has
    /// drifted to n + 1, LAMMPS' Verlet ends at n.
    pub fn state_step(&self, n: u64) -> u64 {
        match self {
            Self::Sllod(_) => n + 1,
            Self::Lammps(_) => n,
        }
    }

    /// Lab-frame velocities of the engine's current state after `done` steps.
    pub fn lab_velocities(&self, eng: &Engine, sched: &Schedule, done: u64) -> Vec<[f64; 3]> {
        let inv_m = 1.0 / eng.sys.mass;
        match self {
            Self::Sllod(_) => {
                // Peculiar momenta at the half step after the last drift: add γ̇_{n+1/2} y.
                let rate = if done > 0 {
                    (sched.strain(done as f64) - sched.strain(done as f64 - 1.0)) / sched.dt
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
            Self::Lammps(_) => eng
                .sys
                .mom
                .iter()
                .map(|p| [p[0] * inv_m, p[1] * inv_m, p[2] * inv_m])
                .collect(),
        }
    }
}
