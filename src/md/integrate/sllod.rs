//! Time stepping of the SLLOD equations (Eqs. SLLOD:1–2) by the leapfrog the paper names.
//!
//! State at the start of step n (t_n = n Δt): positions `r_n` (image offset set for
//! γ(t_n)) and peculiar momenta `p_{n−1/2}`. One step:
//!
//! 1. **Forces at t_n.** Elastic forces from `r_n`. The dashpot sees the half-step velocity,
//!    as in LAMMPS' velocity Verlet: `v_ij = (p_i − p_j)_{n−1/2}/m + γ̇_{n−1/2} y_ij(t_n)`,
//!    with `γ̇_{n−1/2} = (γ_n − γ_{n−1})/Δt` the rate at which the box moved during the
//!    last drift (the streaming part of `(r_n − r_{n−1})/Δt`); at n = 0 it is γ̇(0), the
//!    imposed initial profile (zero for the cosine protocol, γ₀ω for sine). This lag of
//!    half a step makes the dashpot first order in Δt, exactly as in LAMMPS.
//! 2. **Kick** over [t_{n−1/2}, t_{n+1/2}]: `p_y += Δt F_y`, `p_z += Δt F_z`, then
//!    `p_x += Δt F_x − (γ_{n+1/2} − γ_{n−1/2}) · (p_y,old + p_y,new)/2`: the SLLOD term
//!    `−γ̇ p_y` with γ̇ integrated exactly and `p_y` at mid-interval (p_y does not depend
//!    on p_x, so this stays explicit). Optional global drag (preparation only) enters
//!    semi-implicitly: `p_new = (p (1 − c) + Δt F)/(1 + c)`, c = ζΔt/2.
//! 3. **Observables at t_n** use the time-centred momentum `p_n = (p_{n−1/2} + p_{n+1/2})/2`
//!    (so that the total energy of a conservative run is second order) and the virial of
//!    the forces of step 1.
//! 4. **Drift** over [t_n, t_{n+1}]: `y += Δt p_y/m`, `z += Δt p_z/m`,
//!    `x += Δt p_x/m + (γ_{n+1} − γ_n)(y_n + y_{n+1})/2` (the streaming velocity γ̇ y
//!    integrated with the exact strain increment, so an affine configuration stays exactly
//!    affine), then the image offset is set for γ_{n+1}.
//!
//! For η = 0 and no shear this is the standard (symplectic, second-order) leapfrog. A
//! second stepping mode that follows LAMMPS' own order belongs next to this one; both
//! share `Engine` and the force kernel and differ only in the velocity they hand to the
//! dashpot and in how momenta are updated.

use crate::md::engine::DashpotVelocity;
use rayon::prelude::*;

use super::{StepObs, StrainPath};
use crate::md::engine::Engine;
use crate::md::neighbor::NeighborError;
use crate::md::par::{self, CHUNK};

/// The SLLOD leapfrog (module docs). Holds only per-step scratch.
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct SllodLeapfrog {
    #[serde(skip)]
    partials: Vec<[f64; 6]>,
}

impl SllodLeapfrog {
    pub fn new() -> Self {
        Self::default()
    }

    /// Advance the engine from step `n` to `n + 1` under `sched`, with global drag `drag`
    /// (units 1/τ; zero during shear). Returns the observables at t_n.
    pub fn step(
        &mut self,
        eng: &mut Engine,
        sched: &impl StrainPath,
        n: u64,
        drag: f64,
    ) -> Result<StepObs, NeighborError> {
        let dt = sched.dt();
        let nf = n as f64;
        let [g_n, rate_n, _] = sched.eval(nf);
        eng.set_strain(g_n);
        eng.refresh_neighbors()?;
        let stream = if n == 0 {
            rate_n
        } else {
            (g_n - sched.strain(nf - 1.0)) / dt
        };
        let pair = eng.compute_forces(DashpotVelocity::Peculiar { rate: stream });

        let dg_kick = sched.strain(nf + 0.5) - sched.strain(nf - 0.5);
        let dg_drift = sched.strain(nf + 1.0) - g_n;
        let m = eng.sys.mass;
        let inv_m = 1.0 / m;
        let c = 0.5 * drag * dt;
        let (a, b) = ((1.0 - c) / (1.0 + c), dt / (1.0 + c));
        let n_atoms = eng.sys.n();
        self.partials.resize(n_atoms.div_ceil(CHUNK), [0.0; 6]);
        let force = &eng.force;
        let sweep = |pc: &mut [[f64; 3]], rc: &mut [[f64; 3]], fc: &[[f64; 3]]| {
            let mut k = [0.0; 6];
            for ((p, r), f) in pc.iter_mut().zip(rc.iter_mut()).zip(fc) {
                let old = *p;
                let py = a * old[1] + b * f[1];
                let pz = a * old[2] + b * f[2];
                let px = a * old[0] + b * f[0] - dg_kick * 0.5 * (old[1] + py);
                *p = [px, py, pz];
                let h = [
                    0.5 * (old[0] + px),
                    0.5 * (old[1] + py),
                    0.5 * (old[2] + pz),
                ];
                k[0] += h[0] * h[0];
                k[1] += h[1] * h[1];
                k[2] += h[2] * h[2];
                k[3] += h[0] * h[1];
                k[4] += h[0] * h[2];
                k[5] += h[1] * h[2];
                let y_new = r[1] + dt * py * inv_m;
                r[0] += dt * px * inv_m + dg_drift * 0.5 * (r[1] + y_new);
                r[1] = y_new;
                r[2] += dt * pz * inv_m;
            }
            k
        };
        let doms = par::domains(n_atoms.div_ceil(CHUNK));
        if doms.len() > 1 {
            let parts = par::Parts::new(
                par::split_mut(&mut eng.sys.mom, CHUNK, &doms)
                    .zip(par::split_mut(&mut eng.sys.pos, CHUNK, &doms))
                    .zip(par::split_mut(&mut self.partials, 1, &doms)),
            );
            par::on_domains(doms.len(), |d| {
                let ((mom, pos), part) = parts.take(d);
                let fd = &force[par::grains(&doms[d], n_atoms)];
                for (((pc, rc), fc), out) in mom
                    .chunks_mut(CHUNK)
                    .zip(pos.chunks_mut(CHUNK))
                    .zip(fd.chunks(CHUNK))
                    .zip(part.iter_mut())
                {
                    *out = sweep(pc, rc, fc);
                }
            });
        } else {
            par::chunks_mut(&mut eng.sys.mom)
                .zip(eng.sys.pos.par_chunks_mut(CHUNK))
                .zip(force.par_chunks(CHUNK))
                .zip(self.partials.par_iter_mut())
                .for_each(|(((pc, rc), fc), part)| {
                    par::mark_worker();
                    *part = sweep(pc, rc, fc);
                });
        }
        let mut kin = [0.0; 6];
        for p in &self.partials {
            for cc in 0..6 {
                kin[cc] += p[cc] * inv_m;
            }
        }
        eng.set_strain(sched.strain(nf + 1.0));
        Ok(StepObs {
            step: n,
            t: nf * dt,
            gamma: g_n,
            gamma_dot: rate_n,
            pair,
            kinetic: kin,
            volume: eng.sys.space.volume(),
            n: n_atoms,
        })
    }
}
