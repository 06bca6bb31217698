//! Two-grain head-on collisions against the analytic solution.
//!
//! Linear spring with dashpot, reduced mass μ = m/2: δ'' = −(k/μ) δ − (η/μ) δ'. With
//! k = m = 1, η = 1: ω₀² = 2, ζω₀ = 1, ω_d = 1, so δ(t) = (v₀/ω_d) e^{−t} sin t, the
//! contact lasts t_c = π/ω_d = π τ and the restitution coefficient is e = exp(−π) =
//! 0.0432139 (the paper's 0.043).
mod common;

use common::*;
use granshear::md::contact::Normal;

/// (restitution coefficient, contact duration) of one collision at time step dt.
fn collide(law: Normal, eta: f64, v0: f64, dt: f64) -> (f64, f64) {
    collide_gap(law, eta, v0, dt, 0.01)
}

fn collide_gap(law: Normal, eta: f64, v0: f64, dt: f64, gap: f64) -> (f64, f64) {
    let mut eng = two_grains(law, eta, gap, v0);
    let mut first: Option<u64> = None;
    let mut last = 0u64;
    let mut done_at: Option<u64> = None;
    let max_steps = ((gap / v0 + 20.0) / dt) as u64;
    let mut n_seen = 0;
    run_until(&mut eng, dt, max_steps, |o| {
        n_seen += 1;
        if o.pair.contacts > 0 {
            first.get_or_insert(o.step);
            last = o.step;
        } else if first.is_some() {
            done_at = Some(o.step);
            return true;
        }
        false
    });
    assert!(
        done_at.is_some(),
        "collision did not finish in {n_seen} steps"
    );
    let vrel = (eng.sys.mom[1][0] - eng.sys.mom[0][0]) / eng.sys.mass;
    let duration = (last - first.unwrap() + 1) as f64 * dt;
    (vrel / v0, duration)
}

#[test]
fn linear_spring_restitution_is_exp_minus_pi_first_order_in_dt() {
    let exact = (-std::f64::consts::PI).exp();
    let (e, tc) = collide(Normal::Hooke, 1.0, 0.1, 1e-4);
    let rel = (e - exact).abs() / exact;
    let dtc = (tc - std::f64::consts::PI).abs();
    println!(
        "dt = 1e-4: e = {e:.9}, rel err {rel:.3e}; contact duration {tc:.6}, |t_c - pi| {dtc:.3e}"
    );
    // First order in dt: measured 1.3e-4 = 1.3 dt, held at 1e-3 (10 dt). The contact time
    // is counted in whole steps: one step of counting plus the O(dt) shift of the lagged
    // dashpot, so held at two steps (measured 0.93 step).
    assert!(rel < 1e-3, "e = {e}, exact {exact}, rel err {rel:e}");
    assert!(
        dtc < 2e-4,
        "contact duration {tc}: more than two steps off pi"
    );
    // Order of convergence: the dashpot switches on and off abruptly (the contact begins
    // and ends at a phase within a step that changes with dt) and sees a half-step-old
    // velocity, so the error is first order with a coefficient that jitters from one dt
    // to the next. Fit the slope of ln|err| against ln dt over more than two decades.
    let pts: Vec<(f64, f64)> = (0..16)
        .map(|k| {
            let dt = 1e-2 * 0.5f64.powf(k as f64 / 2.0);
            let err = (collide(Normal::Hooke, 1.0, 0.1, dt).0 - exact).abs();
            (dt.ln(), err.ln())
        })
        .collect();
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    println!("fitted order of convergence {slope:.4}");
    // First order; the fit over 16 jittering points is held to ±0.15.
    assert!(
        (0.85..1.15).contains(&slope),
        "convergence order {slope}, expected 1"
    );
}

/// Restitution at the production time step: the band e = 0.01045 … 0.01761 published in
/// docs/physics.md. The run is deterministic, so the ends are held to 5e-5 (five units of
/// the last published digit): a change of the dashpot or of the step order moves them.
#[test]
fn restitution_at_production_dt() {
    let exact = (-std::f64::consts::PI).exp();
    // Average over the phase at which the contact begins within a step.
    let es: Vec<f64> = (0..20)
        .map(|k| {
            let gap = 0.01 + 0.02 * k as f64 / 20.0;
            collide_gap(Normal::Hooke, 1.0, 0.1, 0.2, gap).0
        })
        .collect();
    let (lo, hi) = es
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    println!("dt = 0.2: e in [{lo:.5}, {hi:.5}] over onset phases (exact {exact:.5})");
    assert!(
        hi < exact,
        "at dt = 0.2 the lagged dashpot dissipates more: e = {lo}..{hi}"
    );
    assert!(
        (lo - 0.01045).abs() < 5e-5 && (hi - 0.01761).abs() < 5e-5,
        "e = {lo}..{hi} at dt = 0.2, docs/physics.md publishes 0.01045..0.01761"
    );
}

#[test]
fn restitution_does_not_depend_on_approach_speed_for_the_linear_spring() {
    let a = collide(Normal::Hooke, 1.0, 0.01, 1e-3).0;
    let b = collide(Normal::Hooke, 1.0, 0.3, 1e-3).0;
    let rel = (a - b).abs() / a.max(b);
    println!("e(v0 = 0.01) = {a:.12}, e(v0 = 0.3) = {b:.12}, rel diff {rel:.3e}");
    // Measured 4.0e-7 at dt = 1e-3 (the onset phase differs between the two speeds).
    assert!(rel < 2e-5, "{a} vs {b}: rel diff {rel:e}");
}

#[test]
fn hertz_elastic_collision_conserves_kinetic_energy() {
    let v0 = 0.1;
    let mut eng = two_grains(Normal::Hertz, 0.0, 0.01, v0);
    let ke0 = 0.25 * v0 * v0; // two grains, m = 1, ±v0/2
    let mut touched = false;
    run_until(&mut eng, 0.01, 100_000, |o| {
        touched |= o.pair.contacts > 0;
        touched && o.pair.contacts == 0
    });
    assert!(touched);
    let ke1: f64 = eng.sys.mom.iter().map(|p| 0.5 * p[0] * p[0]).sum();
    let rel = ((ke1 - ke0) / ke0).abs();
    println!("Hertz elastic collision: |dKE|/KE = {rel:.3e}");
    // Measured 5.6e-7 (docs/physics.md): the leapfrog's energy error left when the
    // grains part; held at 100× that.
    assert!(rel < 5e-5, "KE before {ke0}, after {ke1}");
    assert!(
        eng.sys.mom[0][0] < 0.0,
        "grains separate after the collision"
    );
}
