//! Storage and loss moduli: exact recovery from synthetic stress, and the affine modulus of
//! a compressed FCC crystal against its analytic value.
mod common;

use common::*;
use granshear::md::contact::Normal;
use granshear::md::integrate::SllodLeapfrog;
use granshear::shear::cycles::CycleAccumulator;
use granshear::shear::observables::Stress;
use granshear::shear::protocol::Waveform;

#[test]
fn moduli_recovered_from_synthetic_stress() {
    for waveform in [Waveform::Cosine, Waveform::Sine] {
        for &(dt, omega) in &[(0.2, 1e-2), (0.2, 3.3e-3), (0.05, 0.7)] {
            let (g1, g2) = (0.0371, 0.00853);
            let sched = one_stage(dt, waveform, 1e-3, omega, 2);
            let st = &sched.stages[0];
            let mut acc = CycleAccumulator::new(0, st, dt);
            let mean = st.mean_strain();
            let mut got = Vec::new();
            for n in 0..sched.total_steps() {
                let [g, r, _] = sched.eval(n as f64);
                let s = 0.02 + g1 * (g - mean) + g2 / st.omega * r;
                if let Some(c) = acc.push(g, r, s, 0.0, 0.0) {
                    got.push(c);
                }
            }
            assert_eq!(got.len(), 2);
            for c in got {
                println!(
                    "{waveform:?} dt {dt} omega {omega}: rel err G' {:.2e}, G'' {:.2e}",
                    ((c.g_storage - g1) / g1).abs(),
                    ((c.g_loss - g2) / g2).abs()
                );
                // Measured ≤ 4.8e-13 (G') and ≤ 3.4e-12 (G''): round-off of the sums.
                assert!(
                    ((c.g_storage - g1) / g1).abs() < 5e-11,
                    "{waveform:?} dt {dt} omega {omega}: G' {}",
                    c.g_storage
                );
                assert!(
                    ((c.g_loss - g2) / g2).abs() < 5e-10,
                    "{waveform:?}: G'' {}",
                    c.g_loss
                );
            }
        }
    }
}

#[test]
fn fcc_affine_modulus_and_pressure_match_analytic() {
    for law in [Normal::Hooke, Normal::Hertz] {
        let mut eng = fcc(4, 1e-2, law, 1.0);
        let (g_exact, p_exact, _) = fcc_analytic(law, 1e-2);
        let sched = one_stage(0.2, Waveform::Cosine, 1e-7, 1e-3, 1);
        let mut acc = CycleAccumulator::new(0, &sched.stages[0], 0.2);
        let mut integ = SllodLeapfrog::new();
        let mut p0 = None;
        let mut res = None;
        for n in 0..sched.total_steps() {
            let o = integ.step(&mut eng, &sched, n, 0.0).unwrap();
            p0.get_or_insert(Stress::of(&o).pressure());
            if let Some(c) = acc.push_obs(&o) {
                res = Some(c);
            }
        }
        let c = res.unwrap();
        let p0 = p0.unwrap();
        // The dashpot sees the streaming rate half a step late: G' exceeds the elastic
        // modulus by η_eff ω² Δt/2, with η_eff = (η/V) Σ_contacts r² n_x² n_y² = ρ η r²/2
        // for the cubic crystal (the 4 of 12 neighbours in the xy plane have n_x² n_y² = 1/4).
        let omega = sched.stages[0].omega;
        let a = (1.0 - 1e-2) * 2f64.sqrt();
        let eta_eff = 4.0 / a.powi(3) * (1.0 - 1e-2f64).powi(2) / 2.0;
        let lag = eta_eff * omega * omega * 0.2 / 2.0;
        let resid = (c.g_storage - g_exact - lag).abs() / lag;
        println!("{law:?}: G' = {:.12e} (analytic {g_exact:.12e}), P = {p0:.15e} (analytic {p_exact:.15e}); G' - G = {:.6e}, lag model {lag:.6e}, residual {resid:.2e} of it; rel err P {:.2e}", c.g_storage, c.g_storage - g_exact, ((p0 - p_exact) / p_exact).abs());
        assert!(
            // Measured 1.1e-4 (Hooke), 7.5e-5 (Hertz) of the lag term.
            resid < 1e-2,
            "{law:?}: G' {} vs {g_exact} + lag {lag:e}",
            c.g_storage
        );
        assert!(
            // Measured 9.6e-16 and 3.0e-16.
            ((p0 - p_exact) / p_exact).abs() < 1e-13,
            "{law:?}: P {p0} vs {p_exact}"
        );
        println!("{law:?}: max grain KE {:.2e}", eng.sys.max_grain_ke());
        assert!(
            eng.sys.max_grain_ke() < 1e-28,
            "the crystal deforms affinely (no peculiar motion)"
        );
    }
}
