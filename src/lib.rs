//! granshear: a reference SLLOD / Lees–Edwards engine for frictionless granular matter
//! under oscillatory shear near jamming (Otsuki & Hayakawa, PRE 2014), validated against LAMMPS.
pub mod analysis;
pub mod contact;
pub mod engine;
pub mod forces;
pub mod integrate;
pub mod io;
pub mod lammps;
pub mod minimize;
pub mod modulus;
pub mod neighbor;
pub mod observe;
pub mod order;
pub mod par;
pub mod plot;
pub mod prepare;
pub mod protocol;
pub mod run;
pub mod scene;
pub mod space;
pub mod system;
pub mod validate;
