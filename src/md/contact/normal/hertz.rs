//! The paper's Hertz law `F_el = k δ^{3/2}` (Eq. Fel with Δ = 3/2), with no radius factor.
//!
//! LAMMPS' `hertz k_n` is `k_n a δ = k_n √(R_eff) δ^{3/2}` with `a = √(R_eff δ)`: the deck
//! writes `k_n = k/√R_IJ` per type pair, so that LAMMPS computes exactly `k δ^{3/2}`.

use crate::md::contact::{LammpsNormal, NormalInfo, NormalLaw};

#[derive(Debug, Clone, Copy)]
pub struct Hertz;

impl NormalLaw for Hertz {
    const INFO: NormalInfo = NormalInfo {
        name: "hertz",
        delta: 1.5,
        coeffs: &[super::K],
        kernel_coeff: |c| c[0],
        lammps: Some(LammpsNormal {
            style: "hertz",
            deck_law: "hertz",
            args: |c, ri, rj, damp| vec![c[0] / (ri * rj / (ri + rj)).sqrt(), damp],
        }),
        doc: "the paper's Hertz law k δ^{3/2}, no radius factor (Eq. Fel, Δ = 3/2)",
    };
    const USES_RADIUS: bool = false;
    #[inline(always)]
    fn force(k: f64, d: f64, _r: f64) -> f64 {
        k * d * d.sqrt()
    }
    #[inline(always)]
    fn energy(k: f64, d: f64, _r: f64) -> f64 {
        0.4 * k * d * d * d.sqrt()
    }
    #[inline(always)]
    fn stiffness(k: f64, d: f64, _r: f64) -> f64 {
        1.5 * k * d.sqrt()
    }
}
