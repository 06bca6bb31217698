//! Linear-response moduli from the Hessian (issue 5), fast checks: the compressed FCC crystal
//! against its analytic modulus, the Hessian and the mixed derivatives against finite
//! differences of the engine's own forces and stresses (Lees–Edwards images in play), the
//! CG pseudo-inverse against a dense eigen-decomposition, and the refusal of a packing
//! that is not force balanced.
mod common;

use common::*;
use granshear::md::contact::Normal;
use granshear::md::engine::DashpotVelocity;
use granshear::md::engine::Engine;
use granshear::modulus::{self as lr, check, ModulusError, ModulusParams};

#[test]
fn fcc_crystal_is_affine_and_matches_the_analytic_moduli() {
    for law in [Normal::Hooke, Normal::Hertz] {
        let mut eng = fcc(4, 1e-2, law, 0.0);
        let (g_exact, p_exact, k_exact) = fcc_analytic(law, 1e-2);
        let (m, f) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
        println!(
            "FCC {law:?}: G_lr = {:.15e} (analytic {g_exact:.15e}), non-affine {:.3e}, K_lr = {:.15e} (analytic {k_exact:.15e}), K non-affine {:.3e}, P = {:.15e}, rattlers {}, CG {} its residual {:.1e}",
            m.g_lr, m.g_nonaffine, m.k_lr, m.k_nonaffine, m.pressure, m.rattlers, m.cg_shear.iterations, m.cg_shear.residual
        );
        assert_eq!(m.rattlers, 0);
        assert_eq!(m.contacts, 6 * 256);
        assert!((m.z - 12.0).abs() < 1e-12);
        // Zero by symmetry; what is left is round-off squared (measured ≤ 2.5e-28 of G).
        assert!(m.g_nonaffine.abs() < 3e-26 * g_exact, "{}", m.g_nonaffine);
        assert!(m.k_nonaffine.abs() < 3e-26 * k_exact, "{}", m.k_nonaffine);
        assert!(((m.g_lr - g_exact) / g_exact).abs() < 1e-12, "{law:?}");
        assert!(((m.k_lr - k_exact) / k_exact).abs() < 1e-12, "{law:?}");
        assert!(((m.pressure - p_exact) / p_exact).abs() < 1e-12);
        // The pre-stress term of G is −P_yy, which for the cubic crystal is −P.
        assert!(((m.g_prestress + p_exact) / p_exact).abs() < 1e-12);
        let umax = f
            .u_shear
            .iter()
            .flat_map(|u| u.iter())
            .fold(0.0f64, |a, b| a.max(b.abs()));
        println!(
            "FCC {law:?}: rel err G {:.2e}, K {:.2e}, P {:.2e}, G_prestress {:.2e}; non-affine G/G {:.2e}, K/K {:.2e}; max |u| {umax:.2e}",
            ((m.g_lr - g_exact) / g_exact).abs(),
            ((m.k_lr - k_exact) / k_exact).abs(),
            ((m.pressure - p_exact) / p_exact).abs(),
            ((m.g_prestress + p_exact) / p_exact).abs(),
            (m.g_nonaffine / g_exact).abs(),
            (m.k_nonaffine / k_exact).abs()
        );
        assert!(umax < 1e-12, "non-affine displacement {umax}");
    }
}

/// A relaxed packing, sheared affinely by γ = 0.05 without relaxing (so the Lees–Edwards
/// offset is nonzero, contacts cross the sheared boundary, and forces are unbalanced).
fn sheared_packing(law: Normal) -> Engine {
    let mut eng = relaxed_packing(128, 0.70, law, 3);
    let g = 0.05;
    eng.sys.shear_affinely(g);
    let mut e = Engine::new(eng.sys.clone(), eng.ff.clone(), 0.2);
    e.refresh_neighbors().unwrap();
    e
}

fn forces_of(sys: &granshear::md::system::System, eng: &Engine) -> Vec<[f64; 3]> {
    let mut e = Engine::new(sys.clone(), eng.ff.clone(), 0.2);
    e.refresh_neighbors().unwrap();
    e.compute_forces(DashpotVelocity::Off);
    e.force.clone()
}

fn virial_of(sys: &granshear::md::system::System, eng: &Engine) -> [f64; 6] {
    let mut e = Engine::new(sys.clone(), eng.ff.clone(), 0.2);
    e.refresh_neighbors().unwrap();
    e.compute_forces(DashpotVelocity::Off).virial
}

#[test]
fn hessian_and_mixed_derivatives_match_force_differences() {
    for law in [Normal::Hooke, Normal::Hertz] {
        let eng = sheared_packing(law);
        let asm = lr::assemble_with(&eng, false);
        let n = eng.sys.n();
        assert_eq!(asm.h.n, n);
        let dmin = asm
            .contacts
            .iter()
            .map(|c| c.overlap)
            .fold(f64::INFINITY, f64::min);
        let across = asm
            .contacts
            .iter()
            .filter(|c| (eng.sys.pos[c.i][1] - eng.sys.pos[c.j][1]).abs() > 2.0)
            .count();
        assert!(across > 10, "contacts across the y boundary: {across}");
        // Steps well below the smallest overlap, so no contact opens.
        let h = (1e-3 * dmin).min(1e-7);
        // H v against −[F(r + h v) − F(r − h v)]/(2h) for a pseudo-random v.
        let v: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let s = (i as f64 * 0.7548776662).fract();
                let t = (i as f64 * 0.5698402910).fract();
                [s - 0.5, t - 0.5, (s * t * 7.0).fract() - 0.5]
            })
            .collect();
        let mut hv = vec![[0.0; 3]; n];
        asm.h.matvec(&v, &mut hv);
        let shifted = |sign: f64| {
            let mut sys = eng.sys.clone();
            for (r, d) in sys.pos.iter_mut().zip(&v) {
                for c in 0..3 {
                    r[c] += sign * h * d[c];
                }
            }
            forces_of(&sys, &eng)
        };
        let (fp, fm) = (shifted(1.0), shifted(-1.0));
        let scale = hv.iter().flatten().fold(0.0f64, |a, b| a.max(b.abs()));
        let mut err = 0.0f64;
        for i in 0..n {
            for c in 0..3 {
                let fd = -(fp[i][c] - fm[i][c]) / (2.0 * h);
                err = err.max((fd - hv[i][c]).abs());
            }
        }
        println!("{law:?}: |Hv - FD| / |Hv| = {:.2e}", err / scale);
        assert!(err < 1e-6 * scale, "{law:?}: Hessian {err} vs {scale}");

        // Ξ = −dF/dγ (affine shear of positions and offset), Ξ_K = −dF/dε (scaling).
        let sheared = |g: f64| {
            let mut sys = eng.sys.clone();
            sys.shear_affinely(g);
            sys
        };
        let scaled = |e: f64| {
            let mut sys = eng.sys.clone();
            for r in &mut sys.pos {
                for c in r.iter_mut() {
                    *c *= 1.0 + e;
                }
            }
            sys.space.l *= 1.0 + e;
            sys.space.offset *= 1.0 + e;
            sys
        };
        for (name, xi, deform) in [
            (
                "shear",
                &asm.xi_shear,
                &sheared as &dyn Fn(f64) -> granshear::md::system::System,
            ),
            ("bulk", &asm.xi_bulk, &scaled),
        ] {
            let (fp, fm) = (forces_of(&deform(h), &eng), forces_of(&deform(-h), &eng));
            let scale = xi.iter().flatten().fold(0.0f64, |a, b| a.max(b.abs()));
            let mut err = 0.0f64;
            for i in 0..n {
                for c in 0..3 {
                    let fd = -(fp[i][c] - fm[i][c]) / (2.0 * h);
                    err = err.max((fd - xi[i][c]).abs());
                }
            }
            println!("{law:?}: Xi_{name}: |Xi - FD| / |Xi| = {:.2e}", err / scale);
            assert!(err < 1e-6 * scale, "{law:?} {name}: {err} vs {scale}");
        }

        // Affine moduli against second differences of U, i.e. first differences of the
        // stress: G_affine = dS/dγ, K_affine = −V dP/dV, both without relaxation.
        let vol = eng.sys.space.volume();
        let aff = asm.affine(vol);
        let hs = (1e-2 * dmin).min(1e-6);
        let s = |g: f64| -virial_of(&sheared(g), &eng)[3] / vol;
        let g_fd = (s(hs) - s(-hs)) / (2.0 * hs);
        let g_aff = aff.g_born + aff.g_prestress;
        let p = |e: f64| {
            let w = virial_of(&scaled(e), &eng);
            let ve = vol * (1.0 + e).powi(3);
            ((w[0] + w[1] + w[2]) / (3.0 * ve), ve)
        };
        let ((pp, vp), (pm, vm)) = (p(hs), p(-hs));
        let k_fd = -vol * (pp - pm) / (vp - vm);
        let k_aff = aff.k_born + aff.k_prestress;
        let (eg, ek) = (
            ((g_aff - g_fd) / g_aff).abs(),
            ((k_aff - k_fd) / k_aff).abs(),
        );
        println!("{law:?}: G_affine {g_aff:.12e} vs FD {g_fd:.12e} ({eg:.2e}); K_affine {k_aff:.12e} vs FD {k_fd:.12e} ({ek:.2e})");
        // Central differences at h ≤ 1e-6: truncation O(h²) ~ 1e-12, round-off ε S / h ~
        // 1e-10; measured ≤ 1.0e-10 (G) and ≤ 1.5e-9 (K).
        assert!(eg < 1e-8, "{law:?}: G_affine {g_aff} vs FD {g_fd}");
        assert!(ek < 2e-7, "{law:?}: K_affine {k_aff} vs FD {k_fd}");
    }
}

#[test]
fn cg_pseudo_inverse_matches_dense_eigendecomposition() {
    for law in [Normal::Hooke, Normal::Hertz] {
        let mut eng = relaxed_packing(128, 0.70, law, 5);
        let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
        let asm = lr::assemble(&eng);
        let dof = 3 * asm.h.n;
        let dense = nalgebra::DMatrix::from_row_slice(dof, dof, &asm.h.to_dense());
        let eig = nalgebra::SymmetricEigen::new(dense);
        let lmax = eig.eigenvalues.iter().cloned().fold(f64::MIN, f64::max);
        let cut = 1e-10 * lmax;
        let zero = eig.eigenvalues.iter().filter(|l| l.abs() < cut).count();
        let lmin = eig
            .eigenvalues
            .iter()
            .cloned()
            .filter(|l| *l >= cut)
            .fold(f64::MAX, f64::min);
        let neg = eig.eigenvalues.iter().filter(|l| **l <= -cut).count();
        let xi = nalgebra::DVector::from_iterator(dof, asm.xi_shear.iter().flatten().cloned());
        let proj = eig.eigenvectors.transpose() * &xi;
        let mut q = 0.0;
        for (k, l) in eig.eigenvalues.iter().enumerate() {
            if *l >= cut {
                q += proj[k] * proj[k] / l;
            }
        }
        let g_dense = q / eng.sys.space.volume();
        println!(
            "{law:?} N = 128: {} rattlers, zero modes {zero}, negative {neg}, lambda in [{lmin:.4e}, {lmax:.4e}]; Ritz [{:.4e}, {:.4e}]; non-affine CG {:.12e} dense {g_dense:.12e}; CG {} its, residual {:.1e}",
            m.rattlers, m.cg_shear.lambda_min, m.cg_shear.lambda_max, m.g_nonaffine, m.cg_shear.iterations, m.cg_shear.residual
        );
        println!(
            "{law:?} N = 128: rel err non-affine {:.2e}, lambda_max {:.2e}, lambda_min {:.2e}",
            ((m.g_nonaffine - g_dense) / g_dense).abs(),
            ((m.cg_shear.lambda_max - lmax) / lmax).abs(),
            ((m.cg_shear.lambda_min - lmin) / lmin).abs()
        );
        assert_eq!(zero, 3, "only the global translations are zero modes");
        assert_eq!(neg, 0, "a FIRE minimum has no negative eigenvalue");
        assert!(m.cg_shear.converged && m.cg_shear.residual <= 1e-10);
        // Measured: non-affine ≤ 1.2e-13, λ_max ≤ 1.6e-15, λ_min ≤ 1.3e-12 (relative); the
        // CG bound tol² λ_max/λ_min on the non-affine term is below 1e-16 here.
        assert!(((m.g_nonaffine - g_dense) / g_dense).abs() < 1e-11);
        assert!(m.cg_shear.lambda_min >= lmin * (1.0 - 1e-9));
        assert!(m.cg_shear.lambda_max <= lmax * (1.0 + 1e-9));
        assert!(((m.cg_shear.lambda_max - lmax) / lmax).abs() < 2e-13);
        assert!(((m.cg_shear.lambda_min - lmin) / lmin).abs() < 2e-10);
    }
}

#[test]
fn unbalanced_packing_is_refused_with_its_residual() {
    let sys = granshear::prep::random_system(128, 0.70, &MIX, 9);
    let mut eng = lr::static_engine(sys, Normal::Hooke, 1.0);
    match lr::linear_response(&mut eng, &ModulusParams::default()) {
        Err(ModulusError::NotBalanced { max_force, id, tol }) => {
            assert!(max_force > 1e-3 && tol == 1e-12 && (1..=128).contains(&id));
            let msg = ModulusError::NotBalanced { max_force, id, tol }.to_string();
            assert!(msg.contains("not force balanced") && msg.contains("exceeds"));
        }
        other => panic!("expected NotBalanced, got {other:?}"),
    }
}

/// The quasistatic finite difference agrees with the Hessian on a small packing (a quick
/// version of the N = 256 checks in tests/modulus_md.rs).
#[test]
fn finite_difference_matches_on_a_small_packing() {
    let mut eng = relaxed_packing(128, 0.70, Normal::Hooke, 5);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let g = check::quasistatic_shear(&eng, 1e-6, 1e-13).unwrap();
    let k = check::quasistatic_bulk(&eng, 1e-6, 1e-13).unwrap();
    println!(
        "N = 128 Hooke: G_lr {:.8e} FD {:.8e} (FIRE {:?}); K_lr {:.8e} FD {:.8e}",
        m.g_lr, g.modulus, g.fire_steps, m.k_lr, k.modulus
    );
    let (eg, ek) = (
        ((g.modulus - m.g_lr) / m.g_lr).abs(),
        ((k.modulus - m.k_lr) / m.k_lr).abs(),
    );
    println!("N = 128 Hooke: FD rel err G {eg:.2e}, K {ek:.2e}");
    // Measured 4.5e-8 (G) and 7.0e-9 (K).
    assert!(eg < 5e-6, "G: FD {} vs G_lr {}", g.modulus, m.g_lr);
    assert!(ek < 1e-6, "K: FD {} vs K_lr {}", k.modulus, m.k_lr);
}
