//! Checkpoint and resume (issue 14): a run killed with SIGKILL at random moments, and
//! aborted on purpose in the middle of a checkpoint write and between the final renames,
//! resumed each time (alternating 1 and 2 threads), ends with the same bytes as an
//! uninterrupted run: trace.csv, cycles.csv, runs.csv, final.data, snapshots, packing.
//!
//! The kill moments come from a seeded generator; the seed is printed and can be set with
//! `GRANSHEAR_KILL_SEED`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

const SCENE: &str = r#"
name = "resume"
n = 512
phi = 0.66
seed = 3
[[stage]]
gamma0 = 0.1
omega = 2e-3
cycles = 1
[[stage]]
protocol = "sine"
gamma0 = 1e-3
omega = 4e-3
cycles = 2
[output]
sample_every = 7
snapshot_every = 1000
checkpoint_every = 333
"#;

const COMPARED: &[&str] = &[
    "trace.csv",
    "cycles.csv",
    "runs.csv",
    "final.data",
    "snapshots.lammpstrj",
    "packing.data",
];

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

fn start(scene: &Path, dir: &Path, first: bool, threads: u32, fault: Option<&str>) -> Command {
    let mut c = bin();
    if first {
        c.args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
    } else {
        c.args(["run", "--resume", dir.to_str().unwrap()]);
    }
    c.env("RAYON_NUM_THREADS", threads.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if let Some(f) = fault {
        c.env("GRANSHEAR_FAULT", f);
    }
    c
}

#[test]
fn killed_and_resumed_runs_write_the_bytes_of_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("resume.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let reference = tmp.path().join("reference");
    let t0 = Instant::now();
    let st = start(&scene, &reference, true, 2, None).status().unwrap();
    assert!(st.success());
    let t_ref = t0.elapsed();

    let seed: u64 = std::env::var("GRANSHEAR_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261215);
    println!("kill seed {seed} (set GRANSHEAR_KILL_SEED to repeat), reference run {t_ref:?}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dir = tmp.path().join("killed");
    let mut first = true;
    let mut events = 0;
    let mut landed = 0;
    let mut threads = 1;
    // Faults on purpose: half-written checkpoints (the 2nd and the 5th of a process) ...
    for fault in ["checkpoint-write:2", "checkpoint-write:5"] {
        let st = start(&scene, &dir, first, threads, Some(fault))
            .status()
            .unwrap();
        assert!(!st.success(), "{fault} aborted the process");
        first = false;
        events += 1;
        threads = 3 - threads;
    }
    // ... then SIGKILL at random moments.
    for _ in 0..18 {
        let wait = t_ref.mul_f64(rng.gen_range(0.01..0.06));
        let mut child = start(&scene, &dir, first, threads, None).spawn().unwrap();
        std::thread::sleep(wait);
        let done_before = child.try_wait().unwrap().is_some();
        let _ = child.kill();
        child.wait().unwrap();
        first = false;
        events += 1;
        threads = 3 - threads;
        if !done_before {
            landed += 1;
        }
        if dir.join("summary.json").exists() {
            break;
        }
    }
    // ... and between the renames of the final write-out (after the 1st and 3rd file).
    for fault in ["finish-output:1", "finish-output:3"] {
        if dir.join("summary.json").exists() {
            break;
        }
        let st = start(&scene, &dir, first, threads, Some(fault))
            .status()
            .unwrap();
        assert!(!st.success(), "{fault} aborted the process");
        events += 1;
        threads = 3 - threads;
    }
    println!("{events} interruptions, {landed} SIGKILLs landed during a run");
    assert!(landed >= 12, "too few kills landed mid-run ({landed})");
    let st = start(&scene, &dir, false, threads, None).status().unwrap();
    assert!(st.success());
    assert!(!dir.join("checkpoint.bin").exists());
    for f in COMPARED {
        let a = std::fs::read(reference.join(f)).unwrap();
        let b = std::fs::read(dir.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs after {events} interruptions (seed {seed})"
        );
    }
    // No partial file is left.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.contains(".partial"), "left behind: {name}");
    }
    // A finished run is not run again.
    let out = bin()
        .args(["run", "--resume", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("finished run"));
}

#[test]
fn sigterm_writes_a_checkpoint_and_exits_130() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("resume.toml");
    // No periodic checkpoints: the only one comes from the signal.
    std::fs::write(
        &scene,
        SCENE.replace("checkpoint_every = 333", "checkpoint_seconds = 0"),
    )
    .unwrap();
    let dir = tmp.path().join("run");
    let child = bin()
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the shear has begun (trace open), then signal.
    let t0 = Instant::now();
    while !dir.join("trace.partial.csv").exists() {
        assert!(t0.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "{err}");
    assert!(dir.join("checkpoint.bin").exists());
    let st = bin()
        .args(["run", "--resume", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    assert!(dir.join("summary.json").exists());
}

/// The `lammps` integrator's state survives a checkpoint too: its neighbour list follows
/// LAMMPS' wraps between builds (tests/lammps_wraps.rs), with reference positions and an
/// image frame that a build did not set, and all of it must come back from the file. Two
/// processes are aborted in the middle of a checkpoint write (each resumed from the
/// checkpoint before), then the run is finished and compared byte for byte.
#[test]
fn a_resumed_lammps_order_run_writes_the_bytes_of_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("resume.toml");
    std::fs::write(
        &scene,
        SCENE.replace(
            "name = \"resume\"",
            "name = \"resume\"\nintegrator = \"lammps\"",
        ),
    )
    .unwrap();
    let reference = tmp.path().join("reference");
    assert!(start(&scene, &reference, true, 2, None)
        .status()
        .unwrap()
        .success());
    let dir = tmp.path().join("killed");
    let mut first = true;
    for (fault, threads) in [("checkpoint-write:3", 1), ("checkpoint-write:4", 2)] {
        let st = start(&scene, &dir, first, threads, Some(fault))
            .status()
            .unwrap();
        assert!(!st.success(), "{fault} aborted the process");
        assert!(
            dir.join("checkpoint.bin").exists(),
            "{fault}: a checkpoint to resume"
        );
        first = false;
    }
    assert!(start(&scene, &dir, false, 1, None)
        .status()
        .unwrap()
        .success());
    for f in COMPARED {
        let a = std::fs::read(reference.join(f)).unwrap();
        let b = std::fs::read(dir.join(f)).unwrap();
        assert!(a == b, "{f} differs after two resumes");
    }
}
