//! `granshear sweep` on the local pool: kill -9 at seeded moments and resume, worker-count
//! independence, amplitude sequences, failed runs, status, bad input.
//!
//! The sweep of tests/fixtures/sweep/small.toml: 8 fresh-packing runs (N = 64, 128; 628
//! shear steps each), a fraction of a second per run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BIN: &str = env!("CARGO_BIN_EXE_granshear");

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweep/small.toml")
}

fn sweep(args: &[&str]) -> Output {
    Command::new(BIN).arg("sweep").args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn local(dir: &Path, workers: &str, threads: &str) -> String {
    ok(&sweep(&[
        fixture().to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--workers",
        workers,
        "--threads",
        threads,
    ]))
}

fn ids(dir: &Path) -> Vec<String> {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_str().unwrap().to_string())
        .collect()
}

fn events(dir: &Path) -> Vec<(String, String)> {
    std::fs::read_to_string(dir.join("events.log"))
        .unwrap_or_default()
        .lines()
        .map(|l| {
            let mut it = l.split_whitespace();
            (
                it.next().unwrap().to_string(),
                it.next().unwrap().to_string(),
            )
        })
        .collect()
}

fn partial_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            partial_files(&p, out);
        } else if p.to_string_lossy().contains(".partial") {
            out.push(p);
        }
    }
}

/// Runs whose attempt began but has neither finished nor failed.
fn interrupted(dir: &Path) -> usize {
    ids(dir)
        .iter()
        .filter(|id| {
            let rd = dir.join("runs").join(id);
            rd.exists() && !rd.join("done.json").exists() && !rd.join("failed.json").exists()
        })
        .count()
}

#[test]
fn killed_sweep_resumes_to_the_uninterrupted_table() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("ref");
    let out = local(&reference, "2", "1");
    assert!(out.contains("8 rows of 8 finished runs"), "{out}");
    let want = std::fs::read(reference.join("table.csv")).unwrap();

    let dir = tmp.path().join("killed");
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut kills = 0;
    let mut interrupted_seen = 0;
    let mut last_starts = 0;
    let mut eta_checked = 0;
    // Kill -9 shortly after a seeded number of further runs has started.
    for _ in 0..3 {
        let todo = 8 - ids_done(&dir);
        if todo <= 1 {
            break;
        }
        let target = last_starts + rng.gen_range(1..todo);
        let delay = Duration::from_micros(rng.gen_range(0..3000));
        let mut child = Command::new(BIN)
            .args(["sweep", fixture().to_str().unwrap(), "--out"])
            .arg(&dir)
            .args(["--workers", "2", "--threads", "1"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        loop {
            let starts = events(&dir).iter().filter(|e| e.0 == "start").count();
            if starts >= target || t0.elapsed() > Duration::from_secs(60) {
                break;
            }
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        child.wait().unwrap();
        interrupted_seen += interrupted(&dir);
        last_starts = events(&dir).iter().filter(|e| e.0 == "start").count();
        // Status reads a killed sweep: nothing running, the rest left.
        let st = ok(&sweep(&["status", dir.to_str().unwrap()]));
        assert!(st.contains(" 0 running,"), "{st}");
        let done = ids_done(&dir);
        if done > 0 && done < 8 {
            let left = remaining_atom_steps(&dir);
            assert!(
                st.contains(&format!("remaining: {left:.3e} atom-steps; measured")),
                "{st}"
            );
            assert!(st.contains("2 at a time: about"), "{st}");
            eta_checked += 1;
        }
    }
    assert!(
        kills >= 2,
        "only {kills} kills landed before the sweep ended"
    );
    assert!(
        eta_checked >= 1,
        "no kill left a part-done sweep for `status`"
    );
    assert!(
        interrupted_seen >= 1,
        "no kill interrupted a run in flight (the redo path went untested)"
    );
    let out = local(&dir, "2", "1");
    assert!(out.contains("8 rows of 8 finished runs"), "{out}");
    assert_eq!(
        std::fs::read(dir.join("table.csv")).unwrap(),
        want,
        "resumed table differs from the uninterrupted sweep's"
    );
    // Every run complete exactly once: done, never started again after finishing, at most
    // one finish each, and no half-written file left anywhere.
    let ev = events(&dir);
    for id in ids(&dir) {
        assert!(
            dir.join("runs").join(&id).join("done.json").is_file(),
            "{id}"
        );
        assert!(
            dir.join("runs").join(&id).join("runs.csv").is_file(),
            "{id}"
        );
        let mine: Vec<&str> = ev
            .iter()
            .filter(|e| e.1 == id)
            .map(|e| e.0.as_str())
            .collect();
        let first_done = mine.iter().position(|&k| k == "done");
        assert_eq!(
            mine.iter().filter(|&&k| k == "done").count(),
            1,
            "{id}: {mine:?}"
        );
        assert!(
            !mine[first_done.unwrap()..].contains(&"start"),
            "{id} started again after it finished: {mine:?}"
        );
    }
    let redone = ev.iter().filter(|e| e.0 == "start").count() - 8;
    println!("{kills} kills, {interrupted_seen} runs caught in flight, {redone} attempts redone");
    assert!(redone >= 1, "no run was redone");
    let mut partial = Vec::new();
    partial_files(&dir, &mut partial);
    assert!(partial.is_empty(), "half-written files left: {partial:?}");
    // A finished sweep run again starts nothing.
    let n_ev = ev.len();
    local(&dir, "2", "1");
    assert_eq!(events(&dir).len(), n_ev);
    assert_eq!(std::fs::read(dir.join("table.csv")).unwrap(), want);
}

/// Shear atom-steps of the runs not done, from the manifest.
/// The kill window `killed_sweep_resumes_to_the_uninterrupted_table` hits only now and then:
/// a run's `done.json` written, its `done` line not yet. The next pool appends the line,
/// marked `recovered`, once.
#[test]
fn a_finish_line_lost_to_a_kill_is_recovered_once() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    local(&dir, "2", "1");
    let log = std::fs::read_to_string(dir.join("events.log")).unwrap();
    let lost = log
        .lines()
        .rfind(|l| l.starts_with("done "))
        .unwrap()
        .to_string();
    let id = lost.split_whitespace().nth(1).unwrap().to_string();
    let kept: String = log
        .lines()
        .filter(|l| *l != lost)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("events.log"), kept).unwrap();
    for _ in 0..2 {
        local(&dir, "2", "1");
        let ev = std::fs::read_to_string(dir.join("events.log")).unwrap();
        let mine: Vec<&str> = ev
            .lines()
            .filter(|l| l.split_whitespace().nth(1) == Some(id.as_str()))
            .collect();
        assert_eq!(mine.len(), 2, "{id}: {mine:?}");
        assert!(mine[0].starts_with("start "), "{mine:?}");
        assert!(
            mine[1].starts_with(&format!("done {id} pid=")) && mine[1].ends_with(" recovered"),
            "{mine:?}"
        );
        assert_eq!(
            ev.lines().filter(|l| l.ends_with(" recovered")).count(),
            1,
            "{ev}"
        );
    }
}

fn remaining_atom_steps(dir: &Path) -> f64 {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| {
            !dir.join("runs")
                .join(r["id"].as_str().unwrap())
                .join("done.json")
                .exists()
        })
        .map(|r| r["atom_steps"].as_u64().unwrap() as f64)
        .sum()
}

fn ids_done(dir: &Path) -> usize {
    if !dir.join("sweep.json").exists() {
        return 0;
    }
    ids(dir)
        .iter()
        .filter(|id| dir.join("runs").join(id).join("done.json").exists())
        .count()
}

#[test]
fn table_does_not_depend_on_the_worker_count_and_names_its_provenance() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    local(&a, "1", "2");
    local(&b, "2", "1");
    let ta = std::fs::read_to_string(a.join("table.csv")).unwrap();
    let tb = std::fs::read_to_string(b.join("table.csv")).unwrap();
    let header: Vec<&str> = ta.lines().next().unwrap().split(',').collect();
    assert_eq!(header[0], "run_id");
    // The contact model comes with each run's own runs.csv; the sweep adds the rest.
    assert!(header.contains(&"contact_model") && header.contains(&"contact_coeffs"));
    let tail = ["sample", "packing", "preparation", "commit", "threads"];
    assert_eq!(&header[header.len() - 5..], tail);
    // Everything but the thread count (provenance, not a result) is byte-identical.
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(strip(&ta), strip(&tb));
    let rows: Vec<Vec<&str>> = ta.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8);
    let col = |name: &str| header.iter().position(|h| h.starts_with(name)).unwrap();
    for (r, lb) in rows.iter().zip(tb.lines().skip(1)) {
        assert_eq!(r[col("threads")], "2");
        assert!(lb.ends_with(",1"), "{lb}");
        assert_eq!(r[col("packing")], "fresh");
        assert_eq!(r[col("contact_model")], "hooke/velocity");
        assert_eq!(r[col("preparation")], "fire");
        assert!(!r[col("commit")].is_empty());
    }
    // Each gamma0 point of a sample has a packing of its own seed.
    let seeds: Vec<&str> = rows.iter().map(|r| r[col("seed")]).collect();
    assert_eq!(seeds, ["2", "3", "4", "5", "2", "3", "4", "5"]);
    // The table feeds the fits: the run-table reader accepts the provenance columns.
    let parsed = granshear::io::table::read_run_table(&a.join("table.csv")).unwrap();
    assert_eq!(parsed.len(), 8);
    // Each run is the `granshear run` of its expanded scene (run folder's scene.toml).
    let rd = a.join("runs").join(&ids(&a)[5]);
    let solo = tmp.path().join("solo");
    let o = Command::new(BIN)
        .arg("run")
        .arg(rd.join("scene.toml"))
        .arg("--out")
        .arg(&solo)
        .output()
        .unwrap();
    ok(&o);
    for f in ["runs.csv", "cycles.csv", "trace.csv"] {
        assert_eq!(
            std::fs::read(solo.join(f)).unwrap(),
            std::fs::read(rd.join(f)).unwrap(),
            "{f}"
        );
    }
    // Timings are kept out of the table, in their own file.
    let tim = std::fs::read_to_string(a.join("timings.csv")).unwrap();
    assert_eq!(tim.lines().count(), 2 + 8);
    assert!(!ta.contains("total_s"));
}

#[test]
fn sequence_shears_one_packing_through_the_amplitudes() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("seq.toml");
    let text = std::fs::read_to_string(fixture())
        .unwrap()
        .replace("name = \"small\"", "name = \"seq\"\nsequence = true")
        .replace("n = [64, 128]", "n = [64]")
        .replace("gamma0 = [1e-3, 1e-2]", "gamma0 = [1e-2, 1e-3]");
    std::fs::write(&f, text).unwrap();
    let dir = tmp.path().join("out");
    ok(&sweep(&[
        f.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--workers",
        "2",
    ]));
    let t = std::fs::read_to_string(dir.join("table.csv")).unwrap();
    let header: Vec<&str> = t.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| h.starts_with(name)).unwrap();
    let rows: Vec<Vec<&str>> = t.lines().skip(1).map(|l| l.split(',').collect()).collect();
    // Two samples, one run each, one row per amplitude, in order, on the sample's seed.
    assert_eq!(rows.len(), 4, "{t}");
    let got: Vec<(&str, &str, &str, &str)> = rows
        .iter()
        .map(|r| {
            (
                r[col("run_id")],
                r[col("gamma0")],
                r[col("seed")],
                r[col("packing")],
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            ("r0000-s1", "0.01", "1", "sequence"),
            ("r0000-s1", "0.001", "1", "sequence"),
            ("r0001-s2", "0.01", "2", "sequence"),
            ("r0001-s2", "0.001", "2", "sequence"),
        ]
    );
}

#[test]
fn failed_runs_are_final_until_retried() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("fail.toml");
    // One FIRE step cannot relax a random packing: the engine stops every run.
    let text = std::fs::read_to_string(fixture())
        .unwrap()
        .replace(
            "[scene.output]",
            "[scene.preparation]\nmax_steps = 1\n[scene.output]",
        )
        .replace("n = [64, 128]", "n = [64]")
        .replace("gamma0 = [1e-3, 1e-2]", "gamma0 = [1e-3]");
    std::fs::write(&f, text).unwrap();
    let dir = tmp.path().join("out");
    let args = [
        f.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--workers",
        "2",
    ];
    let o = sweep(&args);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 runs failed") && err.contains("--retry-failed"),
        "{err}"
    );
    let failed = std::fs::read_to_string(dir.join("failed.csv")).unwrap();
    assert_eq!(failed.lines().count(), 3, "{failed}");
    assert!(
        failed.contains("max_steps") || failed.contains("converge"),
        "{failed}"
    );
    assert!(!dir.join("table.csv").exists());
    let n = events(&dir).len();
    assert!(!sweep(&args).status.success());
    assert_eq!(
        events(&dir).len(),
        n,
        "a failed run ran again without --retry-failed"
    );
    let mut retry = args.to_vec();
    retry.push("--retry-failed");
    assert!(!sweep(&retry).status.success());
    let starts = events(&dir).iter().filter(|e| e.0 == "start").count();
    assert_eq!(starts, 4, "--retry-failed reruns both runs once");
    let st = ok(&sweep(&["status", dir.to_str().unwrap()]));
    assert!(
        st.contains("2 runs: 0 done, 0 running, 0 left, 2 failed"),
        "{st}"
    );
}

#[test]
fn status_counts_runs_and_remaining_atom_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    // Emitting a job array creates the folder without running anything.
    ok(&sweep(&[
        fixture().to_str().unwrap(),
        "--emit",
        "slurm",
        dir.to_str().unwrap(),
    ]));
    let st = ok(&sweep(&["status", dir.to_str().unwrap()]));
    // 4 runs x 64 grains + 4 x 128, 628 shear steps each.
    let total = 628 * (4 * 64 + 4 * 128);
    assert!(
        st.contains("8 runs: 0 done, 0 running, 8 left, 0 failed"),
        "{st}"
    );
    assert!(
        st.contains(&format!("remaining: {:.3e} atom-steps", total as f64)),
        "{st}"
    );
    assert!(st.contains("no finished run yet"), "{st}");
    let o = sweep(&["collect", dir.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("8 of 8 runs not finished") && err.contains("r0007"),
        "{err}"
    );
    local(&dir, "2", "1");
    let st = ok(&sweep(&["status", dir.to_str().unwrap()]));
    assert!(
        st.contains("8 runs: 8 done, 0 running, 0 left, 0 failed"),
        "{st}"
    );
    assert!(st.contains("remaining: nothing"), "{st}");
}

#[test]
fn bad_sweep_files_name_the_field_and_leave_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(fixture()).unwrap();
    let cases: BTreeMap<&str, (String, &[&str])> = BTreeMap::from([
        (
            "phi",
            (
                base.replace("[axes]", "[axes]\nphi = [0.6, 1.5]"),
                &["r0004", "phi", "(0, 1)"][..],
            ),
        ),
        (
            "unknown",
            (
                base.replace("[axes]", "[axes]\ntemperature = [1]"),
                &["axes.temperature", "gamma0"][..],
            ),
        ),
        (
            "top",
            (
                base.replace("name = \"small\"", "name = \"small\"\nworkers = 4"),
                &["workers"][..],
            ),
        ),
        (
            "grid",
            (
                base.replace(
                    "gamma0 = [1e-3, 1e-2]",
                    "gamma0 = { from = 1e-3, to = 1e-2, points = 0 }",
                ),
                &["axes.gamma0.points", "2 ..= 10000"][..],
            ),
        ),
        (
            "seeds",
            (
                base.replace("{ from = 1, count = 2 }", "[1, 1]"),
                &["axes.seeds[1]", "distinct"][..],
            ),
        ),
    ]);
    for (name, (text, needles)) in cases {
        let f = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        let dir = tmp.path().join(format!("out-{name}"));
        let o = sweep(&[f.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        for n in needles {
            assert!(err.contains(n), "{name}: `{n}` not in: {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(!dir.exists(), "{name}: output folder created for bad input");
    }
    // A folder of another sweep is never overwritten.
    let dir = tmp.path().join("mine");
    ok(&sweep(&[
        fixture().to_str().unwrap(),
        "--emit",
        "slurm",
        dir.to_str().unwrap(),
    ]));
    let f = tmp.path().join("other.toml");
    std::fs::write(&f, base.replace("n = [64, 128]", "n = [64]")).unwrap();
    let o = sweep(&[f.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("different sweep"),
        "{err}"
    );
}

#[test]
fn shipped_sweeps_expand() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let tmp = tempfile::tempdir().unwrap();
    let mut n = 0;
    for e in std::fs::read_dir(&root).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let m = granshear::run::sweep::load_sweep(&p).unwrap();
            assert!(m.runs.len() >= 2, "{}", p.display());
            let dir = tmp.path().join(&m.name);
            let out = ok(&sweep(&[
                p.to_str().unwrap(),
                "--emit",
                "slurm",
                dir.to_str().unwrap(),
            ]));
            assert!(out.contains(&format!("{} runs", m.runs.len())), "{out}");
            n += 1;
        }
    }
    assert!(n >= 2);
    // The README's example sweep file is a valid sweep (as if it sat in sweeps/).
    let readme = std::fs::read_to_string(root.join("../README.md")).unwrap();
    let sec = &readme[readme.find("## Sweeps").unwrap()..];
    let start = sec.find("```toml\n").unwrap() + 8;
    let text = &sec[start..start + sec[start..].find("```").unwrap()];
    let m = granshear::run::sweep::parse_sweep(text, &root.join("readme.toml")).unwrap();
    assert_eq!(m.runs.len(), 2 * 8 * 2 * 2 * 4);
}
