//! The spatial renumbering before shear (`neighbor.sort`, src/order.rs) is internal: a run
//! with it writes the same grains under the same ids as a run without it, and agrees with
//! it to round-off at small amplitude, for both integrators.
use granshear::io::data::read_data;
use granshear::io::dump::read_dump;
use granshear::run::scene::Scene;
use std::path::Path;

fn run(dir: &Path, integrator: &str, sort: bool) -> granshear::run::RunSummary {
    let text = format!(
        "name = \"order\"\nn = 256\nphi = 0.68\nseed = 5\nintegrator = \"{integrator}\"\n\
         [neighbor]\nsort = {sort}\n\
         [[stage]]\nprotocol = \"sine\"\ngamma0 = 1e-4\nomega = 0.05\n\
         [output]\nsample_every = 1\nplots = false\n"
    );
    let scene = Scene::from_toml(&text, dir).unwrap();
    granshear::run::run(&scene, dir, &mut |_| {}).unwrap()
}

#[test]
fn sorted_and_unsorted_runs_write_the_same_grains() {
    for integ in ["sllod", "lammps"] {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b) = (tmp.path().join("sorted"), tmp.path().join("plain"));
        let sa = run(&a, integ, true);
        let sb = run(&b, integ, false);
        let ga = sa.stages[0].g_storage;
        let gb = sb.stages[0].g_storage;
        println!(
            "{integ}: G' sorted {ga:.17e} vs plain {gb:.17e}: rel {:.2e}",
            ((ga - gb) / gb).abs()
        );
        assert!(
            (ga - gb).abs() <= 1e-11 * gb.abs(),
            "{integ}: G' {ga} (sorted) vs {gb}"
        );
        let fa = read_data(&a.join("final.data")).unwrap();
        let fb = read_data(&b.join("final.data")).unwrap();
        assert_eq!(fa.system.diam, fb.system.diam, "{integ}: grains reordered");
        assert_eq!(fa.system.species, fb.system.species);
        // Measured (both integrators): G′ 9.0e-14 relative, positions 1.3e-14, velocities
        // 8.2e-16, dump numbers 1.3e-14 (abs): the summation order changes, so round-off;
        // held at about 100×.
        let (va, vb) = (fa.velocities.unwrap(), fb.velocities.unwrap());
        let (mut dpos, mut dvel) = (0.0f64, 0.0f64);
        for i in 0..fa.system.n() {
            for c in 0..3 {
                dpos = dpos.max((fa.system.pos[i][c] - fb.system.pos[i][c]).abs());
                dvel = dvel.max((va[i][c] - vb[i][c]).abs());
            }
        }
        println!("{integ}: max |dx| {dpos:.2e}, max |dv| {dvel:.2e}");
        for i in 0..fa.system.n() {
            for c in 0..3 {
                let (pa, pb) = (fa.system.pos[i][c], fb.system.pos[i][c]);
                assert!(
                    (pa - pb).abs() < 2e-12,
                    "{integ}: grain {i} at {pa} vs {pb}"
                );
                assert!(
                    (va[i][c] - vb[i][c]).abs() < 1e-13,
                    "{integ}: velocity of {i}"
                );
            }
        }
        // Dump frames, as text: the same rows in the same order (ids and types equal,
        // numbers equal to round-off), so OVITO sees the same grains.
        let ta = std::fs::read_to_string(a.join("snapshots.lammpstrj")).unwrap();
        let tb = std::fs::read_to_string(b.join("snapshots.lammpstrj")).unwrap();
        let (la, lb): (Vec<&str>, Vec<&str>) = (ta.lines().collect(), tb.lines().collect());
        let mut dump_worst = 0.0f64;
        assert_eq!(la.len(), lb.len());
        assert_eq!(read_dump(&a.join("snapshots.lammpstrj")).unwrap().len(), 2);
        for (x, y) in la.iter().zip(&lb) {
            for (u, v) in x.split_whitespace().zip(y.split_whitespace()) {
                let is_int = |t: &str| t.parse::<i64>().is_ok();
                match (u.parse::<f64>(), v.parse::<f64>()) {
                    // ids, types, counts, timesteps: exactly equal
                    _ if is_int(u) && is_int(v) => assert_eq!(u, v, "{integ}: {x} vs {y}"),
                    (Ok(fu), Ok(fv)) => {
                        dump_worst = dump_worst.max((fu - fv).abs());
                        assert!((fu - fv).abs() < 2e-12, "{integ}: dump {x} vs {y}")
                    }
                    _ => assert_eq!(u, v, "{integ}: dump header {x} vs {y}"),
                }
            }
        }
        println!("{integ}: dump numbers max |diff| {dump_worst:.2e}");
    }
}
