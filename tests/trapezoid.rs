//! The time-centred dashpot integrator (`integrate::TrapezoidLeapfrog`, issue 12): order of
//! convergence on a persistent contact, two-grain restitution (phase average and the
//! per-collision band) against the lagged leapfrog, exactness of SLLOD for affine motion,
//! the FCC modulus, agreement with the leapfrog without damping, and bit-identical results
//! on 1 and 2 threads.
mod common;

use common::*;
use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::integrate::{SllodLeapfrog, StepObs, TrapezoidLeapfrog};
use granshear::shear::cycles::CycleAccumulator;
use granshear::shear::observables::Stress;
use granshear::shear::protocol::{Schedule, Waveform};

#[derive(Clone, Copy, Debug)]
enum M {
    Sllod,
    Trap,
}

struct Stepper {
    m: M,
    s: SllodLeapfrog,
    t: TrapezoidLeapfrog,
}

impl Stepper {
    fn new(m: M) -> Self {
        Self {
            m,
            s: SllodLeapfrog::new(),
            t: TrapezoidLeapfrog::new(),
        }
    }
    fn step(&mut self, eng: &mut Engine, sched: &Schedule, n: u64) -> StepObs {
        match self.m {
            M::Sllod => self.s.step(eng, sched, n, 0.0).unwrap(),
            M::Trap => self.t.step(eng, sched, n).unwrap(),
        }
    }
}

/// Analytic overlap of the Hooke pair with k = m = η = 1 (μ = 1/2): δ'' = −2δ − 2δ',
/// δ(t) = A e^{−t} sin(t + φ), and its rate.
fn delta_exact(a: f64, phi: f64, t: f64) -> (f64, f64) {
    let e = (-t).exp();
    (
        a * e * (t + phi).sin(),
        a * e * ((t + phi).cos() - (t + phi).sin()),
    )
}

/// |δ_num(T) − δ(T)| for a contact present from t = 0 to T (no switching on or off).
fn persistent_error(m: M, dt: f64) -> f64 {
    let (a, phi, t_end) = (0.05, 0.5, 2.0);
    let (d0, _) = delta_exact(a, phi, 0.0);
    // Leapfrog start: r at t = 0, momenta at t = −Δt/2.
    let (_, rate) = delta_exact(a, phi, -0.5 * dt);
    let mut eng = two_grains(Normal::Hooke, 1.0, -d0, 0.0);
    // Relative velocity v1 − v0 = −δ'.
    eng.sys.mom[0][0] = 0.5 * rate;
    eng.sys.mom[1][0] = -0.5 * rate;
    let steps = (t_end / dt).round() as u64;
    let sched = Schedule::new(dt, &[]);
    let mut st = Stepper::new(m);
    for n in 0..steps {
        let o = st.step(&mut eng, &sched, n);
        assert_eq!(o.pair.contacts, 1, "contact persists");
    }
    let d_num = 1.0 - (eng.sys.pos[1][0] - eng.sys.pos[0][0]);
    (d_num - delta_exact(a, phi, t_end).0).abs()
}

/// Restitution of one head-on Hooke collision (η = 1, v0 = 0.1) starting `gap` apart.
fn restitution(m: M, dt: f64, gap: f64) -> f64 {
    let v0 = 0.1;
    let mut eng = two_grains(Normal::Hooke, 1.0, gap, v0);
    let sched = Schedule::new(dt, &[]);
    let mut st = Stepper::new(m);
    let mut touched = false;
    let max = ((gap / v0 + 20.0) / dt) as u64;
    for n in 0..max {
        let o = st.step(&mut eng, &sched, n);
        if o.pair.contacts > 0 {
            touched = true;
        } else if touched {
            return (eng.sys.mom[1][0] - eng.sys.mom[0][0]) / eng.sys.mass / v0;
        }
    }
    panic!("collision did not finish");
}

/// (mean, min, max) of e over `k` onset phases spread evenly over one step.
fn restitution_band(m: M, dt: f64, k: usize) -> (f64, f64, f64) {
    let v0 = 0.1;
    let es: Vec<f64> = (0..k)
        .map(|i| restitution(m, dt, 0.01 + v0 * dt * (i as f64 + 0.5) / k as f64))
        .collect();
    let mean = es.iter().sum::<f64>() / k as f64;
    let lo = es.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = es.iter().cloned().fold(0.0, f64::max);
    (mean, lo, hi)
}

const EXACT_E: f64 = 0.043_213_918_263_772_25; // e^(−π)

/// Least-squares slope of ln err against ln dt.
fn order(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let l: Vec<(f64, f64)> = pts.iter().map(|p| (p.0.ln(), p.1.ln())).collect();
    let (mx, my) = (
        l.iter().map(|p| p.0).sum::<f64>() / n,
        l.iter().map(|p| p.1).sum::<f64>() / n,
    );
    l.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / l.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

#[test]
fn second_order_on_a_persistent_contact_first_order_for_the_lagged_dashpot() {
    let dts = [0.2, 0.1, 0.05, 0.025];
    let mut orders = Vec::new();
    for m in [M::Sllod, M::Trap] {
        let pts: Vec<(f64, f64)> = dts
            .iter()
            .map(|&dt| (dt, persistent_error(m, dt)))
            .collect();
        println!("{m:?}: {pts:?}");
        orders.push(order(&pts));
    }
    println!("orders: sllod {:.4}, trapezoid {:.4}", orders[0], orders[1]);
    // Measured: sllod 1.04, trapezoid 2.04 (errors 2.2e-4, 5.3e-5, 1.3e-5, 3.2e-6).
    assert!(
        (0.9..1.15).contains(&orders[0]),
        "sllod order {}",
        orders[0]
    );
    assert!(
        (1.9..2.15).contains(&orders[1]),
        "trapezoid order {}",
        orders[1]
    );
    let e = persistent_error(M::Trap, 0.1);
    assert!(
        e < 1e-4,
        "trapezoid error at dt = 0.1: {e:e} (measured 5.3e-5)"
    );
}

#[test]
fn phase_averaged_restitution_converges_to_exp_minus_pi() {
    // Measured (40 onset phases): 0.044088, 0.043298, 0.043217 at dt = 0.2, 0.1, 0.05;
    // bands [0.03566, 0.05449], [0.03775, 0.04634], [0.04231, 0.04680]. The lagged
    // leapfrog: means 0.01662, 0.02999, 0.03639, band at 0.2 [0.01044, 0.01761].
    let mut widths = Vec::new();
    for (dt, tol) in [(0.2, 2e-3), (0.1, 2e-4), (0.05, 2e-5)] {
        let (mean, lo, hi) = restitution_band(M::Trap, dt, 40);
        let (ms, ls, hs) = restitution_band(M::Sllod, dt, 40);
        println!(
            "dt {dt}: trapezoid e = {mean:.6} [{lo:.6}, {hi:.6}]; sllod {ms:.6} [{ls:.6}, {hs:.6}]"
        );
        assert!(
            (mean - EXACT_E).abs() < tol,
            "dt {dt}: phase-averaged e = {mean}, exact {EXACT_E}"
        );
        assert!(
            lo < EXACT_E && EXACT_E < hi,
            "the band brackets the exact value"
        );
        assert!(hs < EXACT_E, "the lagged dashpot over-damps at every phase");
        widths.push(hi - lo);
    }
    // Each single collision stays first order (the dashpot switches on mid-step).
    for w in widths.windows(2) {
        let r = w[0] / w[1];
        assert!(
            (1.6..2.6).contains(&r),
            "band width ratio {r} (measured 2.19, 1.91)"
        );
    }
}

/// Dilute grains without contacts and at rest in the sheared frame: positions follow the
/// affine map exactly, momenta stay zero.
#[test]
fn affine_motion_without_contacts_stays_affine() {
    // A 6×6×6 lattice of spacing 2 (diameters 0.7–1: no contacts), jittered so that no
    // two grains share a y.
    let mut sys = granshear::prep::random_system(216, 0.05, &MIX, 3);
    for (k, p) in sys.pos.iter_mut().enumerate() {
        let (a, b, c) = ((k % 6) as f64, ((k / 6) % 6) as f64, (k / 36) as f64);
        *p = [2.0 * a + 0.3, 2.0 * b + 0.01 * a + 0.3, 2.0 * c + 0.3];
    }
    sys.space = granshear::md::space::LeBox::new(12.0);
    sys.mom.iter_mut().for_each(|p| *p = [0.0; 3]);
    let pos0 = sys.pos.clone();
    let mut eng = Engine::new(sys, ff(Normal::Hooke, 1.0), 0.2);
    let sched = one_stage(0.2, Waveform::Sine, 0.3, 0.05, 1);
    let mut t = TrapezoidLeapfrog::new();
    let steps = sched.total_steps() / 3;
    for n in 0..steps {
        let o = t.step(&mut eng, &sched, n).unwrap();
        assert_eq!(o.pair.contacts, 0);
    }
    let g = sched.strain(steps as f64);
    let l = eng.sys.space.l;
    let mut worst = 0.0f64;
    for (p, q) in eng.sys.pos.iter().zip(&pos0) {
        assert_eq!(eng.sys.mom.len(), pos0.len());
        let dx = (p[0] - (q[0] + g * q[1])).rem_euclid(l);
        let dx = dx.min(l - dx);
        worst = worst
            .max(dx)
            .max((p[1] - q[1]).abs())
            .max((p[2] - q[2]).abs());
    }
    println!("gamma {g}: worst deviation from the affine map {worst:e}");
    assert!(worst < 1e-12, "deviation {worst:e}");
    assert!(eng.sys.mom.iter().all(|p| *p == [0.0; 3]));
}

#[test]
fn fcc_affine_modulus_and_pressure_match_analytic() {
    for law in [Normal::Hooke, Normal::Hertz] {
        let mut eng = fcc(4, 1e-2, law, 1.0);
        let (g_exact, p_exact, _) = fcc_analytic(law, 1e-2);
        let sched = one_stage(0.2, Waveform::Cosine, 1e-7, 1e-3, 1);
        let mut acc = CycleAccumulator::new(0, &sched.stages[0], 0.2);
        let mut integ = TrapezoidLeapfrog::new();
        let mut p0 = None;
        let mut res = None;
        for n in 0..sched.total_steps() {
            let o = integ.step(&mut eng, &sched, n).unwrap();
            p0.get_or_insert(Stress::of(&o).pressure());
            if let Some(c) = acc.push_obs(&o) {
                res = Some(c);
            }
        }
        let c = res.unwrap();
        let p0 = p0.unwrap();
        println!(
            "{law:?}: G' = {:.12e} (analytic {g_exact:.12e}), P = {p0:.15e} (analytic {p_exact:.15e}), max KE {:e}, CG its/step {}",
            c.g_storage,
            eng.sys.max_grain_ke(),
            integ.mean_cg_iterations()
        );
        // Measured: G' 8.7e-12 (Hooke), 2.9e-11 (Hertz) relative; P 1e-15.
        assert!(((c.g_storage - g_exact) / g_exact).abs() < 3e-9);
        assert!(((p0 - p_exact) / p_exact).abs() < 1e-13);
        assert!(
            eng.sys.max_grain_ke() < 1e-30,
            "the crystal deforms affinely"
        );
    }
}

/// Without damping the scheme is the leapfrog (the solve is the identity).
#[test]
fn without_damping_it_is_the_leapfrog() {
    let mut a = relaxed_packing(300, 0.68, Normal::Hooke, 5);
    a.ff.eta = 0.0;
    let mut b = a.clone();
    let sched = one_stage(0.1, Waveform::Sine, 0.05, 0.05, 1);
    let (mut s, mut t) = (SllodLeapfrog::new(), TrapezoidLeapfrog::new());
    let mut worst = 0.0f64;
    for n in 0..400 {
        let oa = s.step(&mut a, &sched, n, 0.0).unwrap();
        let ob = t.step(&mut b, &sched, n).unwrap();
        worst = worst.max((Stress::of(&oa).shear() - Stress::of(&ob).shear()).abs());
    }
    let dp = a
        .sys
        .mom
        .iter()
        .zip(&b.sys.mom)
        .map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    println!(
        "eta = 0: |dS| {worst:e}, |dp| {dp:e}, CG iterations {}",
        t.cg_iterations
    );
    assert_eq!(t.cg_iterations, 0);
    // Measured: |dp| 1.8e-14, |dS| 2.3e-16 (round-off of a different summation order).
    assert!(dp < 2e-12 && worst < 3e-14, "dp {dp:e}, dS {worst:e}");
}

/// 3200 grains (50 chunks of 64: every grain loop splits in two, the contact loops
/// further) give the same bits on 1 and 2 threads, CG stopping step included.
#[test]
fn one_and_two_threads_give_identical_bits() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let sys = granshear::prep::random_system(3200, 0.66, &MIX, 11);
            let mut eng = Engine::new(sys, ff(Normal::Hooke, 1.0), 0.2);
            let sched = one_stage(0.02, Waveform::Sine, 0.05, 0.1, 1);
            let mut t = TrapezoidLeapfrog::new();
            let mut trace = Vec::new();
            for n in 0..40 {
                let o = t.step(&mut eng, &sched, n).unwrap();
                trace.push(o.pair.virial[3].to_bits());
                trace.push(o.kinetic[0].to_bits());
            }
            (eng.sys.pos, eng.sys.mom, trace, t.cg_iterations)
        })
    };
    let one = run(1);
    assert!(one.3 > 40, "the solve did work");
    // On a loaded machine (the other tests of this file run beside it) the pool's second
    // thread may not be scheduled during a whole 2-thread run, so that the first one runs
    // every chunk: such a run proves nothing about the split and is repeated, each run's
    // bits checked (as tests/threads.rs does).
    let mut tries = 0;
    loop {
        granshear::md::par::reset_workers_seen();
        let two = run(2);
        let seen = granshear::md::par::workers_seen();
        tries += 1;
        assert_eq!(one.2, two.2, "2 threads, run {tries}: traces differ");
        assert!(
            one.0 == two.0 && one.1 == two.1,
            "2 threads, run {tries}: positions and momenta differ"
        );
        println!(
            "CG iterations: {} over 40 steps; run {tries}: pool threads that ran chunks {seen}",
            one.3
        );
        if seen >= 2 {
            break;
        }
        assert!(tries < 10, "the work did not split in {tries} runs");
    }
}

/// `granshear run` with `integrator = "trapezoid"`: the stability estimate drops the
/// damping (ωΔt < 2), so Δt = 0.6, refused for `sllod` (beyond twice its 0.27), runs
/// without a warning and completes a cycle with finite moduli.
#[test]
fn cli_runs_the_trapezoid_beyond_the_lagged_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = |integ: &str| {
        format!(
            "name = \"trap\"\nn = 256\nphi = 0.66\ndt = 0.6\nintegrator = \"{integ}\"\n\
             [[stage]]\ngamma0 = 1e-3\nomega = 5e-2\n[output]\nplots = false\n"
        )
    };
    let run = |integ: &str| {
        let sc = tmp.path().join(format!("{integ}.toml"));
        std::fs::write(&sc, scene(integ)).unwrap();
        let out = tmp.path().join(integ);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_granshear"))
            .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        (o, out)
    };
    let (o, _) = run("sllod");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let (o, out) = run("trapezoid");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("exceeds"), "{err}");
    let s = std::fs::read_to_string(out.join("summary.json")).unwrap();
    println!("{s}");
    assert!(!s.contains("\"failed\""), "{s}");
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert!(!runs.contains("NaN") && runs.lines().count() >= 2, "{runs}");
}
