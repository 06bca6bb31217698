//! Linear spring `F_el = k δ` (paper Eq. Fel with Δ = 1); LAMMPS `hooke k_n` with k_n = k.

use crate::md::contact::{LammpsNormal, NormalInfo, NormalLaw};

#[derive(Debug, Clone, Copy)]
pub struct Hooke;

impl NormalLaw for Hooke {
    const INFO: NormalInfo = NormalInfo {
        name: "hooke",
        delta: 1.0,
        coeffs: &[super::K],
        kernel_coeff: |c| c[0],
        lammps: Some(LammpsNormal {
            style: "hooke",
            deck_law: "hooke",
            args: |c, _, _, damp| vec![c[0], damp],
        }),
        doc: "linear spring k δ (Eq. Fel, Δ = 1)",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn force(k: f64, d: f64, _r: f64) -> f64 {
        k * d
    }
    #[inline(always)]
    fn energy(k: f64, d: f64, _r: f64) -> f64 {
        0.5 * k * d * d
    }
    #[inline(always)]
    fn stiffness(k: f64, _d: f64, _r: f64) -> f64 {
        k
    }
}
