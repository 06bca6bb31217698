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
                assert!(
                    ((c.g_storage - g1) / g1).abs() < 1e-9,
                    "{waveform:?} dt {dt} omega {omega}: G' {}",
                    c.g_storage
                );
                assert!(
                    ((c.g_loss - g2) / g2).abs() < 1e-9,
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
        println!("{law:?}: G' = {:.12e} (analytic {g_exact:.12e}), P = {p0:.15e} (analytic {p_exact:.15e})", c.g_storage);
        assert!(
            ((c.g_storage - g_exact) / g_exact).abs() < 1e-6,
            "{law:?}: G' {} vs {g_exact}",
            c.g_storage
        );
        assert!(
            ((p0 - p_exact) / p_exact).abs() < 1e-10,
            "{law:?}: P {p0} vs {p_exact}"
        );
        assert!(
            eng.sys.max_grain_ke() < 1e-30,
            "the crystal deforms affinely (no peculiar motion)"
        );
    }
}
