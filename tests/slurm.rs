//! `granshear sweep --emit slurm` against a real single-node Slurm (scripts/slurm-up: Debian's
//! slurm-wlm and munge, slurmctld + slurmd on this host). Fails, never skips, when the
//! cluster does not come up.
//!
//! The sweep of tests/fixtures/sweep/small.toml (8 runs) as a 4-task array, 2 runs a task.
//! Tasks 0 and 2 are submitted first (an array half done, as after a time-out); `collect`
//! must then fail naming the four runs of tasks 1 and 3, `--only-missing` must emit just
//! those, and after that array the collected table must equal a local sweep's byte for byte.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_granshear");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn show(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", show(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn granshear(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// `sbatch --wait` (returns when every task has ended), under a time limit.
fn sbatch_wait(script: &Path, extra: &[&str]) {
    let o = Command::new("timeout")
        .arg("180")
        .arg("sbatch")
        .arg("--wait")
        .args(extra)
        .arg(script)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "sbatch {}: {}",
        script.display(),
        show(&o)
    );
}

#[derive(serde::Deserialize)]
struct Array {
    tasks: Vec<Vec<String>>,
}

fn array(dir: &Path, e: u32) -> Array {
    let p = dir.join(format!("slurm/array-{e}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The share a task's own log says it ran, and the runs it reports done.
fn log_share(dir: &Path, e: u32, task: usize) -> (Vec<String>, Vec<String>) {
    let p = dir.join(format!("slurm/logs/array-{e}_{task}.out"));
    let log = std::fs::read_to_string(&p).unwrap_or_else(|err| panic!("{}: {err}", p.display()));
    let share = log
        .lines()
        .find_map(|l| l.split_once(": share ").map(|(_, s)| s.to_string()))
        .unwrap_or_else(|| panic!("no share line in {}:\n{log}", p.display()));
    let done = log
        .lines()
        .filter_map(|l| l.strip_prefix("run ")?.strip_suffix(" s"))
        .filter_map(|l| l.split_once(": done in ").map(|(id, _)| id.to_string()))
        .collect();
    (share.split_whitespace().map(str::to_string).collect(), done)
}

#[test]
fn job_array_on_real_slurm_matches_the_local_sweep() {
    let up = Command::new(root().join("scripts/slurm-up"))
        .output()
        .unwrap();
    assert!(
        up.status.success(),
        "scripts/slurm-up: Slurm did not come up\n{}",
        show(&up)
    );

    let fixture = root().join("tests/fixtures/sweep/small.toml");
    let fx = fixture.to_str().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let local = tmp.path().join("local");
    let dir: PathBuf = tmp.path().join("cluster");
    let d = dir.to_str().unwrap();
    // The local reference with the engine threads of the array tasks (1).
    ok(granshear(&[
        "sweep",
        fx,
        "--out",
        local.to_str().unwrap(),
        "--workers",
        "2",
        "--threads",
        "1",
    ]));

    let out = ok(granshear(&[
        "sweep",
        fx,
        "--emit",
        "slurm",
        d,
        "--partition",
        "granshear",
        "--runs-per-task",
        "2",
    ]));
    assert!(out.contains("4 tasks, 8 runs"), "{out}");
    let script = dir.join("slurm/array-1.sbatch");
    let text = std::fs::read_to_string(&script).unwrap();
    for line in [
        "#SBATCH --array=0-3",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH --partition=granshear",
        "#SBATCH --time=0-00:06:00",
        "sweep run-task",
        "--task \"$SLURM_ARRAY_TASK_ID\"",
    ] {
        assert!(text.contains(line), "`{line}` not in the script:\n{text}");
    }
    let a1 = array(&dir, 1);
    assert_eq!(a1.tasks.len(), 4);

    // Half the array: tasks 0 and 2.
    sbatch_wait(&script, &["--array=0,2"]);
    let o = granshear(&["sweep", "collect", d]);
    assert!(!o.status.success(), "collect on a half-run array succeeded");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let missing: Vec<&String> = a1.tasks[1].iter().chain(&a1.tasks[3]).collect();
    assert!(err.contains("4 of 8 runs not finished"), "{err}");
    for id in &missing {
        assert!(err.contains(id.as_str()), "{id} not named: {err}");
    }
    for id in a1.tasks[0].iter().chain(&a1.tasks[2]) {
        assert!(
            !err.contains(id.as_str()),
            "finished {id} named missing: {err}"
        );
    }
    assert!(!dir.join("table.csv").exists());

    // Resubmit just the missing runs.
    let out = ok(granshear(&[
        "sweep",
        fx,
        "--emit",
        "slurm",
        d,
        "--partition",
        "granshear",
        "--runs-per-task",
        "2",
        "--only-missing",
    ]));
    assert!(out.contains("2 tasks, 4 runs"), "{out}");
    let a2 = array(&dir, 2);
    let resent: Vec<&String> = a2.tasks.iter().flatten().collect();
    assert_eq!(resent, missing, "--only-missing emitted other runs");
    let script2 = dir.join("slurm/array-2.sbatch");
    assert!(std::fs::read_to_string(&script2)
        .unwrap()
        .contains("#SBATCH --array=0-1"));
    sbatch_wait(&script2, &[]);

    let out = ok(granshear(&["sweep", "collect", d]));
    assert!(out.contains("8 rows of 8 finished runs"), "{out}");
    assert_eq!(
        std::fs::read(dir.join("table.csv")).unwrap(),
        std::fs::read(local.join("table.csv")).unwrap(),
        "the Slurm array's table differs from the local sweep's"
    );

    // From the tasks' own logs and folders: each ran a distinct, non-empty share, exactly
    // the share it was given, and the run folders name the array task that made them.
    let ran = [(1, 0, &a1), (1, 2, &a1), (2, 0, &a2), (2, 1, &a2)];
    let mut seen = BTreeSet::new();
    for (e, t, a) in ran {
        let (share, done) = log_share(&dir, e, t);
        assert!(!share.is_empty(), "array {e} task {t}: empty share");
        assert_eq!(share, a.tasks[t], "array {e} task {t}: log share");
        assert_eq!(done, share, "array {e} task {t}: runs done per its log");
        for id in &share {
            assert!(seen.insert(id.clone()), "{id} ran in two tasks");
            let marker: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(dir.join("runs").join(id).join("done.json")).unwrap(),
            )
            .unwrap();
            assert_eq!(marker["attempt"]["slurm_task"], t.to_string(), "{id}");
            assert!(marker["attempt"]["slurm_job"].is_string(), "{id}: {marker}");
        }
    }
    assert_eq!(seen.len(), 8);
    for t in [1, 3] {
        assert!(
            !dir.join(format!("slurm/logs/array-1_{t}.out")).exists(),
            "array 1 task {t} ran although not submitted"
        );
    }
    let starts = std::fs::read_to_string(dir.join("events.log"))
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("start "))
        .count();
    assert_eq!(starts, 8, "some run started twice");
}
