//! Data files through both codes: granshear → granshear is bit-exact; granshear → LAMMPS
//! (`read_data`, `write_data`) → granshear keeps velocities, diameters, types and the tilt
//! exactly and positions to the few ulps of LAMMPS' own box-fraction round trip (LAMMPS maps
//! every atom to λ = h⁻¹ x and back when it reads a file; docs/lammps_step_order.md §1.3).
use std::process::Command;

use granshear::io::data::{read_data, to_tilted_cell, write_data};
use granshear::lammps::find_lmp;
use granshear::prep::random_system;

fn ulps(a: f64, b: f64) -> u64 {
    (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
}

#[test]
fn data_round_trip_through_granshear_and_lammps() {
    let lmp = find_lmp().expect(
        "LAMMPS is needed: run scripts/install-lammps (a skipped comparison is not a pass)",
    );
    let dir = tempfile::tempdir().unwrap();
    let mut sys = random_system(64, 0.3, &[0.7, 0.8, 0.9, 1.0], 5);
    sys.space.offset = 0.37 * sys.space.l; // a tilted box
    let l = sys.space.l;
    let v: Vec<[f64; 3]> = (0..64)
        .map(|i| [1e-3 * i as f64 / 3.0, -2e-4 / (i as f64 + 1.0), 1.0 / 7.0])
        .collect();
    let a = dir.path().join("a.data");
    write_data(&a, &sys, Some(&v), "round trip").unwrap();

    // granshear → granshear: every number exactly.
    let back = read_data(&a).unwrap();
    assert_eq!(back.system.space.offset, sys.space.reduced_offset());
    assert_eq!(back.system.space.l, l);
    for i in 0..64 {
        let want = to_tilted_cell(sys.pos[i], l, sys.space.reduced_offset());
        assert_eq!(back.system.pos[i], want, "atom {i}");
        assert_eq!(back.system.diam[i], sys.diam[i]);
        assert_eq!(back.system.species[i], sys.species[i]);
        assert_eq!(back.velocities.as_ref().unwrap()[i], v[i]);
    }

    // granshear → LAMMPS → granshear.
    let input = dir.path().join("in.rt");
    let b = dir.path().join("b.data");
    std::fs::write(
        &input,
        format!(
            "units lj\natom_style sphere\nboundary p p p\nread_data {}\nwrite_data {} nocoeff\n",
            a.display(),
            b.display()
        ),
    )
    .unwrap();
    let o = Command::new(&lmp)
        .arg("-in")
        .arg(&input)
        .arg("-log")
        .arg(dir.path().join("log"))
        .arg("-screen")
        .arg("none")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "LAMMPS failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(&b).unwrap();
    assert!(
        text.contains("Velocities"),
        "LAMMPS wrote no Velocities section"
    );
    let c = read_data(&b).expect("granshear reads LAMMPS' write_data output");
    assert_eq!(c.system.n(), 64);
    assert_eq!(c.system.space.offset, sys.space.reduced_offset(), "tilt");
    assert_eq!(c.system.space.l, l, "box");
    let mut worst = 0;
    let mut worst_abs = 0.0f64;
    for i in 0..64 {
        assert_eq!(c.system.diam[i], sys.diam[i], "diameter of atom {}", i + 1);
        assert_eq!(
            c.system.species[i],
            sys.species[i],
            "type of atom {}",
            i + 1
        );
        assert_eq!(
            c.velocities.as_ref().unwrap()[i],
            v[i],
            "velocity of atom {}",
            i + 1
        );
        let want = to_tilted_cell(sys.pos[i], l, sys.space.reduced_offset());
        for k in 0..3 {
            worst = worst.max(ulps(c.system.pos[i][k], want[k]));
            worst_abs = worst_abs.max((c.system.pos[i][k] - want[k]).abs());
        }
    }
    println!(
        "positions through LAMMPS: worst {worst} ulp, |dx| {worst_abs:.2e} = {:.2} eps L",
        worst_abs / (f64::EPSILON * l)
    );
    // Measured 4 ulp (1.9 ε L): the tolerance sits at the measured value on purpose, the
    // check is there to catch a lost printed digit (≥ 5 ulp); the LAMMPS build is pinned and
    // the value does not vary between runs.
    assert!(worst <= 4, "positions moved by {worst} ulp through LAMMPS");
    assert!((c.system.mass - 1.0).abs() < 1e-15);
}
