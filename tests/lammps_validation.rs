//! The `--quick` cross-validation set against the real LAMMPS (CI): the N = 256
//! small-amplitude cases (both laws, both protocols, γ0 = 1e-5 at φ = 0.66 and 1e-4 at
//! φ = 0.70) and one large-amplitude case over 8 seeds, with the targets of
//! validation/REPORT.md. LAMMPS missing is a failure, not a skip.
use granshear::validate::{cases, report, run_all, Amplitude, Options};

#[test]
fn quick_validation_against_lammps_meets_its_targets() {
    let dir = tempfile::tempdir().unwrap();
    let opts = Options::new(false, dir.path().join("report"), dir.path().join("work")).expect(
        "LAMMPS is needed: run scripts/install-lammps (a skipped LAMMPS comparison is not a pass)",
    );
    let t0 = std::time::Instant::now();
    let results = granshear::md::par::on_pool(|| run_all(&opts, &mut |l| eprintln!("{l}")))
        .expect("validation runs");
    assert_eq!(results.len(), cases(false).len());
    assert_eq!(
        results
            .iter()
            .filter(|r| r.case.kind == Amplitude::Small)
            .count(),
        8
    );
    for r in &results {
        match r.case.kind {
            Amplitude::Small => {
                let d = &r.seeds[0].lammps_mode;
                println!(
                    "{}: max|dS|/max|S| {:.3e}, |dP|/P {:.3e}, |dG'|/G' {:.3e}",
                    r.case.name, d.ds_rel, d.dp_rel, d.dg_storage_rel
                );
                // Measured (validation/REPORT.md, the same runs): max|dS|/max|S| ≤ 1.23e-12,
                // |dP|/P ≤ 8.0e-15, |dG'|/G' ≤ 8.9e-13: round-off. Held at about 100× that
                // (the report's own looser targets, 1e-6/1e-8/1e-6, are what it prints).
                assert!(
                    d.ds_rel <= 1e-10,
                    "{}: max|dS|/max|S| = {:e}",
                    r.case.name,
                    d.ds_rel
                );
                assert!(
                    d.dp_rel <= 1e-12,
                    "{}: |dP|/P = {:e}",
                    r.case.name,
                    d.dp_rel
                );
                assert!(
                    d.dg_storage_rel <= 1e-10,
                    "{}: |dG'|/G' = {:e}",
                    r.case.name,
                    d.dg_storage_rel
                );
                // The SLLOD leapfrog differs from LAMMPS at first order in dt (the report
                // derives why): each halving of dt halves the difference.
                let s = &r.seeds[0].sllod;
                assert_eq!(s.len(), 3, "{}: convergence study", r.case.name);
                for w in s.windows(2) {
                    for (what, a, b) in [
                        ("G'", w[0].1.dg_storage_rel, w[1].1.dg_storage_rel),
                        ("mean |dS|", w[0].1.ds_mean_range, w[1].1.ds_mean_range),
                        ("mean |dP|", w[0].1.dp_mean_rel, w[1].1.dp_mean_rel),
                    ] {
                        let order = (a / b).log2();
                        println!("{}: {what} order {order:.4}", r.case.name);
                        assert!(
                            (0.8..1.2).contains(&order),
                            "{}: {what} difference {a:e} at dt {} -> {b:e} at dt {}: order {order}",
                            r.case.name,
                            w[0].0,
                            w[1].0
                        );
                    }
                }
            }
            Amplitude::Large => {
                let (_, p) = r.paired_g_storage();
                println!(
                    "{}: paired dG' mean {:e}, s.e. {:e}, |mean|/s.e. {:.3}",
                    r.case.name,
                    p.mean,
                    p.se,
                    (p.mean / p.se).abs()
                );
                assert!(p.n >= 8);
                // At γ₀ = 1e-2 the traces never part: each seed's G′ agrees to round-off
                // (measured ≤ 3.4e-12).
                for (k, s) in r.seeds.iter().enumerate().filter(|_| r.case.gamma0 <= 1e-2) {
                    let g = s.lammps_mode.dg_storage_rel;
                    println!("{} seed {}: |dG'|/G' {g:.3e}", r.case.name, k + 1);
                    assert!(
                        g <= 3e-10,
                        "{} seed {}: |dG'|/G' = {g:e}",
                        r.case.name,
                        k + 1
                    );
                }
                assert!(
                    p.pass,
                    "{}: paired dG' mean {:e} vs s.e. {:e}",
                    r.case.name, p.mean, p.se
                );
            }
            Amplitude::TwoGrain => panic!("{}: run_all runs no two-grain case", r.case.name),
        }
    }
    report::write(
        &opts,
        &[],
        &results,
        t0.elapsed().as_secs_f64(),
        "test",
        "test",
    )
    .unwrap();
    let md = std::fs::read_to_string(opts.out.join("REPORT.md")).unwrap();
    assert!(md.contains("All LAMMPS-order targets met: **yes**"));
    assert!(opts.out.join("figures/convergence.png").is_file());
}

/// Every registered contact model with a LAMMPS equivalent, at its registry default
/// coefficients, against the pinned LAMMPS: the small-amplitude case of `granshear
/// validate --model` (N = 256, γ0 = 1e-5, LAMMPS-order mode) meets the round-off targets
/// of the paper's laws. A model added to the registry is checked here with no new test.
#[test]
fn every_registered_model_matches_lammps_at_small_amplitude() {
    use granshear::md::contact::ContactModel;
    let dir = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for model in ContactModel::all() {
        if !model.in_lammps() {
            println!("{model}: no LAMMPS equivalent (registry), not cross-checked");
            continue;
        }
        let mut opts = Options::new(
            false,
            dir.path().join(format!("report{checked}")),
            dir.path().join("work"),
        )
        .expect("LAMMPS is needed: run scripts/install-lammps");
        opts.model = Some(model);
        opts.filter = Some("g1e-5".into());
        let results = granshear::md::par::on_pool(|| run_all(&opts, &mut |l| eprintln!("{l}")))
            .expect("validation runs");
        assert_eq!(results.len(), 1);
        let d = &results[0].seeds[0].lammps_mode;
        // Measured over the registry: max|dS|/max|S| ≤ 1.3e-11, |dP|/P ≤ 3.4e-14,
        // |dG'|/G' ≤ 1.1e-12 (round-off).
        assert!(d.ds_rel <= 1e-9, "{model}: max|dS|/max|S| = {:e}", d.ds_rel);
        assert!(d.dp_rel <= 1e-12, "{model}: |dP|/P = {:e}", d.dp_rel);
        assert!(
            d.dg_storage_rel <= 1e-10,
            "{model}: |dG'|/G' = {:e}",
            d.dg_storage_rel
        );
        checked += 1;
    }
    assert!(checked >= 1);
}
