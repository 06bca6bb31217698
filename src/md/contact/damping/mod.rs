//! Damping sub-models: the prefactor of `−prefactor · v_n` (Eq. Fdis generalised), and
//! the LAMMPS mapping. One file per model; register it in `contact/mod.rs`.

pub mod coeff_restitution;
pub mod mass_velocity;
pub mod none;
pub mod tsuji;
pub mod velocity;
pub mod viscoelastic;

use super::Coeff;

/// A viscous coefficient η ≥ 0.
pub(crate) const ETA: Coeff = Coeff {
    name: "eta",
    min: (0.0, true),
    max: (f64::INFINITY, false),
    default: 1.0,
    doc: "damping coefficient η",
};

/// A restitution coefficient e ∈ (0, 1] (LAMMPS reads the damping argument as e for
/// `tsuji` and `coeff_restitution`).
pub(crate) const E_REST: Coeff = Coeff {
    name: "e",
    min: (0.0, false),
    max: (1.0, true),
    default: 0.9,
    doc: "coefficient of restitution e",
};
