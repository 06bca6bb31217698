//! `granshear reproduce`: the tiny preset end to end (sweeps, FSS, collapse, report, PNGs)
//! and the paper preset's cost gate.
use std::path::Path;
use std::process::Command;

use granshear::run::reproduce::{self, Preset};

fn granshear(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
        .args(args)
        .output()
        .expect("granshear runs")
}

#[test]
fn tiny_preset_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tiny");
    let o = granshear(&[
        "reproduce",
        "--preset",
        "tiny",
        "--out",
        out.to_str().unwrap(),
        "--bootstrap",
        "20",
        "--trial",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for needle in [
        "git commit",
        "LAMMPS",
        "CPU",
        "wall time",
        "| phi_J | 1 |",
        "| phi_J (damped-MD starts) | 1 |",
        "| a + bc | 1 |",
    ] {
        assert!(report.contains(needle), "REPORT.md lacks {needle:?}");
    }
    for png in [
        "f_hooke.png",
        "G_scale_hooke.png",
        "G_large_hooke.png",
        "loss_hooke.png",
        "conf_hooke.png",
        "conf_fraction_hooke.png",
        "st_ga_hooke.png",
        "hist_hooke.png",
        "elastoplastic.png",
        "meanfield.png",
        "omega_hooke.png",
        "size_hooke.png",
        "cycles_hooke.png",
        "hessian_hooke.png",
        "trial_hooke.png",
    ] {
        let p = out.join(png);
        assert!(
            std::fs::metadata(&p)
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{}",
            p.display()
        );
    }
    // The numbers, from the collected tables through the library.
    let laws =
        reproduce::analyse(&Preset::tiny().with_trial().unwrap(), Path::new(&out), 0).unwrap();
    let l = &laws[0];
    assert_eq!(
        l.fss_rows.len(),
        2 * 8 * 6,
        "one last-stage row per FSS run"
    );
    assert_eq!(l.grid_rows.len(), 3 * 4 * 2, "one row per grid run");
    for r in l.fss_rows.iter().chain(&l.grid_rows) {
        for v in [r.g_storage, r.g_loss, r.pressure, r.z] {
            assert!(v.is_some_and(f64::is_finite), "non-finite row {r:?}");
        }
    }
    // The side sweeps, each figure path from the preset's own runs.
    let x = l.extras.as_ref().expect("Delta = 1 has the side sweeps");
    assert!(x.missing.is_empty(), "{:?}", x.missing);
    // Broken gamma = 0 contacts grow along the loading branch (measured 0, 2, 6 of 967).
    let c = x.conf.as_ref().expect("Fig. conf");
    let broken: Vec<usize> = c.picks.iter().map(|p| c.rows[p.2].broken).collect();
    assert!(
        broken.windows(2).all(|w| w[1] >= w[0]) && broken[2] > 0,
        "{broken:?}"
    );
    // One loop of 315 samples (a cycle of 31416 steps sampled every 100).
    let (_, _, _, loop_pts) = x.st_ga.as_ref().expect("Fig. st_ga");
    assert!(loop_pts.len() > 300, "{}", loop_pts.len());
    // Measured 232 events in one cycle sampled every step.
    let h = x.hist.as_ref().expect("Fig. hist");
    assert!(h.events.len() > 50, "{} events", h.events.len());
    assert!(x.ep.is_ok() && x.mf.as_ref().is_ok_and(|m| m.len() == 3));
    // Two cycles per gamma0; two omegas; two sizes; one Hessian per grid phi.
    assert_eq!(x.cycles.len(), 2);
    assert_eq!(x.omega.len(), 2);
    assert_eq!(x.size.len(), 2);
    assert_eq!(x.hessian.len(), 3);
    // The N x omega trial: one cell per (N, omega), every grid phi with its two seeds, each
    // run's time read back; a where three phi lie above phi_J (measured: N = 256 gives
    // 0.71 ± 0.19 at phi_J = 0.6438; N = 128 had a negative G' at phi = 0.70).
    assert_eq!(x.trial.len(), 2);
    for c in &x.trial {
        assert_eq!(c.points.iter().map(|p| p.3).sum::<usize>(), 3 * 2, "{c:?}");
        assert!(c.wall_s > 0.0 && c.atom_steps > 0.0, "{c:?}");
    }
    assert!(report.contains("### The N × ω trial of a"));
    assert!(report.contains("--trial"));
    for hs in &x.hessian {
        assert!(hs.2.is_finite() && hs.3 > 0.0, "{hs:?}");
    }
    // Measured 0.6474 ± 0.0081 from the relaxed packings (FIRE starts), 0.6442 ± 0.0023
    // from damped-MD starts.
    let (pj, _) = l.phi_j().expect("a phi_J measurement");
    assert!((0.63..=0.67).contains(&pj), "phi_J = {pj}");
    // The same FSS from damped-MD starts (sweep fssd_hooke).
    let pjd = l.ours("phi_J (damped-MD starts)");
    println!(
        "phi_J {:?} (FIRE starts), {pjd:?} (damped-MD starts)",
        l.phi_j()
    );
    let (pjd, _) = pjd.expect("a phi_J from damped-MD starts");
    assert!(
        (0.63..=0.67).contains(&pjd),
        "phi_J (damped-MD starts) = {pjd}"
    );
    // G' rises with phi at every gamma0 between the grid's ends, and step by step at the
    // largest gamma0 (measured at 1e-1: 0.0057, 0.0127, 0.0226); at gamma0 = 1e-3 the
    // N = 256 first cycle scatters by more than the step between neighbours.
    let cells = l.g_cells();
    let mut gam: Vec<f64> = cells.iter().map(|c| c.1).collect();
    gam.sort_by(f64::total_cmp);
    gam.dedup();
    for &g0 in &gam {
        let g: Vec<f64> = cells.iter().filter(|c| c.1 == g0).map(|c| c.2).collect();
        assert!(g[g.len() - 1] > g[0], "G' at gamma0 = {g0}: {g:?}");
        if g0 == gam[gam.len() - 1] {
            assert!(
                g.windows(2).all(|w| w[1] > w[0]),
                "G' at gamma0 = {g0}: {g:?}"
            );
        }
    }
}

#[test]
fn paper_preset_needs_yes_and_states_its_cost() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("paper");
    let o = granshear(&[
        "reproduce",
        "--preset",
        "paper",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        err.contains("--yes") && err.contains("--emit slurm"),
        "{err}"
    );
    assert!(
        stdout.contains("atom-steps") && stdout.contains(" h "),
        "{stdout}"
    );
    assert!(!out.exists(), "nothing written without --yes");
    let o = granshear(&["reproduce", "--preset", "huge"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("allowed tiny, quick, paper"));
}

#[test]
fn only_names_a_sweep_of_the_preset() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tiny");
    let o = granshear(&[
        "reproduce",
        "--preset",
        "tiny",
        "--out",
        out.to_str().unwrap(),
        "--only",
        "trial_hooke",
    ]);
    // Without --trial the preset has no trial sweep: refused, with the labels it has.
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--only trial_hooke") && err.contains("fss_hooke, grid_hooke"),
        "{err}"
    );
    assert!(!out.join("trial_hooke").exists());
}
