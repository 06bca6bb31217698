//! Conservation laws: total energy without damping (second order in dt, no drift) and
//! total peculiar momentum with damping and shear.
mod common;

use common::*;
use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::integrate::SllodLeapfrog;
use granshear::shear::protocol::Waveform;
use rand::{Rng, SeedableRng};

/// Random peculiar momenta with kinetic energy `ke` per grain and zero total momentum.
fn thermalise(eng: &mut Engine, ke: f64, seed: u64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n = eng.sys.n();
    let mut p: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                rng.gen::<f64>() - 0.5,
                rng.gen::<f64>() - 0.5,
                rng.gen::<f64>() - 0.5,
            ]
        })
        .collect();
    let mut mean = [0.0; 3];
    for v in &p {
        for c in 0..3 {
            mean[c] += v[c] / n as f64;
        }
    }
    let mut k = 0.0;
    for v in &mut p {
        for c in 0..3 {
            v[c] -= mean[c];
            k += 0.5 * v[c] * v[c];
        }
    }
    let s = (ke * n as f64 / k).sqrt();
    for v in &mut p {
        for c in 0..3 {
            v[c] *= s;
        }
    }
    eng.sys.mom = p;
}

/// (amplitude = max − min of the total-energy error, drift, mean total energy).
fn energy_run(base: &Engine, dt: f64, steps: u64) -> (f64, f64, f64) {
    let mut eng = base.clone();
    eng.ff.eta = 0.0;
    let mut e = Vec::with_capacity(steps as usize);
    run_free(&mut eng, dt, steps, |o, _| {
        e.push(o.kinetic_energy() + o.pair.energy)
    });
    let (lo, hi) = e
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let m = e.len() / 10;
    let first = e[..m].iter().sum::<f64>() / m as f64;
    let last = e[e.len() - m..].iter().sum::<f64>() / m as f64;
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    (hi - lo, last - first, mean)
}

fn check_energy(law: Normal, seed: u64) {
    let mut base = relaxed_packing(256, 0.70, law, seed);
    thermalise(&mut base, 1e-6, seed + 100);
    let (a1, d1, e1) = energy_run(&base, 0.05, 10_000);
    let (a2, d2, e2) = energy_run(&base, 0.025, 10_000);
    let ratio = a1 / a2;
    println!("{law:?}: amplitude {a1:.3e} (dt 0.05), {a2:.3e} (dt 0.025), ratio {ratio:.5}; drift {d1:.2e}, {d2:.2e}; E {e1:.6e}; relative drift {:.2e}, {:.2e}", (d1 / e1).abs(), (d2 / e2).abs());
    // Measured ratio 4.000 (Hooke) and 4.001 (Hertz): |ratio − 4| ≤ 1e-3, held at 0.1.
    assert!(
        (ratio - 4.0).abs() <= 0.1,
        "{law:?}: energy-error amplitude ratio {ratio}, expected 4 ± 0.1 (second order)"
    );
    // Measured relative drift (docs/physics.md): ≤ 5.1e-8 at dt 0.05, ≤ 2.4e-9 at
    // dt 0.025; held at about 100× that.
    for (d, e, tol) in [(d1, e1, 5e-6), (d2, e2, 3e-7)] {
        assert!(
            d.abs() < tol * e,
            "{law:?}: energy drift {d:e} of total {e:e} (tolerance {tol:e} of E)"
        );
    }
}

#[test]
fn energy_is_second_order_without_drift_hooke() {
    check_energy(Normal::Hooke, 3);
}

#[test]
fn energy_is_second_order_without_drift_hertz() {
    check_energy(Normal::Hertz, 4);
}

#[test]
fn peculiar_momentum_is_conserved_with_damping_and_shear() {
    let mut eng = relaxed_packing(256, 0.66, Normal::Hooke, 5);
    thermalise(&mut eng, 1e-6, 7);
    let p0 = eng.sys.total_momentum();
    let scale: f64 = eng
        .sys
        .mom
        .iter()
        .map(|p| p[0].abs() + p[1].abs() + p[2].abs())
        .sum();
    for (waveform, g0) in [(Waveform::Sine, 0.05), (Waveform::Cosine, 0.5)] {
        let sched = one_stage(0.2, waveform, g0, 0.01, 1);
        let mut integ = SllodLeapfrog::new();
        let mut worst = 0.0f64;
        for n in 0..sched.total_steps() {
            integ.step(&mut eng, &sched, n, 0.0).unwrap();
            let p = eng.sys.total_momentum();
            for c in 0..3 {
                worst = worst.max((p[c] - p0[c]).abs());
            }
        }
        println!("{waveform:?}: max |P(t) - P(0)| = {worst:.3e} (sum |p| = {scale:.3e})");
        // Round-off: a few ulps of the summed force per step, accumulated over the run.
        assert!(
            worst < 1e-13,
            "{waveform:?}: total peculiar momentum moved by {worst:e} (sum |p| = {scale:e})"
        );
    }
}
