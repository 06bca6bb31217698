//! Results do not depend on the thread count (issue 14): the default path (FIRE
//! preparation, SLLOD shear) at a size where every parallel loop splits into up to four
//! tasks (6400 grains = 100 chunks of 64, at least 24 chunks a task), run with 1, 2, 3 and
//! 4 threads (3 and 4 oversubscribe the 2-core machines), and once killed and resumed on
//! 3 threads, gives the same bytes. `summary.json` records how many pool threads ran
//! chunks, so the test knows the work was really split.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SCENE: &str = "name = \"threads\"\nn = 6400\nphi = 0.68\nseed = 9\n\
[[stage]]\nprotocol = \"sine\"\ngamma0 = 0.05\nomega = 0.1\n\
[output]\nsample_every = 1\nplots = false\ncheckpoint_every = 100\n";

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

#[test]
fn one_to_four_threads_and_a_resume_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("t.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let mut outs = Vec::new();
    for threads in 1..=4u32 {
        // On a loaded machine a pool thread may get no CPU while another steals every
        // task; such a run proves nothing about the split and is repeated (up to 4 runs;
        // every run's bytes are compared below).
        for attempt in 0..4 {
            let out = dir.path().join(format!("out{threads}_{attempt}"));
            let o = bin()
                .env("RAYON_NUM_THREADS", threads.to_string())
                .args([
                    "run",
                    scene.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ])
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                    .unwrap();
            let seen = s["timing"]["workers_seen"].as_u64().unwrap();
            println!("{threads} threads, run {attempt}: {seen} pool threads ran chunks");
            assert_eq!(s["timing"]["threads"].as_u64(), Some(threads as u64));
            outs.push(out);
            if threads == 1 || seen >= 2 {
                break;
            }
            assert!(
                attempt < 3,
                "{threads} threads, but only {seen} ran chunks in 4 runs"
            );
        }
    }
    // Killed after the shear has begun, resumed on 3 threads.
    let killed = dir.path().join("killed");
    let mut child = bin()
        .env("RAYON_NUM_THREADS", "2")
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !killed.join("checkpoint.bin").exists() && child.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(120));
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    child.wait().unwrap();
    let o = bin()
        .env("RAYON_NUM_THREADS", "3")
        .args(["run", "--resume", killed.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    outs.push(killed);
    for f in [
        "trace.csv",
        "final.data",
        "packing.data",
        "cycles.csv",
        "runs.csv",
        "snapshots.lammpstrj",
    ] {
        let a = std::fs::read(outs[0].join(f)).unwrap();
        for (k, o) in outs.iter().enumerate().skip(1) {
            let b = std::fs::read(o.join(f)).unwrap();
            assert!(a == b, "{f} differs between run 1 and run {}", k + 1);
        }
    }
}
