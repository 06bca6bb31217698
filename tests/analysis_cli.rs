//! The analysis verbs end to end through the binary: CSV in, CSV + PNG + summary out, and
//! bad input answered by a clear error (exit code 2, naming the field), never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use granshear::analysis::synthetic::{
    avalanche_sizes, jamming_rows, sawtooth, scaling_rows, trace_csv, Drop, PAPER_COLLAPSE,
};
use granshear::analysis::table::write_run_table;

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
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`: {err}");
    }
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
    write_run_table(&table, &scaling_rows(&PAPER_COLLAPSE, 3, 0.05, 11)).unwrap();
    let out = ok(&granshear(
        &["fit", "scaling", "runs.csv", "--bootstrap", "10"],
        dir.path(),
    ));
    assert!(
        out.contains("phi_J free") && out.contains("a + b c") && out.contains("x* = 10"),
        "{out}"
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
    assert!(
        out.contains("phi_J vs P_th") && out.contains("stable within errors"),
        "{out}"
    );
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
        trace_csv(&sawtooth(cycles, per_cycle, false, &drops, &[])),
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
        &["events.csv", "rho.csv", "avalanches.png", "summary.txt"],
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
    assert!(
        out.contains("direct F (yields for x < 2) = 1.200421754876")
            && out.contains("paper's F (F = 1 for x >= 1) = 1.776008573298"),
        "{out}"
    );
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
