//! The Verlet list must hold every touching pair at every force evaluation, under
//! Lees–Edwards shear up to γ = 2 (image offsets of two box lengths).
mod common;

use common::*;
use granshear::contact::ContactLaw;
use granshear::integrate::SllodLeapfrog;
use granshear::neighbor::code_of;
use granshear::protocol::Waveform;
use std::collections::HashMap;

#[test]
fn every_overlapping_pair_is_listed_up_to_strain_two() {
    let mut eng = relaxed_packing(256, 0.66, ContactLaw::Hooke, 11);
    // Cosine, γ0 = 1: γ sweeps 0 → 2 → 0 over one cycle of 1571 steps.
    let sched = one_stage(0.2, Waveform::Cosine, 1.0, 0.02, 1);
    let mut integ = SllodLeapfrog::new();
    let n = eng.sys.n();
    let mut max_gamma: f64 = 0.0;
    let mut checked_pairs = 0u64;
    for step in 0..sched.total_steps() {
        let g = sched.strain(step as f64);
        max_gamma = max_gamma.max(g);
        eng.set_strain(g);
        eng.refresh_neighbors().unwrap();
        let listed: HashMap<(usize, usize), [i32; 3]> =
            eng.nl.pairs().map(|(i, j, img)| ((i, j), img)).collect();
        let space = eng.sys.space;
        for i in 0..n {
            for j in i + 1..n {
                let (d, img) = space.min_image(eng.sys.pos[i], eng.sys.pos[j]);
                let dij = 0.5 * (eng.sys.diam[i] + eng.sys.diam[j]);
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < dij * dij {
                    checked_pairs += 1;
                    let got = listed.get(&(i, j)).unwrap_or_else(|| {
                        panic!("step {step}, gamma {g}: overlapping pair ({i}, {j}) missing")
                    });
                    // The stored image must be the minimum image: same separation.
                    let shift = eng.nl.shift_table(&space)[code_of(*got) as usize];
                    let e = [
                        eng.sys.pos[i][0] - eng.sys.pos[j][0] - shift[0],
                        eng.sys.pos[i][1] - eng.sys.pos[j][1] - shift[1],
                        eng.sys.pos[i][2] - eng.sys.pos[j][2] - shift[2],
                    ];
                    for c in 0..3 {
                        assert!(
                            (e[c] - d[c]).abs() < 1e-9,
                            "step {step}: pair ({i},{j}) image {got:?} vs {img:?}"
                        );
                    }
                }
            }
        }
        integ.step(&mut eng, &sched, step, 0.0).unwrap();
    }
    assert!(max_gamma > 1.999, "strain reached {max_gamma}");
    assert!(
        eng.nl.builds > 10,
        "the list was rebuilt {} times",
        eng.nl.builds
    );
    assert!(checked_pairs > 1000);
}
