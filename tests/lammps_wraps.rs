//! The LAMMPS-order integrator lets its neighbour list follow LAMMPS' wraps
//! (`LammpsVerlet::follow_wraps`): at a re-neighbouring the list is rebuilt only if it went
//! stale, else its images are relabelled for the grains that were wrapped; and where the
//! list goes stale between two re-neighbourings it is built without wrapping anything.
//! Neither may change a bit: the forces are summed over each grain's neighbours in
//! ascending id with exact zeros for pairs that do not touch, and the image shifts are
//! taken in the frame of the last re-neighbouring either way. So a run must give the bits
//! of the run that rebuilds at every re-neighbouring (the LAMMPS schedule itself), step by
//! step, while all three paths are taken: small strain, and a strain of order one where
//! the offset passes half a box length (the reduced offset's whole box lengths change,
//! so some wraps cannot be followed and fall back to a build).

use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::forces::{Detail, ForceField};
use granshear::md::integrate::{LammpsVerlet, Stepper};
use granshear::md::order::Reorder;
use granshear::prep::random_system;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

fn start() -> Engine {
    // Random placement at φ = 0.62 (overlaps up to ~a diameter), small Δt and strong
    // damping so that the first steps stay finite and grains cross the box often.
    let sys = random_system(1500, 0.62, &[0.7, 0.8, 0.9, 1.0], 3);
    let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
    Engine::new(sorted, ForceField::paper(Normal::Hooke, 1.0, 2.0), 0.15)
}

fn sched(gamma0: f64, omega: f64) -> Schedule {
    Schedule::new(
        0.02,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0,
            omega,
            cycles: 1,
            warmup: 0,
        }],
    )
}

fn bits(v: &[[f64; 3]]) -> Vec<[u64; 3]> {
    v.iter().map(|x| x.map(f64::to_bits)).collect()
}

/// Both runs step by step; returns (re-neighbourings, of them kept, of them refused,
/// builds between) of the following run, and its list builds against the rebuilding
/// run's.
fn compare(gamma0: f64, omega: f64, steps: u64) -> ([u64; 4], u64, u64) {
    let sched = sched(gamma0, omega);
    let mut a = start();
    LammpsVerlet::to_lab_frame(&mut a, &sched);
    let mut b = a.clone();
    let mut rebuilding = LammpsVerlet::new(true);
    rebuilding.follow_wraps = false;
    let mut sa = Stepper::Lammps(rebuilding);
    let mut sb = Stepper::Lammps(LammpsVerlet::new(true));
    for n in 0..steps {
        let detail = if n % 5 == 0 {
            Detail::Full
        } else {
            Detail::Lean
        };
        a.detail = detail;
        b.detail = detail;
        let oa = sa.step(&mut a, &sched, n).expect("step");
        let ob = sb.step(&mut b, &sched, n).expect("step");
        let shown = if detail == Detail::Full { 6 } else { 4 };
        for c in 0..shown {
            assert_eq!(
                oa.pair.virial[c].to_bits(),
                ob.pair.virial[c].to_bits(),
                "γ0 {gamma0}, step {n}: virial {c}"
            );
        }
        assert_eq!(oa.pair.contacts, ob.pair.contacts, "γ0 {gamma0}, step {n}");
        assert_eq!(oa.pair.energy.to_bits(), ob.pair.energy.to_bits());
        assert_eq!(oa.kinetic.map(f64::to_bits), ob.kinetic.map(f64::to_bits));
        assert!(
            bits(&a.force) == bits(&b.force),
            "γ0 {gamma0}, step {n}: forces"
        );
        assert!(
            bits(&a.sys.pos) == bits(&b.sys.pos) && bits(&a.sys.mom) == bits(&b.sys.mom),
            "γ0 {gamma0}, step {n}: state"
        );
    }
    let (Stepper::Lammps(la), Stepper::Lammps(lb)) = (&sa, &sb) else {
        unreachable!()
    };
    assert_eq!(
        la.reneighbors, lb.reneighbors,
        "the re-neighbouring schedule is LAMMPS'"
    );
    assert_eq!(
        la.reneighbors, a.nl.builds,
        "rebuilding at every re-neighbouring"
    );
    assert_eq!(
        b.sys.space.offset.to_bits(),
        a.sys.space.offset.to_bits(),
        "same box"
    );
    (
        [lb.reneighbors, lb.kept, lb.refused, lb.between],
        b.nl.builds,
        a.nl.builds,
    )
}

#[test]
fn following_lammps_wraps_changes_no_bit() {
    // Small strain: the reduced offset never changes its whole box lengths.
    let ([events, kept, refused, between], builds, rebuilt) = compare(0.05, 0.5, 600);
    println!("γ0 0.05: {events} re-neighbourings, {kept} kept, {refused} refused, {between} builds between; list builds {builds} against {rebuilt}");
    assert!(kept > 0 && between > 0, "both paths taken");
    assert_eq!(refused, 0);
    assert!(builds < rebuilt, "fewer builds: {builds} against {rebuilt}");
    // Large strain: γ reaches 2, the offset two box lengths.
    let sched = sched(1.0, 0.4);
    let top = (0..500).map(|n| sched.strain(n as f64)).fold(0.0, f64::max);
    assert!(top > 0.5, "the offset must pass L/2");
    let ([events, kept, refused, between], builds, rebuilt) = compare(1.0, 0.4, 500);
    println!("γ0 1: {events} re-neighbourings, {kept} kept, {refused} refused, {between} builds between; list builds {builds} against {rebuilt}");
    assert!(kept > 0 && between > 0 && refused > 0, "all paths taken");
}
