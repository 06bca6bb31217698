//! The paper's dashpot `−η v_n` (Eq. Fdis): LAMMPS `damping velocity`, damp = η.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct Velocity;

impl DampingLaw for Velocity {
    const INFO: DampingInfo = DampingInfo {
        name: "velocity",
        coeff: Some(super::ETA),
        kernel_coeff: |eta, _| eta,
        lammps: Some(LammpsDamping {
            style: "velocity",
            damp: |eta| eta,
        }),
        doc: "constant dashpot η v_n (the paper's Eq. Fdis)",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn prefactor(c: f64, _st: &ContactState) -> f64 {
        c
    }
}
