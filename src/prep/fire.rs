//! FIRE energy minimisation (Bitzek et al., PRL 97, 170201 (2006), with the corrections of
//! Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020): semi-implicit Euler steps,
//! mixing after the velocity update, half-step back-off on uphill moves).
//!
//! It relaxes the elastic energy only (the dashpot is off: FIRE's velocities are not
//! physical). It stops when the largest net force on a grain is at most `force_tol` and
//! the largest grain kinetic energy is at most `ke_tol`, or fails at `max_steps`.
//! All global sums are taken in fixed chunks, so the path is the same for any thread count.

use crate::md::engine::DashpotVelocity;
use rayon::prelude::*;

use crate::md::engine::Engine;
use crate::md::forces::Detail;
use crate::md::neighbor::{NeighborError, NeighborList};
use crate::md::par::{self, CHUNK};

#[derive(Debug, Clone, Copy)]
pub struct FireParams {
    pub dt_init: f64,
    pub dt_max: f64,
    pub dt_min: f64,
    pub n_delay: u32,
    pub f_inc: f64,
    pub f_dec: f64,
    pub alpha0: f64,
    pub f_alpha: f64,
    /// Largest factor by which `dt_max` may grow where the stiffest contact is softer than
    /// k ([`soft_contact_scale`]); 1 (the default) keeps `dt_max` fixed.
    pub soft_cap: f64,
}

/// `soft_cap` of [`FireParams::with_soft_contacts`]: 5 × 2Δt = 10Δt, LAMMPS' default dtmax.
pub const SOFT_CAP: f64 = 5.0;

impl FireParams {
    /// Defaults scaled to the MD time step (LAMMPS' fire defaults: dtmax = 10 dt, dtmin =
    /// 0.02 dt). Here dtmax = 2 dt = 0.4 τ: the stiffest modes of a packing at φ ≈ 0.66
    /// (ω ≈ √(2Zk/m) ≈ 3.5/τ) limit explicit steps to ≈ 2/ω ≈ 0.57 τ, and beyond it FIRE
    /// keeps tripping its uphill reset. Measured, N = 256, φ = 0.66, Δ = 1, seeds 1–4, steps
    /// to |F| ≤ 1e-12: dtmax = 1 dt: 5037, 3311, 2593, 2730; 2 dt: 2532, 3329, 3930, 2894;
    /// 3 dt: 27450, 12804, 28067, 13986; 5 dt: 8772, 22059, 13532 (seeds 1–3).
    pub fn for_dt(dt: f64) -> Self {
        Self {
            dt_init: dt,
            dt_max: 2.0 * dt,
            soft_cap: 1.0,
            dt_min: 0.02 * dt,
            n_delay: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha0: 0.25,
            f_alpha: 0.99,
        }
    }

    /// The same, with the largest step following the stiffest contact up to [`SOFT_CAP`]
    /// ([`soft_contact_scale`]; scene key `preparation.fire_soft_contacts`). Opt-in, so that
    /// every packing made before it keeps its bits; Hooke with k ≥ 1 is unchanged by it.
    pub fn with_soft_contacts(mut self) -> Self {
        self.soft_cap = SOFT_CAP;
        self
    }
}

#[derive(Debug, Clone, Copy)]
pub struct FireOutcome {
    pub steps: u64,
    pub converged: bool,
    pub max_force: f64,
    pub max_grain_ke: f64,
}

fn chunked_sum(partials: &[[f64; 3]]) -> [f64; 3] {
    let mut s = [0.0; 3];
    for p in partials {
        for c in 0..3 {
            s[c] += p[c];
        }
    }
    s
}

/// Steps between two updates of the stiffness-scaled `dt_max` ([`soft_contact_scale`]).
const SOFT_EVERY: u64 = 25;

/// How much longer than `dt_max` FIRE's step may be on this configuration:
/// √(m / k_s) in reduced units (k = m = 1), with k_s = dF/dδ of the stiffest contact,
/// clamped to [1, cap]. `dt_max` is tuned for contacts of stiffness k (Hooke's law,
/// [`FireParams::for_dt`]); explicit steps are stable for dt < 2/ω_max with ω_max ∝
/// √(k_s/m), so a softer network allows a proportionally longer step. That matters for
/// Hertz near jamming, where k_s = (3/2) k √δ is 0.015 k at δ = 1e-4: there FIRE at the
/// Hooke-tuned 0.4 τ needed 2.1e5 steps to |F| ≤ 1e-10 on a shaken N = 1000 packing at
/// φ = 0.642, against 3.3e4 with dt_max = 2 τ (measured on the quick preset's FSS runs).
/// Hooke with k ≥ 1 gives exactly 1 (bit-identical to a fixed `dt_max`). Scanned every
/// [`SOFT_EVERY`] steps; between scans FIRE's uphill reset guards a network that stiffens.
pub fn soft_contact_scale(eng: &Engine, cap: f64) -> f64 {
    if cap <= 1.0 {
        return 1.0;
    }
    let ff = &eng.ff;
    let law = ff.model.normal;
    let sys = &eng.sys;
    let mut ks: f64 = 0.0;
    for t in crate::md::forces::touching_pairs(sys, &eng.nl) {
        let (kn, _) = ff.pair_coeffs(sys.species[t.i], sys.species[t.j]);
        let delta = t.dij - t.rsq.sqrt();
        let r = crate::md::forces::ForceField::r_eff(sys.diam[t.i], sys.diam[t.j]);
        ks = ks.max(law.stiffness(kn, delta, r));
    }
    if ks <= 0.0 {
        // No contact: nothing limits the step but the step cap itself.
        return cap;
    }
    (sys.mass / ks).sqrt().clamp(1.0, cap)
}

/// Run FIRE on `eng` (no shear: the image offset stays as it is). Momenta are used as the
/// FIRE velocities and are zero on return.
///
/// The loop runs on a worker of the thread pool (`par::on_pool`), as the shear loop does:
/// called from outside the pool, each of a step's parallel regions would otherwise be
/// injected into the pool and waited for, a thread wake-up per region, which made a FIRE
/// step at N = 4000 (where the regions split) 3.3× as slow as a shear step. Where the loop
/// runs does not change its results.
pub fn fire(
    eng: &mut Engine,
    p: &FireParams,
    force_tol: f64,
    ke_tol: f64,
    max_steps: u64,
    progress: impl FnMut(u64, f64) + Send,
) -> Result<FireOutcome, NeighborError> {
    par::on_pool(|| fire_loop(eng, p, force_tol, ke_tol, max_steps, progress))
}

fn fire_loop(
    eng: &mut Engine,
    p: &FireParams,
    force_tol: f64,
    ke_tol: f64,
    max_steps: u64,
    progress: impl FnMut(u64, f64),
) -> Result<FireOutcome, NeighborError> {
    // FIRE reads the forces alone: no virial or energy is formed (`Detail::Forces`, the
    // same force bits), and with the dashpot off the pair loop reads no momenta.
    let detail = std::mem::replace(&mut eng.detail, Detail::Forces);
    let out = fire_steps(eng, p, force_tol, ke_tol, max_steps, progress);
    eng.detail = detail;
    out
}

/// The FIRE iterations. Each step sweeps the grains three times after the forces: (1) the
/// largest |F|² and |p|² and P = F·v, (2) p += Δt F with |p|² and |F|², (3) the mixing and
/// the drift, measuring on the way the displacement the next step's rebuild test needs.
/// The largest force and grain kinetic energy are those of `Engine::max_force` and
/// `System::max_grain_ke` exactly (√ and the positive factor 1/2m are monotone, so they
/// commute with the maximum), and the rebuild test is `NeighborList::needs_rebuild`'s.
fn fire_steps(
    eng: &mut Engine,
    p: &FireParams,
    force_tol: f64,
    ke_tol: f64,
    max_steps: u64,
    mut progress: impl FnMut(u64, f64),
) -> Result<FireOutcome, NeighborError> {
    let n = eng.sys.n();
    let m = eng.sys.mass;
    let inv2m = 0.5 / m;
    eng.sys.zero_momenta();
    let mut dt = p.dt_init;
    let mut alpha = p.alpha0;
    let mut npos = 0u32;
    let mut partials = vec![[0.0; 3]; n.div_ceil(CHUNK)];
    let mut disp = vec![0.0f64; n.div_ceil(CHUNK)];
    let mut step = 0u64;
    let mut dt_max = p.dt_max;
    // The largest squared displacement since the last build, measured by the last drift.
    let mut max_disp2 = None;
    loop {
        eng.refresh_neighbors_given(max_disp2)?;
        if step.is_multiple_of(SOFT_EVERY) {
            dt_max = p.dt_max * soft_contact_scale(eng, p.soft_cap);
        }
        eng.compute_forces(DashpotVelocity::Off);
        // (1) Largest |F|², largest |p|², and P = F·v over fixed chunks.
        par::chunks(&eng.sys.mom)
            .zip(eng.force.par_chunks(CHUNK))
            .zip(partials.par_iter_mut())
            .for_each(|((vc, fc), out)| {
                let (mut s, mut f2, mut p2) = (0.0, 0.0f64, 0.0f64);
                for (v, f) in vc.iter().zip(fc) {
                    s += v[0] * f[0] + v[1] * f[1] + v[2] * f[2];
                    f2 = f2.max(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
                    p2 = p2.max(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
                }
                *out = [s, f2, p2];
            });
        let (f2, p2) = partials
            .iter()
            .fold((0.0f64, 0.0f64), |(a, b), q| (a.max(q[1]), b.max(q[2])));
        let fmax = f2.sqrt();
        let kmax = p2 * inv2m;
        if step.is_multiple_of(100) {
            progress(step, fmax);
        }
        if fmax <= force_tol && kmax <= ke_tol {
            eng.sys.zero_momenta();
            return Ok(FireOutcome {
                steps: step,
                converged: true,
                max_force: fmax,
                max_grain_ke: kmax,
            });
        }
        if step >= max_steps {
            eng.sys.zero_momenta();
            return Ok(FireOutcome {
                steps: step,
                converged: false,
                max_force: fmax,
                max_grain_ke: kmax,
            });
        }
        let power = chunked_sum(&partials)[0];
        if power > 0.0 {
            npos += 1;
            if npos > p.n_delay {
                dt = (dt * p.f_inc).min(dt_max);
                alpha *= p.f_alpha;
            }
        } else {
            npos = 0;
            dt = (dt * p.f_dec).max(p.dt_min);
            alpha = p.alpha0;
            let back = 0.5 * dt / m;
            for (r, v) in eng.sys.pos.iter_mut().zip(eng.sys.mom.iter_mut()) {
                for c in 0..3 {
                    r[c] -= back * v[c];
                    v[c] = 0.0;
                }
            }
        }
        // (2) p += dt F, then (3) mixing p ← (1−α) p + α |p| F̂ (momenta serve as
        // velocities) and the drift.
        let h = dt;
        par::chunks_mut(&mut eng.sys.mom)
            .zip(eng.force.par_chunks(CHUNK))
            .zip(partials.par_iter_mut())
            .for_each(|((vc, fc), out)| {
                let (mut vv, mut ff) = (0.0, 0.0);
                for (v, f) in vc.iter_mut().zip(fc) {
                    for c in 0..3 {
                        v[c] += h * f[c];
                        vv += v[c] * v[c];
                        ff += f[c] * f[c];
                    }
                }
                *out = [vv, ff, 0.0];
            });
        let s = chunked_sum(&partials);
        let (vnorm, fnorm) = (s[0].sqrt(), s[1].sqrt());
        let mix = if fnorm > 0.0 {
            alpha * vnorm / fnorm
        } else {
            0.0
        };
        let dtm = dt / m;
        let reference = eng.nl.displacement_reference(&eng.sys);
        let (ref_pos, dg) = reference.unwrap_or((&[], 0.0));
        par::chunks_mut(&mut eng.sys.mom)
            .zip(eng.sys.pos.par_chunks_mut(CHUNK))
            .zip(eng.force.par_chunks(CHUNK))
            .zip(disp.par_iter_mut())
            .enumerate()
            .for_each(|(ci, (((vc, rc), fc), d))| {
                for ((v, r), f) in vc.iter_mut().zip(rc.iter_mut()).zip(fc) {
                    for c in 0..3 {
                        v[c] = (1.0 - alpha) * v[c] + mix * f[c];
                        r[c] += dtm * v[c];
                    }
                }
                let mut dm: f64 = 0.0;
                if !ref_pos.is_empty() {
                    let r0 = &ref_pos[ci * CHUNK..ci * CHUNK + rc.len()];
                    for (a, b) in rc.iter().zip(r0) {
                        dm = dm.max(NeighborList::disp2(a, b, dg));
                    }
                }
                *d = dm;
            });
        max_disp2 = reference
            .is_some()
            .then(|| disp.iter().copied().fold(0.0, f64::max));
        step += 1;
    }
}
