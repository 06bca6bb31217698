//! Normal contact laws between frictionless spheres (paper Eqs. Fel, Fdis).
//!
//! The elastic force is `k δ^Δ` along `n_ij`, with overlap `δ = d_ij − r_ij` and
//! `d_ij = (d_i + d_j)/2`, for Δ = 1 (linear spring, "Hooke") or Δ = 3/2 ("Hertz"). The
//! Hertz law here is exactly `k δ^{3/2}` with no radius factor, as in the paper; LAMMPS'
//! `hertz` carries `√(R_eff δ)`, which the decks remove by choosing `k_n = k/√R_eff`.
//! The dissipative force `−η v_n n_ij` acts on the full relative normal velocity. Both act
//! only while `δ > 0`. The law is written once here and used by MD, FIRE, the Hessian and
//! the tests, so there is one source of truth per formula.

use serde::{Deserialize, Serialize};

/// The two contact laws of the paper, selected by the exponent Δ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactLaw {
    /// Δ = 1.
    Hooke,
    /// Δ = 3/2.
    Hertz,
}

impl ContactLaw {
    /// The law for exponent Δ; only 1 and 3/2 exist.
    pub fn from_delta(delta: f64) -> Option<Self> {
        if delta == 1.0 {
            Some(Self::Hooke)
        } else if delta == 1.5 {
            Some(Self::Hertz)
        } else {
            None
        }
    }

    pub fn delta(self) -> f64 {
        match self {
            Self::Hooke => 1.0,
            Self::Hertz => 1.5,
        }
    }

    /// Elastic force magnitude `k δ^Δ` (Eq. Fel), for δ > 0.
    #[inline(always)]
    pub fn force(self, k: f64, overlap: f64) -> f64 {
        match self {
            Self::Hooke => Hooke::force(k, overlap),
            Self::Hertz => Hertz::force(k, overlap),
        }
    }

    /// Elastic energy `k δ^{1+Δ}/(1+Δ)` whose derivative is the force.
    #[inline]
    pub fn energy(self, k: f64, overlap: f64) -> f64 {
        match self {
            Self::Hooke => Hooke::energy(k, overlap),
            Self::Hertz => Hertz::energy(k, overlap),
        }
    }

    /// Contact stiffness `dF/dδ = k Δ δ^{Δ−1}` (the Hessian's normal term).
    #[inline]
    pub fn stiffness(self, k: f64, overlap: f64) -> f64 {
        match self {
            Self::Hooke => Hooke::stiffness(k, overlap),
            Self::Hertz => Hertz::stiffness(k, overlap),
        }
    }
}

/// A contact law as a type, so that the force kernel is compiled once per law with no
/// branch on the law inside the pair loop.
pub trait Law: Copy + Send + Sync + 'static {
    const LAW: ContactLaw;
    fn force(k: f64, overlap: f64) -> f64;
    fn energy(k: f64, overlap: f64) -> f64;
    fn stiffness(k: f64, overlap: f64) -> f64;
}

#[derive(Debug, Clone, Copy)]
pub struct Hooke;
#[derive(Debug, Clone, Copy)]
pub struct Hertz;

impl Law for Hooke {
    const LAW: ContactLaw = ContactLaw::Hooke;
    #[inline(always)]
    fn force(k: f64, d: f64) -> f64 {
        k * d
    }
    #[inline(always)]
    fn energy(k: f64, d: f64) -> f64 {
        0.5 * k * d * d
    }
    #[inline(always)]
    fn stiffness(k: f64, _d: f64) -> f64 {
        k
    }
}

impl Law for Hertz {
    const LAW: ContactLaw = ContactLaw::Hertz;
    #[inline(always)]
    fn force(k: f64, d: f64) -> f64 {
        k * d * d.sqrt()
    }
    #[inline(always)]
    fn energy(k: f64, d: f64) -> f64 {
        0.4 * k * d * d * d.sqrt()
    }
    #[inline(always)]
    fn stiffness(k: f64, d: f64) -> f64 {
        1.5 * k * d.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_is_minus_energy_derivative_and_stiffness_its_derivative() {
        // Central differences at h = 1e-5 δ: truncation (h/δ)²/6 ≈ 2e-11 relative (Hertz),
        // round-off ε/(h/δ) ≈ 2e-11; measured worst 1.7e-11 (force), 1.5e-11 (stiffness).
        let (mut wf, mut ws) = (0.0f64, 0.0f64);
        for law in [ContactLaw::Hooke, ContactLaw::Hertz] {
            for &d in &[1e-6, 1e-3, 0.05, 0.3] {
                let h = d * 1e-5;
                let fd = (law.energy(1.7, d + h) - law.energy(1.7, d - h)) / (2.0 * h);
                let ef = (fd - law.force(1.7, d)).abs() / law.force(1.7, d);
                let sd = (law.force(1.7, d + h) - law.force(1.7, d - h)) / (2.0 * h);
                let es = (sd - law.stiffness(1.7, d)).abs() / law.stiffness(1.7, d);
                println!("{law:?} delta {d:e}: force {ef:.2e}, stiffness {es:.2e}");
                (wf, ws) = (wf.max(ef), ws.max(es));
            }
        }
        assert!(wf < 2e-9, "force vs -dU/d delta: {wf:e}");
        assert!(ws < 2e-9, "stiffness vs d force/d delta: {ws:e}");
        let h = ContactLaw::Hertz.force(2.0, 0.04);
        assert!((h - 2.0 * 0.04f64.powf(1.5)).abs() < 1e-15 * h);
        assert_eq!(ContactLaw::from_delta(1.5), Some(ContactLaw::Hertz));
        assert_eq!(ContactLaw::from_delta(2.0), None);
    }
}
