//! The largest stable time step of a packing, estimated before a run.
//!
//! Near a configuration the equations of motion linearise to `M ẍ = −H x − C ẋ`, with H
//! the contact Hessian (`hessian`) and C the dashpot matrix `Σ_c η (e_i − e_j)(e_i − e_j)ᵀ ⊗
//! n nᵀ`. A mode of frequency ω_m and damping rate γ_m (`ẍ + γ_m ẋ + ω_m² x = 0`) stepped
//! by the explicit integrators, whose dashpot sees the half-step-old velocity, is stable iff
//! `γ_m Δt < 2` and `ω_m² Δt² + 2 γ_m Δt < 4` (`docs/physics.md`). With the largest
//! eigenvalues `ω²_max = λ_max(H)/m` and `γ_max = λ_max(C)/m` taken together (a bound: the
//! two maxima need not belong to one mode) the estimate is
//!
//! `Δt_s = min( 2/γ_max, (√(γ_max² + 4ω²_max) − γ_max)/ω²_max )`.
//!
//! The dashpot prefactor of each contact comes from the scene's damping sub-model
//! (`md::contact`), evaluated on the contact's state, so the estimate holds for every
//! registered model.
//!
//! Both maxima come from power iteration (Rayleigh quotients, which approach λ_max from
//! below, so the estimate errs on the large side by the iteration's residual: 200
//! iterations from a fixed start vector).

use crate::md::engine::Engine;
use crate::md::neighbor::NeighborError;

use super::hessian::contacts;
use crate::md::contact::ContactState;

const ITERATIONS: usize = 200;

/// `Δt_s` of the module docs for the engine's configuration, or None without contacts.
pub fn stable_dt(eng: &Engine) -> Result<Option<f64>, NeighborError> {
    let (w2, g) = extreme_rates(eng)?;
    Ok(dt_from_rates(w2, g))
}

/// `Δt_s` for an integrator: `centred` (the trapezoidal dashpot, `integrate::trapezoid`)
/// is stable for `ω²Δt² < 4` whatever the damping, the lagged explicit ones as above.
pub fn stable_dt_for(eng: &Engine, centred: bool) -> Result<Option<f64>, NeighborError> {
    let (w2, g) = extreme_rates(eng)?;
    Ok(if centred {
        dt_from_rates(w2, 0.0)
    } else {
        dt_from_rates(w2, g)
    })
}

/// `Δt_s` from ω²_max and γ_max.
pub fn dt_from_rates(w2: f64, g: f64) -> Option<f64> {
    if w2 <= 0.0 {
        return None;
    }
    let dt_osc = ((g * g + 4.0 * w2).sqrt() - g) / w2;
    Some(if g > 0.0 { dt_osc.min(2.0 / g) } else { dt_osc })
}

/// (ω²_max, γ_max) of the engine's configuration by power iteration.
pub fn extreme_rates(eng: &Engine) -> Result<(f64, f64), NeighborError> {
    let mut e = eng.clone();
    e.refresh_neighbors()?;
    let cs = contacts(&e.sys, &e.nl, &e.ff);
    if cs.is_empty() {
        return Ok((0.0, 0.0));
    }
    let n = e.sys.n();
    let blocks: Vec<[[f64; 3]; 3]> = cs.iter().map(|c| c.block()).collect();
    // The dashpot prefactor of each contact from the damping sub-model, with the state it
    // reads (overlap, contact radius √(R_eff δ), elastic force, m_eff = m/2).
    let sys = &e.sys;
    let damping = e.ff.model.damping;
    let mut any_damping = false;
    let damp: Vec<[[f64; 3]; 3]> = cs
        .iter()
        .map(|c| {
            let (ri, rj) = (0.5 * sys.diam[c.i], 0.5 * sys.diam[c.j]);
            let r_eff = ri * rj / (ri + rj);
            let (_, coeff) = e.ff.spec.kernel_coeffs(sys.species[c.i], sys.species[c.j]);
            let st = ContactState {
                overlap: c.overlap,
                radius: (r_eff * c.overlap).sqrt(),
                f_el: c.f,
                m_eff: 0.5 * sys.mass,
            };
            let eta = damping.prefactor(coeff, &st);
            any_damping |= eta > 0.0;
            let nv = [c.rij[0] / c.r, c.rij[1] / c.r, c.rij[2] / c.r];
            let mut b = [[0.0; 3]; 3];
            for p in 0..3 {
                for q in 0..3 {
                    b[p][q] = eta * nv[p] * nv[q];
                }
            }
            b
        })
        .collect();
    let pairs: Vec<(usize, usize)> = cs.iter().map(|c| (c.i, c.j)).collect();
    let lam_h = power(n, &pairs, &blocks);
    let lam_c = if any_damping {
        power(n, &pairs, &damp)
    } else {
        0.0
    };
    Ok((lam_h / e.sys.mass, lam_c / e.sys.mass))
}

/// Largest eigenvalue of `Σ_c (e_i − e_j)(e_i − e_j)ᵀ ⊗ B_c` by power iteration.
fn power(n: usize, pairs: &[(usize, usize)], blocks: &[[[f64; 3]; 3]]) -> f64 {
    // A fixed, non-degenerate start vector (no randomness: the estimate is reproducible).
    let mut x: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64;
            [
                (1.3 * t + 0.1).sin(),
                (2.1 * t + 0.7).cos(),
                (0.7 * t + 1.9).sin(),
            ]
        })
        .collect();
    let mut y = vec![[0.0; 3]; n];
    let mut lam = 0.0;
    for _ in 0..ITERATIONS {
        let norm: f64 = x.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            return 0.0;
        }
        x.iter_mut().flatten().for_each(|v| *v /= norm);
        y.iter_mut().for_each(|v| *v = [0.0; 3]);
        for (&(i, j), b) in pairs.iter().zip(blocks) {
            let d = [x[i][0] - x[j][0], x[i][1] - x[j][1], x[i][2] - x[j][2]];
            for p in 0..3 {
                let f = b[p][0] * d[0] + b[p][1] * d[1] + b[p][2] * d[2];
                y[i][p] += f;
                y[j][p] -= f;
            }
        }
        lam = x
            .iter()
            .zip(&y)
            .map(|(a, b)| a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
            .sum();
        std::mem::swap(&mut x, &mut y);
    }
    lam
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_of_the_bound() {
        // Undamped: the leapfrog limit ω Δt < 2.
        assert!((dt_from_rates(4.0, 0.0).unwrap() - 1.0).abs() < 1e-15);
        // Overdamped: 2/γ binds.
        let g = 100.0;
        assert!((dt_from_rates(1.0, g).unwrap() - ((g * g + 4.0f64).sqrt() - g)).abs() < 1e-12);
        // ω² = γ = 7 (η = 1 packings): about 0.254.
        let d = dt_from_rates(7.0, 7.0).unwrap();
        assert!((d - (77f64.sqrt() - 7.0) / 7.0).abs() < 1e-15);
        assert!(dt_from_rates(0.0, 1.0).is_none());
    }
}
