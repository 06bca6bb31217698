//! Readers accept the documented layouts and reject rows that do not fit, naming the line,
//! the column and the allowed range; the contact breakdown uses the minimum image under tilt.

use granshear::analysis::contacts::{
    analyse_frames, compare, frame_contacts, parse_contact_csv, parse_dump,
};
use granshear::analysis::trace::parse_trace;
use granshear::io::table::{parse_run_table, read_run_table, write_run_table, RunRow};

#[test]
fn run_table_round_trip_and_rejections() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("runs.csv");
    let mut r = RunRow::new(0.655, 1e-3, 1.0, 4000, 7, 1e-4, "cosine");
    r.g_storage = Some(0.0123);
    r.pressure = Some(-1e-9);
    let mut r2 = r.clone();
    r2.g_storage = None;
    r2.z = Some(6.1);
    r2.source = Some("lammps".into());
    write_run_table(&p, &[r.clone(), r2.clone()]).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(
        text.starts_with("phi,gamma0,delta,n,seed,omega[1/tau],protocol,g_storage[k d0^(Delta-2)]")
    );
    assert_eq!(read_run_table(&p).unwrap(), vec![r.clone(), r2.clone()]);
    // The nominal phi is written, read back, and groups samples; without it the measured
    // phi is rounded to 9 decimals, which removes float noise and nothing else.
    let mut r3 = r.clone();
    r3.phi = 0.6549999999999969;
    assert_eq!(r3.phi_group(), 0.655);
    r3.phi = 0.655012;
    assert_eq!(r3.phi_group(), 0.655012);
    r3.phi_nominal = Some(0.655);
    assert_eq!(r3.phi_group(), 0.655);
    write_run_table(&p, &[r3.clone()]).unwrap();
    // (A column of the header; the contact-model columns of issue 9 follow it.)
    assert!(std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .split(',')
        .any(|c| c == "phi_nominal"));
    assert_eq!(read_run_table(&p).unwrap(), vec![r3]);

    let header = "phi,gamma0,delta,n,seed,omega,protocol,g_storage,g_loss,pressure,z\n";
    let bad = |row: &str| {
        parse_run_table(&format!("{header}{row}\n"), "t.csv")
            .unwrap_err()
            .to_string()
    };
    let e = bad("1.2,1e-3,1,1000,1,1e-4,cosine,0.1,,1e-3,6");
    assert!(
        e.contains("line 2") && e.contains("`phi`") && e.contains("0 < phi < 1"),
        "{e}"
    );
    let e = bad("0.66,1e-3,1,0,1,1e-4,cosine,0.1,,1e-3,6");
    assert!(e.contains("`n`") && e.contains("integer >= 1"), "{e}");
    let e = bad("0.66,1e-3,1,100,1,1e-4,cosine,abc,,1e-3,6");
    assert!(
        e.contains("`g_storage`") && e.contains("not a number"),
        "{e}"
    );
    let e = bad("0.66,1e-3,3,100,1,1e-4,cosine,0.1,,1e-3,6");
    assert!(
        e.contains("`delta`") && e.contains("1 <= delta <= 2.5"),
        "{e}"
    );
    let e = bad("0.66,,1,100,1,1e-4,cosine,0.1,,1e-3,6");
    assert!(e.contains("`gamma0`") && e.contains("empty"), "{e}");
    let e = parse_run_table(
        "phi,gamma0,delta,n,seed,omega,protocol,g_storage,g_loss,pressure\n",
        "t.csv",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("missing required column `z`"), "{e}");
    let e = parse_run_table(&format!("{},phi_typo\n", header.trim_end()), "t.csv")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown column `phi_typo`"), "{e}");
}

#[test]
fn trace_reader_finds_columns_by_name() {
    let a = "# granshear trace\n# t [tau], gamma, gamma_dot [1/tau], S [k d0^(Delta-2)], P [k d0^(Delta-2)]\n0,0,1,0,1\n1,1,1,2,1\n2,2,1,1,1\n";
    let b = "P,S[k d0^(Delta-2)],time,gamma_dot\n1,0,0,1\n1,2,1,1\n1,1,2,1\n";
    for text in [a, b] {
        let tr = parse_trace(text, "x", None, false).unwrap();
        assert_eq!(tr.stress, vec![0.0, 2.0, 1.0]);
        assert_eq!(tr.t, vec![0.0, 1.0, 2.0]);
    }
    let e = parse_trace("t,gamma,P\n0,0,1\n", "x", None, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no header row naming") || e.contains("expected a header"),
        "{e}"
    );
    let e = parse_trace("t,gamma_dot,S\n0,1,0\n1,1,x\n2,1,0\n", "x", None, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 3") && e.contains("`s`") && e.contains("not a finite number"),
        "{e}"
    );
    let e = parse_trace("t,gamma_dot,S\n0,1,0\n0,1,1\n2,1,0\n", "x", None, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("increase strictly"), "{e}");
}

/// A tilted box with two grains that touch only through the tilted periodic image, and a
/// pair that separates in the second frame.
const DUMP: &str = "ITEM: TIMESTEP
0
ITEM: NUMBER OF ATOMS
4
ITEM: BOX BOUNDS xy xz yz pp pp pp
0.0 10.0 0.0
0.0 10.0 0.0
0.0 10.0 0.0
ITEM: ATOMS id type diameter x y z
1 1 1.0 5.0 5.0 5.0
2 1 1.0 5.9 5.0 5.0
3 1 0.8 2.0 0.2 5.0
4 1 0.8 2.0 9.5 5.0
ITEM: TIMESTEP
100
ITEM: NUMBER OF ATOMS
4
ITEM: BOX BOUNDS xy xz yz pp pp pp
0.0 13.0 3.0
0.0 10.0 0.0
0.0 10.0 0.0
ITEM: ATOMS id type diameter x y z
1 1 1.0 5.0 5.0 5.0
2 1 1.0 6.2 5.0 5.0
3 1 0.8 5.0 0.2 5.0
4 1 0.8 8.0 9.5 5.0
";

#[test]
fn contacts_under_tilt_and_broken_fraction() {
    let frames = parse_dump(DUMP, "dump").unwrap();
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[1].sim_box.xy, 3.0);
    // xy/ly = 3/10 in one correctly rounded division: exact (was 1e-15).
    assert_eq!(frames[1].sim_box.gamma(), 0.3);
    // Frame 0: 1-2 overlap (0.9 < 1.0); 3-4 touch across y (0.7 < 0.8).
    assert_eq!(frame_contacts(&frames[0]).unwrap(), vec![(1, 2), (3, 4)]);
    // Frame 1 (xy = 3): 1-2 separated (1.2). Grain 4 at (8, 9.5) seen from 3 at (5, 0.2)
    // through the lower y face is at (8 − xy, 9.5 − ly) = (5, −0.5): distance 0.7, a contact
    // that exists only under the tilt (ignoring it would give (8, −0.5), distance 3.1).
    assert_eq!(frame_contacts(&frames[1]).unwrap(), vec![(3, 4)]);
    let b = analyse_frames(&frames[0], &frames[1..]).unwrap();
    assert_eq!((b[0].broken, b[0].reference_contacts), (1, 2));
    assert_eq!(b[0].lost.len(), 2);
    assert_eq!(b[0].fraction_broken(), 0.5); // 1/2, exact (was 1e-15)

    let snaps = parse_contact_csv(
        "snapshot,gamma,i,j\n0,0,1,2\n0,0,2,3\n1,1e-4,2,1\n",
        "c.csv",
    )
    .unwrap();
    let b = compare(&snaps[0].pairs, &snaps[1].pairs, 1, 1e-4, 3);
    assert_eq!(b.broken, 1);
    let e = parse_contact_csv("snapshot,gamma,i,j\n0,0,1,1\n1,0,1,2\n", "c.csv")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("`j`"), "{e}");
}
