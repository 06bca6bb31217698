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
//!    displacement of the tilted box corners since the last build (|Δxy| for simple shear),
//!    rebuild if any grain moved more than `max(0, (skin − 2D)/2)` from where it was at the
//!    build. Only then are grains wrapped, and a grain wrapped across y gets
//!    `v_x ∓= h_rate` (`remap v`), h_rate being the rate set at the end of step n−1;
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
//! Not reproduced: LAMMPS' box flip (`fix deform … flip yes` when |xy| > L/2); this mode
//! behaves like `flip no`, which is what the validation decks use. The λ-coordinate round
//! trips of LAMMPS change positions by an ulp and are not reproduced either.

use crate::md::engine::DashpotVelocity;
use rayon::prelude::*;

use super::{StepObs, StrainPath};
use crate::md::engine::Engine;
use crate::md::neighbor::NeighborError;
use crate::md::par::{self, CHUNK};
use crate::md::system::MomentumFrame;

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LammpsVerlet {
    /// Add the SLLOD body force (the deck's `sllod_force yes`).
    pub body_force: bool,
    tilt: f64,
    h_rate: f64,
    tilt_start: f64,
    tilt_hold: f64,
    xhold: Vec<[f64; 3]>,
    #[serde(skip)]
    partials: Vec<[f64; 6]>,
    started: bool,
    /// Re-neighbourings done (LAMMPS' own count, setup included).
    pub builds: u64,
}

impl LammpsVerlet {
    pub fn new(body_force: bool) -> Self {
        Self {
            body_force,
            tilt: 0.0,
            h_rate: 0.0,
            tilt_start: 0.0,
            tilt_hold: 0.0,
            xhold: Vec::new(),
            partials: Vec::new(),
            started: false,
            builds: 0,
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

    fn rebuild(&mut self, eng: &mut Engine) -> Result<(), NeighborError> {
        eng.sys.space.offset = self.tilt;
        eng.nl.build(&mut eng.sys)?;
        let m = eng.sys.mass;
        for &(i, ny) in eng.nl.wrapped() {
            eng.sys.mom[i as usize][0] -= m * ny as f64 * self.h_rate;
        }
        self.xhold.clear();
        self.xhold.extend_from_slice(&eng.sys.pos);
        self.tilt_hold = self.tilt;
        self.builds += 1;
        Ok(())
    }

    fn needs_rebuild(&self, eng: &Engine) -> bool {
        let d = (self.tilt - self.tilt_hold).abs();
        let delta = (0.5 * (eng.nl.skin - 2.0 * d)).max(0.0);
        let delta2 = delta * delta;
        par::chunks(&eng.sys.pos)
            .zip(self.xhold.par_chunks(CHUNK))
            .any(|(p, h)| {
                p.iter().zip(h).any(|(a, b)| {
                    let dx = a[0] - b[0];
                    let dy = a[1] - b[1];
                    let dz = a[2] - b[2];
                    dx * dx + dy * dy + dz * dz > delta2
                })
            })
    }

    fn pair_forces_and_body_force(
        &mut self,
        eng: &mut Engine,
        gamma_ddot: f64,
    ) -> crate::md::forces::PairSums {
        eng.sys.space.offset = self.tilt;
        let pair = eng.compute_forces(DashpotVelocity::Lab {
            image_vx: self.h_rate,
        });
        if self.body_force {
            let m = eng.sys.mass;
            for (f, r) in eng.force.iter_mut().zip(&eng.sys.pos) {
                f[0] += m * gamma_ddot * r[1];
            }
        }
        pair
    }

    fn half_kick(eng: &mut Engine, h: f64) {
        par::chunks_mut(&mut eng.sys.mom)
            .zip(eng.force.par_chunks(CHUNK))
            .for_each(|(pc, fc)| {
                for (p, f) in pc.iter_mut().zip(fc) {
                    for c in 0..3 {
                        p[c] += h * f[c];
                    }
                }
            });
    }

    /// Kinetic tensor of `compute temp/deform` with the current h_rate.
    fn kinetic(&mut self, eng: &Engine) -> [f64; 6] {
        let inv_m = 1.0 / eng.sys.mass;
        let m = eng.sys.mass;
        let u_per_y = self.h_rate / eng.sys.space.l;
        self.partials.resize(eng.sys.n().div_ceil(CHUNK), [0.0; 6]);
        par::chunks(&eng.sys.mom)
            .zip(eng.sys.pos.par_chunks(CHUNK))
            .zip(self.partials.par_iter_mut())
            .for_each(|((pc, rc), out)| {
                let mut k = [0.0; 6];
                for (p, r) in pc.iter().zip(rc) {
                    let v = [p[0] * inv_m - u_per_y * r[1], p[1] * inv_m, p[2] * inv_m];
                    k[0] += m * v[0] * v[0];
                    k[1] += m * v[1] * v[1];
                    k[2] += m * v[2] * v[2];
                    k[3] += m * v[0] * v[1];
                    k[4] += m * v[0] * v[2];
                    k[5] += m * v[1] * v[2];
                }
                *out = k;
            });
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
        let pair = if !self.started || n == 0 {
            // Verlet::setup: wrap and build at xy(0), h_rate = 0, forces with v(0).
            self.tilt_start = eng.offset0;
            self.tilt = eng.offset0;
            self.h_rate = 0.0;
            self.rebuild(eng)?;
            self.started = true;
            self.pair_forces_and_body_force(eng, acc_n)
        } else {
            Self::half_kick(eng, 0.5 * dt);
            let inv_m = dt / eng.sys.mass;
            par::chunks_mut(&mut eng.sys.pos)
                .zip(eng.sys.mom.par_chunks(CHUNK))
                .for_each(|(rc, pc)| {
                    for (r, p) in rc.iter_mut().zip(pc) {
                        for c in 0..3 {
                            r[c] += inv_m * p[c];
                        }
                    }
                });
            if self.needs_rebuild(eng) {
                self.rebuild(eng)?;
            }
            let pair = self.pair_forces_and_body_force(eng, acc_n);
            Self::half_kick(eng, 0.5 * dt);
            // fix deform, end of step n.
            self.tilt = self.tilt_start + g_n * l;
            self.h_rate = rate_n * l;
            pair
        };
        let kinetic = self.kinetic(eng);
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
