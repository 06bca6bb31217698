//! The user's path to LAMMPS and back: `granshear lammps export` writes a packing, the
//! include file, the deck and a script; the script runs the real LAMMPS; `granshear analyze`
//! reads its trace; the moduli equal those of granshear's LAMMPS-order mode on the same file.
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

#[test]
fn export_run_analyze_round_trip() {
    let lmp = granshear::lammps::find_lmp().expect("LAMMPS is needed: run scripts/install-lammps");
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(
        &scene,
        "name = \"rt\"\nn = 256\nphi = 0.66\nseed = 4\n[neighbor]\nskin = 0.1\n\
         [[stage]]\nprotocol = \"sine\"\ngamma0 = 1e-3\nomega = 0.05\ncycles = 2\n[output]\nsample_every = 1\nplots = false\n",
    )
    .unwrap();
    let out = dir.path().join("lmp");
    let o = bin()
        .args(["lammps", "export"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("lmp -in in.oscillatory_shear"), "{text}");
    for f in [
        "packing.data",
        "coeffs.in",
        "in.oscillatory_shear",
        "hook_none.in",
        "run_lammps.sh",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let o = Command::new("bash")
        .arg(out.join("run_lammps.sh"))
        .env("LMP", &lmp)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "LAMMPS: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.join("final.data").is_file(),
        "write_data of the final state"
    );
    let o = bin()
        .arg("analyze")
        .arg(out.join("trace.txt"))
        .arg("--out")
        .arg(dir.path().join("an"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let an: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("an/analysis.json")).unwrap(),
    )
    .unwrap();
    assert!(
        dir.path().join("an/cycles.csv").is_file() && dir.path().join("an/trace.png").is_file()
    );
    let g_lammps = an["stage"]["g_storage"].as_f64().unwrap();
    assert_eq!(an["stride"].as_u64(), Some(1));

    // granshear's LAMMPS-order mode on the exported packing.
    let mode = dir.path().join("mode.toml");
    std::fs::write(
        &mode,
        format!(
            "name = \"mode\"\nintegrator = \"lammps\"\n[preparation]\nmethod = \"file\"\nfile = \"{}\"\n[neighbor]\nskin = 0.1\n\
             [[stage]]\nprotocol = \"sine\"\ngamma0 = 1e-3\nomega = 0.05\ncycles = 2\n[output]\nsample_every = 1\nplots = false\n",
            out.join("packing.data").display()
        ),
    )
    .unwrap();
    let o = bin()
        .arg("run")
        .arg(&mode)
        .arg("--out")
        .arg(dir.path().join("mode"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let js: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("mode/summary.json")).unwrap(),
    )
    .unwrap();
    let g_mode = js["stages"][0]["g_storage"].as_f64().unwrap();
    // Both integrate every step of the same trajectory (to round-off).
    println!(
        "G' granshear LAMMPS-order {g_mode:.17e} vs LAMMPS {g_lammps:.17e}: rel {:.2e}",
        ((g_mode - g_lammps) / g_lammps).abs()
    );
    assert!(
        // Measured 3.8e-15.
        ((g_mode - g_lammps) / g_lammps).abs() < 4e-13,
        "G' granshear {g_mode} vs LAMMPS {g_lammps}"
    );
}
