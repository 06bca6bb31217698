//! The analysis verbs end to end through the binary: CSV in, CSV + PNG + summary out, and
//! bad input answered by a clear error (exit code 2, naming the field), never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use granshear::analysis::elastoplastic::{f_moment, FVariant};
use granshear::analysis::synthetic::{
    avalanche_sizes, jamming_rows, sawtooth, sawtooth_loaded, scaling_rows, trace_csv, Drop,
    PAPER_COLLAPSE,
};
use granshear::io::table::{write_run_table, RunRow};

fn granshear(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run granshear")
}

fn ok(o: &Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    // Shown with --nocapture: docs/analysis.md quotes these summaries.
    println!("{out}");
    assert!(
        o.status.success(),
        "failed: {}\nstdout: {out}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// Asserts exit code 2, no panic, and that stderr contains every needle.
fn fails_with(o: &Output, needles: &[&str]) {
    fails_with_code(o, 2, needles)
}

/// Asserts the exit code (2 bad input, 3 a failed fit), no panic, and the needles in stderr.
fn fails_with_code(o: &Output, code: i32, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`: {err}");
    }
}

/// The number printed right after `needle` in `out` (up to the next space or comma).
fn number_after(out: &str, needle: &str) -> f64 {
    let at = out
        .find(needle)
        .unwrap_or_else(|| panic!("no `{needle}` in {out}"))
        + needle.len();
    let tail = &out[at..];
    let end = tail
        .find(|c: char| c.is_whitespace() || c == ',')
        .unwrap_or(tail.len());
    tail[..end]
        .parse()
        .unwrap_or_else(|e| panic!("`{}` after `{needle}`: {e}", &tail[..end]))
}

fn fixture(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/analysis")
        .join(name)
        .display()
        .to_string()
}

fn has_files(dir: &Path, names: &[&str]) {
    for n in names {
        let p = dir.join(n);
        assert!(
            p.is_file() && std::fs::metadata(&p).unwrap().len() > 0,
            "missing {}",
            p.display()
        );
    }
}

#[test]
fn fit_scaling() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("runs.csv");
    let mut rows = scaling_rows(&PAPER_COLLAPSE, 3, 0.05, 11);
    // Measured phi with float noise per seed and no phi_nominal (an older table): the
    // bootstrap must still find the seeds of one cell.
    for r in &mut rows {
        r.phi += 2.2e-16 * r.seed as f64;
    }
    write_run_table(&table, &rows).unwrap();
    let out = ok(&granshear(
        &["fit", "scaling", "runs.csv", "--bootstrap", "10"],
        dir.path(),
    ));
    assert!(
        out.contains("phi_J free")
            && out.contains("a + b c")
            && out.contains("x* = 10 (the paper's")
            && out.contains("resampling seeds within each (N, nominal phi, gamma0) cell"),
        "{out}"
    );
    // Statistical: the free phi_J within 3 s.e. (the fit's and the bootstrap's) of the
    // synthetic truth (fixed seed; measured 0.649392 ± 2.74e-5, bootstrap 3.13e-5: 0.3 s.e.).
    let free = &out[out.find("phi_J free:").unwrap()..];
    let line = free.lines().find(|l| l.contains("phi_j  = ")).unwrap();
    let (phi_j, se, bse) = (
        number_after(line, "= "),
        number_after(line, "± "),
        number_after(line, "bootstrap s.e. "),
    );
    println!("fit scaling: phi_J = {phi_j} ± {se} (bootstrap {bse})");
    assert!(
        (phi_j - PAPER_COLLAPSE[0]).abs() <= 3.0 * se.min(bse),
        "{line}"
    );
    has_files(
        &dir.path().join("runs_scaling"),
        &[
            "collapse.csv",
            "scaling_params.csv",
            "scaling.png",
            "summary.txt",
        ],
    );
    let params =
        std::fs::read_to_string(dir.path().join("runs_scaling/scaling_params.csv")).unwrap();
    assert_eq!(params.lines().count(), 1 + 7 + 7 + 2);
}

#[test]
fn fit_scaling_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &granshear(
            &["fit", "scaling", &fixture("bad/runs_phi_out_of_range.csv")],
            dir.path(),
        ),
        &["line 3", "`phi`", "0 < phi < 1"],
    );
    fails_with(
        &granshear(
            &["fit", "scaling", &fixture("bad/runs_unknown_column.csv")],
            dir.path(),
        ),
        &["unknown column `temperature`"],
    );
    fails_with(
        &granshear(&["fit", "scaling", "no_such_table.csv"], dir.path()),
        &["no_such_table.csv"],
    );
    let table = dir.path().join("runs.csv");
    write_run_table(&table, &scaling_rows(&PAPER_COLLAPSE, 1, 0.05, 1)).unwrap();
    fails_with(
        &granshear(
            &["fit", "scaling", "runs.csv", "--phi-j", "0.66"],
            dir.path(),
        ),
        &["phi_j", "smallest phi"],
    );
}

#[test]
fn fit_jamming() {
    let dir = tempfile::tempdir().unwrap();
    let phis: Vec<f64> = (0..39).map(|i| 0.640 + 0.0005 * i as f64).collect();
    let rows = jamming_rows(
        &[0.6494, 0.66, 0.4, 2.0],
        &[1000, 4000, 16000],
        &phis,
        30,
        0.5,
        5,
    );
    write_run_table(&dir.path().join("jam.csv"), &rows).unwrap();
    let out = ok(&granshear(
        &["fit", "jamming", "jam.csv", "--out", "j"],
        dir.path(),
    ));
    // "stable within errors" alone would also match "NOT stable within errors": read the
    // number. The criterion is a shift ≤ 1 combined s.e. (measured 0.15).
    assert!(out.contains("phi_J vs P_th"), "{out}");
    let shift = number_after(&out, "from the P_th = 1e-6 value: ");
    assert!(shift <= 1.0, "phi_J moves by {shift} s.e. with P_th: {out}");
    // Statistical: the synthetic truth 0.6494 within 3 s.e. of the fit (fixed seed;
    // measured 0.6492982 ± 1.24e-4, 0.82 s.e.).
    let line = out.lines().find(|l| l.contains("phi_j    = ")).unwrap();
    let (phi_j, se) = (number_after(line, "= "), number_after(line, "± "));
    println!("fit jamming: phi_J = {phi_j} ± {se}, shift {shift}");
    assert!((phi_j - 0.6494).abs() <= 3.0 * se, "{line}");
    has_files(
        &dir.path().join("j"),
        &[
            "jammed_fraction.csv",
            "pth_scan.csv",
            "jamming.png",
            "summary.txt",
        ],
    );
    let scan = std::fs::read_to_string(dir.path().join("j/pth_scan.csv")).unwrap();
    assert_eq!(scan.lines().count(), 6);
}

#[test]
fn fit_jamming_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &granshear(
            &["fit", "jamming", &fixture("bad/runs_one_size.csv")],
            dir.path(),
        ),
        &["at least two system sizes"],
    );
    fails_with(
        &granshear(
            &[
                "fit",
                "jamming",
                &fixture("bad/runs_one_size.csv"),
                "--p-th=-1",
            ],
            dir.path(),
        ),
        &["p_th", "> 0"],
    );
}

#[test]
fn avalanches() {
    let dir = tempfile::tempdir().unwrap();
    // 600 drops with sizes from Eq. (rhos), away from the reversals of gamma = gamma0(1 - cos wt).
    let sizes = avalanche_sizes(600, 1.5, 1e-6, 1e-3, 0.0, 3);
    let per_cycle = 4000;
    let mut drops = Vec::new();
    let mut k = 0;
    for (i, &s) in sizes.iter().enumerate() {
        loop {
            k += 23;
            let ph = k % (per_cycle / 2);
            if ph > 40 && ph < per_cycle / 2 - 40 {
                break;
            }
        }
        drops.push(Drop {
            at: k,
            steps: 1 + i % 3,
            size: s,
        });
    }
    let cycles = k / per_cycle + 1;
    std::fs::write(
        dir.path().join("trace.csv"),
        // Loading goes on during the drops (G = 0.01, below 1e-6/3 per sample).
        trace_csv(&sawtooth_loaded(cycles, per_cycle, &drops, 0.01)),
    )
    .unwrap();
    let out = ok(&granshear(
        &[
            "avalanches",
            "trace.csv",
            "--noise-floor",
            "1e-9",
            "--s0",
            "1e-6",
        ],
        dir.path(),
    ));
    assert!(
        out.contains("events: 600") && out.contains("tau = 3/2 fixed") && out.contains("tau free"),
        "{out}"
    );
    let d = dir.path().join("trace_avalanches");
    has_files(
        &d,
        &[
            "events.csv",
            "rho.csv",
            "rho_raw.csv",
            "avalanches.png",
            "summary.txt",
        ],
    );
    assert_eq!(
        std::fs::read_to_string(d.join("events.csv"))
            .unwrap()
            .lines()
            .count(),
        601
    );
}

#[test]
fn avalanches_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &granshear(
            &["avalanches", &fixture("bad/trace_no_stress.csv")],
            dir.path(),
        ),
        &["header", "`S`"],
    );
    fails_with(
        &granshear(
            &["avalanches", &fixture("bad/trace_bad_value.csv")],
            dir.path(),
        ),
        &["line 4", "not a finite number"],
    );
    let drops = [
        Drop {
            at: 100,
            steps: 1,
            size: 0.3,
        },
        Drop {
            at: 300,
            steps: 2,
            size: 0.1,
        },
    ];
    std::fs::write(
        dir.path().join("t.csv"),
        trace_csv(&sawtooth(1, 1000, false, &drops, &[])),
    )
    .unwrap();
    fails_with(
        &granshear(
            &["avalanches", "t.csv", "--bins-per-decade", "0"],
            dir.path(),
        ),
        &["bins_per_decade", "1..=100"],
    );
    fails_with(
        &granshear(&["avalanches", "t.csv", "--noise-floor=-1"], dir.path()),
        &["noise_floor"],
    );
}

#[test]
fn model_elastoplastic_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&granshear(&["model", "elastoplastic"], dir.path()));
    // The printed moments are the library's f_moment rounded to 12 decimals (deterministic:
    // the check is that the verb prints this quantity, to its printed precision 5e-13; the
    // value itself is checked against an independent quadrature in tests/analysis_models.rs).
    for (needle, v) in [
        ("direct F (yields for x < 2) = ", FVariant::Direct),
        ("paper's F (F = 1 for x >= 1) = ", FVariant::Paper),
    ] {
        let printed = number_after(&out, needle);
        let want = f_moment(v);
        println!("{v:?}: printed {printed}, f_moment {want:.16}");
        assert!(
            (printed - want).abs() <= 5e-13,
            "{v:?}: {printed} vs {want}: {out}"
        );
    }
    assert!(out.contains("G turns negative"), "{out}");
    has_files(
        &dir.path().join("model-elastoplastic"),
        &[
            "f_x.csv",
            "g_gamma0.csv",
            "elastoplastic.png",
            "summary.txt",
        ],
    );
    fails_with(
        &granshear(&["model", "elastoplastic", "--s-c=-1"], dir.path()),
        &["s_c", "must be finite and > 0"],
    );
    fails_with(
        &granshear(
            &["model", "elastoplastic", "--gamma-max", "1e-20"],
            dir.path(),
        ),
        &["gamma_min < gamma_max"],
    );
}

#[test]
fn model_meanfield_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&granshear(&["model", "meanfield"], dir.path()));
    for c in ["C = 0.9 ", "C = 0.95 ", "C = 0.99 "] {
        assert!(out.contains(c), "{out}");
    }
    assert!(
        out.contains("exact cycle of the fixed-sigma_a dynamics: yes")
            && out.contains("steady state, disorder"),
        "{out}"
    );
    has_files(
        &dir.path().join("model-meanfield"),
        &["meanfield.csv", "meanfield.png", "summary.txt"],
    );
    fails_with(
        &granshear(&["model", "meanfield", "--c", "1.2"], dir.path()),
        &["0 < C < 1"],
    );
}

/// Jamming rows as the engine writes them: the measured phi carries float noise that differs
/// per seed, the nominal phi does not.
fn noisy_jamming_rows() -> Vec<RunRow> {
    let phis: Vec<f64> = (0..13).map(|i| 0.643 + 0.001 * i as f64).collect();
    let mut rows = jamming_rows(&[0.6494, 0.66, 0.4, 2.0], &[1000, 4000], &phis, 12, 0.5, 9);
    for r in &mut rows {
        r.phi_nominal = Some(r.phi);
        r.phi -= 3.1e-15 * (1 + r.seed % 5) as f64;
    }
    rows
}

#[test]
fn fit_jamming_groups_by_nominal_phi_across_files() {
    let dir = tempfile::tempdir().unwrap();
    let rows = noisy_jamming_rows();
    let (small, big): (Vec<RunRow>, Vec<RunRow>) = rows.iter().cloned().partition(|r| r.n == 1000);
    write_run_table(&dir.path().join("a.csv"), &small).unwrap();
    write_run_table(&dir.path().join("b.csv"), &big).unwrap();
    // `cat a.csv b.csv`: the header repeats.
    let cat = std::fs::read_to_string(dir.path().join("a.csv")).unwrap()
        + &std::fs::read_to_string(dir.path().join("b.csv")).unwrap();
    std::fs::write(dir.path().join("cat.csv"), &cat).unwrap();
    // An older table without the phi_nominal column falls back to the rounded measured phi.
    let col = cat
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == "phi_nominal")
        .expect("phi_nominal column");
    let old: String = cat
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(col);
            f.join(",") + "\n"
        })
        .collect();
    assert!(old.starts_with("phi,") && !old.contains("phi_nominal"));
    std::fs::write(dir.path().join("old.csv"), &old).unwrap();
    let mut phi_j = Vec::new();
    for args in [
        vec!["fit", "jamming", "a.csv", "b.csv", "--out", "j1"],
        vec!["fit", "jamming", "cat.csv", "--out", "j2"],
        vec!["fit", "jamming", "old.csv", "--out", "j3"],
    ] {
        let o = granshear(&args, dir.path());
        let out = ok(&o);
        // 2 sizes x 13 phi, 12 seeds each: not one cell per sample.
        assert!(
            out.contains("26 cells (N, nominal phi), 312 samples"),
            "{out}"
        );
        assert!(!out.contains("FAILED"), "{out}");
        phi_j.push(
            out.lines()
                .find(|l| l.contains("phi_j "))
                .unwrap()
                .to_string(),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            args[2] == "old.csv",
            err.contains("no phi_nominal"),
            "{err}"
        );
    }
    assert!(phi_j.iter().all(|l| l == &phi_j[0]), "{phi_j:?}");
    // A header that disagrees with the schema further down is named with its line.
    std::fs::write(
        dir.path().join("bad.csv"),
        cat.clone() + "phi,gamma0,typo\n",
    )
    .unwrap();
    fails_with(
        &granshear(&["fit", "jamming", "bad.csv"], dir.path()),
        &["repeated header", "unknown column `typo`"],
    );
}

#[test]
fn degenerate_fits_fail_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    // Every sample jammed.
    let mut rows = noisy_jamming_rows();
    for r in &mut rows {
        r.pressure = Some(1e-3);
    }
    write_run_table(&dir.path().join("all.csv"), &rows).unwrap();
    fails_with(
        &granshear(&["fit", "jamming", "all.csv"], dir.path()),
        &["every sample is jammed", "add lower phi"],
    );
    // One intermediate cell in all: phi_J and alpha are not determined, LM still converges.
    let mut rows = Vec::new();
    for n in [1000, 4000] {
        for phi in [0.640, 0.645, 0.650, 0.655, 0.660] {
            for s in 0..6 {
                let jam = phi > 0.647 || (phi == 0.645 && s < 3 && n == 1000);
                let mut r = RunRow::new(phi, 1e-3, 1.0, n, s, 1e-3, "cosine");
                r.pressure = Some(if jam { 1e-3 } else { 1e-9 });
                r.phi_nominal = Some(phi);
                rows.push(r);
            }
        }
    }
    write_run_table(&dir.path().join("near.csv"), &rows).unwrap();
    let o = granshear(&["fit", "jamming", "near.csv", "--out", "j"], dir.path());
    fails_with_code(
        &o,
        3,
        &["fit failed", "phi_j", "the error exceeds the value"],
    );
    let summary = std::fs::read_to_string(dir.path().join("j/summary.txt")).unwrap();
    assert!(
        summary.contains("FAILED") && summary.contains("not judged"),
        "{summary}"
    );
}

#[test]
fn fit_scaling_filters_and_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = scaling_rows(&PAPER_COLLAPSE, 2, 0.05, 4);
    let mut other = scaling_rows(&PAPER_COLLAPSE, 2, 0.05, 5);
    for r in &mut other {
        r.n = 4000;
    }
    rows.extend(other);
    write_run_table(&dir.path().join("runs.csv"), &rows).unwrap();
    fails_with(
        &granshear(
            &["fit", "scaling", "runs.csv", "--bootstrap", "0"],
            dir.path(),
        ),
        &["mixes system sizes N = [4000, 16000]", "--n N", "--pool-n"],
    );
    let out = ok(&granshear(
        &[
            "fit",
            "scaling",
            "runs.csv",
            "--bootstrap",
            "0",
            "--n",
            "4000",
            "--gamma0-max",
            "1e-2",
        ],
        dir.path(),
    ));
    // 5 phi x 4 gamma0 x 2 seeds.
    assert!(
        out.contains("points: 40 ") && out.contains("N = [4000]"),
        "{out}"
    );
    // Only 2 points above the paper's x* = 10: x* comes from the data, and the summary says so.
    assert!(
        out.contains("x* = 10 leaves 2 of 40 points") && out.contains("10 points, x ="),
        "{out}"
    );
    let out = ok(&granshear(
        &[
            "fit",
            "scaling",
            "runs.csv",
            "--bootstrap",
            "0",
            "--pool-n",
            "--phi-min",
            "0.652",
        ],
        dir.path(),
    ));
    assert!(
        out.contains("points: 80 ") && out.contains("(pooled, --pool-n)"),
        "{out}"
    );
    fails_with(
        &granshear(
            &[
                "fit",
                "scaling",
                "runs.csv",
                "--n",
                "4000",
                "--gamma0-min",
                "1",
            ],
            dir.path(),
        ),
        &["no rows of 100 left"],
    );
}

#[test]
fn contacts_writes_next_to_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("run1");
    std::fs::create_dir(&sub).unwrap();
    // A square of 4 contacts; two break while gamma rises, one re-forms as it falls.
    let mut csv = String::from("snapshot,gamma,i,j\n");
    let snaps: [(f64, &[(u32, u32)]); 4] = [
        (0.0, &[(1, 2), (2, 3), (3, 4), (1, 4)]),
        (0.05, &[(1, 2), (2, 3), (3, 4)]),
        (0.1, &[(1, 2), (2, 3)]),
        (0.05, &[(1, 2), (2, 3), (3, 4)]),
    ];
    for (k, (g, cs)) in snaps.iter().enumerate() {
        for (i, j) in cs.iter() {
            csv.push_str(&format!("{k},{g},{i},{j}\n"));
        }
    }
    std::fs::write(sub.join("net.csv"), csv).unwrap();
    let out = ok(&granshear(&["contacts", "run1/net.csv"], dir.path()));
    assert!(
        out.contains("2 of 4 gamma = 0 contacts broken (0.5000)"),
        "{out}"
    );
    assert!(!dir.path().join("contacts").exists());
    has_files(
        &sub.join("net_contacts"),
        &["broken.csv", "contacts.png", "summary.txt"],
    );
    // Loading and unloading are separate branches of the strain (rows: the later snapshots).
    let rows = granshear::analysis::contacts::analyse_snapshots(
        &granshear::analysis::contacts::read_contact_csv(&sub.join("net.csv")).unwrap(),
    );
    assert_eq!(
        granshear::analysis::contacts::strain_branches(&rows),
        vec![(0, 1, 1), (1, 2, -1)]
    );
}

#[test]
fn avalanche_fit_without_cutoff_fails() {
    let dir = tempfile::tempdir().unwrap();
    // A pure power law (s_c = 1e3, far beyond every drop): the fit cannot see a cut-off.
    let sizes = avalanche_sizes(600, 1.5, 1e-6, 1e3, 0.0, 3);
    let per_cycle = 4000;
    let mut drops = Vec::new();
    let mut k = 0;
    for &s in &sizes {
        loop {
            k += 23;
            let ph = k % (per_cycle / 2);
            if ph > 40 && ph < per_cycle / 2 - 40 {
                break;
            }
        }
        drops.push(Drop {
            at: k,
            steps: 1,
            size: s,
        });
    }
    std::fs::write(
        dir.path().join("t.csv"),
        trace_csv(&sawtooth_loaded(k / per_cycle + 1, per_cycle, &drops, 0.01)),
    )
    .unwrap();
    let o = granshear(
        &[
            "avalanches",
            "t.csv",
            "--noise-floor",
            "1e-9",
            "--s0",
            "1e-6",
        ],
        dir.path(),
    );
    println!("{}", String::from_utf8_lossy(&o.stdout));
    fails_with_code(&o, 3, &["fit failed", "s_c"]);
    let summary = std::fs::read_to_string(dir.path().join("t_avalanches/summary.txt")).unwrap();
    assert!(summary.contains("FAILED"), "{summary}");
}
