//! No damping (elastic contacts): LAMMPS `damping none` (its damping argument is unused;
//! the deck writes 0).

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct NoDamping;

impl DampingLaw for NoDamping {
    const INFO: DampingInfo = DampingInfo {
        name: "none",
        coeff: None,
        kernel_coeff: |_, _| 0.0,
        lammps: Some(LammpsDamping {
            style: "none",
            damp: |_| 0.0,
        }),
        doc: "no dissipation",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn prefactor(_c: f64, _st: &ContactState) -> f64 {
        0.0
    }
}
