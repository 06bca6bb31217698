//! How slow must "quasistatic" be? (issue 5, reported in docs/modulus.md.) Studies that
//! print the tables of docs/modulus.md; they assert nothing beyond "CG converged", so they
//! are an example, not tests (the strict checks of the same quantities are in
//! tests/modulus_md.rs). Run
//!
//!     cargo run --release --example modulus_convergence -- [STUDY ...]
//!
//! with STUDY one of (default: all, tens of minutes):
//! - `convergence`: at φ = 0.66 the MD storage modulus of one cycle at γ₀ = 1e-6 at
//!   ωτ = 1e-3, 1e-4 and 1e-5 on one N = 256 packing per law, set against G_lr (the
//!   ωτ = 1e-5 cycle is 3.14 million steps, several minutes);
//! - `convergence_hertz_1e7`: the Hertz study again at γ₀ = 1e-7;
//! - `backbone`: the table of P, Z, rattlers, G_lr, K_lr and CG statistics at φ = 0.66,
//!   0.65, 0.645 (N = 256) and 0.66, 0.65 (N = 1000);
//! - `small_amplitude`: the φ = 0.70 MD cycle of tests/modulus_md.rs at γ₀ = 1e-7;
//! - `strain_scan`: the φ = 0.66 packings followed through small quasistatic strains
//!   (FIRE at each γ), G_lr and the contact network there.
#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::*;
use granshear::md::contact::Normal;
use granshear::modulus::{self as lr, check, ModulusParams};

fn study(law: Normal) {
    study_at(law, 1e-6, &[1e-3, 1e-4, 1e-5]);
}

/// The ω study at amplitude `gamma0` over `omegas` (ωτ).
fn study_at(law: Normal, gamma0: f64, omegas: &[f64]) {
    let mut eng = relaxed_packing(256, 0.66, law, 1);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let fd = check::quasistatic_shear(&eng, 1e-6, 1e-13).unwrap();
    // The cosine cycle oscillates about γ₀: compare also with the slope there.
    let mut at_mean = check::sheared_relaxed(&eng, gamma0, 1e-13).unwrap();
    let (mm, _) = lr::linear_response(&mut at_mean, &ModulusParams::default()).unwrap();
    println!(
        "{law:?} N = 256 phi = 0.66 seed 1: P = {:.6e}, Z = {:.4}, rattlers {}, min overlap {:.3e}, G_affine {:.8e}, G_lr {:.8e} (FD {:.8e}), CG {} its residual {:.2e}, Ritz lambda_min {:.3e}",
        m.pressure, m.z, m.rattlers, m.min_overlap, m.g_affine, m.g_lr, fd.modulus,
        m.cg_shear.iterations, m.cg_shear.residual, m.cg_shear.lambda_min
    );
    println!(
        "  G_lr at gamma = gamma0 = {gamma0:.0e}: {:.8e} ({:+.3e} rel)",
        mm.g_lr,
        (mm.g_lr - m.g_lr) / m.g_lr
    );
    println!("| law | omega tau | steps | G' | G'' | (G' - G_lr)/G_lr | (G' - G_lr(gamma0))/G_lr(gamma0) | wall s |");
    let mut prev: Option<(f64, f64)> = None;
    for &omega in omegas {
        let t0 = Instant::now();
        let c = check::md_one_cycle(&eng, gamma0, omega, 0.2).unwrap();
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

fn convergence_hooke_phi_066() {
    study(Normal::Hooke);
}

fn convergence_hertz_phi_066() {
    study(Normal::Hertz);
}

/// The Hertz study again at γ₀ = 1e-7: the cycle (γ from 0 to 2γ₀) then stays below the
/// strain ≈ 5e-7 at which a contact of this packing closes (`strain_scan_hertz_phi_066`).
fn convergence_hertz_phi_066_gamma0_1e7() {
    study_at(Normal::Hertz, 1e-7, &[1e-3, 1e-4, 1e-5]);
}

/// The "backbone statistics nearer jamming" table of docs/modulus.md: seed 1, FIRE to
/// 1e-12 (`relaxed_packing`), then the linear response, timed alone.
fn backbone_statistics_nearer_jamming() {
    println!("| N | phi | law | P | Z | rattlers | G_lr | K_lr | CG its | Ritz lambda_min | restarts | residual | FIRE s | LR s |");
    for law in [Normal::Hooke, Normal::Hertz] {
        for (n, phi) in [
            (256, 0.66),
            (256, 0.65),
            (256, 0.645),
            (1000, 0.66),
            (1000, 0.65),
        ] {
            let t0 = Instant::now();
            let mut eng = relaxed_packing(n, phi, law, 1);
            let t_fire = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
            let t_lr = t1.elapsed().as_secs_f64();
            println!(
                "| {n} | {phi} | {law:?} | {:.3e} | {:.3} | {} | {:.4e} | {:.4e} | {} | {:.3e} | {} | {:.1e} | {t_fire:.1} | {t_lr:.3} |",
                m.pressure,
                m.z,
                m.rattlers,
                m.g_lr,
                m.k_lr,
                m.cg_shear.iterations,
                m.cg_shear.lambda_min,
                m.cg_shear.restarts + m.cg_bulk.restarts,
                m.cg_shear.residual.max(m.cg_bulk.residual)
            );
            assert!(
                m.cg_shear.converged && m.cg_bulk.converged,
                "CG did not converge at N = {n}, phi = {phi}, {law:?}"
            );
        }
    }
}

/// The φ = 0.70, N = 256, seed 1 packing of tests/modulus_md.rs, one cosine cycle at
/// ωτ = 1e-4 with γ₀ = 1e-7: how much of the MD − G_lr gap at γ₀ = 1e-6 is the strain
/// curvature (it scales with γ₀) and how much the finite frequency (it does not).
fn small_amplitude(law: Normal) {
    let mut eng = relaxed_packing(256, 0.70, law, 1);
    let (m, _) = lr::linear_response(&mut eng, &ModulusParams::default()).unwrap();
    let mut at_mean = check::sheared_relaxed(&eng, 1e-7, 1e-13).unwrap();
    let (mm, _) = lr::linear_response(&mut at_mean, &ModulusParams::default()).unwrap();
    let t0 = Instant::now();
    let c = check::md_one_cycle(&eng, 1e-7, 1e-4, 0.2).unwrap();
    println!(
        "{law:?} N = 256 phi = 0.70 seed 1, gamma0 = 1e-7, omega {:.6e}: G' = {:.8e} ({:+.3e} rel to G_lr {:.8e}), G_lr at gamma = 1e-7 {:.8e} ({:+.3e} rel), G' rel to it {:+.3e}; MD {:.1} s",
        c.omega,
        c.g_storage,
        (c.g_storage - m.g_lr) / m.g_lr,
        m.g_lr,
        mm.g_lr,
        (mm.g_lr - m.g_lr) / m.g_lr,
        (c.g_storage - mm.g_lr) / mm.g_lr,
        t0.elapsed().as_secs_f64()
    );
}

fn small_amplitude_hooke_phi_070() {
    small_amplitude(Normal::Hooke);
}

fn small_amplitude_hertz_phi_070() {
    small_amplitude(Normal::Hertz);
}

/// The packing of `study` sheared quasistatically to γ (FIRE to 1e-13 at each γ): S,
/// G_lr and the contact network there, with the contacts and rattlers that differ
/// from γ = 0.
fn strain_scan(law: Normal) {
    let eng = relaxed_packing(256, 0.66, law, 1);
    let pairs = |e: &granshear::md::engine::Engine| {
        let a = lr::assemble_with(e, false);
        a.contacts
            .iter()
            .map(|c| ((c.i.min(c.j), c.i.max(c.j)), c.overlap))
            .collect::<std::collections::BTreeMap<_, _>>()
    };
    let mut base = check::sheared_relaxed(&eng, 0.0, 1e-13).unwrap();
    let (m0, f0) = lr::linear_response(&mut base, &ModulusParams::default()).unwrap();
    let p0 = pairs(&base);
    println!("{law:?} N = 256 phi = 0.66 seed 1, quasistatic strain scan:");
    println!("| gamma | S | G_lr | (G_lr - G_lr(0))/G_lr(0) | contacts | backbone contacts | rattlers | min backbone overlap | contacts made / broken vs gamma = 0 | rattler flags changed |");
    for gamma in [
        -2e-6, -1e-6, -5e-7, -2.5e-7, 0.0, 1e-7, 2.5e-7, 5e-7, 7.5e-7, 1e-6, 1.5e-6, 2e-6,
    ] {
        let mut e = check::sheared_relaxed(&eng, gamma, 1e-13).unwrap();
        let (m, f) = lr::linear_response(&mut e, &ModulusParams::default()).unwrap();
        let p = pairs(&e);
        let made: Vec<String> = p
            .iter()
            .filter(|(k, _)| !p0.contains_key(k))
            .map(|(k, d)| format!("+{}-{} ({d:.1e})", k.0, k.1))
            .collect();
        let broken: Vec<String> = p0
            .iter()
            .filter(|(k, _)| !p.contains_key(k))
            .map(|(k, d)| format!("-{}-{} ({d:.1e})", k.0, k.1))
            .collect();
        let flips: Vec<String> = (0..f.rattler.len())
            .filter(|&i| f.rattler[i] != f0.rattler[i])
            .map(|i| {
                format!(
                    "{i}:{}",
                    if f.rattler[i] {
                        "now rattler"
                    } else {
                        "now backbone"
                    }
                )
            })
            .collect();
        println!(
            "| {gamma:.2e} | {:.6e} | {:.8e} | {:+.3e} | {} | {} | {} | {:.3e} | {} {} | {} |",
            m.shear_stress,
            m.g_lr,
            (m.g_lr - m0.g_lr) / m0.g_lr,
            m.contacts,
            m.backbone_contacts,
            m.rattlers,
            m.min_overlap,
            made.join(" "),
            broken.join(" "),
            flips.join(" ")
        );
    }
}

fn strain_scan_hooke_phi_066() {
    strain_scan(Normal::Hooke);
}

fn strain_scan_hertz_phi_066() {
    strain_scan(Normal::Hertz);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let all = [
        "convergence",
        "convergence_hertz_1e7",
        "backbone",
        "small_amplitude",
        "strain_scan",
    ];
    let chosen: Vec<&str> = if args.is_empty() {
        all.to_vec()
    } else {
        args.iter().map(|s| s.as_str()).collect()
    };
    for s in &chosen {
        if !all.contains(s) {
            eprintln!("unknown study {s:?}; allowed: {}", all.join(", "));
            std::process::exit(2);
        }
    }
    granshear::md::par::on_pool(|| {
        for s in chosen {
            match s {
                "convergence" => {
                    convergence_hooke_phi_066();
                    convergence_hertz_phi_066();
                }
                "convergence_hertz_1e7" => convergence_hertz_phi_066_gamma0_1e7(),
                "backbone" => backbone_statistics_nearer_jamming(),
                "small_amplitude" => {
                    small_amplitude_hooke_phi_070();
                    small_amplitude_hertz_phi_070();
                }
                _ => {
                    strain_scan_hooke_phi_066();
                    strain_scan_hertz_phi_066();
                }
            }
        }
    });
}
