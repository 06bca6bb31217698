//! Hertz with material constants, LAMMPS' `hertz/material E damp ν`:
//! `F_el = (4/3) E_eff a δ`, `a = √(R_eff δ)`, `E_eff = 1/((1−ν²)/E + (1−ν²)/E)
//! = E/(2(1−ν²))` for a type pair given its own E and ν (LAMMPS' `mix_stiffnessE(E, E, ν,
//! ν)`; LAMMPS mixes per-type values only when a pair has no `pair_coeff` of its own,
//! which the deck never relies on). Unlike the paper's Hertz it carries the radius
//! factor, so polydisperse pairs differ in stiffness at equal δ. The exponent is Δ = 3/2,
//! so the reduced unit of stress is still k d0^(Δ−2) with k ≡ (4/3) E_eff √(d0/2)
//! numerically equal to 1 only if the user chooses E so.

use crate::md::contact::{Coeff, LammpsNormal, NormalInfo, NormalLaw};

#[derive(Debug, Clone, Copy)]
pub struct HertzMaterial;

const E: Coeff = Coeff {
    name: "E",
    min: (0.0, false),
    max: (f64::INFINITY, false),
    default: 1.0,
    doc: "Young's modulus E",
};
const NU: Coeff = Coeff {
    name: "nu",
    min: (-1.0, false),
    max: (0.5, true),
    default: 0.0,
    doc: "Poisson's ratio ν",
};

/// `(4/3) E_eff` with `E_eff = E/(2(1 − ν²))`.
fn kn(c: &[f64]) -> f64 {
    let (e, nu) = (c[0], c[1]);
    4.0 / 3.0 / (2.0 * (1.0 - nu * nu) / e)
}

impl NormalLaw for HertzMaterial {
    const INFO: NormalInfo = NormalInfo {
        name: "hertz/material",
        delta: 1.5,
        coeffs: &[E, NU],
        kernel_coeff: kn,
        lammps: Some(LammpsNormal {
            style: "hertz/material",
            deck_law: "hertz",
            args: |c, _, _, damp| vec![c[0], damp, c[1]],
        }),
        doc: "Hertz with Young's modulus and Poisson ratio, (4/3) E_eff √(R_eff δ) δ (LAMMPS hertz/material)",
    };
    const USES_RADIUS: bool = true;
    #[inline(always)]
    fn force(kn: f64, d: f64, r: f64) -> f64 {
        kn * (r * d).sqrt() * d
    }
    #[inline(always)]
    fn energy(kn: f64, d: f64, r: f64) -> f64 {
        0.4 * kn * (r * d).sqrt() * d * d
    }
    #[inline(always)]
    fn stiffness(kn: f64, d: f64, r: f64) -> f64 {
        1.5 * kn * (r * d).sqrt()
    }
}
