//! The molecular-dynamics core: the Lees–Edwards box, the grains, the contact law, the
//! neighbour list and the force loop, and the integrators that step them. Nothing here
//! knows about scenes, files or analysis; the strain path reaches the integrators through
//! the [`integrate::StrainPath`] trait.
pub mod contact;
pub mod engine;
pub mod forces;
pub mod integrate;
pub mod neighbor;
pub mod order;
pub mod par;
pub mod space;
pub mod system;
