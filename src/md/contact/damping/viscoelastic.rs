//! `−η m_eff a v_n` with the contact radius `a = √(R_eff δ)`: LAMMPS `damping
//! viscoelastic` (its default), damp = η.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct Viscoelastic;

impl DampingLaw for Viscoelastic {
    const INFO: DampingInfo = DampingInfo {
        name: "viscoelastic",
        coeff: Some(super::ETA),
        kernel_coeff: |eta, _| eta,
        lammps: Some(LammpsDamping {
            style: "viscoelastic",
            damp: |eta| eta,
        }),
        doc: "dashpot η m_eff √(R_eff δ) v_n",
    };
    const USES_RADIUS: bool = true;
    #[inline(always)]
    fn prefactor(c: f64, st: &ContactState) -> f64 {
        c * st.m_eff * st.radius
    }
}
