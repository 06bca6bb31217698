//! Registry-driven tests: every registered contact model (normal × damping, with its
//! registry default coefficients) gets these without anyone writing a test for it —
//! finite-difference checks of force against energy and of stiffness against force,
//! energy conservation with the damping switched off, momentum conservation with damping
//! and shear, and the Hessian-vs-MD small-amplitude modulus. Then two-grain tests of the
//! damping sub-models against closed forms (coeff_restitution with Hooke, the η–e
//! relation) and against a converged ODE solution (Tsuji with Hertz), and the per-type-
//! pair coefficient table against the uniform fast path. N ≤ 256 throughout.
mod common;

use common::*;
use granshear::md::contact::{
    ContactModel, ContactSpec, ContactState, Damping, Normal, PairCoeffs,
};
use granshear::md::engine::DashpotVelocity;
use granshear::md::engine::Engine;
use granshear::md::forces::ForceField;
use granshear::md::integrate::SllodLeapfrog;
use granshear::modulus::{self as lr, check, ModulusParams};
use granshear::prep::{random_system, relax};
use granshear::run::scene::Preparation;
use granshear::shear::protocol::Waveform;

fn ff_of(spec: &ContactSpec, species: usize) -> ForceField {
    ForceField::from_spec(spec, species).expect("valid spec")
}

/// A FIRE-relaxed packing (FIRE switches damping off, so the elastic part alone decides).
fn packing(model: ContactModel, n: usize, phi: f64, seed: u64) -> Engine {
    let sys = random_system(n, phi, &MIX, seed);
    let ff = ff_of(
        &ContactSpec::with_defaults(model),
        sys.species_diameters.len(),
    );
    let mut eng = Engine::new(sys, ff, 0.2);
    granshear::md::par::on_pool(|| {
        relax(
            &mut eng,
            granshear::prep::Relaxer::Fire,
            &Preparation::default(),
            0.2,
            |_, _| {},
        )
        .expect("packing relaxes")
    });
    eng
}

/// Small random velocities with zero total momentum.
fn stir(eng: &mut Engine, v: f64) {
    let n = eng.sys.n();
    let mut s: u64 = 12345;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut p: Vec<[f64; 3]> = (0..n).map(|_| [rnd(), rnd(), rnd()]).collect();
    let mut mean = [0.0; 3];
    for q in &p {
        for c in 0..3 {
            mean[c] += q[c] / n as f64;
        }
    }
    for q in &mut p {
        for c in 0..3 {
            q[c] = (q[c] - mean[c]) * v;
        }
    }
    eng.sys.mom = p;
}

#[test]
fn every_normal_model_force_is_minus_energy_derivative_and_stiffness_its_derivative() {
    let mut worst = (0.0f64, 0.0f64);
    for &law in Normal::ALL {
        for &r in &[0.175, 0.25, 0.5] {
            for &d in &[1e-6, 1e-3, 0.05, 0.3] {
                let h = d * 1e-5;
                let f = law.force(1.7, d, r);
                let fd = (law.energy(1.7, d + h, r) - law.energy(1.7, d - h, r)) / (2.0 * h);
                let sd = (law.force(1.7, d + h, r) - law.force(1.7, d - h, r)) / (2.0 * h);
                let s = law.stiffness(1.7, d, r);
                let (e1, e2) = ((fd - f).abs() / f, (sd - s).abs() / s);
                worst = (worst.0.max(e1), worst.1.max(e2));
                assert!(e1 < 1e-7, "{}: dE/dδ {fd} vs F {f} at δ {d}", law.name());
                assert!(e2 < 1e-7, "{}: dF/dδ {sd} vs k {s} at δ {d}", law.name());
            }
        }
    }
    println!(
        "worst relative FD error: force {:.2e}, stiffness {:.2e}",
        worst.0, worst.1
    );
}

/// In the kernel: the force on a grain is minus the derivative of the summed elastic
/// energy with respect to its position (damping off), for every registered model, on an
/// unrelaxed random packing (large overlaps, large forces).
#[test]
fn every_model_kernel_force_is_minus_energy_gradient() {
    for model in ContactModel::all() {
        let sys = random_system(128, 0.70, &MIX, 3);
        let ff = ff_of(&ContactSpec::with_defaults(model), 4);
        let mut eng = Engine::new(sys, ff, 0.2);
        eng.refresh_neighbors().unwrap();
        eng.compute_forces(DashpotVelocity::Off);
        let f0 = eng.force.clone();
        let mut worst = 0.0f64;
        let fscale = f0.iter().map(|f| f[0].abs()).fold(0.0, f64::max);
        for i in [0usize, 17, 64, 127] {
            for c in 0..3 {
                let h = 1e-6;
                let x0 = eng.sys.pos[i][c];
                eng.sys.pos[i][c] = x0 + h;
                let ep = eng.compute_forces(DashpotVelocity::Off).energy;
                eng.sys.pos[i][c] = x0 - h;
                let em = eng.compute_forces(DashpotVelocity::Off).energy;
                eng.sys.pos[i][c] = x0;
                let g = -(ep - em) / (2.0 * h);
                worst = worst.max((g - f0[i][c]).abs() / fscale);
            }
        }
        println!("{model}: max |F + dE/dx| / max|F| = {worst:.2e}");
        // Measured ≤ 9.2e-10 (central difference, h = 1e-6).
        assert!(worst < 1e-7, "{model}: force vs energy gradient {worst:e}");
    }
}

/// Velocity-Verlet-type energy conservation with every damping switched off (kernel
/// coefficient c = 0, which zeroes every damping prefactor: they are linear in c).
#[test]
fn every_model_conserves_energy_without_damping() {
    for model in ContactModel::all() {
        let mut eng = packing(model, 128, 0.70, 5);
        stir(&mut eng, 1e-3);
        eng.ff.eta = 0.0;
        let mut e = Vec::new();
        run_free(&mut eng, 0.05, 4000, |o, _| {
            e.push(o.kinetic_energy() + o.pair.energy)
        });
        let (lo, hi) = e
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let m = e.len() / 10;
        let drift = (e[e.len() - m..].iter().sum::<f64>() - e[..m].iter().sum::<f64>()) / m as f64;
        println!(
            "{model}: energy error amplitude {:.2e}, drift {:.2e} of E {mean:.4e}",
            (hi - lo) / mean,
            drift / mean
        );
        // Measured ≤ 4.2e-7 (amplitude) and ≤ 3.1e-9 (drift) at dt = 0.05.
        assert!(
            (hi - lo) / mean < 4e-5,
            "{model}: amplitude {}",
            (hi - lo) / mean
        );
        assert!(drift.abs() / mean < 3e-7, "{model}: drift {}", drift / mean);
    }
}

/// With damping and shear, total peculiar momentum stays at its initial value to
/// round-off: every pair force is antisymmetric whatever the model.
#[test]
fn every_model_conserves_momentum_with_damping_and_shear() {
    for model in ContactModel::all() {
        let mut eng = packing(model, 128, 0.66, 7);
        stir(&mut eng, 1e-3);
        let p0 = eng.sys.total_momentum();
        let sched = one_stage(0.2, Waveform::Sine, 0.05, 0.05, 1);
        let mut integ = SllodLeapfrog::new();
        let mut worst = 0.0f64;
        let mut contacts = 0;
        for n in 0..sched.total_steps() {
            let o = integ.step(&mut eng, &sched, n, 0.0).unwrap();
            contacts = o.pair.contacts;
            let p = eng.sys.total_momentum();
            for c in 0..3 {
                worst = worst.max((p[c] - p0[c]).abs());
            }
        }
        println!("{model}: |ΔP_total| ≤ {worst:.2e} ({contacts} contacts)");
        assert!(contacts > 0);
        // Measured ≤ 1.2e-16.
        assert!(worst < 1e-14, "{model}: momentum moved by {worst:e}");
    }
}

/// The Hessian's G (the normal part's stiffness) against one MD cycle at γ₀ = 1e-6 and
/// against the quasistatic finite difference, for every model (MD includes the model's
/// damping; the modulus does not see it).
#[test]
fn every_model_hessian_modulus_matches_md_and_finite_difference() {
    // The balance check's tolerance is force_tol · kn; hertz/material's kn = (4/3) E_eff
    // = 2/3 at the registry defaults, below the 1e-12 the preparation relaxes to.
    let params = ModulusParams {
        force_tol: 2e-12,
        ..ModulusParams::default()
    };
    for model in ContactModel::all() {
        let mut eng = packing(model, 128, 0.70, 1);
        let (m, _) = lr::linear_response(&mut eng, &params).unwrap();
        let mut at_mean = check::sheared_relaxed(&eng, 1e-6, 1e-13).unwrap();
        let (m_mean, _) = lr::linear_response(&mut at_mean, &params).unwrap();
        let fd = check::quasistatic_shear(&eng, 1e-6, 1e-13).unwrap();
        let md = check::md_one_cycle(&eng, 1e-6, 1e-3, 0.2).unwrap();
        let rel_md = (md.g_storage - m_mean.g_lr) / m_mean.g_lr;
        let rel_fd = (fd.modulus - m.g_lr) / m.g_lr;
        println!(
            "{model}: G_lr {:.6e}, G_lr(γ0) {:.6e}, MD G' {:.6e} ({rel_md:+.2e}), FD {:.6e} ({rel_fd:+.2e})",
            m.g_lr, m_mean.g_lr, md.g_storage, fd.modulus
        );
        // Measured: FD ≤ 1.6e-6, MD (ω = 1e-3, finite frequency) ≤ 1.2e-4.
        assert!(rel_fd.abs() < 1e-4, "{model}: FD {rel_fd:e}");
        assert!(rel_md.abs() < 1e-2, "{model}: MD {rel_md:e}");
    }
}

/// Two grains of diameter 1 (R_eff = 1/4, m_eff = 1/2), approaching at v0, under a model;
/// returns the restitution coefficient measured at time step dt.
fn restitution(spec: &ContactSpec, v0: f64, dt: f64) -> f64 {
    let mut eng = two_grains(Normal::Hooke, 0.0, 0.001, v0);
    eng.ff = ff_of(spec, 1);
    let mut touched = false;
    let max_steps = ((0.001 / v0 + 200.0) / dt) as u64;
    let mut done = false;
    run_until(&mut eng, dt, max_steps, |o| {
        if o.pair.contacts > 0 {
            touched = true;
        } else if touched {
            done = true;
            return true;
        }
        false
    });
    assert!(done, "{}: collision did not end", spec.model);
    (eng.sys.mom[1][0] - eng.sys.mom[0][0]) / eng.sys.mass / v0
}

fn spec(normal: Normal, damping: Damping, k: f64, coeff: f64) -> ContactSpec {
    let mut s = ContactSpec::with_defaults(ContactModel::new(normal, damping));
    s.normal_coeffs[0] = k;
    s.damping_coeff = coeff;
    s
}

/// LAMMPS' coeff_restitution with a linear spring restores exactly e: the prefactor is
/// the dashpot η = 2√(m_eff k)(−ln e)/√(π² + ln² e) of the damped oscillator, whose
/// half period returns with velocity ratio e.
#[test]
fn coeff_restitution_with_hooke_gives_e_and_the_eta_e_relation() {
    for &(k, e) in &[(1.0, 0.5), (1.0, 0.9), (3.0, 0.2)] {
        let m_eff: f64 = 0.5;
        let l = f64::ln(e);
        let eta = 2.0 * (m_eff * k).sqrt() * (-l) / (std::f64::consts::PI.powi(2) + l * l).sqrt();
        let s = spec(Normal::Hooke, Damping::CoeffRestitution, k, e);
        let ff = ff_of(&s, 1);
        let st = ContactState {
            overlap: 0.01,
            radius: 0.05,
            f_el: k * 0.01,
            m_eff,
        };
        let pre = Damping::CoeffRestitution.prefactor(ff.eta, &st);
        assert!(
            (pre - eta).abs() < 1e-15 * eta,
            "prefactor {pre} vs η {eta}"
        );
        let got = restitution(&s, 0.01, 1e-4);
        let got_fine = restitution(&s, 0.01, 1e-5);
        let with_eta = restitution(&spec(Normal::Hooke, Damping::Velocity, k, eta), 0.01, 1e-4);
        println!(
            "k {k}, e {e}: measured {got:.8} (dt 1e-4, {:+.2e}), {got_fine:.8} (dt 1e-5, {:+.2e}); velocity damping with η(e) {with_eta:.8}",
            got / e - 1.0,
            got_fine / e - 1.0
        );
        // First order in dt (the dashpot switches on and off within a step; tests/
        // collision.rs): measured ≤ 3e-4 at dt = 1e-4 and ≤ 3e-5 at 1e-5.
        assert!((got / e - 1.0).abs() < 3e-3, "e {e}: {got}");
        assert!((got_fine / e - 1.0).abs() < 3e-4, "e {e}: {got_fine}");
        assert!(
            ((got_fine - e) / (got - e)).abs() < 0.3,
            "not converging in dt"
        );
        assert!((with_eta - got).abs() < 1e-12, "η(e) {with_eta} vs {got}");
    }
}

/// Tsuji damping with the paper's Hertz law: m_eff δ'' = −k δ^{3/2} − α(e)√(m_eff k √δ) δ',
/// solved by RK4 at a tiny step until δ returns to 0 (refined by interpolation), against
/// the MD collision. The restitution of Hertz + Tsuji does not depend on v0.
#[test]
fn tsuji_with_hertz_matches_a_converged_ode_solution() {
    let m_eff = 0.5;
    let k = 1.0;
    for &e in &[0.5, 0.9] {
        let s = spec(Normal::Hertz, Damping::Tsuji, k, e);
        let c = ff_of(&s, 1).eta;
        let rhs = |d: f64, v: f64| -> f64 {
            if d <= 0.0 {
                return 0.0;
            }
            let fel = k * d * d.sqrt();
            (-fel - c * (m_eff * fel / d).sqrt() * v) / m_eff
        };
        let ode = |v0: f64, h: f64| -> f64 {
            let (mut d, mut v) = (0.0f64, v0);
            let mut t = 0.0;
            loop {
                let (k1d, k1v) = (v, rhs(d, v));
                let (k2d, k2v) = (v + 0.5 * h * k1v, rhs(d + 0.5 * h * k1d, v + 0.5 * h * k1v));
                let (k3d, k3v) = (v + 0.5 * h * k2v, rhs(d + 0.5 * h * k2d, v + 0.5 * h * k2v));
                let (k4d, k4v) = (v + h * k3v, rhs(d + h * k3d, v + h * k3v));
                let dn = d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
                let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                t += h;
                if t > h && dn <= 0.0 {
                    // Linear interpolation of v at δ = 0 inside the last step.
                    let w = d / (d - dn);
                    return -(v + w * (vn - v)) / v0;
                }
                d = dn;
                v = vn;
            }
        };
        let v0 = 0.01;
        let e_ode = ode(v0, 2e-5);
        let e_ode2 = ode(v0, 1e-5);
        let e_md = restitution(&s, v0, 1e-4);
        let e_md_fast = restitution(&s, 0.04, 1e-4);
        println!(
            "Tsuji e = {e}: ODE {e_ode:.10} (h 2e-5) {e_ode2:.10} (h 1e-5); MD {e_md:.8} ({:+.2e}); MD at 4 v0 {e_md_fast:.8}",
            e_md / e_ode2 - 1.0
        );
        // Measured: ODE step halving ≤ 1.9e-8; MD (dt 1e-4) against the ODE ≤ 8.4e-7;
        // 4× the impact speed changes e by ≤ 5.2e-7 relative. (With LAMMPS 22 Jul
        // 2025's α(e) the restitution is 0.61608 for e = 0.5: docs/models.md.)
        assert!((e_ode - e_ode2).abs() < 1e-7, "ODE not converged");
        assert!(
            (e_md / e_ode2 - 1.0).abs() < 3e-4,
            "MD {e_md} vs ODE {e_ode2}"
        );
        assert!((e_md_fast / e_md - 1.0).abs() < 1e-5, "v0 dependence");
    }
}

/// Per-type-pair coefficients: a table whose every entry equals the global coefficients
/// gives the uniform fast path's forces bit for bit, and an override changes exactly the
/// pairs of that type pair.
#[test]
fn pair_table_matches_uniform_path_and_overrides_only_its_pair() {
    for model in [
        ContactModel::new(Normal::Hooke, Damping::Velocity),
        ContactModel::new(Normal::HertzMaterial, Damping::Tsuji),
    ] {
        let mut eng = packing(model, 128, 0.70, 9);
        stir(&mut eng, 1e-3);
        let base = ContactSpec::with_defaults(model);
        let mut same = base.clone();
        same.pairs.push(PairCoeffs {
            types: [2, 3],
            normal_coeffs: base.normal_coeffs.clone(),
            damping_coeff: base.damping_coeff,
        });
        eng.refresh_neighbors().unwrap();
        eng.ff = ff_of(&base, 4);
        assert!(eng.ff.table.is_none());
        eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.0 });
        let f_uniform = eng.force.clone();
        eng.ff = ff_of(&same, 4);
        assert!(eng.ff.table.is_some());
        eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.0 });
        assert_eq!(eng.force, f_uniform, "{model}: table path differs");
        // Override type pair (1, 4) with a stiffer spring.
        let mut stiff = base.clone();
        let mut nc = base.normal_coeffs.clone();
        nc[0] *= 2.0;
        stiff.pairs.push(PairCoeffs {
            types: [1, 4],
            normal_coeffs: nc,
            damping_coeff: base.damping_coeff,
        });
        eng.ff = ff_of(&stiff, 4);
        eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.0 });
        let f_table = eng.force.clone();
        // Grains with no 1–4 contact see the uniform forces; species-1 grains touching a
        // species-4 grain see a change.
        let contacts = eng.last_contacts();
        let mut has14 = vec![false; eng.sys.n()];
        for &(i, j) in &contacts {
            let (a, b) = (eng.sys.species[i], eng.sys.species[j]);
            if (a.min(b), a.max(b)) == (0, 3) {
                has14[i] = true;
                has14[j] = true;
            }
        }
        assert!(has14.iter().any(|&b| b), "no 1-4 contact in the packing");
        for i in 0..eng.sys.n() {
            if has14[i] {
                assert_ne!(f_table[i], f_uniform[i], "{model}: grain {i}");
            } else {
                assert_eq!(f_table[i], f_uniform[i], "{model}: grain {i}");
            }
        }
    }
}
