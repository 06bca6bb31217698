//! Stress and pressure from one force evaluation, written once for every caller (the step
//! loop, the preparation report, the modulus checks and the trace writer).
//!
//! Pressure tensor (Eqs. S:calc and P:calc with V = L³; the paper's 1/L² and kinetic 1/(2m)
//! are slips from 2D): `P_ab = V⁻¹ [Σ_{i<j} r_ij,a f_ij,b + Σ_i p_i,a p_i,b / m]`, with
//! r_ij = r_i − r_j, f_ij the force on i from j and p the peculiar momenta. The shear stress
//! is `S = −P_xy` and the pressure `P = (P_xx + P_yy + P_zz)/3`, as LAMMPS defines `pxy` and
//! `press`. Components are ordered xx, yy, zz, xy, xz, yz throughout.

use crate::md::integrate::StepObs;

/// The two sums behind the pressure tensor and the volume they are divided by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stress {
    /// Contact virial `Σ_{i<j} r_ij,a f_ij,b` (elastic and dissipative parts).
    pub virial: [f64; 6],
    /// Kinetic tensor `Σ_i p_i,a p_i,b / m` of peculiar momenta.
    pub kinetic: [f64; 6],
    pub volume: f64,
}

impl Stress {
    pub fn new(virial: [f64; 6], kinetic: [f64; 6], volume: f64) -> Self {
        Self {
            virial,
            kinetic,
            volume,
        }
    }

    /// Contacts only: a configuration at rest (or a quasistatic state).
    pub fn contacts_only(virial: [f64; 6], volume: f64) -> Self {
        Self::new(virial, [0.0; 6], volume)
    }

    /// The stress of the observables of one step.
    pub fn of(obs: &StepObs) -> Self {
        Self::new(obs.pair.virial, obs.kinetic, obs.volume)
    }

    /// `P_ab`, ordered xx, yy, zz, xy, xz, yz.
    pub fn tensor(&self) -> [f64; 6] {
        let mut p = [0.0; 6];
        for (c, v) in p.iter_mut().enumerate() {
            *v = (self.virial[c] + self.kinetic[c]) / self.volume;
        }
        p
    }

    /// Shear stress `S = −P_xy` (LAMMPS' −pxy).
    pub fn shear(&self) -> f64 {
        -(self.virial[3] + self.kinetic[3]) / self.volume
    }

    /// Pressure `P = tr(P)/3` (LAMMPS' press).
    pub fn pressure(&self) -> f64 {
        let t = self.virial[0]
            + self.virial[1]
            + self.virial[2]
            + self.kinetic[0]
            + self.kinetic[1]
            + self.kinetic[2];
        t / (3.0 * self.volume)
    }
}

/// Kinetic tensor `Σ_i p_i,a p_i,b / m` of the given momenta (xx, yy, zz, xy, xz, yz).
pub fn kinetic_tensor(mom: &[[f64; 3]], mass: f64) -> [f64; 6] {
    let inv_m = 1.0 / mass;
    let mut k = [0.0; 6];
    for p in mom {
        k[0] += p[0] * p[0] * inv_m;
        k[1] += p[1] * p[1] * inv_m;
        k[2] += p[2] * p[2] * inv_m;
        k[3] += p[0] * p[1] * inv_m;
        k[4] += p[0] * p[2] * inv_m;
        k[5] += p[1] * p[2] * inv_m;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shear_and_pressure_are_the_tensor_components() {
        let s = Stress::new(
            [3.0, 6.0, 9.0, -2.0, 0.5, 0.25],
            [1.0, 1.0, 1.0, 0.5, 0.0, 0.0],
            2.0,
        );
        let t = s.tensor();
        assert_eq!(t[3], -0.75);
        assert_eq!(s.shear(), 0.75);
        assert_eq!(s.pressure(), (t[0] + t[1] + t[2]) / 3.0);
        assert_eq!(Stress::contacts_only([3.0; 6], 1.0).pressure(), 3.0);
    }
}
