//! A full disk (issue 14): on a 1 MiB tmpfs that the test mounts (as root, as CI runs),
//! the run stops with an error naming the file and "No space left on device", the last
//! checkpoint and every completed file stay intact, and the folder copied to a disk with
//! room resumes to the bytes of an uninterrupted run.

use std::path::Path;
use std::process::Command;

const SCENE: &str = r#"
name = "full"
n = 512
phi = 0.66
seed = 3
[[stage]]
gamma0 = 0.1
omega = 2e-3
[output]
sample_every = 3
snapshot_every = 2000
checkpoint_every = 500
"#;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

struct Mount(std::path::PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn a_full_disk_stops_the_run_and_loses_nothing_completed() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = tmp.path().join("full.toml");
    std::fs::write(&sc, SCENE).unwrap();
    let reference = tmp.path().join("reference");
    assert!(bin()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            reference.to_str().unwrap()
        ])
        .output()
        .unwrap()
        .status
        .success());

    let mnt = tmp.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let st = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=1m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .status()
        .expect("mount runs");
    assert!(
        st.success(),
        "mounting a tmpfs needs root (CI runs as root); this test does not skip"
    );
    let _m = Mount(mnt.clone());
    let out = mnt.join("run");
    let r = bin()
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(
        err.contains(&out.display().to_string()),
        "names the file: {err}"
    );
    // The completed file and the last checkpoint are intact.
    assert_eq!(
        std::fs::read(out.join("packing.data")).unwrap(),
        std::fs::read(reference.join("packing.data")).unwrap()
    );
    assert!(
        out.join("checkpoint.bin").exists(),
        "the last checkpoint stays"
    );
    assert!(!out.join("summary.json").exists());
    // On a disk with room the run continues to the uninterrupted bytes.
    let moved = tmp.path().join("moved");
    copy_dir(&out, &moved);
    let r = bin()
        .args(["run", "--resume", moved.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in [
        "trace.csv",
        "cycles.csv",
        "runs.csv",
        "final.data",
        "snapshots.lammpstrj",
    ] {
        assert!(
            std::fs::read(reference.join(f)).unwrap() == std::fs::read(moved.join(f)).unwrap(),
            "{f} differs"
        );
    }
}
