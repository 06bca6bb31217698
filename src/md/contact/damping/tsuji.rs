//! Tsuji et al. (1992) damping `−α(e) √(m_eff F_el/δ) v_n`: LAMMPS `damping tsuji`, whose
//! damping argument is the restitution coefficient e. α(e) is Marshall's (2009, Eq. 53)
//! sixth-order fit, exactly as LAMMPS 22 Jul 2025 uses it (checked to round-off against
//! the pinned LAMMPS by `granshear validate --model hooke/tsuji`). LAMMPS' main branch
//! has since multiplied α by √2 ("effective mass convention, as in Tsuji 1992"); with the
//! effective mass m_eff in the prefactor, the restitution of α(e) without that √2 is not
//! e (tests/models.rs measures it): docs/models.md. `√(F_el/δ)` is the secant stiffness: `√k` for Hooke, `√(k √δ)` for
//! Hertz, so that for Hertz contacts the restitution coefficient does not depend on the
//! impact speed.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct Tsuji;

/// Marshall's α(e), as LAMMPS 22 Jul 2025 (no √2).
pub fn alpha(e: f64) -> f64 {
    1.2728 - 4.2783 * e + 11.087 * e * e - 22.348 * e.powi(3) + 27.467 * e.powi(4)
        - 18.022 * e.powi(5)
        + 4.8218 * e.powi(6)
}

/// `c √(m_eff F_el/δ)`, clamped at 0 as LAMMPS does against round-off.
#[inline(always)]
pub(crate) fn secant_prefactor(c: f64, st: &ContactState) -> f64 {
    c * (st.m_eff * st.f_el / st.overlap).max(0.0).sqrt()
}

impl DampingLaw for Tsuji {
    const INFO: DampingInfo = DampingInfo {
        name: "tsuji",
        coeff: Some(super::E_REST),
        kernel_coeff: |e, _| alpha(e),
        lammps: Some(LammpsDamping {
            style: "tsuji",
            damp: |e| e,
        }),
        doc: "Tsuji damping α(e) √(m_eff F_el/δ) v_n, coefficient = restitution e",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn prefactor(c: f64, st: &ContactState) -> f64 {
        secant_prefactor(c, st)
    }
}
