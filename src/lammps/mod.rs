//! The LAMMPS side of granshear: the deck family (embedded, so the binary can write it
//! anywhere), the species/contact include files, running the pinned `lmp`, and reading
//! what the deck writes. See docs/lammps.md and docs/lammps_step_order.md.

pub mod analyze;
pub mod deck;
pub mod trace;

pub use deck::{coeffs_include, find_lmp, run_lmp, DeckParams, LammpsError};
pub use trace::{parse_lammps_trace, read_lammps_trace, LammpsTrace};
