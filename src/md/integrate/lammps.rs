//! LAMMPS-order stepping: the velocity Verlet of `fix nve` with `fix deform … xy variable |
//! wiggle … remap v` and the SLLOD body force of `fix addforce`, in exactly the order
//! LAMMPS 22 Jul 2025 executes them (docs/lammps_step_order.md, where each point is backed
//! by a bit-for-bit comparison with LAMMPS). Momenta are **lab-frame** (m v) in this mode.
//!
//! Setup (step 0): forces from x(0) and the full-step v(0), image offset xy(0), image
//! velocity offset (h_rate) **zero** (fix deform sets no rate before its first end of step),
//! plus the body force at t = 0. Observables at step 0 use h_rate = 0 (lab-frame kinetic part).
//!
//! Step n ≥ 1:
//! 1. half kick `v += Δt/2 f/m`, drift `x += Δt v` (v is now v_{n−1/2});
//! 2. LAMMPS' re-neighbour test (`neigh_modify delay 0 every 1 check yes`): with D the
//!    displacement of the tilted box corners since the last re-neighbouring (|Δxy| for
//!    simple shear),
//!    re-neighbour if any grain moved more than `max(0, (skin − 2D)/2)` from where it was
//!    at the last re-neighbouring. Only then are grains wrapped, and a grain wrapped
//!    across y gets `v_x ∓= h_rate` (`remap v`), h_rate being the rate set at the end of
//!    step n−1;
//! 3. pair forces from x_n and **v_{n−1/2}**, with the image offset **xy(t_{n−1})** and the
//!    image velocity offset h_rate(t_{n−1}): the box is only moved at the end of the step;
//! 4. body force `m γ̈(t_n) y` on x (SLLOD written for lab velocities is Newton plus this
//!    force; LAMMPS alone, without `fix addforce`, integrates Newtonian Lees–Edwards);
//! 5. half kick `v += Δt/2 f/m` (v_n);
//! 6. end of step: xy = xy₀ + γ(t_n) L, h_rate = γ̇(t_n) L.
//!
//! Observables at step n: the virial of the forces of 3 (not the body force), the kinetic
//! tensor of `compute temp/deform`: `v' = v − h_rate(t_n)·y/L e_x`.
//!
//! **The neighbour list is not LAMMPS'.** LAMMPS rebuilds its list at every
//! re-neighbouring; here only the wraps and `remap v` happen on LAMMPS' schedule. The list
//! is rebuilt by its own test (`NeighborList::needs_rebuild_given`, on the non-affine
//! displacement), and at a re-neighbouring where it is still valid it follows the wrap
//! (`NeighborList::rewrap`); where it goes stale between two re-neighbourings it is built
//! without wrapping (`NeighborList::build_unwrapped`). LAMMPS' trigger counts the
//! streaming motion, so it fires about 1.5 times as often as the list goes stale (31
//! against 20 per 1000 steps in the benchmarks). Forces are summed over neighbours in
//! ascending id with exact zeros for pairs that do not touch, so which list holds the
//! pairs changes no bit (tests/lammps_wraps.rs, against `follow_wraps = false`, which
//! rebuilds at every re-neighbouring).
//!
//! Not reproduced: LAMMPS' box flip (`fix deform … flip yes` when |xy| > L/2); this mode
//! behaves like `flip no`, which is what the validation decks use. The λ-coordinate round
//! trips of LAMMPS change positions by an ulp and are not reproduced either.

use crate::md::engine::DashpotVelocity;
use rayon::prelude::*;

use super::{StepObs, StrainPath};
use crate::md::engine::Engine;
use crate::md::neighbor::{NeighborError, NeighborList};
use crate::md::par::{self, CHUNK};
use crate::md::system::MomentumFrame;

/// One grain of step 1: half kick, drift, and the squared displacement from `x0`.
#[inline(always)]
fn kick_drift_one(
    p: &mut [f64; 3],
    r: &mut [f64; 3],
    f: &[f64; 3],
    x0: &[f64; 3],
    h: f64,
    dt_over_m: f64,
) -> f64 {
    for c in 0..3 {
        p[c] += h * f[c];
    }
    for c in 0..3 {
        r[c] += dt_over_m * p[c];
    }
    let dx = r[0] - x0[0];
    let dy = r[1] - x0[1];
    let dz = r[2] - x0[2];
    dx * dx + dy * dy + dz * dz
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LammpsVerlet {
    /// Add the SLLOD body force (the deck's `sllod_force yes`).
    pub body_force: bool,
    /// Let the neighbour list follow LAMMPS' wraps instead of being rebuilt at each of
    /// its re-neighbourings (module docs); the same bits either way (tested).
    pub follow_wraps: bool,
    tilt: f64,
    h_rate: f64,
    tilt_start: f64,
    tilt_hold: f64,
    xhold: Vec<[f64; 3]>,
    #[serde(skip)]
    partials: Vec<[f64; 6]>,
    started: bool,
    /// Re-neighbourings done (LAMMPS' own count, setup included).
    pub reneighbors: u64,
    /// Of those, the ones where the neighbour list followed the wrap instead of being
    /// rebuilt.
    pub kept: u64,
    /// Re-neighbourings where the list was valid but could not follow the wrap (the
    /// reduced offset changed its whole box lengths, `NeighborList::rewrap`): rebuilt.
    pub refused: u64,
    /// Neighbour-list builds between re-neighbourings (the list went stale first).
    pub between: u64,
}

impl LammpsVerlet {
    pub fn new(body_force: bool) -> Self {
        Self {
            body_force,
            follow_wraps: true,
            kept: 0,
            refused: 0,
            between: 0,
            tilt: 0.0,
            h_rate: 0.0,
            tilt_start: 0.0,
            tilt_hold: 0.0,
            xhold: Vec::new(),
            partials: Vec::new(),
            started: false,
            reneighbors: 0,
        }
    }

    /// Convert the engine's peculiar momenta at t = 0 to lab momenta, as the deck's
    /// `velocity … ramp` does for the sine protocol: v = p/m + γ̇(0) y.
    pub fn to_lab_frame(eng: &mut Engine, sched: &impl StrainPath) {
        assert_eq!(
            eng.sys.frame,
            MomentumFrame::Peculiar,
            "momenta already in the lab frame"
        );
        eng.sys.frame = MomentumFrame::Lab;
        let rate0 = sched.rate(0.0);
        let m = eng.sys.mass;
        for (p, r) in eng.sys.mom.iter_mut().zip(&eng.sys.pos) {
            p[0] += m * rate0 * r[1];
        }
    }

    /// LAMMPS' re-neighbouring: wrap every grain, `remap v` for those wrapped across y,
    /// and a new reference for the trigger. The neighbour list is rebuilt only where it
    /// has gone stale (`list_valid` false); else it follows the wrap
    /// (`NeighborList::rewrap`), which wraps the same grains to the same bits.
    fn reneighbor(&mut self, eng: &mut Engine, list_valid: bool) -> Result<(), NeighborError> {
        eng.sys.space.offset = self.tilt;
        let kept = list_valid && eng.nl.rewrap(&mut eng.sys);
        if kept {
            self.kept += 1;
        } else {
            self.refused += list_valid as u64;
            eng.nl.build(&mut eng.sys)?;
        }
        let m = eng.sys.mass;
        for &(i, n) in eng.nl.wrapped() {
            if n[1] != 0 {
                eng.sys.mom[i as usize][0] -= m * n[1] as f64 * self.h_rate;
            }
        }
        self.xhold.clear();
        self.xhold.extend_from_slice(&eng.sys.pos);
        self.tilt_hold = self.tilt;
        self.reneighbors += 1;
        Ok(())
    }

    /// LAMMPS' trigger distance squared: rebuild when a grain moved more than
    /// `max(0, (skin − 2D)/2)` from where it was at the last build.
    fn trigger2(&self, eng: &Engine) -> f64 {
        let d = (self.tilt - self.tilt_hold).abs();
        let delta = (0.5 * (eng.nl.skin - 2.0 * d)).max(0.0);
        delta * delta
    }

    /// Steps 1 and the test of 2 in one sweep: half kick `v += h f/m`, drift `x += Δt v`,
    /// and the largest squared displacement since LAMMPS' last re-neighbouring (compared
    /// with the trigger afterwards: `max > δ²` is `any(> δ²)`, and a maximum is exact in
    /// any order). Where the list can follow wraps (`follow`), also the largest squared
    /// non-affine displacement since the list's reference, for its own rebuild test.
    fn kick_drift(
        &self,
        eng: &mut Engine,
        h: f64,
        dt_over_m: f64,
        follow: bool,
    ) -> (f64, Option<f64>) {
        let list_ref = if follow {
            eng.nl.displacement_reference(&eng.sys)
        } else {
            None
        };
        let n = eng.sys.n();
        let doms = par::domains(n.div_ceil(CHUNK));
        if doms.len() > 1 {
            let parts = par::Parts::new(
                par::split_mut(&mut eng.sys.mom, CHUNK, &doms).zip(par::split_mut(
                    &mut eng.sys.pos,
                    CHUNK,
                    &doms,
                )),
            );
            let most = std::sync::Mutex::new((0.0f64, 0.0f64));
            let (force, xhold) = (&eng.force, &self.xhold);
            par::on_domains(doms.len(), |d| {
                let (mom, pos) = parts.take(d);
                let g = par::grains(&doms[d], n);
                let (fd, hd) = (&force[g.clone()], &xhold[g.clone()]);
                let (mut m, mut ml): (f64, f64) = (0.0, 0.0);
                let grains = mom.iter_mut().zip(pos.iter_mut()).zip(fd).zip(hd);
                if let Some((refs, dg)) = list_ref {
                    for ((((p, r), f), x0), b) in grains.zip(&refs[g]) {
                        m = m.max(kick_drift_one(p, r, f, x0, h, dt_over_m));
                        ml = ml.max(NeighborList::disp2(r, b, dg));
                    }
                } else {
                    for (((p, r), f), x0) in grains {
                        m = m.max(kick_drift_one(p, r, f, x0, h, dt_over_m));
                    }
                }
                let mut w = most.lock().unwrap_or_else(|e| e.into_inner());
                *w = (w.0.max(m), w.1.max(ml));
            });
            let (a, b) = most.into_inner().unwrap_or_else(|e| e.into_inner());
            return (a, list_ref.map(|_| b));
        }
        if let Some((refs, dg)) = list_ref {
            let (a, b) = par::chunks_mut(&mut eng.sys.mom)
                .zip(eng.sys.pos.par_chunks_mut(CHUNK))
                .zip(eng.force.par_chunks(CHUNK))
                .zip(self.xhold.par_chunks(CHUNK))
                .zip(refs.par_chunks(CHUNK))
                .map(|((((pc, rc), fc), hc), bc)| {
                    par::mark_worker();
                    let (mut m, mut ml): (f64, f64) = (0.0, 0.0);
                    for ((((p, r), f), x0), b) in
                        pc.iter_mut().zip(rc.iter_mut()).zip(fc).zip(hc).zip(bc)
                    {
                        m = m.max(kick_drift_one(p, r, f, x0, h, dt_over_m));
                        ml = ml.max(NeighborList::disp2(r, b, dg));
                    }
                    (m, ml)
                })
                .reduce(|| (0.0, 0.0), |x, y| (x.0.max(y.0), x.1.max(y.1)));
            return (a, Some(b));
        }
        let moved = par::chunks_mut(&mut eng.sys.mom)
            .zip(eng.sys.pos.par_chunks_mut(CHUNK))
            .zip(eng.force.par_chunks(CHUNK))
            .zip(self.xhold.par_chunks(CHUNK))
            .map(|(((pc, rc), fc), hc)| {
                par::mark_worker();
                let mut m: f64 = 0.0;
                for (((p, r), f), x0) in pc.iter_mut().zip(rc.iter_mut()).zip(fc).zip(hc) {
                    m = m.max(kick_drift_one(p, r, f, x0, h, dt_over_m));
                }
                m
            })
            .reduce(|| 0.0, f64::max);
        (moved, None)
    }

    /// Pair forces of step 3 (the virial is theirs alone, without the body force).
    fn pair_forces(&mut self, eng: &mut Engine) -> crate::md::forces::PairSums {
        eng.sys.space.offset = self.tilt;
        eng.compute_forces(DashpotVelocity::Lab {
            image_vx: self.h_rate,
        })
    }

    /// Steps 4 and 5 and the kinetic tensor in one sweep: body force `m γ̈ y` added to the
    /// stored force (the next step's first kick reads it), half kick `v += h f/m` (h = 0:
    /// no kick, at setup), kinetic tensor of `compute temp/deform` with the current h_rate.
    fn body_kick_kinetic(&mut self, eng: &mut Engine, gamma_ddot: f64, h: Option<f64>) -> [f64; 6] {
        let m = eng.sys.mass;
        let inv_m = 1.0 / m;
        let u_per_y = self.h_rate / eng.sys.space.l;
        let body = self.body_force;
        let n = eng.sys.n();
        self.partials.resize(n.div_ceil(CHUNK), [0.0; 6]);
        let sweep = |pc: &mut [[f64; 3]], fc: &mut [[f64; 3]], rc: &[[f64; 3]]| {
            let mut k = [0.0; 6];
            for ((p, f), r) in pc.iter_mut().zip(fc.iter_mut()).zip(rc) {
                if body {
                    f[0] += m * gamma_ddot * r[1];
                }
                if let Some(h) = h {
                    for c in 0..3 {
                        p[c] += h * f[c];
                    }
                }
                let v = [p[0] * inv_m - u_per_y * r[1], p[1] * inv_m, p[2] * inv_m];
                k[0] += m * v[0] * v[0];
                k[1] += m * v[1] * v[1];
                k[2] += m * v[2] * v[2];
                k[3] += m * v[0] * v[1];
                k[4] += m * v[0] * v[2];
                k[5] += m * v[1] * v[2];
            }
            k
        };
        let doms = par::domains(n.div_ceil(CHUNK));
        if doms.len() > 1 {
            let parts = par::Parts::new(
                par::split_mut(&mut eng.sys.mom, CHUNK, &doms)
                    .zip(par::split_mut(&mut eng.force, CHUNK, &doms))
                    .zip(par::split_mut(&mut self.partials, 1, &doms)),
            );
            let pos = &eng.sys.pos;
            par::on_domains(doms.len(), |d| {
                let ((mom, force), part) = parts.take(d);
                let rd = &pos[par::grains(&doms[d], n)];
                for (((pc, fc), rc), out) in mom
                    .chunks_mut(CHUNK)
                    .zip(force.chunks_mut(CHUNK))
                    .zip(rd.chunks(CHUNK))
                    .zip(part.iter_mut())
                {
                    *out = sweep(pc, fc, rc);
                }
            });
        } else {
            par::chunks_mut(&mut eng.sys.mom)
                .zip(eng.force.par_chunks_mut(CHUNK))
                .zip(eng.sys.pos.par_chunks(CHUNK))
                .zip(self.partials.par_iter_mut())
                .for_each(|(((pc, fc), rc), out)| *out = sweep(pc, fc, rc));
        }
        let mut kin = [0.0; 6];
        for p in &self.partials {
            for c in 0..6 {
                kin[c] += p[c];
            }
        }
        kin
    }

    /// LAMMPS step n (setup for n = 0); returns the observables LAMMPS prints at step n.
    pub fn step(
        &mut self,
        eng: &mut Engine,
        sched: &impl StrainPath,
        n: u64,
    ) -> Result<StepObs, NeighborError> {
        let dt = sched.dt();
        let l = eng.sys.space.l;
        let [g_n, rate_n, acc_n] = sched.eval(n as f64);
        let (pair, kinetic) = if !self.started || n == 0 {
            // Verlet::setup: wrap and build at xy(0), h_rate = 0, forces with v(0).
            self.tilt_start = eng.offset0;
            self.tilt = eng.offset0;
            self.h_rate = 0.0;
            self.reneighbor(eng, false)?;
            self.started = true;
            let pair = self.pair_forces(eng);
            (pair, self.body_kick_kinetic(eng, acc_n, None))
        } else {
            // The box of this step's forces (the list's rebuild test reads it).
            eng.sys.space.offset = self.tilt;
            let follow = self.follow_wraps && eng.nl.follows_wraps(l);
            let (moved2, list2) = self.kick_drift(eng, 0.5 * dt, dt / eng.sys.mass, follow);
            let list_valid = list2.map(|m2| !eng.nl.needs_rebuild_lagged(&eng.sys, m2));
            if moved2 > self.trigger2(eng) {
                self.reneighbor(eng, list_valid == Some(true))?;
            } else if list_valid == Some(false) {
                // Stale between two re-neighbourings: LAMMPS wraps nothing now.
                eng.nl.build_unwrapped(&mut eng.sys)?;
                self.between += 1;
            }
            let pair = self.pair_forces(eng);
            // fix deform, end of step n (before the kinetic tensor, which reads h_rate(t_n);
            // the kick does not read the box).
            self.tilt = self.tilt_start + g_n * l;
            self.h_rate = rate_n * l;
            (pair, self.body_kick_kinetic(eng, acc_n, Some(0.5 * dt)))
        };
        Ok(StepObs {
            step: n,
            t: n as f64 * dt,
            // The protocol's γ(t_n) and γ̇(t_n), as the deck prints them (v_gam, v_gdot); the
            // kinetic part above used h_rate, which is zero at step 0.
            gamma: g_n,
            gamma_dot: rate_n,
            pair,
            kinetic,
            volume: eng.sys.space.volume(),
            n: eng.sys.n(),
        })
    }
}
