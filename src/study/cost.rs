//! The other axes of cost (`granshear study cost`): what a run's answer depends on besides
//! the time step, each measured against what it costs.
//!
//! - **System size**: G′ at the elastic amplitude over seeds for several N (finite size, error
//!   bars over packings), beside the Hessian G_lr of the same packings (`modulus`), and the
//!   wall time of each.
//! - **Frequency**: G′ against ω at fixed N, γ0, against G_lr, the ω → 0, γ0 → 0 limit: where
//!   MD at a finite ω gives G_lr within the error bar, the Hessian (no time integration) is
//!   the cheaper model.
//! - **Neighbour skin**: wall time per cycle and neighbour-list builds against the skin at the
//!   plastic amplitude (γ0 = 0.1, where grains move); the answer changes only by round-off
//!   (the list holds every pair within the cut-off plus skin whatever the skin), which the
//!   study records.
//! - **Preparation**: FIRE against damped MD (drag 0.01, the scenes' choice) from the same
//!   random placements: wall time and steps against the P, Z and G′ of the packings.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::plastic::MeanSe;
use super::{measure_cycle, packing_by, StudyError};
use crate::md::engine::Engine;
use crate::modulus::{linear_response, ModulusParams};
use crate::prep::Relaxer;
use crate::run::scene::IntegratorKind;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CostCfg {
    pub n: usize,
    pub phi: f64,
    pub delta: f64,
    /// Packings per point.
    pub seeds: u64,
    /// System sizes of the N scan (at `omega`).
    pub ns: Vec<usize>,
    /// Frequencies of the ω scan (at `n`).
    pub omegas: Vec<f64>,
    pub omega: f64,
    pub gamma0: f64,
    pub skins: Vec<f64>,
    pub dt: f64,
}

impl CostCfg {
    pub fn full() -> Self {
        Self {
            n: 1000,
            phi: 0.66,
            delta: 1.0,
            seeds: 5,
            ns: vec![250, 500, 1000, 2000, 4000],
            omegas: vec![1e-1, 3e-2, 1e-2, 3e-3, 1e-3],
            omega: 1e-2,
            gamma0: 1e-4,
            skins: vec![0.05, 0.1, 0.2, 0.3, 0.5],
            dt: 0.2,
        }
    }
    pub fn small() -> Self {
        Self {
            n: 128,
            phi: 0.70,
            delta: 1.0,
            seeds: 3,
            ns: vec![64, 128],
            omegas: vec![1e-1, 3e-2],
            omega: 5e-2,
            gamma0: 1e-4,
            skins: vec![0.1, 0.3],
            dt: 0.2,
        }
    }
}

/// G′ by MD and G_lr by the Hessian over the seeds at one (N, ω).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SizePoint {
    pub n: usize,
    pub omega: f64,
    pub g_storage: MeanSe,
    pub g_lr: MeanSe,
    /// Mean over the seeds of the paired relative difference (G′ − G_lr)/G_lr.
    pub rel_diff: MeanSe,
    /// Wall seconds per packing: two MD cycles, and one Hessian solve.
    pub md_s: f64,
    pub hessian_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SkinPoint {
    pub skin: f64,
    pub wall_per_cycle: f64,
    /// Neighbour-list builds per cycle.
    pub builds_per_cycle: f64,
    pub g_storage: f64,
    pub pressure: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PrepPoint {
    pub method: String,
    pub seeds: usize,
    pub wall_s: MeanSe,
    pub steps: MeanSe,
    pub pressure: MeanSe,
    pub z: MeanSe,
    pub g_storage: MeanSe,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CostResult {
    pub cfg: CostCfg,
    pub sizes: Vec<SizePoint>,
    pub omegas: Vec<SizePoint>,
    pub skins: Vec<SkinPoint>,
    pub prep: Vec<PrepPoint>,
    pub wall_s: f64,
    pub provenance: String,
}

/// G′ (MD, sllod) and G_lr (Hessian) over the seeds at (n, ω).
fn size_point(cfg: &CostCfg, n: usize, omega: f64) -> Result<SizePoint, StudyError> {
    let (mut g, mut lr, mut rel, mut md_s, mut h_s) = (vec![], vec![], vec![], 0.0, 0.0);
    for seed in 1..=cfg.seeds {
        let (eng, _) = packing_by(n, cfg.phi, cfg.delta, 1.0, seed, Relaxer::Fire)?;
        let (g1, _, _, wall) =
            measure_cycle(&eng, IntegratorKind::Sllod, cfg.dt, cfg.gamma0, omega)?;
        md_s += 2.0 * wall;
        let t = Instant::now();
        let mut e = eng.clone();
        let (m, _) = linear_response(&mut e, &ModulusParams::default())
            .map_err(|e| StudyError::Prep(format!("Hessian modulus: {e}")))?;
        h_s += t.elapsed().as_secs_f64();
        g.push(g1);
        lr.push(m.g_lr);
        rel.push((g1 - m.g_lr) / m.g_lr);
    }
    let k = cfg.seeds as f64;
    Ok(SizePoint {
        n,
        omega,
        g_storage: MeanSe::of(&g),
        g_lr: MeanSe::of(&lr),
        rel_diff: MeanSe::of(&rel),
        md_s: md_s / k,
        hessian_s: h_s / k,
    })
}

/// Run the cost study; `log` gets one line per point.
pub fn cost(cfg: &CostCfg, log: &mut dyn FnMut(String)) -> Result<CostResult, StudyError> {
    let t0 = Instant::now();
    let mut sizes = Vec::new();
    for &n in &cfg.ns {
        let p = size_point(cfg, n, cfg.omega)?;
        log(format!(
            "N {n}: G' {:.5e} +- {:.1e}, G_lr {:.5e} +- {:.1e}, (G'-G_lr)/G_lr {:.2e} +- {:.1e}; MD {:.2} s, Hessian {:.2} s",
            p.g_storage.mean, p.g_storage.se, p.g_lr.mean, p.g_lr.se, p.rel_diff.mean, p.rel_diff.se, p.md_s, p.hessian_s
        ));
        sizes.push(p);
    }
    let mut omegas = Vec::new();
    for &w in &cfg.omegas {
        let p = size_point(cfg, cfg.n, w)?;
        log(format!(
            "omega {w}: G' {:.5e} +- {:.1e}, (G'-G_lr)/G_lr {:.2e} +- {:.1e}; MD {:.2} s, Hessian {:.2} s",
            p.g_storage.mean, p.g_storage.se, p.rel_diff.mean, p.rel_diff.se, p.md_s, p.hessian_s
        ));
        omegas.push(p);
    }
    let mut skins = Vec::new();
    let (packed, _) = packing_by(cfg.n, cfg.phi, cfg.delta, 1.0, 1, Relaxer::Fire)?;
    for &skin in &cfg.skins {
        let eng = Engine::new(packed.sys.clone(), packed.ff.clone(), skin);
        let (g1, _, p, wall, builds) =
            super::measure_cycles(&eng, IntegratorKind::Sllod, cfg.dt, 0.1, cfg.omega)?;
        log(format!(
            "skin {skin}: {wall:.3} s/cycle, {builds:.1} builds/cycle, G' {g1:.6e}, P {p:.6e}"
        ));
        skins.push(SkinPoint {
            skin,
            wall_per_cycle: wall,
            builds_per_cycle: builds,
            g_storage: g1,
            pressure: p,
        });
    }
    let mut prep = Vec::new();
    for (name, how) in [("fire", Relaxer::Fire), ("damped", Relaxer::Damped)] {
        let (mut w, mut st, mut pr, mut z, mut g) = (vec![], vec![], vec![], vec![], vec![]);
        for seed in 1..=cfg.seeds {
            let (eng, rep) = packing_by(cfg.n, cfg.phi, cfg.delta, 1.0, seed, how)?;
            let (g1, _, _, _) =
                measure_cycle(&eng, IntegratorKind::Sllod, cfg.dt, cfg.gamma0, cfg.omega)?;
            w.push(rep.wall_s);
            st.push(rep.steps as f64);
            pr.push(rep.pressure);
            z.push(rep.z);
            g.push(g1);
        }
        let p = PrepPoint {
            method: name.into(),
            seeds: w.len(),
            wall_s: MeanSe::of(&w),
            steps: MeanSe::of(&st),
            pressure: MeanSe::of(&pr),
            z: MeanSe::of(&z),
            g_storage: MeanSe::of(&g),
        };
        log(format!(
            "prep {name}: {:.2} s, {:.0} steps, P {:.5e} +- {:.1e}, Z {:.4} +- {:.3}, G' {:.5e} +- {:.1e}",
            p.wall_s.mean, p.steps.mean, p.pressure.mean, p.pressure.se, p.z.mean, p.z.se, p.g_storage.mean, p.g_storage.se
        ));
        prep.push(p);
    }
    Ok(CostResult {
        cfg: cfg.clone(),
        sizes,
        omegas,
        skins,
        prep,
        wall_s: t0.elapsed().as_secs_f64(),
        provenance: super::report::provenance(),
    })
}
