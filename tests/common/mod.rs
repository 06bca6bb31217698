//! Shared builders for the integration tests.
#![allow(dead_code)]

use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::forces::ForceField;
use granshear::md::integrate::SllodLeapfrog;
use granshear::md::space::LeBox;
use granshear::md::system::System;
use granshear::prep::{random_system, relax};
use granshear::run::scene::Preparation;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

pub const MIX: [f64; 4] = [0.7, 0.8, 0.9, 1.0];

pub fn ff(law: Normal, eta: f64) -> ForceField {
    ForceField::paper(law, 1.0, eta)
}

/// A FIRE-relaxed random packing of the default four-species mix.
pub fn relaxed_packing(n: usize, phi: f64, law: Normal, seed: u64) -> Engine {
    let sys = random_system(n, phi, &MIX, seed);
    let mut eng = Engine::new(sys, ff(law, 1.0), 0.2);
    let prep = Preparation::default();
    granshear::md::par::on_pool(|| {
        relax(
            &mut eng,
            granshear::prep::Relaxer::Fire,
            &prep,
            0.2,
            |_, _| {},
        )
        .expect("packing relaxes")
    });
    eng
}

/// Two grains of diameter 1 on the x axis of a large box, approaching with relative speed v0.
pub fn two_grains(law: Normal, eta: f64, gap: f64, v0: f64) -> Engine {
    let l = 10.0;
    let sys = System {
        space: LeBox::new(l),
        pos: vec![
            [5.0 - 0.5 - gap / 2.0, 5.0, 5.0],
            [5.0 + 0.5 + gap / 2.0, 5.0, 5.0],
        ],
        mom: vec![[0.5 * v0, 0.0, 0.0], [-0.5 * v0, 0.0, 0.0]],
        frame: granshear::md::system::MomentumFrame::Peculiar,
        diam: vec![1.0, 1.0],
        species: vec![0, 0],
        species_diameters: vec![1.0],
        mass: 1.0,
    };
    Engine::new(sys, ff(law, eta), 0.2)
}

/// FCC crystal of equal spheres (d = 1), cube axes along x, y, z, `cells`³ unit cells,
/// nearest neighbours overlapping by `overlap`.
pub fn fcc(cells: usize, overlap: f64, law: Normal, eta: f64) -> Engine {
    let a = (1.0 - overlap) * 2f64.sqrt();
    let l = a * cells as f64;
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let mut pos = Vec::new();
    for i in 0..cells {
        for j in 0..cells {
            for k in 0..cells {
                for b in &basis {
                    pos.push([
                        (i as f64 + b[0] + 0.25) * a,
                        (j as f64 + b[1] + 0.25) * a,
                        (k as f64 + b[2] + 0.25) * a,
                    ]);
                }
            }
        }
    }
    let n = pos.len();
    let sys = System {
        space: LeBox::new(l),
        pos,
        mom: vec![[0.0; 3]; n],
        frame: granshear::md::system::MomentumFrame::Peculiar,
        diam: vec![1.0; n],
        species: vec![0; n],
        species_diameters: vec![1.0],
        mass: 1.0,
    };
    Engine::new(sys, ff(law, eta), 0.2)
}

pub fn one_stage(dt: f64, waveform: Waveform, gamma0: f64, omega: f64, cycles: u64) -> Schedule {
    Schedule::new(
        dt,
        &[StageSpec {
            waveform,
            gamma0,
            omega,
            cycles,
            warmup: 0,
        }],
    )
}

/// Run `steps` steps without shear.
pub fn run_free(
    eng: &mut Engine,
    dt: f64,
    steps: u64,
    mut each: impl FnMut(&granshear::md::integrate::StepObs, &Engine),
) {
    let sched = Schedule::new(dt, &[]);
    let mut integ = SllodLeapfrog::new();
    for n in 0..steps {
        let o = integ.step(eng, &sched, n, 0.0).expect("step");
        each(&o, eng);
    }
}

/// Run without shear until `stop` returns true (or `max_steps`).
pub fn run_until(
    eng: &mut Engine,
    dt: f64,
    max_steps: u64,
    mut stop: impl FnMut(&granshear::md::integrate::StepObs) -> bool,
) {
    let sched = Schedule::new(dt, &[]);
    let mut integ = SllodLeapfrog::new();
    for n in 0..max_steps {
        let o = integ.step(eng, &sched, n, 0.0).expect("step");
        if stop(&o) {
            return;
        }
    }
}

/// Analytic affine shear modulus and pressure of the compressed FCC crystal.
///
/// With pair energy φ(r), φ' = −k δ^Δ, φ'' = k Δ δ^{Δ−1} (δ = 1 − r), the stress
/// S = V⁻¹ Σ φ'(r) x y / r under x → x + γ y gives
/// G = V⁻¹ Σ_pairs [(φ'' − φ'/r) x² y²/r² + φ' y²/r] (Born term + pre-stress term).
/// Per grain, over its 6 pairs of nearest neighbours at (a/2)(±1, ±1, 0) and permutations:
/// Σ x²y²/r² = r²/2 and Σ y²/r = 2 r. Hence
/// G = ρ [(k Δ δ^{Δ−1} + k δ^Δ / r) r²/2 − 2 k δ^Δ r], and P = (3V)⁻¹ Σ r k δ^Δ = 2 ρ r k δ^Δ.
/// The affine bulk modulus: with 6 pairs per grain at distance r, (9V)⁻¹ Σ φ″ r² =
/// (2/3) ρ φ″ r², so K = (2/3) ρ φ″ r² + (2/3) P. Returns (G, P, K).
pub fn fcc_analytic(law: Normal, overlap: f64) -> (f64, f64, f64) {
    let a = (1.0 - overlap) * 2f64.sqrt();
    let rho = 4.0 / (a * a * a);
    let r = 1.0 - overlap;
    let (f, kk) = (
        law.force(1.0, overlap, 0.25),
        law.stiffness(1.0, overlap, 0.25),
    );
    let g = rho * ((kk + f / r) * r * r / 2.0 - 2.0 * f * r);
    let p = 2.0 * rho * r * f;
    let k = 2.0 / 3.0 * rho * kk * r * r + 2.0 / 3.0 * p;
    (g, p, k)
}
