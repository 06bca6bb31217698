//! granshear: a reference SLLOD / Lees–Edwards engine for frictionless granular matter
//! under oscillatory shear near jamming (Otsuki & Hayakawa, PRE 2014), validated against LAMMPS.
//!
//! The tree follows the pipeline: `run` (scene → driver → observers) builds a packing with
//! `prep`, shears it with the `md` core along a `shear` protocol, and writes through `io`;
//! `lammps` and `validate` hand the same scene to LAMMPS and compare; `modulus` is the
//! Hessian linear response; `analysis` reads run tables only.
pub mod analysis;
pub mod fuzz_entry;
pub mod io;
pub mod lammps;
pub mod md;
pub mod modulus;
pub mod plot;
pub mod prep;
pub mod run;
pub mod shear;
pub mod study;
pub mod validate;
