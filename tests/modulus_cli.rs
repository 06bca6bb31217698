//! `granshear modulus`: outputs on a granshear data file and on a LAMMPS-style
//! `write_data` file, `--relax`, and clear errors (never a panic) for bad input.
mod common;

use std::path::Path;
use std::process::Command;

use common::*;
use granshear::io::data::{to_tilted_cell, write_data};
use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::system::System;
use granshear::modulus::{self as lr, output, ModulusParams};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

/// The rows of moduli.csv as (header, rows) after the `#` lines.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], row: &[String], name: &str) -> f64 {
    let k = header
        .iter()
        .position(|h| h.starts_with(&format!("{name}[")) || h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    row[k].parse().unwrap()
}

/// The configuration as LAMMPS' own `write_data` writes it for atom_style sphere: a
/// comment title, atoms in the tilted cell with image flags, `%.16e` numbers, and a
/// Velocities section with angular velocities.
fn lammps_style(sys: &System) -> String {
    let l = sys.space.l;
    let xy = sys.space.reduced_offset();
    let mut s = String::from(
        "LAMMPS data file via write_data, version 2 Aug 2023, timestep = 0, units = lj\n\n",
    );
    s += &format!(
        "{} atoms\n{} atom types\n\n",
        sys.n(),
        sys.species_diameters.len()
    );
    s += &format!("0.0000000000000000e+00 {l:.16e} xlo xhi\n");
    s += &format!("0.0000000000000000e+00 {l:.16e} ylo yhi\n");
    s += &format!("0.0000000000000000e+00 {l:.16e} zlo zhi\n");
    s += &format!("{xy:.16e} 0.0000000000000000e+00 0.0000000000000000e+00 xy xz yz\n\n");
    s += "Atoms # sphere\n\n";
    for i in 0..sys.n() {
        let d = sys.diam[i];
        let dens = sys.mass / (std::f64::consts::PI / 6.0 * d * d * d);
        let r = to_tilted_cell(sys.pos[i], l, xy);
        s += &format!(
            "{} {} {d:.16e} {dens:.16e} {:.16e} {:.16e} {:.16e} 0 0 0\n",
            i + 1,
            sys.species[i] + 1,
            r[0],
            r[1],
            r[2]
        );
    }
    s += "\nVelocities\n\n";
    for i in 0..sys.n() {
        s += &format!("{} 0 0 0 0 0 0\n", i + 1);
    }
    s
}

#[test]
fn modulus_writes_csv_and_field_dump_for_granshear_and_lammps_files() {
    let dir = tempfile::tempdir().unwrap();
    let mut eng = relaxed_packing(128, 0.70, Normal::Hertz, 2);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let a = dir.path().join("packing.data");
    write_data(&a, &eng.sys, None, "test packing").unwrap();
    let b = dir.path().join("lammps_packing.data");
    std::fs::write(&b, lammps_style(&eng.sys)).unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("modulus")
        .arg(&a)
        .arg(&b)
        .args(["--law", "hertz", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("G_lr"), "{stdout}");
    let (header, rows) = read_csv(&out.join("moduli.csv"));
    assert_eq!(header.len(), output::CSV_COLUMNS.len());
    assert_eq!(rows.len(), 2);
    for row in &rows {
        assert_eq!(row.len(), header.len());
        let g = col(&header, row, "G_lr");
        println!(
            "CSV vs library: G_lr {:.2e}, K_lr {:.2e}, G_affine - G_nonaffine - G_lr {:.2e} (rel)",
            ((g - m.g_lr) / m.g_lr).abs(),
            ((col(&header, row, "K_lr") - m.k_lr) / m.k_lr).abs(),
            ((col(&header, row, "G_affine") - col(&header, row, "G_nonaffine") - g) / g).abs()
        );
        // Measured 1.7e-14 (G_lr) and 1.5e-13 (K_lr): the CSV holds the row of the file as
        // read back, not of `eng` (see below); held at about 100×.
        assert!(((g - m.g_lr) / m.g_lr).abs() < 2e-12, "{g} vs {}", m.g_lr);
        let k = col(&header, row, "K_lr");
        assert!(((k - m.k_lr) / m.k_lr).abs() < 2e-11);
        assert_eq!(col(&header, row, "rattlers") as usize, m.rattlers);
        assert_eq!(col(&header, row, "Delta"), 1.5);
        assert!(col(&header, row, "cg_shear_residual") <= 1e-10);
        let ga = col(&header, row, "G_affine");
        let gn = col(&header, row, "G_nonaffine");
        // Measured 0: the three columns are written at full precision.
        assert!((ga - gn - g).abs() < 1e-14 * g);
    }
    // The CLI reads the granshear file losslessly: the same numbers to the last digit as
    // the library on the file's configuration. (Not on `eng` itself: the writer folds grains
    // that FIRE left just outside the box back in by whole box lengths, which changes the
    // last bits of those coordinates and, near jamming, G_lr at 1e-14; tests/lammps_roundtrip.rs
    // checks the file against the configuration.)
    let back = granshear::io::data::read_data(&a).unwrap();
    let mut eng_back = Engine::new(back.system, eng.ff.clone(), eng.nl.skin);
    let (m_back, _) = lr::linear_response(&mut eng_back, &ModulusParams::default()).unwrap();
    assert_eq!(col(&header, &rows[0], "G_lr"), m_back.g_lr);
    for name in ["packing", "lammps_packing"] {
        let dump =
            std::fs::read_to_string(out.join(format!("nonaffine_{name}.lammpstrj"))).unwrap();
        let atoms = dump.lines().find(|l| l.starts_with("ITEM: ATOMS")).unwrap();
        assert!(
            atoms.ends_with("ux uy uz u ukx uky ukz uk rattler contacts"),
            "{atoms}"
        );
        assert_eq!(dump.lines().count(), 9 + 128);
    }
    // --delta 1.5 is --law hertz.
    let out2 = dir.path().join("out2");
    let o = bin()
        .arg("modulus")
        .arg(&a)
        .args(["--delta", "1.5", "--out"])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o.status.success());
    let (h2, r2) = read_csv(&out2.join("moduli.csv"));
    assert_eq!(col(&h2, &r2[0], "G_lr"), m_back.g_lr);
}

#[test]
fn modulus_reports_an_unconverged_solve_and_still_writes_its_row() {
    let dir = tempfile::tempdir().unwrap();
    let eng = relaxed_packing(128, 0.70, Normal::Hooke, 2);
    let p = dir.path().join("packing.data");
    write_data(&p, &eng.sys, None, "test packing").unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("modulus")
        .arg(&p)
        .args(["--cg-max-iter", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("CG did not reach --cg-tol"), "{err}");
    let (h, r) = read_csv(&out.join("moduli.csv"));
    let k = h.iter().position(|c| c == "cg_shear_converged").unwrap();
    assert_eq!(r[0][k], "false");
    assert!(col(&h, &r[0], "cg_shear_residual") > 1e-10);
    assert_eq!(col(&h, &r[0], "cg_shear_iterations"), 3.0);
}

#[test]
fn modulus_relax_balances_a_raw_configuration() {
    let dir = tempfile::tempdir().unwrap();
    let sys = granshear::prep::random_system(128, 0.70, &MIX, 4);
    let p = dir.path().join("raw.data");
    write_data(&p, &sys, None, "unrelaxed").unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("modulus")
        .arg(&p)
        .arg("--relax")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (h, r) = read_csv(&out.join("moduli.csv"));
    assert!(col(&h, &r[0], "max_force") <= 1e-12);
    assert!(col(&h, &r[0], "G_lr") > 0.0);
    assert!(out.join("relaxed_raw.data").exists());
}

#[test]
fn modulus_bad_inputs_give_clear_errors_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw.data");
    write_data(
        &raw,
        &granshear::prep::random_system(128, 0.70, &MIX, 4),
        None,
        "unrelaxed",
    )
    .unwrap();
    let raw = raw.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["no/such/file.data"], "cannot read data file"),
        (vec!["tests/fixtures/bad/garbage.data"], "data file"),
        (vec!["tests/fixtures/bad/unequal_mass.data"], "same mass"),
        (vec![&raw], "not force balanced"),
        (vec![&raw, "--delta", "2"], "1 (hooke) or 1.5 (hertz)"),
        (vec![&raw, "--k", "-1"], "--k -1"),
        (vec![&raw, "--cg-tol", "0"], "--cg-tol"),
        (
            vec![&raw, "--law", "hertz", "--delta", "1"],
            "cannot be used with",
        ),
        (vec![&raw, "--law", "spring"], "invalid value"),
        (vec![], "required"),
    ];
    for (k, (args, expect)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("out{k}"));
        let o = bin()
            .arg("modulus")
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert_ne!(o.status.code(), Some(101), "{args:?} panicked: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: `{err}` lacks `{expect}`");
        assert!(!out.exists(), "{args:?}: output created");
    }
}
