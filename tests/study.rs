//! The small versions of `granshear study accuracy` and `granshear study stability`
//! (issue 12), through the CLI, asserting what they measure. Measured on this machine
//! (N = 128, φ = 0.70, Hooke, ωτ = 0.05, γ0 = 1e-4; stability over η ∈ {0.1, 1, 10},
//! 2000 steps at rest): sllod G′ errors 5.7e-4, 3.1e-4, 1.4e-4, 7.8e-5 at Δt = 0.2, 0.1,
//! 0.05, 0.025 (order 0.96); trapezoid 2.2e-5 at Δt = 0.2; sllod stable Δt within
//! [bound, 1.016 bound] at every η (bounds 0.676, 0.260, 0.0293), trapezoid 0.771–0.783
//! whatever η (bound 0.771).

use std::process::Command;

fn order(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let l: Vec<(f64, f64)> = pts.iter().map(|p| (p.0.ln(), p.1.ln())).collect();
    let (mx, my) = (
        l.iter().map(|p| p.0).sum::<f64>() / n,
        l.iter().map(|p| p.1).sum::<f64>() / n,
    );
    l.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / l.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

#[test]
fn small_studies_measure_order_and_stable_dt() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("acc");
    for which in ["accuracy", "stability"] {
        let o = Command::new(env!("CARGO_BIN_EXE_granshear"))
            .args(["study", which, "--small", "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let acc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("accuracy.json")).unwrap()).unwrap();
    let pts = acc["points"].as_array().unwrap();
    let err = |m: &str, dt: f64| {
        pts.iter()
            .find(|p| p["method"] == m && (p["dt"].as_f64().unwrap() - dt).abs() < 1e-12)
            .unwrap()["err_g_storage"]
            .as_f64()
            .unwrap()
    };
    let sllod: Vec<(f64, f64)> = [0.025, 0.05, 0.1, 0.2]
        .iter()
        .map(|&dt| (dt, err("sllod", dt)))
        .collect();
    let p = order(&sllod);
    println!("sllod G' errors {sllod:?}, order {p:.3}");
    assert!((0.8..1.2).contains(&p), "sllod order {p} (measured 0.96)");
    for w in sllod.windows(2) {
        assert!(w[0].1 < w[1].1, "sllod error decreases with dt: {sllod:?}");
    }
    let t = err("trapezoid", 0.2);
    assert!(
        t < err("sllod", 0.2) / 10.0,
        "trapezoid {t} vs sllod {} at dt = 0.2 (measured 2.2e-5 vs 5.7e-4)",
        err("sllod", 0.2)
    );
    let exact = (-std::f64::consts::PI).exp();
    for r in acc["restitution"].as_array().unwrap() {
        if r["method"] == "trapezoid" && r["dt"].as_f64() == Some(0.05) {
            let m = r["mean"].as_f64().unwrap();
            assert!((m - exact).abs() < 2e-5, "trapezoid e at dt 0.05: {m}");
        }
    }

    // LAMMPS itself against granshear's LAMMPS-order integrator on the same packing:
    // measured G′ ≤ 1.8e-9, G″ ≤ 5.1e-11, P ≤ 4.1e-12 relative.
    let q = |m: &str, dt: f64, k: &str| {
        pts.iter()
            .find(|p| p["method"] == m && (p["dt"].as_f64().unwrap() - dt).abs() < 1e-12)
            .unwrap_or_else(|| panic!("no {m} point at dt {dt}"))[k]
            .as_f64()
            .unwrap()
    };
    for dt in [0.025, 0.05, 0.1, 0.2] {
        for (k, tol) in [("g_storage", 2e-7), ("g_loss", 5e-9), ("pressure", 4e-10)] {
            let (a, b) = (q("lammps", dt, k), q("LAMMPS", dt, k));
            assert!(
                ((a - b) / b).abs() < tol,
                "{k} at dt {dt}: granshear lammps {a}, LAMMPS {b}"
            );
        }
        assert!(q("LAMMPS", dt, "wall_per_cycle") > 0.0);
    }
    // Hertz at v0 = 10: sllod's phase-averaged e approaches the converged one at first
    // order (measured 0.0469, 0.0532 at dt 0.05, 0.025 against 0.05945: order 1.01).
    let he = acc["hertz_reference"].as_f64().unwrap();
    let hr = acc["hertz_restitution"].as_array().unwrap();
    let hm = |m: &str, dt: f64| {
        hr.iter()
            .find(|r| r["method"] == m && (r["dt"].as_f64().unwrap() - dt).abs() < 1e-12)
            .unwrap()["mean"]
            .as_f64()
            .unwrap()
    };
    let o = ((he - hm("sllod", 0.05)) / (he - hm("sllod", 0.025))).log2();
    assert!((0.8..1.2).contains(&o), "Hertz e order {o}");
    for c in acc["creep"].as_array().unwrap() {
        // Measured 1.0040–1.0050: the inertia left at t = 200 … 400.
        let r = c["slope_ratio"].as_f64().unwrap();
        assert!((r - 1.0).abs() < 1e-2, "creep slope ratio {r}");
    }
    // The plastic amplitude over 3 seeds: every method at each dt, and sllod against
    // LAMMPS at dt 0.2 (measured |Δ| = 0.004, 0.47, 0.05 combined s.e. for G′, G″, P).
    let pl = acc["plastic"].as_array().unwrap();
    assert_eq!(pl.len(), 4 * 2, "4 methods x 2 dt");
    let at = |m: &str| {
        pl.iter()
            .find(|p| p["method"] == m && p["dt"].as_f64() == Some(0.2))
            .unwrap()
    };
    for k in ["g_storage", "g_loss", "pressure"] {
        let (g, l) = (&at("sllod")[k], &at("LAMMPS")[k]);
        let d = (g["mean"].as_f64().unwrap() - l["mean"].as_f64().unwrap()).abs();
        let se = (g["se"].as_f64().unwrap().powi(2) + l["se"].as_f64().unwrap().powi(2)).sqrt();
        assert!(d < 3.0 * se, "{k}: sllod {g} LAMMPS {l}");
    }

    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stability.json")).unwrap())
            .unwrap();
    let mut seen = 0;
    for p in st["points"].as_array().unwrap() {
        let (s, u, b) = (
            p["dt_stable"].as_f64().unwrap(),
            p["dt_unstable"].as_f64().unwrap(),
            p["dt_bound"].as_f64().unwrap(),
        );
        let mid = 0.5 * (s + u);
        println!(
            "{} eta {}: stable {s} unstable {u} bound {b}",
            p["method"], p["eta"]
        );
        assert!((u - s) / s <= 0.021, "bisection to 2 %");
        match p["method"].as_str().unwrap() {
            // Measured within 1.6 % above the bound; asked: within 10 %.
            "sllod" | "trapezoid" => {
                assert!((mid / b - 1.0).abs() < 0.1, "{p}");
                seen += 1;
            }
            // LAMMPS' order measured 3–10 % above the same bound.
            _ => assert!((0.98..1.2).contains(&(mid / b)), "{p}"),
        }
    }
    assert_eq!(seen, 6);
    // The sheared criterion through the run pipeline: every scheme stops by a failure
    // flag (the energy balance here), at 0.95–1.48 x the at-rest limit (measured).
    for p in st["points"].as_array().unwrap() {
        let (c, s) = (
            p["dt_completes"].as_f64().unwrap(),
            p["dt_stable"].as_f64().unwrap(),
        );
        assert!((0.9..1.6).contains(&(c / s)), "{p}");
        assert!(
            p["completes_fail_reason"]
                .as_str()
                .unwrap()
                .starts_with("failure flag: "),
            "{p}"
        );
        assert!(p["dt_sheared"].as_f64().unwrap() <= c * 1.0001, "{p}");
    }
    let md = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(md.contains("## Error against cost") && md.contains("## Stability"));
    assert!(md.contains("commit ") && md.contains("CPU "));
    assert!(
        out.join("figures/accuracy.png").exists()
            && out.join("figures/restitution.png").exists()
            && out.join("figures/stability.png").exists()
            && out.join("figures/creep.png").exists()
            && out.join("figures/plastic.png").exists()
    );
    assert!(md.contains("## The plastic amplitude") && md.contains("sllod` against LAMMPS"));
    // The default-integrator verdict counts, per (Δ, φ, quantity), whether the trapezoid
    // reaches sllod Δt = 0.2's error in less wall time: recount it from the JSON.
    let (mut entries, mut wins) = (0, 0);
    let key = |p: &serde_json::Value| (p["delta"].as_f64().unwrap(), p["phi"].as_f64().unwrap());
    for base in pts
        .iter()
        .filter(|p| p["method"] == "sllod" && p["dt"].as_f64() == Some(0.2) && p["finite"] == true)
    {
        for q in ["err_g_storage", "err_g_loss", "err_pressure"] {
            entries += 1;
            let e0 = base[q].as_f64().unwrap();
            let t0 = base["wall_per_cycle"].as_f64().unwrap();
            let trap_cheaper = pts.iter().any(|p| {
                p["method"] == "trapezoid"
                    && key(p) == key(base)
                    && p["finite"] == true
                    && p[q].as_f64().unwrap() <= e0
                    && p["wall_per_cycle"].as_f64().unwrap() < t0
            });
            wins += trap_cheaper as usize;
        }
    }
    assert!(entries > 0);
    assert!(
        md.contains("### Which integrator is the default")
            && md.contains(&format!("in {wins} of {entries} (case, quantity) entries")),
        "verdict: {wins} of {entries}"
    );
    // LAMMPS ran with the study's hook, and the report says so (an older study's JSON, with
    // `lammps_hook: false`, gets the other sentence).
    assert_eq!(acc["lammps_hook"], true);
    assert!(md.contains("the study's hook leaves out the trace's contact count"));
}

#[test]
fn bad_study_options_are_refused() {
    let o = Command::new(env!("CARGO_BIN_EXE_granshear"))
        .args(["study", "accuracy", "--small", "--dt", "0,0.1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--dt 0") && e.contains("allowed range"), "{e}");
    for (args, want) in [
        (&["--jobs", "0"][..], "--jobs 0: allowed range 1..16"),
        (&["--jobs", "17"][..], "--jobs 17: allowed range 1..16"),
        (
            &["--methods", "sllod,verlet"][..],
            "--methods verlet: allowed values sllod, lammps, trapezoid, LAMMPS",
        ),
        (
            &["--methods", "LAMMPS", "--no-lammps"][..],
            "contradicts --no-lammps",
        ),
        (
            &["--plastic-ref-dt", "0"][..],
            "--plastic-ref-dt 0: allowed range",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_granshear"))
            .args(["study", "accuracy", "--small"])
            .args(args)
            .output()
            .unwrap();
        assert_ne!(o.status.code(), Some(0), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{args:?}: {e}");
    }
}

/// `study cost --small`: the skin changes the cost, not the answer (measured |ΔG′|/G′ =
/// 5.0e-15, |ΔP|/P = 1.5e-15 between skins 0.1 and 0.3 at γ0 = 0.1; builds 42 → 12.5 per
/// cycle), and MD's G′ at the smallest ω meets the Hessian G_lr of the same packings
/// (measured (G′ − G_lr)/G_lr = 0.030 ± 0.036, i.e. 0.85 s.e.).
#[test]
fn small_cost_study() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cost");
    let o = Command::new(env!("CARGO_BIN_EXE_granshear"))
        .args(["study", "cost", "--small", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cost.json")).unwrap()).unwrap();
    let sk = c["skins"].as_array().unwrap();
    let f = |i: usize, k: &str| sk[i][k].as_f64().unwrap();
    assert!(((f(0, "g_storage") - f(1, "g_storage")) / f(1, "g_storage")).abs() < 5e-13);
    assert!(((f(0, "pressure") - f(1, "pressure")) / f(1, "pressure")).abs() < 2e-13);
    assert!(f(0, "builds_per_cycle") > 2.0 * f(1, "builds_per_cycle"));
    let om = c["omegas"].as_array().unwrap();
    let last = &om[om.len() - 1]["rel_diff"];
    let (m, se) = (last["mean"].as_f64().unwrap(), last["se"].as_f64().unwrap());
    assert!(
        m.abs() < 3.0 * se && se < 0.1,
        "(G' - G_lr)/G_lr = {m} +- {se}"
    );
    assert_eq!(c["prep"].as_array().unwrap().len(), 2);
    for p in c["prep"].as_array().unwrap() {
        assert!(p["z"]["mean"].as_f64().unwrap() > 6.0, "{p}");
    }
    let md = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(
        md.contains("## Other axes of cost") && out.join("figures/cost_size_omega.png").exists()
    );
}

/// The accuracy study's run list: two runs at a time give the same numbers as one at a
/// time, and a study interrupted after some runs resumes from its checkpoint (the runs
/// already in it are not redone) to the same numbers, bit for bit. Also Richardson's
/// reference: exact for an error that is exactly quadratic in Δt.
#[test]
fn accuracy_runs_resume_and_do_not_depend_on_jobs() {
    use granshear::study::{accuracy, richardson, AccuracyCfg, AccuracyResult, Reference};
    let x = |h: f64| 3.0 + 0.7 * h * h;
    assert!((richardson(x(0.01), 0.01, x(0.02), 0.02) - 3.0).abs() < 1e-15);
    assert!((richardson(x(0.05), 0.05, x(0.2), 0.2) - 3.0).abs() < 1e-15);
    let cfg = AccuracyCfg {
        n: 64,
        phis: vec![0.7],
        laws: vec![1.0],
        omega: 0.2,
        gamma0: 1e-4,
        dts: vec![0.05, 0.1, 0.2],
        seed: 1,
        lammps: false,
        plastic_gamma0: 0.1,
        plastic_dts: vec![0.2],
        plastic_seeds: 2,
        plastic_laws: Vec::new(),
        plastic_phis: Vec::new(),
        reference: Reference::Richardson,
        jobs: 1,
        methods: Vec::new(),
        plastic_ref_dt: None,
    };
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt.jsonl");
    let strip = |r: &granshear::study::AccuracyResult| {
        let mut v: Vec<u64> = Vec::new();
        for p in &r.points {
            v.extend([p.g_storage, p.g_loss, p.pressure, p.err_g_storage].map(f64::to_bits));
        }
        for p in r.plastic.iter().chain(&r.plastic_reference) {
            v.extend([p.g_storage.mean, p.g_loss.mean, p.pressure.mean].map(f64::to_bits));
        }
        v
    };
    let mut quiet = |_: String| {};
    let one = accuracy(&cfg, Some(&ckpt), &mut quiet).unwrap();
    // 9 elastic runs + 2 seeds × (reference + 3 methods).
    let lines = std::fs::read_to_string(&ckpt).unwrap();
    assert_eq!(
        lines.lines().count(),
        1 + 9 + 8,
        "header + one line per run"
    );
    // Keep the header and the first 5 runs, as if the study had been stopped there.
    let cut: Vec<&str> = lines.lines().take(6).collect();
    std::fs::write(&ckpt, cut.join("\n") + "\n").unwrap();
    let mut log = Vec::new();
    let resumed = accuracy(
        &AccuracyCfg {
            jobs: 2,
            ..cfg.clone()
        },
        Some(&ckpt),
        &mut |l: String| log.push(l),
    )
    .unwrap();
    assert!(
        log.iter()
            .any(|l| l.contains("5 from the checkpoint, 12 to do")),
        "{log:?}"
    );
    assert_eq!(
        strip(&one),
        strip(&resumed),
        "a resumed study gives the same numbers"
    );
    let two = accuracy(
        &AccuracyCfg {
            jobs: 2,
            ..cfg.clone()
        },
        None,
        &mut quiet,
    )
    .unwrap();
    assert_eq!(strip(&one), strip(&two), "2 jobs give the same numbers");
    // A focused study: one method, the plastic reference at a chosen Δt. The Richardson
    // reference still gets its trapezoid runs, so the chosen method's errors are the full
    // study's, bit for bit; and the plastic reference at Δt = 0.1 is the full study's
    // reference run (0.2 / 2).
    let focused = accuracy(
        &AccuracyCfg {
            methods: vec!["sllod".into()],
            plastic_ref_dt: Some(0.1),
            ..cfg.clone()
        },
        None,
        &mut quiet,
    )
    .unwrap();
    assert!(focused.points.iter().all(|p| p.method == "sllod"));
    assert!(focused.plastic.iter().all(|p| p.method == "sllod"));
    let sl = |r: &granshear::study::AccuracyResult| {
        r.points
            .iter()
            .filter(|p| p.method == "sllod")
            .map(|p| {
                (
                    p.dt.to_bits(),
                    p.err_g_storage.to_bits(),
                    p.err_pressure.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(sl(&focused).len(), 3);
    assert_eq!(sl(&focused), sl(&one));
    assert_eq!(focused.plastic_reference[0].dt, 0.1);
    assert_eq!(
        focused.plastic_reference[0].g_storage.mean.to_bits(),
        one.plastic_reference[0].g_storage.mean.to_bits()
    );

    // A focused study kept in a subfolder with a plastic Δt the main study lacks: the main
    // report lists it with the study's link and, since its reference is the main one bit
    // for bit, says so (and charts it). A kept study at another ω is left out.
    let more_dt = accuracy(
        &AccuracyCfg {
            methods: vec!["sllod".into()],
            dts: vec![0.2],
            plastic_dts: vec![0.25],
            plastic_ref_dt: Some(0.1),
            ..cfg.clone()
        },
        None,
        &mut quiet,
    )
    .unwrap();
    let other_omega = AccuracyResult {
        cfg: AccuracyCfg {
            omega: 0.4,
            ..more_dt.cfg.clone()
        },
        ..more_dt.clone()
    };
    let report = tempfile::tempdir().unwrap();
    let save = |sub: &str, r: &AccuracyResult, title: &str| {
        let d = report.path().join(sub);
        granshear::study::report::save(&d, "accuracy.json", r).unwrap();
        if !sub.is_empty() {
            std::fs::write(d.join("README.md"), format!("# {title}\n")).unwrap();
        }
    };
    // A kept study with the main study's plastic Δt over one more packing: its packings
    // 1–2 are the main study's runs bit for bit, and the report lists its reference and
    // its Δt = 0.2 row (more packings than here) against its own reference.
    let more_seeds = accuracy(
        &AccuracyCfg {
            methods: vec!["sllod".into()],
            dts: vec![0.2],
            plastic_seeds: 3,
            plastic_ref_dt: Some(0.1),
            ..cfg.clone()
        },
        None,
        &mut quiet,
    )
    .unwrap();
    let per_seed = |r: &AccuracyResult, m: &str| {
        r.plastic
            .iter()
            .chain(&r.plastic_reference)
            .find(|p| p.method == m && (m != "trapezoid" || p.dt == 0.1))
            .unwrap()
            .per_seed
            .iter()
            .map(|x| x.map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    for m in ["sllod", "trapezoid"] {
        let (a, b) = (per_seed(&one, m), per_seed(&more_seeds, m));
        assert_eq!((a.len(), b.len()), (2, 3), "{m}");
        assert_eq!(a[..], b[..2], "{m}: packings 1-2 are the same runs");
    }
    save("", &one, "");
    save("plastic_dt", &more_dt, "More plastic time steps");
    save("plastic_more", &more_seeds, "More packings");
    save("omega_other", &other_omega, "Another frequency");
    granshear::study::report::write_report(report.path(), "test").unwrap();
    let md = std::fs::read_to_string(report.path().join("REPORT.md")).unwrap();
    let section = md
        .split("### Time steps measured in the studies kept beside this one")
        .nth(1)
        .expect("the kept studies' time steps are listed");
    let rows: Vec<&str> = section
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains("README.md) |"))
        .collect();
    assert_eq!(rows.len(), 3, "{section}");
    assert!(
        rows[0].contains("| sllod | 0.25 | 2 |")
            && rows[0].contains("[plastic_dt/](plastic_dt/README.md)")
            && rows[0].ends_with("| this study's |"),
        "{}",
        rows[0]
    );
    assert!(
        rows[1].contains("| trapezoid (reference) | 0.1 | 3 |")
            && rows[1].contains("[plastic_more/](plastic_more/README.md)")
            && rows[1].ends_with("| its own |"),
        "{}",
        rows[1]
    );
    assert!(
        rows[2].contains("| sllod | 0.2 | 3 |") && rows[2].ends_with("| its own |"),
        "{}",
        rows[2]
    );
    assert!(!section.contains("omega_other/README.md) |"), "{section}");
}

/// The stability study's bisections run as independent tasks: two at a time give the same
/// stable, sheared and completing Δt (bits) and the same failure reasons as one at a time.
#[test]
fn stability_does_not_depend_on_jobs() {
    use granshear::study::{stability, StabilityCfg};
    let cfg = StabilityCfg {
        n: 64,
        phis: vec![0.7],
        laws: vec![1.0],
        etas: vec![1.0, 10.0],
        steps: 500,
        seed: 1,
        shear_gamma0: 0.1,
        shear_omega: 0.2,
        shear_tolerance: 0.05,
        jobs: 1,
    };
    let mut quiet = |_: String| {};
    let key = |r: &granshear::study::StabilityResult| {
        r.points
            .iter()
            .map(|p| {
                (
                    p.method.clone(),
                    p.eta.to_bits(),
                    [p.dt_stable, p.dt_unstable, p.dt_sheared, p.dt_completes].map(f64::to_bits),
                    p.sheared_fail_reason.clone(),
                    p.completes_fail_reason.clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    let one = stability(&cfg, &mut quiet).unwrap();
    let two = stability(
        &StabilityCfg {
            jobs: 2,
            ..cfg.clone()
        },
        &mut quiet,
    )
    .unwrap();
    assert_eq!(one.points.len(), 2 * 3, "2 cells x 3 methods");
    assert!(one.points.iter().all(|p| p.dt_stable.is_finite()));
    assert_eq!(key(&one), key(&two));

    // A stability study kept beside this one at another N (η = 1 only) is paired row by
    // row with this one's in the report; its η = 10 rows have no counterpart there.
    let other = stability(
        &StabilityCfg {
            n: 96,
            etas: vec![1.0],
            ..cfg
        },
        &mut quiet,
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("granshear-kept-stab-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let save = |d: &std::path::Path, r: &granshear::study::StabilityResult| {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("stability.json"), serde_json::to_string(r).unwrap()).unwrap();
    };
    save(&dir, &one);
    save(&dir.join("n96"), &other);
    std::fs::write(dir.join("n96/README.md"), "# N = 96\n").unwrap();
    // A kept study at the same N adds nothing to this table.
    save(&dir.join("same_n"), &two);
    granshear::study::report::write_report(&dir, "test").unwrap();
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let section = md
        .split("### Other sizes, from the studies kept beside this one")
        .nth(1)
        .expect("kept stability table")
        .split("\n\n")
        .take(3)
        .collect::<Vec<_>>()
        .join("\n\n");
    let rows: Vec<&str> = section
        .lines()
        .filter(|l| l.starts_with("| [n96/](n96/README.md) | 96 |"))
        .collect();
    assert_eq!(rows.len(), 3, "{section}");
    assert!(!section.contains("same_n/"), "{section}");
    assert!(md.contains("![stable dt at two sizes](figures/stability_sizes.png)"));
    assert!(dir.join("figures/stability_sizes.png").exists());
    // The kept study has one η: its own report draws the limits against φ instead.
    granshear::study::report::write_report(&dir.join("n96"), "test").unwrap();
    assert!(dir.join("n96/figures/stability.png").exists());
    for q in &other.points {
        let own = one
            .points
            .iter()
            .find(|p| p.method == q.method && p.eta == 1.0)
            .unwrap();
        let row = rows
            .iter()
            .find(|r| r.contains(&format!("| {} |", q.method)))
            .unwrap();
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // | study | N | Δ | φ | η | method | ω²_max | ratio | bound | stable | ratio | ...
        assert_eq!(cells[10], format!("{:.4}", q.dt_stable), "{row}");
        assert_eq!(
            cells[11],
            format!("{:.3}", q.dt_stable / own.dt_stable),
            "{row}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
