//! `−η m_eff v_n`: LAMMPS `damping mass_velocity`, damp = η. With equal masses m this is
//! the paper's dashpot with η_paper = η m/2.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct MassVelocity;

impl DampingLaw for MassVelocity {
    const INFO: DampingInfo = DampingInfo {
        name: "mass_velocity",
        coeff: Some(super::ETA),
        kernel_coeff: |eta, _| eta,
        lammps: Some(LammpsDamping {
            style: "mass_velocity",
            damp: |eta| eta,
        }),
        doc: "dashpot η m_eff v_n",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn prefactor(c: f64, st: &ContactState) -> f64 {
        c * st.m_eff
    }
}
