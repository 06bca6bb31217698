//! granshear: a reference SLLOD / Lees–Edwards engine for frictionless granular matter
//! under oscillatory shear near jamming (Otsuki & Hayakawa, PRE 2014), validated against LAMMPS.
pub mod io;
pub mod plot;
pub mod analysis;
