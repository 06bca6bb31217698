//! No damping (elastic contacts). LAMMPS 22 Jul 2025 has no `damping none` (its main
//! branch does; 22 Jul 2025 stops with "Must specify damping granular model"), so the
//! deck writes the exact equivalent `damping velocity` with damp = 0.

use crate::md::contact::{ContactState, DampingInfo, DampingLaw, LammpsDamping};

#[derive(Debug, Clone, Copy)]
pub struct NoDamping;

impl DampingLaw for NoDamping {
    const INFO: DampingInfo = DampingInfo {
        name: "none",
        coeff: None,
        kernel_coeff: |_, _| 0.0,
        lammps: Some(LammpsDamping {
            style: "velocity",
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
