//! Damping that gives a prescribed restitution coefficient e: LAMMPS `damping
//! coeff_restitution` (the Tsuji form `−c √(m_eff F_el/δ) v_n` with c from e in closed
//! form). For a linear spring (Δ = 1) `c = 2(−ln e)/√(π² + ln² e)`, i.e. the dashpot
//! `η = 2√(m_eff k)(−ln e)/√(π² + ln² e)` of the damped oscillator, which restores
//! exactly e; for any other normal model LAMMPS uses its Hertz constant
//! `c = √(3/2)·2√(5/6)(−ln e)/√(π² + ln² e)` (approximate for Hertz). LAMMPS picks the
//! branch by the normal style name `hooke`; here by Δ = 1, the same models.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping, NormalInfo};

#[derive(Debug, Clone, Copy)]
pub struct CoeffRestitution;

/// The constant c for restitution e and the given normal sub-model.
pub fn constant(e: f64, normal: &NormalInfo) -> f64 {
    let l = e.ln();
    let s = (std::f64::consts::PI.powi(2) + l * l).sqrt();
    if normal.delta == 1.0 {
        -2.0 * l / s
    } else {
        -(1.5f64).sqrt() * 2.0 * (5.0f64 / 6.0).sqrt() * l / s
    }
}

impl DampingLaw for CoeffRestitution {
    const INFO: DampingInfo = DampingInfo {
        name: "coeff_restitution",
        coeff: Some(super::E_REST),
        kernel_coeff: constant,
        lammps: Some(LammpsDamping {
            style: "coeff_restitution",
            damp: |e| e,
        }),
        doc: "damping set by the restitution coefficient e (exact for Hooke)",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn prefactor(c: f64, st: &ContactState) -> f64 {
        super::tsuji::secant_prefactor(c, st)
    }
}
