//! How slow must "quasistatic" be? (issue 5, reported in docs/modulus.md.) Closer to
//! jamming, at φ = 0.66, the MD storage modulus of one cycle at γ₀ = 1e-6 is measured at
//! ωτ = 1e-3, 1e-4 and 1e-5 on one N = 256 packing per law and set against G_lr. The
//! ωτ = 1e-5 cycle is 3.14 million steps (several minutes), so the study is ignored by
//! default; run it with
//!
//!     cargo test --release --test modulus_convergence -- --ignored --nocapture
mod common;

use std::time::Instant;

use common::*;
use granshear::contact::ContactLaw;
use granshear::modulus::{self as lr, check, ModulusParams};

fn study(law: ContactLaw) {
    let mut eng = relaxed_packing(256, 0.66, law, 1);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let fd = check::quasistatic_shear(&eng, 1e-6, 1e-13).unwrap();
    // The cosine cycle oscillates about γ₀ = 1e-6: compare also with the slope there.
    let mut at_mean = check::sheared_relaxed(&eng, 1e-6, 1e-13).unwrap();
    let (mm, _) = lr::linear_response(&mut at_mean, &ModulusParams::default()).unwrap();
    println!(
        "{law:?} N = 256 phi = 0.66 seed 1: P = {:.6e}, Z = {:.4}, rattlers {}, min overlap {:.3e}, G_affine {:.8e}, G_lr {:.8e} (FD {:.8e}), CG {} its residual {:.2e}, Ritz lambda_min {:.3e}",
        m.pressure, m.z, m.rattlers, m.min_overlap, m.g_affine, m.g_lr, fd.modulus,
        m.cg_shear.iterations, m.cg_shear.residual, m.cg_shear.lambda_min
    );
    println!(
        "  G_lr at gamma = 1e-6: {:.8e} ({:+.3e} rel)",
        mm.g_lr,
        (mm.g_lr - m.g_lr) / m.g_lr
    );
    println!("| law | omega tau | steps | G' | G'' | (G' - G_lr)/G_lr | (G' - G_lr(gamma0))/G_lr(gamma0) | wall s |");
    let mut prev: Option<(f64, f64)> = None;
    for omega in [1e-3, 1e-4, 1e-5] {
        let t0 = Instant::now();
        let c = check::md_one_cycle(&eng, 1e-6, omega, 0.2).unwrap();
        let rel = (c.g_storage - m.g_lr) / m.g_lr;
        let rel0 = (c.g_storage - mm.g_lr) / mm.g_lr;
        let steps = (std::f64::consts::TAU / (omega * 0.2)).round();
        println!(
            "| {law:?} | {omega:.0e} | {steps} | {:.8e} | {:.4e} | {rel:+.3e} | {rel0:+.3e} | {:.1} |",
            c.g_storage,
            c.g_loss,
            t0.elapsed().as_secs_f64()
        );
        if let Some((w0, r0)) = prev {
            println!(
                "  slope d ln|G' - G_lr(gamma0)| / d ln omega from {w0:.0e} to {omega:.0e}: {:.3}",
                (rel0.abs() / r0.abs()).ln() / (omega / w0).ln()
            );
        }
        prev = Some((omega, rel0));
    }
}

#[test]
#[ignore]
fn convergence_hooke_phi_066() {
    study(ContactLaw::Hooke);
}

#[test]
#[ignore]
fn convergence_hertz_phi_066() {
    study(ContactLaw::Hertz);
}
