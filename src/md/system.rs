//! The state of the grains, as flat per-quantity arrays.
//!
//! Positions and peculiar momenta are stored as `[f64; 3]` per grain (one array per
//! quantity, components of one grain adjacent): the force kernel gathers neighbours by
//! index, and one cache line then brings all three coordinates of a neighbour.

use crate::md::space::LeBox;

/// The frame the momenta of a [`System`] are measured in. The SLLOD integrators hold
/// peculiar momenta `p = m (v − γ̇ y e_x)`; LAMMPS' order holds lab momenta `m v`. The
/// frame travels with the momenta so that nothing reads them in the wrong one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum MomentumFrame {
    /// Peculiar momenta (Eq. SLLOD:1): the streaming velocity is not included.
    #[default]
    Peculiar,
    /// Lab-frame momenta: the streaming velocity is included.
    Lab,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct System {
    /// Box and Lees–Edwards offset.
    pub space: LeBox,
    /// Positions (lab frame). Between neighbour-list builds they are not wrapped.
    pub pos: Vec<[f64; 3]>,
    /// Momenta in the frame `frame` names: peculiar `p_i = m (v_i − γ̇ y_i e_x)`
    /// (Eq. SLLOD:1) for the SLLOD integrators, lab-frame under LAMMPS' order.
    pub mom: Vec<[f64; 3]>,
    /// The frame of `mom`.
    pub frame: MomentumFrame,
    /// Diameters.
    pub diam: Vec<f64>,
    /// Species index of each grain (0-based; LAMMPS type = index + 1).
    pub species: Vec<u32>,
    /// Diameter of each species.
    pub species_diameters: Vec<f64>,
    /// Mass of every grain (the paper's grains all have mass m).
    pub mass: f64,
}

impl System {
    pub fn n(&self) -> usize {
        self.pos.len()
    }

    /// Volume fraction `Σ (π/6) d³ / L³`.
    pub fn phi(&self) -> f64 {
        let vs: f64 = self
            .diam
            .iter()
            .map(|d| std::f64::consts::PI / 6.0 * d * d * d)
            .sum();
        vs / self.space.volume()
    }

    pub fn max_diameter(&self) -> f64 {
        self.diam.iter().copied().fold(0.0, f64::max)
    }

    /// Total momentum.
    pub fn total_momentum(&self) -> [f64; 3] {
        let mut s = [0.0; 3];
        for p in &self.mom {
            for c in 0..3 {
                s[c] += p[c];
            }
        }
        s
    }

    /// Largest kinetic energy of any grain, `max p²/2m`.
    pub fn max_grain_ke(&self) -> f64 {
        let inv2m = 0.5 / self.mass;
        self.mom
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) * inv2m)
            .fold(0.0, f64::max)
    }

    /// Shear the configuration affinely by strain γ: `x += γ y` for every grain and the
    /// Lees–Edwards offset `+= γ L`, so that every image moves with the same affine field.
    /// The one place the affine shear is written (the integrators integrate the streaming
    /// velocity step by step instead).
    pub fn shear_affinely(&mut self, gamma: f64) {
        for r in &mut self.pos {
            r[0] += gamma * r[1];
        }
        self.space.offset += gamma * self.space.l;
    }

    pub fn zero_momenta(&mut self) {
        for p in &mut self.mom {
            *p = [0.0; 3];
        }
    }
}
