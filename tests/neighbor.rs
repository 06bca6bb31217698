//! The Verlet list must hold every touching pair at every force evaluation, under
//! Lees–Edwards shear up to γ = 2 (image offsets of two box lengths).
mod common;

use common::*;
use granshear::md::contact::Normal;
use granshear::md::integrate::SllodLeapfrog;
use granshear::md::neighbor::code_of;
use granshear::shear::protocol::Waveform;
use std::collections::HashMap;

#[test]
fn every_overlapping_pair_is_listed_up_to_strain_two() {
    let mut eng = relaxed_packing(256, 0.66, Normal::Hooke, 11);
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

/// At any skin the list holds exactly the pairs within `d_ij + skin` (brute force, minimum
/// image under the offset), each row ascending. The large skins make rows longer than the
/// first build's width, so the list must grow its width and refill.
#[test]
fn list_is_exactly_the_pairs_within_the_cutoff_at_any_skin() {
    let n = 500;
    let mut sys = granshear::prep::random_system(n, 0.5, &MIX, 3);
    for (skin, gamma) in [(0.1, 0.0), (0.3, 0.37), (0.9, 1.6), (0.05, 2.0)] {
        sys.space.offset = gamma * sys.space.l;
        let mut nl = granshear::md::neighbor::NeighborList::new(skin);
        nl.build(&mut sys).unwrap();
        let listed: HashMap<(usize, usize), [i32; 3]> =
            nl.pairs().map(|(i, j, img)| ((i, j), img)).collect();
        assert_eq!(listed.len(), nl.len(), "a pair is listed twice");
        let mut expected = 0usize;
        let mut longest = 0usize;
        for i in 0..n {
            let row: Vec<usize> = nl.pairs().filter(|p| p.0 == i).map(|p| p.1).collect();
            assert!(row.windows(2).all(|w| w[0] < w[1]), "row {i} not ascending");
            longest = longest.max(row.len());
            for j in i + 1..n {
                let (d, img) = sys.space.min_image(sys.pos[i], sys.pos[j]);
                let rc = 0.5 * (sys.diam[i] + sys.diam[j]) + skin;
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if (r2 - rc * rc).abs() < 1e-9 {
                    continue; // on the cut-off: either answer is right
                }
                if r2 < rc * rc {
                    expected += 1;
                    let got = listed.get(&(i, j)).unwrap_or_else(|| {
                        panic!("skin {skin}, gamma {gamma}: pair ({i}, {j}) missing")
                    });
                    // Images are stored relative to the reduced offset: compare separations.
                    let sh = nl.shift_table(&sys.space)[code_of(*got) as usize];
                    for c in 0..3 {
                        let e = sys.pos[i][c] - sys.pos[j][c] - sh[c];
                        assert!(
                            (e - d[c]).abs() < 1e-9,
                            "skin {skin}: pair ({i}, {j}) image {got:?}, minimum image {img:?}"
                        );
                    }
                } else {
                    assert!(
                        !listed.contains_key(&(i, j)),
                        "skin {skin}: pair ({i}, {j}) beyond the cut-off is listed"
                    );
                }
            }
        }
        assert!(expected > n, "too few pairs ({expected}) to test anything");
        if skin > 0.8 {
            assert!(
                longest > 16,
                "rows of {longest} do not exercise the width growth"
            );
        }
    }
}
