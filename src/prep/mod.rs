//! Making the packing a shear run starts from: random placement and relaxation (FIRE or
//! the paper's damped MD), or a configuration read from a LAMMPS data file.
//!
//! The paper places grains at random and waits until the kinetic energy of every grain is
//! below 1e-14 k d0^(1+Δ). Damping acts only at contacts, so a grain without contacts
//! (below jamming, or a rattler in its cage) only slows down when it hits something, like
//! a granular gas; damped relaxation therefore offers an optional weak global drag, used
//! during preparation only. FIRE additionally requires the largest net force on a grain
//! to be below a tolerance. Both stop with a clear error at their step cap. A packing
//! ends at rest: momenta are zeroed once the criterion holds.

pub mod fire;

use crate::md::engine::DashpotVelocity;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::md::engine::Engine;
use crate::md::forces::{contact_pairs, rattlers_and_z};
use crate::md::integrate::{AtRest, SllodLeapfrog};
use crate::md::neighbor::NeighborError;
use crate::md::space::{box_edge, LeBox};
use crate::md::system::System;
use crate::prep::fire::{fire, FireParams};
use crate::run::scene::Preparation;
use crate::shear::observables::{kinetic_tensor, Stress};

#[derive(Debug, thiserror::Error)]
pub enum PrepError {
    #[error(transparent)]
    Neighbor(#[from] NeighborError),
    #[error(
        "{method} relaxation did not converge within preparation.max_steps = {steps}: largest grain kinetic energy {ke:.3e} (threshold {ke_tol:.1e}), largest net force {f:.3e}{hint}"
    )]
    NotConverged {
        method: &'static str,
        steps: u64,
        ke: f64,
        ke_tol: f64,
        f: f64,
        hint: &'static str,
    },
}

/// What the preparation did and where it ended.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct PrepReport {
    pub method: String,
    pub steps: u64,
    pub wall_s: f64,
    pub n: usize,
    pub phi: f64,
    pub l: f64,
    /// Pressure of the relaxed packing (k d0^(Δ−2)).
    pub pressure: f64,
    /// Mean contact number without rattlers.
    pub z: f64,
    pub rattlers: usize,
    pub max_force: f64,
    /// Largest grain kinetic energy when the criterion was met (before zeroing momenta).
    pub max_grain_ke: f64,
    pub max_overlap: f64,
    pub neighbor_builds: u64,
}

/// N grains of the given species in equal numbers (species s holds ids s·N/S .. (s+1)·N/S),
/// placed uniformly at random in the cube of volume fraction φ.
pub fn random_system(n: usize, phi: f64, diameters: &[f64], seed: u64) -> System {
    let species = species_of(n, diameters.len());
    let diam: Vec<f64> = species.iter().map(|&s| diameters[s as usize]).collect();
    let l = box_edge(&diam, phi);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pos = (0..n)
        .map(|_| {
            [
                rng.gen::<f64>() * l,
                rng.gen::<f64>() * l,
                rng.gen::<f64>() * l,
            ]
        })
        .collect();
    System {
        space: LeBox::new(l),
        pos,
        mom: vec![[0.0; 3]; n],
        frame: crate::md::system::MomentumFrame::Peculiar,
        diam,
        species,
        species_diameters: diameters.to_vec(),
        mass: 1.0,
    }
}

/// Species of grains 0..n for `ns` species in equal numbers, in blocks of n/ns ids.
pub fn species_of(n: usize, ns: usize) -> Vec<u32> {
    let per = (n / ns).max(1);
    (0..n).map(|i| (i / per).min(ns - 1) as u32).collect()
}

/// How a random packing is relaxed: the scene's `method` without `file`, which is no
/// relaxation at all (a start read from a file is used as it is), so it cannot be passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Relaxer {
    Fire,
    Damped,
}

/// Relax `eng` in place by `method`; `prep` gives the tolerances and the step cap.
pub fn relax(
    eng: &mut Engine,
    method: Relaxer,
    prep: &Preparation,
    dt: f64,
    progress: impl FnMut(u64, f64) + Send,
) -> Result<PrepReport, PrepError> {
    // On a pool worker, as the shear loop (see `fire::fire`): same results, no wake-up per
    // parallel region.
    crate::md::par::on_pool(|| relax_on_pool(eng, method, prep, dt, progress))
}

fn relax_on_pool(
    eng: &mut Engine,
    method: Relaxer,
    prep: &Preparation,
    dt: f64,
    mut progress: impl FnMut(u64, f64) + Send,
) -> Result<PrepReport, PrepError> {
    let t0 = Instant::now();
    let (method, steps, ke_end) = match method {
        Relaxer::Fire => {
            let out = fire(
                eng,
                &if prep.fire_soft_contacts {
                    FireParams::for_dt(dt).with_soft_contacts()
                } else {
                    FireParams::for_dt(dt)
                },
                prep.force_tolerance,
                prep.ke_threshold,
                prep.max_steps,
                &mut progress,
            )?;
            if !out.converged {
                return Err(PrepError::NotConverged {
                    method: "FIRE",
                    steps: out.steps,
                    ke: out.max_grain_ke,
                    ke_tol: prep.ke_threshold,
                    f: out.max_force,
                    hint: " (raise preparation.max_steps or preparation.force_tolerance)",
                });
            }
            ("fire", out.steps, out.max_grain_ke)
        }
        Relaxer::Damped => {
            let sched = AtRest { dt };
            let mut integ = SllodLeapfrog::new();
            let mut step = 0u64;
            loop {
                integ.step(eng, &sched, step, prep.drag)?;
                step += 1;
                let ke = eng.sys.max_grain_ke();
                if step.is_multiple_of(100) {
                    progress(step, ke);
                }
                if ke < prep.ke_threshold {
                    break;
                }
                if step >= prep.max_steps {
                    return Err(PrepError::NotConverged {
                        method: "damped-MD",
                        steps: step,
                        ke,
                        ke_tol: prep.ke_threshold,
                        f: eng.max_force(),
                        hint: if prep.drag == 0.0 {
                            " (free grains only cool by collisions: set preparation.drag, e.g. 0.01, or raise preparation.max_steps)"
                        } else {
                            " (raise preparation.max_steps or preparation.drag)"
                        },
                    });
                }
            }
            let ke = eng.sys.max_grain_ke();
            eng.sys.zero_momenta();
            ("damped", step, ke)
        }
    };
    let mut report = static_report(eng)?;
    report.method = method.into();
    report.steps = steps;
    report.wall_s = t0.elapsed().as_secs_f64();
    report.max_grain_ke = ke_end;
    Ok(report)
}

/// Pressure, contacts and residual force of the engine's current configuration, with the
/// momenta as they are (zero for a packing at rest).
pub fn static_report(eng: &mut Engine) -> Result<PrepReport, NeighborError> {
    let max_ke = eng.sys.max_grain_ke();
    eng.refresh_neighbors()?;
    let pair = eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.0 });
    let kinetic = kinetic_tensor(&eng.sys.mom, eng.sys.mass);
    let pressure = Stress::new(pair.virial, kinetic, eng.sys.space.volume()).pressure();
    let (rattler, z) = rattlers_and_z(eng.sys.n(), &contact_pairs(&eng.sys, &eng.nl));
    Ok(PrepReport {
        method: "none".into(),
        steps: 0,
        wall_s: 0.0,
        n: eng.sys.n(),
        phi: eng.sys.phi(),
        l: eng.sys.space.l,
        pressure,
        z,
        rattlers: rattler.iter().filter(|r| **r).count(),
        max_force: eng.max_force(),
        max_grain_ke: max_ke,
        max_overlap: pair.max_overlap,
        neighbor_builds: eng.nl.builds,
    })
}
