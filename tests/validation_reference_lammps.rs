//! The pinned LAMMPS still reproduces the stored references (validation/reference/), bit
//! for bit: every stored S, P, KE, G′, G″ and restitution coefficient, rerun from the
//! stored data file with the deck, hook and include file of this tree (whose hash must be
//! the stored deck hash). One binary, one MPI rank, the same inputs: LAMMPS is
//! deterministic, so any difference means LAMMPS or its inputs changed. LAMMPS missing is
//! a failure, not a skip.

use std::path::PathBuf;

use granshear::validate::reference::reproduce_references;

#[test]
fn pinned_lammps_reproduces_every_stored_reference_bit_for_bit() {
    let lmp = granshear::lammps::find_lmp().expect(
        "LAMMPS is needed: run scripts/install-lammps (a skipped LAMMPS comparison is not a pass)",
    );
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("validation/reference");
    let work = tempfile::tempdir().unwrap();
    let res = reproduce_references(&dir, work.path(), &lmp, None).unwrap();
    assert!(res.len() >= 18 * 3, "only {} references", res.len());
    let values: usize = res.iter().map(|r| r.values).sum();
    println!("{} references, {values} stored values rerun", res.len());
    for r in &res {
        assert!(
            r.problems.is_empty(),
            "{}: {}",
            r.case,
            r.problems.join("; ")
        );
        assert_eq!(
            r.differing, 0,
            "{}: {} of {} stored values not reproduced (max relative difference {:e})",
            r.case, r.differing, r.values, r.max_rel
        );
    }
}
