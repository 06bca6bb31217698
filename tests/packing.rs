//! Relaxed random packings above and below jamming.
mod common;

use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::forces::ForceField;
use granshear::prep::{random_system, relax, Relaxer};
use granshear::run::scene::Preparation;

fn packing(
    phi: f64,
    method: Relaxer,
    drag: f64,
    seed: u64,
) -> (Engine, granshear::prep::PrepReport) {
    let sys = random_system(256, phi, &common::MIX, seed);
    let mut eng = Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, 1.0), 0.2);
    let prep = Preparation {
        drag,
        max_steps: 400_000,
        ..Preparation::default()
    };
    let rep = relax(&mut eng, method, &prep, 0.2, |_, _| {})
        .expect("relaxation ends within its step cap");
    (eng, rep)
}

#[test]
fn fire_packing_above_jamming_is_jammed_and_at_rest() {
    for seed in [1, 2] {
        let (eng, rep) = packing(0.66, Relaxer::Fire, 0.0, seed);
        println!("phi 0.66 seed {seed}: {rep:?}");
        assert!(rep.max_grain_ke < 1e-14);
        assert!(eng.sys.max_grain_ke() < 1e-14);
        assert!(rep.max_force <= 1e-12);
        assert!(rep.pressure > 1e-6, "P = {}", rep.pressure);
        assert!(
            rep.z > 6.0,
            "Z = {} without {} rattlers",
            rep.z,
            rep.rattlers
        );
    }
}

/// The paper's damped MD, with a weak global drag: with the dashpot alone a rattler that
/// has lost its contacts crosses its cage in ~1e5 steps at the speeds left near the
/// threshold, and only cools at each rare collision (measured with seed 3: after 4e5
/// steps the largest grain KE was still 3.0e-12, on a grain with net force 4e-15).
#[test]
fn damped_md_packing_above_jamming_reaches_the_paper_threshold() {
    let (_eng, rep) = packing(0.66, Relaxer::Damped, 0.01, 3);
    println!("damped phi 0.66: {rep:?}");
    assert!(rep.max_grain_ke < 1e-14);
    assert!(rep.pressure > 1e-6, "P = {}", rep.pressure);
    assert!(rep.z > 6.0, "Z = {}", rep.z);
}

#[test]
fn packing_below_jamming_has_no_pressure() {
    let (_e, rep) = packing(0.60, Relaxer::Fire, 0.0, 4);
    println!("phi 0.60 FIRE: {rep:?}");
    // What is left is the overlap FIRE leaves at net forces ≤ 1e-12: measured P = 3.2e-13.
    assert!(rep.pressure < 3e-11, "P = {}", rep.pressure);
    // Damped MD below jamming needs the global drag to stop the free grains.
    let (_e, rep) = packing(0.60, Relaxer::Damped, 0.05, 4);
    println!("phi 0.60 damped+drag: {rep:?}");
    // Measured P = 0 (no contact left).
    assert!(rep.pressure < 3e-11, "P = {}", rep.pressure);
    assert!(rep.max_grain_ke < 1e-14);
}

/// `preparation.fire_soft_contacts`: FIRE's largest step follows the stiffest contact.
/// Hooke (k = 1) is bit for bit the fixed-step FIRE; a Hertz packing near jamming (soft
/// contacts) relaxes to the same tolerances in fewer steps.
#[test]
fn fire_soft_contacts_keep_hooke_bits_and_speed_up_soft_hertz() {
    let run = |law: Normal, phi: f64, soft: bool| {
        let sys = random_system(256, phi, &common::MIX, 3);
        let mut eng = Engine::new(sys, ForceField::paper(law, 1.0, 1.0), 0.2);
        let prep = Preparation {
            fire_soft_contacts: soft,
            max_steps: 1_000_000,
            ..Preparation::default()
        };
        let rep = relax(&mut eng, Relaxer::Fire, &prep, 0.2, |_, _| {}).expect("relaxes");
        (eng, rep)
    };
    let (a, ra) = run(Normal::Hooke, 0.66, false);
    let (b, rb) = run(Normal::Hooke, 0.66, true);
    assert_eq!(ra.steps, rb.steps);
    assert!(a
        .sys
        .pos
        .iter()
        .zip(&b.sys.pos)
        .all(|(p, q)| p.iter().zip(q).all(|(x, y)| x.to_bits() == y.to_bits())));
    let (_, fixed) = run(Normal::Hertz, 0.645, false);
    let (_, soft) = run(Normal::Hertz, 0.645, true);
    println!(
        "Hertz phi 0.645: fixed {} steps (P {:.3e}), soft {} steps (P {:.3e})",
        fixed.steps, fixed.pressure, soft.steps, soft.pressure
    );
    // Measured: 20624 steps fixed (P 4.26e-5), 3284 soft (P 2.40e-4: another path ends in
    // another minimum of a packing this close to jamming), a factor 6.3.
    assert!(soft.max_force <= 1e-12 && soft.max_grain_ke < 1e-14);
    assert!(
        3 * soft.steps < fixed.steps,
        "soft {} against fixed {} steps",
        soft.steps,
        fixed.steps
    );
}
