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

use super::{add_outer, StepObs, StrainPath};
use crate::md::engine::Engine;
use crate::md::neighbor::{NeighborError, NeighborList};
use crate::md::par::{self, CHUNK};

/// The SLLOD leapfrog (module docs). Holds per-step scratch, and the rebuild test's
/// largest displacement as measured by the last drift ([`NextTest`]).
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct SllodLeapfrog {
    /// Per chunk: the six kinetic sums, then the largest squared displacement of the drift.
    #[serde(skip)]
    partials: Vec<[f64; 7]>,
    #[serde(skip)]
    next: Option<NextTest>,
}

/// The largest squared displacement since the last neighbour build of the positions a
/// drift wrote, against the list's reference at the next step's strain: the rebuild test
/// of that step then needs no sweep of its own (`NeighborList::needs_rebuild_given`; the
/// same maximum, so the same answer and the same bits). It is used only by the step it
/// was measured for, on the same list and at the same image offset; a caller that moves
/// grains between two consecutive steps of one stepper must not (nothing in granshear
/// does), or must call [`SllodLeapfrog::forget`] first.
#[derive(Debug, Clone, Copy)]
struct NextTest {
    step: u64,
    generation: u64,
    offset_bits: u64,
    max_disp2: f64,
}

impl SllodLeapfrog {
    pub fn new() -> Self {
        Self::default()
    }

    /// Drop the displacement the last drift measured, so that the next step's rebuild test
    /// sweeps the positions itself: for a caller that moved grains since ([`NextTest`]).
    pub fn forget(&mut self) {
        self.next = None;
    }

    /// The last drift's largest displacement if it was measured for step `n` on `eng`'s
    /// current list and image offset ([`NextTest`]); `None` makes the rebuild test sweep.
    fn given(&self, eng: &Engine, n: u64) -> Option<f64> {
        self.next.and_then(|t| {
            (t.step == n
                && t.generation == eng.nl.generation()
                && t.offset_bits == eng.sys.space.offset.to_bits())
            .then_some(t.max_disp2)
        })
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
        let given = self.given(eng, n);
        self.next = None;
        eng.refresh_neighbors_given(given)?;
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
        self.partials.resize(n_atoms.div_ceil(CHUNK), [0.0; 7]);
        // The drift's positions are those of step n + 1: their displacement is measured
        // against the list at that step's offset (the sweep itself does not read it).
        eng.set_strain(sched.strain(nf + 1.0));
        let list_ref = eng.nl.displacement_reference(&eng.sys);
        let (refs, dg_ref): (&[[f64; 3]], f64) = list_ref.unwrap_or((&[], 0.0));
        let force = &eng.force;
        // Kick and drift one grain, adding its time-centred momentum to the sums `k`.
        let one = |p: &mut [f64; 3], r: &mut [f64; 3], f: &[f64; 3], k: &mut [f64; 7]| {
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
            add_outer(k, &h, &h);
            let y_new = r[1] + dt * py * inv_m;
            r[0] += dt * px * inv_m + dg_drift * 0.5 * (r[1] + y_new);
            r[1] = y_new;
            r[2] += dt * pz * inv_m;
        };
        // One chunk; `bc` the list's reference positions of its grains (empty: no list).
        let sweep = |pc: &mut [[f64; 3]], rc: &mut [[f64; 3]], fc: &[[f64; 3]], bc: &[[f64; 3]]| {
            let mut k = [0.0; 7];
            let grains = pc.iter_mut().zip(rc.iter_mut()).zip(fc);
            if bc.is_empty() {
                for ((p, r), f) in grains {
                    one(p, r, f, &mut k);
                }
            } else {
                let mut m: f64 = 0.0;
                for (((p, r), f), b) in grains.zip(bc) {
                    one(p, r, f, &mut k);
                    m = m.max(NeighborList::disp2(r, b, dg_ref));
                }
                k[6] = m;
            }
            k
        };
        let refs_of = |g: std::ops::Range<usize>| -> &[[f64; 3]] {
            if refs.is_empty() {
                &[]
            } else {
                &refs[g]
            }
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
                let g = par::grains(&doms[d], n_atoms);
                let (fd, bd) = (&force[g.clone()], refs_of(g));
                for (k, (((pc, rc), fc), out)) in mom
                    .chunks_mut(CHUNK)
                    .zip(pos.chunks_mut(CHUNK))
                    .zip(fd.chunks(CHUNK))
                    .zip(part.iter_mut())
                    .enumerate()
                {
                    let bc = if bd.is_empty() {
                        bd
                    } else {
                        &bd[k * CHUNK..k * CHUNK + pc.len()]
                    };
                    *out = sweep(pc, rc, fc, bc);
                }
            });
        } else {
            par::chunks_mut(&mut eng.sys.mom)
                .zip(eng.sys.pos.par_chunks_mut(CHUNK))
                .zip(force.par_chunks(CHUNK))
                .zip(self.partials.par_iter_mut())
                .enumerate()
                .for_each(|(c, (((pc, rc), fc), part))| {
                    par::mark_worker();
                    let bc = refs_of(c * CHUNK..c * CHUNK + pc.len());
                    *part = sweep(pc, rc, fc, bc);
                });
        }
        let mut kin = [0.0; 6];
        let mut most: f64 = 0.0;
        for p in &self.partials {
            for cc in 0..6 {
                kin[cc] += p[cc] * inv_m;
            }
            most = most.max(p[6]);
        }
        self.next = list_ref.is_some().then(|| NextTest {
            step: n + 1,
            generation: eng.nl.generation(),
            offset_bits: eng.sys.space.offset.to_bits(),
            max_disp2: most,
        });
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

#[cfg(test)]
mod tests {
    use super::SllodLeapfrog;
    use crate::md::contact::Normal;
    use crate::md::engine::Engine;
    use crate::md::forces::ForceField;
    use crate::md::order::Reorder;
    use crate::prep::random_system;
    use crate::shear::protocol::{Schedule, StageSpec, Waveform};

    fn start() -> Engine {
        let sys = random_system(2000, 0.64, &[0.7, 0.8, 0.9, 1.0], 7);
        let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
        Engine::new(sorted, ForceField::paper(Normal::Hooke, 1.0, 2.0), 0.2)
    }

    /// The rebuild test fed by the drift's displacement takes the decisions of a test that
    /// sweeps the positions itself (`forget` before every step), bit for bit; and a grain
    /// moved between steps is seen once the caller says so.
    #[test]
    fn the_drifts_displacement_gives_the_sweeps_rebuilds() {
        let sched = Schedule::new(
            0.02,
            &[StageSpec {
                waveform: Waveform::Cosine,
                gamma0: 0.2,
                omega: 0.2,
                cycles: 1,
                warmup: 0,
            }],
        );
        let (mut a, mut b) = (start(), start());
        let (mut sa, mut sb) = (SllodLeapfrog::new(), SllodLeapfrog::new());
        let mut used = 0;
        for n in 0..300 {
            // The step sets the offset for γ_n before it asks; the last drift left it so.
            a.set_strain(sched.strain(n as f64));
            used += sa.given(&a, n).is_some() as u32;
            sa.step(&mut a, &sched, n, 0.0).expect("step");
            sb.forget();
            sb.step(&mut b, &sched, n, 0.0).expect("step");
            assert_eq!(a.nl.builds, b.nl.builds, "step {n}");
        }
        let bits = |e: &Engine| -> Vec<u64> {
            e.sys
                .pos
                .iter()
                .chain(&e.sys.mom)
                .flatten()
                .map(|x| x.to_bits())
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
        assert!(
            a.nl.builds > 10,
            "the list was rebuilt often: {}",
            a.nl.builds
        );
        // Every step after the first takes the drift's maximum, builds or not.
        assert_eq!(
            used, 299,
            "the drift's displacement was taken at {used} of 299 steps"
        );
        // A grain moved by a whole skin: the test must see it after `forget`.
        let builds = a.nl.builds;
        a.sys.pos[0][0] += a.nl.skin;
        sa.forget();
        sa.step(&mut a, &sched, 300, 0.0).expect("step");
        assert_eq!(a.nl.builds, builds + 1, "the moved grain made a build");
    }
}
