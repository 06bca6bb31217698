//! A run that diverges is caught (issue 12): the engine stops it, exits non-zero with the
//! step, the grain and a suggested Δt, writes nothing non-finite, keeps the outputs up to
//! the failure valid and says in summary.json that the run failed. A Δt beyond twice the
//! stability estimate is refused unless `--force`; beyond it once, a warning.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

fn scene(dt: f64) -> String {
    format!(
        r#"
name = "blowup"
n = 256
phi = 0.66
dt = {dt}
[[stage]]
gamma0 = 1e-3
omega = 1e-2
[output]
sample_every = 1
"#
    )
}

#[test]
fn a_diverging_run_fails_cleanly_and_names_step_grain_and_dt() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = tmp.path().join("blowup.toml");
    std::fs::write(&sc, scene(0.7)).unwrap();
    let out = tmp.path().join("out");

    // Refused without --force: 0.7 is beyond twice the estimate (about 0.27 here).
    let r = bin()
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("more than twice the estimated stable time step"),
        "{err}"
    );
    assert!(err.contains("--force"), "{err}");

    let r = bin()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--force",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(3), "{err}");
    assert!(err.contains("run failed at step"), "{err}");
    assert!(err.contains("grain"), "{err}");
    assert!(err.contains("suggested dt <="), "{err}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    let step = summary["failure"]["step"].as_u64().unwrap();
    let dt_stable = summary["dt_stable"].as_f64().unwrap();
    // Deterministic (fixed start vector, fixed summation order): measured 0.26697020102132846
    // (docs/physics.md); 1e-9 relative leaves room for round-off-level changes only.
    assert!(
        (dt_stable / 0.26697020102132846 - 1.0).abs() < 1e-9,
        "dt_stable = {dt_stable}"
    );
    // Caught at step 13 (measured), long before any value is non-finite (step ~140).
    assert!(step <= 20, "failed only at step {step}");

    // Every file written is complete and finite; no result files for a failed run.
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let rows: Vec<&str> = trace
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .collect();
    assert_eq!(
        rows.len() as u64,
        step,
        "one row per step before the failure"
    );
    for f in [
        "trace.csv",
        "cycles.csv",
        "summary.json",
        "snapshots.lammpstrj",
    ] {
        let t = std::fs::read_to_string(out.join(f)).unwrap();
        let low = t.to_ascii_lowercase();
        assert!(
            !low.contains("nan") && !low.contains("inf,"),
            "{f} holds a non-finite value"
        );
    }
    assert!(!out.join("runs.csv").exists());
    assert!(!out.join("final.data").exists());
    assert!(!out.join("checkpoint.bin").exists());
}

#[test]
fn a_time_step_just_beyond_the_estimate_runs_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = tmp.path().join("warn.toml");
    // 0.3: beyond the estimate (~0.27), below twice it. Short run.
    std::fs::write(&sc, scene(0.3).replace("omega = 1e-2", "omega = 5e-2")).unwrap();
    let out = tmp.path().join("out");
    let r = bin()
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("exceeds the estimated stable time step"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let w = summary["warnings"].as_array().unwrap();
    assert!(w
        .iter()
        .any(|w| w.as_str().unwrap().contains("stable time step")));
}
