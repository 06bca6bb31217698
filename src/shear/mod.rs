//! Oscillatory shear: the strain protocols γ(t) (Eq. gammat), the observables computed
//! from one force evaluation (stress and pressure, Eqs. S:calc and P:calc, written once),
//! and the per-cycle accumulators of G′ and G″ (Eq. G:def).
pub mod cycles;
pub mod observables;
pub mod protocol;
