//! The Hessian modulus as an oracle for the MD (issue 5): on a random packing of N = 256
//! grains at φ = 0.70, G_lr must agree (to about 100× the measured difference) with the storage modulus G′ of one MD
//! cycle at γ₀ = 1e-6, ωτ = 1e-4 (paper Eq. G:def, η = 1, Δt = 0.2τ: 314159 steps), and
//! with the quasistatic finite difference (affine strain ±1e-6, FIRE to 1e-13, stress
//! difference); K_lr with its finite difference likewise. One test per law, so the two
//! MD runs go in parallel.
mod common;

use std::time::Instant;

use common::*;
use granshear::md::contact::Normal;
use granshear::modulus::{self as lr, check, ModulusParams};

fn oracle(law: Normal) {
    let t0 = Instant::now();
    let mut eng = relaxed_packing(256, 0.70, law, 1);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let t_lr = t0.elapsed().as_secs_f64();
    let g_fd = check::quasistatic_shear(&eng, 1e-6, 1e-13).unwrap();
    let k_fd = check::quasistatic_bulk(&eng, 1e-6, 1e-13).unwrap();
    // The cosine cycle oscillates about γ₀: its G′ is the slope at the mean strain.
    let mut at_mean = check::sheared_relaxed(&eng, 1e-6, 1e-13).unwrap();
    let (m_mean, _) = lr::linear_response(&mut at_mean, &ModulusParams::default()).unwrap();
    let t_fd = t0.elapsed().as_secs_f64() - t_lr;
    let md = check::md_one_cycle(&eng, 1e-6, 1e-4, 0.2).unwrap();
    let t_md = t0.elapsed().as_secs_f64() - t_lr - t_fd;
    println!(
        "{law:?} N = 256 phi = 0.70: P = {:.6e}, Z = {:.4}, rattlers {}, min overlap {:.3e}",
        m.pressure, m.z, m.rattlers, m.min_overlap
    );
    println!(
        "  G_affine {:.8e}, non-affine {:.8e}, G_lr {:.8e}; CG {} its ({} restarts), residual {:.2e}, Ritz lambda [{:.3e}, {:.3e}]",
        m.g_affine, m.g_nonaffine, m.g_lr, m.cg_shear.iterations, m.cg_shear.restarts, m.cg_shear.residual, m.cg_shear.lambda_min, m.cg_shear.lambda_max
    );
    println!(
        "  G' (MD, gamma0 1e-6, omega {:.6e}) = {:.8e} ({:+.3e} rel), G'' = {:.4e}; G_fd = {:.8e} ({:+.3e} rel, FIRE {:?})",
        md.omega,
        md.g_storage,
        (md.g_storage - m.g_lr) / m.g_lr,
        md.g_loss,
        g_fd.modulus,
        (g_fd.modulus - m.g_lr) / m.g_lr,
        g_fd.fire_steps
    );
    println!(
        "  G_lr at the mean strain gamma = 1e-6 (sheared, FIRE): {:.8e} ({:+.3e} rel to G_lr); MD G' relative to it {:+.3e}",
        m_mean.g_lr,
        (m_mean.g_lr - m.g_lr) / m.g_lr,
        (md.g_storage - m_mean.g_lr) / m_mean.g_lr
    );
    println!(
        "  K_affine {:.8e}, K_lr {:.8e}, K_fd {:.8e} ({:+.3e} rel); CG {} its, residual {:.2e}",
        m.k_affine,
        m.k_lr,
        k_fd.modulus,
        (k_fd.modulus - m.k_lr) / m.k_lr,
        m.cg_bulk.iterations,
        m.cg_bulk.residual
    );
    println!(
        "  wall: packing + Hessian {t_lr:.1} s, finite differences {t_fd:.1} s, MD {t_md:.1} s"
    );
    assert!(m.cg_shear.converged && m.cg_bulk.converged);
    // Tolerances about 100× the deterministic differences measured (docs/modulus.md,
    // docs/tests.md): (MD vs G_lr, MD vs G_lr(γ₀), FD vs G_lr, FD vs K_lr).
    let tol = match law {
        // measured +8.8e-6, −1.4e-7, +2.5e-7, +3.5e-9
        Normal::Hooke => [1e-3, 2e-5, 3e-5, 4e-7],
        // measured +8.9e-5, +5.1e-5, +2.6e-6, +1.6e-8
        Normal::Hertz => [1e-2, 5e-3, 3e-4, 2e-6],
        other => panic!("no measured tolerances for {other:?} (this test covers the paper's laws)"),
    };
    assert!(
        ((md.g_storage - m.g_lr) / m.g_lr).abs() < tol[0],
        "{law:?}: MD G' {} vs G_lr {}",
        md.g_storage,
        m.g_lr
    );
    // Against the Hessian at the mean strain the only difference left is the finite
    // frequency.
    assert!(
        ((md.g_storage - m_mean.g_lr) / m_mean.g_lr).abs() < tol[1],
        "{law:?}: MD G' {} vs G_lr(gamma0) {}",
        md.g_storage,
        m_mean.g_lr
    );
    assert!(
        ((g_fd.modulus - m.g_lr) / m.g_lr).abs() < tol[2],
        "{law:?}: FD {} vs G_lr {}",
        g_fd.modulus,
        m.g_lr
    );
    assert!(
        ((k_fd.modulus - m.k_lr) / m.k_lr).abs() < tol[3],
        "{law:?}: FD {} vs K_lr {}",
        k_fd.modulus,
        m.k_lr
    );
}

#[test]
fn hooke_g_lr_matches_md_and_finite_difference() {
    oracle(Normal::Hooke);
}

#[test]
fn hertz_g_lr_matches_md_and_finite_difference() {
    oracle(Normal::Hertz);
}
