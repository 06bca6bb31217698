//! Normal sub-models: the elastic force `F_el(δ)`, its energy and stiffness, and the
//! LAMMPS mapping. One file per model; register it in `contact/mod.rs`.

pub mod hertz;
pub mod hertz_material;
pub mod hooke;

use super::Coeff;

/// The paper's stiffness k (the unit of force per d0^Δ): any finite k > 0.
pub(crate) const K: Coeff = Coeff {
    name: "k",
    min: (0.0, false),
    max: (f64::INFINITY, false),
    default: 1.0,
    doc: "spring constant k of Eq. Fel (k = 1 sets the unit)",
};
