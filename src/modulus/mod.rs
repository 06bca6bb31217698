//! Linear-response (athermal, quasistatic) shear and bulk moduli of a packing from its
//! Hessian: the γ₀ → 0, ω → 0 limit of the storage modulus G′ of paper Eq. G:def, whose
//! scaling G ~ (φ − φ_J)^{Δ−1/2} the paper's small-amplitude data follow.
//!
//! **Definitions** (stress convention of the engine: S = −P_xy with
//! `P_ab = V⁻¹ Σ_{i<j} r_ij,a f_ij,b`, V = L³; docs/physics.md). With U the elastic energy
//! (`k δ^{1+Δ}/(1+Δ)` per contact) of the configuration strained by simple shear `x += γ y`
//! (positions and Lees–Edwards offset), `S = V⁻¹ ∂U/∂γ` exactly. Expanding U about a
//! force-balanced packing in γ and in the non-affine displacements u,
//! `U = U₀ + γ V S + ½γ² V G_affine + γ Ξᵀu + ½ uᵀHu`, and minimising over u gives
//! `u = −γ H⁺Ξ` and
//!
//! `G_lr = dS/dγ = G_affine − ΞᵀH⁺Ξ / V`,
//!
//! with `G_affine = V⁻¹ ∂²U/∂γ² = V⁻¹ Σ [(φ″ − φ′/r) x²y²/r² + φ′ y²/r]`
//! (`G_born`: the first sum; `G_prestress`: the second, equal to −P_yy of the contacts),
//! the same expression as the analytic FCC modulus of tests/moduli.rs, so that for the
//! crystal G_lr equals the G′ the MD measures. H is the Hessian and Ξ = ∂²U/∂r∂γ
//! ([`hessian`]).
//!
//! The bulk modulus is `K = −V dP/dV` (P = tr P/3, the engine's pressure) under isotropic
//! affine compression `r → (1 + ε) r` of positions and box, followed by relaxation. With
//! V = V₀(1 + ε)³ and `P = −∂U/∂V`:
//!
//! `K = (2/3) P + (9V)⁻¹ [Σ φ″ r² − Ξ_Kᵀ H⁺ Ξ_K]`,  `Ξ_K = ∂²U/∂r∂ε`,
//!
//! `K_born = (9V)⁻¹ Σ φ″ r²`, `K_prestress = (2/3) P`, non-affine part `(9V)⁻¹ Ξ_KᵀH⁺Ξ_K`.
//!
//! **Rattlers** (fewer than 4 contacts, removed iteratively, `forces::rattlers_and_z`) and
//! every contact they take part in are left out of G_affine, H and Ξ alike: a rattler
//! carries no load (its contacts have overlaps at the force tolerance) and under any finite
//! strain it moves away in its cage, so it does not contribute to the stress the MD
//! measures; for the Hooke law, whose stiffness k does not vanish at δ → 0, keeping such a
//! contact would add a spurious Born term k n_x² n_y² r²/V. The remaining zero modes are
//! the three global translations, removed by the projection in [`cg`]. The smallest
//! overlap on the backbone is reported: a shear amplitude γ₀ much below it is needed for a
//! measured G′ to be in the linear regime. Even then a cosine cycle γ₀(1 − cos ωt)
//! measures the slope at its mean strain γ₀, which differs from G_lr at γ = 0 by the
//! curvature of S(γ) (8e-4 relative for a Hertz packing at γ₀ = 1e-6; docs/modulus.md);
//! [`check::sheared_relaxed`] gives the packing at γ₀ for a like-for-like comparison.
//!
//! The packing must be force balanced: the largest net force on a grain at most
//! `force_tol · k` (default 1e-12 k d0^Δ), otherwise [`ModulusError::NotBalanced`].

pub mod cg;
pub mod check;
pub mod hessian;
pub mod output;
pub mod stability;

use crate::md::engine::DashpotVelocity;
use serde::Serialize;

use crate::md::contact::Normal;
use crate::md::engine::Engine;
use crate::md::forces::{rattlers_and_z, ForceField};
use crate::md::neighbor::NeighborError;
use crate::md::system::System;
use cg::{CgError, CgReport};
use hessian::{contacts, BlockCsr, Contact};

/// Tolerances of a linear-response calculation.
#[derive(Debug, Clone, Copy)]
pub struct ModulusParams {
    /// Largest allowed net force per grain, in units of k d0^Δ.
    pub force_tol: f64,
    /// CG relative residual tolerance `‖Ξ − H u‖/‖Ξ‖` (see [`cg`] for why 1e-10 suffices).
    pub cg_tol: f64,
    /// CG iteration cap; `None`: max(1000, 20 × degrees of freedom).
    pub cg_max_iter: Option<usize>,
}

impl Default for ModulusParams {
    fn default() -> Self {
        Self {
            force_tol: 1e-12,
            cg_tol: 1e-10,
            cg_max_iter: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ModulusError {
    #[error(
        "the packing is not force balanced: largest net force on a grain {max_force:.3e} (grain id {id}) exceeds the tolerance {tol:.1e} k d0^Delta; relax it first (e.g. `granshear modulus --relax`)"
    )]
    NotBalanced { max_force: f64, id: usize, tol: f64 },
    #[error(transparent)]
    Neighbor(#[from] NeighborError),
    #[error("{what} solve: {source}")]
    Cg {
        what: &'static str,
        #[source]
        source: CgError,
    },
}

/// The moduli of one packing and how they were obtained. Stresses and moduli in
/// k d0^(Δ−2).
#[derive(Debug, Clone, Serialize)]
pub struct Moduli {
    pub n: usize,
    pub phi: f64,
    pub l: f64,
    pub law: Normal,
    pub delta: f64,
    pub k: f64,
    /// Pressure of all contacts, P = tr P/3 (elastic; the packing is at rest).
    pub pressure: f64,
    /// Residual shear stress S = −P_xy of all contacts.
    pub shear_stress: f64,
    /// Touching pairs, all grains.
    pub contacts: usize,
    /// Touching pairs between backbone grains.
    pub backbone_contacts: usize,
    pub rattlers: usize,
    /// Mean contact number of the backbone (rattlers removed).
    pub z: f64,
    /// Smallest and largest overlap on the backbone (d0; NaN without backbone).
    pub min_overlap: f64,
    pub max_overlap: f64,
    /// Largest net force on a grain (k d0^Δ).
    pub max_force: f64,
    pub g_born: f64,
    pub g_prestress: f64,
    pub g_affine: f64,
    /// ΞᵀH⁺Ξ/V ≥ 0, subtracted from G_affine.
    pub g_nonaffine: f64,
    pub g_lr: f64,
    pub k_born: f64,
    pub k_prestress: f64,
    pub k_affine: f64,
    /// Ξ_KᵀH⁺Ξ_K/(9V) ≥ 0, subtracted from K_affine.
    pub k_nonaffine: f64,
    pub k_lr: f64,
    pub cg_shear: CgReport,
    pub cg_bulk: CgReport,
}

/// Per-grain fields: non-affine displacement per unit strain, `−H⁺Ξ` (so that the relaxed
/// configuration at strain γ is the affine one plus γ u), zero on rattlers.
#[derive(Debug, Clone)]
pub struct Fields {
    pub u_shear: Vec<[f64; 3]>,
    pub u_bulk: Vec<[f64; 3]>,
    pub rattler: Vec<bool>,
    /// Contacts of each grain (all contacts).
    pub z: Vec<u32>,
}

/// An engine for a static configuration: no dashpot (it plays no part in a static
/// modulus), the default skin.
pub fn static_engine(sys: System, law: Normal, k: f64) -> Engine {
    Engine::new(sys, ForceField::paper(law, k, 0.0), 0.2)
}

/// Check force balance: returns the largest net force and its grain, or the error.
pub fn check_balance(eng: &mut Engine, force_tol: f64) -> Result<f64, ModulusError> {
    eng.refresh_neighbors()?;
    eng.compute_forces(DashpotVelocity::Off);
    let (mut id, mut fmax) = (0, 0.0f64);
    for (i, f) in eng.force.iter().enumerate() {
        let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if m > fmax || m.is_nan() {
            fmax = m;
            id = i;
        }
    }
    let tol = force_tol * eng.ff.k;
    if fmax.is_nan() || fmax > tol {
        return Err(ModulusError::NotBalanced {
            max_force: fmax,
            id: id + 1,
            tol: force_tol,
        });
    }
    Ok(fmax)
}

/// The contact network split into backbone and rattlers, with the Hessian and the mixed
/// derivatives of the backbone.
pub struct Assembly {
    /// All touching pairs.
    pub contacts: Vec<Contact>,
    /// Indices into `contacts` of the backbone contacts (both grains non-rattlers).
    pub backbone_contacts: Vec<usize>,
    pub rattler: Vec<bool>,
    /// Backbone index of each grain, `None` for a rattler.
    pub index: Vec<Option<usize>>,
    /// Mean contact number of the backbone.
    pub z: f64,
    /// Backbone Hessian.
    pub h: BlockCsr,
    /// Ξ = ∂²U/∂r∂γ (simple shear) and Ξ_K = ∂²U/∂r∂ε (isotropic compression), per
    /// backbone grain.
    pub xi_shear: Vec<[f64; 3]>,
    pub xi_bulk: Vec<[f64; 3]>,
}

/// Build the [`Assembly`] of the engine's configuration; the neighbour list must be
/// current for the positions (`Engine::refresh_neighbors`).
pub fn assemble(eng: &Engine) -> Assembly {
    assemble_with(eng, true)
}

/// [`assemble`], optionally keeping rattlers and their contacts in H and Ξ (for checks of
/// the derivatives against finite differences of the forces; rattler flags are still set).
pub fn assemble_with(eng: &Engine, exclude_rattlers: bool) -> Assembly {
    let n = eng.sys.n();
    let cs = contacts(&eng.sys, &eng.nl, &eng.ff);
    let pairs: Vec<(usize, usize)> = cs.iter().map(|c| (c.i, c.j)).collect();
    let (rattler, z) = rattlers_and_z(n, &pairs);
    let mut index = vec![None; n];
    let mut nb = 0;
    for i in 0..n {
        if !(exclude_rattlers && rattler[i]) {
            index[i] = Some(nb);
            nb += 1;
        }
    }
    let mut entries = Vec::new();
    let mut backbone = Vec::new();
    let mut xi_s = vec![[0.0; 3]; nb];
    let mut xi_k = vec![[0.0; 3]; nb];
    for (t, c) in cs.iter().enumerate() {
        let (Some(a), Some(b)) = (index[c.i], index[c.j]) else {
            continue;
        };
        let kb = c.block();
        // Ξ_i = K (y_ij e_x) = y_ij K[:, 0]; Ξ_K,i = K r_ij = φ″ r_ij (hessian docs).
        for p in 0..3 {
            let s = c.rij[1] * kb[p][0];
            xi_s[a][p] += s;
            xi_s[b][p] -= s;
            let q = c.stiffness * c.rij[p];
            xi_k[a][p] += q;
            xi_k[b][p] -= q;
        }
        entries.push((a, b, kb));
        backbone.push(t);
    }
    Assembly {
        contacts: cs,
        backbone_contacts: backbone,
        rattler,
        index,
        z,
        h: BlockCsr::assemble(nb, &entries),
        xi_shear: xi_s,
        xi_bulk: xi_k,
    }
}

/// The affine moduli of an assembly's (backbone) contacts in a box of volume `v`.
#[derive(Debug, Clone, Copy)]
pub struct Affine {
    /// V⁻¹ Σ (φ″ − φ′/r) x²y²/r².
    pub g_born: f64,
    /// V⁻¹ Σ φ′ y²/r (= −P_yy of these contacts).
    pub g_prestress: f64,
    /// (9V)⁻¹ Σ φ″ r².
    pub k_born: f64,
    /// (2/3) P of these contacts.
    pub k_prestress: f64,
    pub min_overlap: f64,
    pub max_overlap: f64,
}

impl Assembly {
    /// Affine (Born + pre-stress) terms of the backbone contacts (module docs).
    pub fn affine(&self, v: f64) -> Affine {
        let (mut g_born, mut g_pre, mut k_born, mut w) = (0.0, 0.0, 0.0, 0.0);
        let (mut dmin, mut dmax) = (f64::NAN, f64::NAN);
        for &t in &self.backbone_contacts {
            let c = &self.contacts[t];
            let [x, y, _] = c.rij;
            let r2 = c.r * c.r;
            // φ′ = −f, φ″ = stiffness.
            g_born += (c.stiffness + c.f / c.r) * x * x * y * y / r2;
            g_pre -= c.f * y * y / c.r;
            k_born += c.stiffness * r2;
            w += c.f * c.r;
            dmin = dmin.min(c.overlap);
            dmax = dmax.max(c.overlap);
        }
        Affine {
            g_born: g_born / v,
            g_prestress: g_pre / v,
            k_born: k_born / (9.0 * v),
            k_prestress: 2.0 / 3.0 * w / (3.0 * v),
            min_overlap: dmin,
            max_overlap: dmax,
        }
    }
}

fn quad(xi: &[[f64; 3]], u: &[[f64; 3]]) -> f64 {
    xi.iter()
        .zip(u)
        .map(|(a, b)| a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
        .sum()
}

/// Compute the linear-response moduli of the engine's configuration (module docs). The
/// engine's contact law and k are used; its dashpot is ignored.
pub fn linear_response(
    eng: &mut Engine,
    params: &ModulusParams,
) -> Result<(Moduli, Fields), ModulusError> {
    let max_force = check_balance(eng, params.force_tol)?;
    let (law, k) = (eng.ff.model.normal, eng.ff.k);
    let asm = assemble(eng);
    let sys = &eng.sys;
    let n = sys.n();
    let v = sys.space.volume();
    let nb = asm.h.n;

    let mut zc = vec![0u32; n];
    let (mut w_tr, mut w_xy) = (0.0, 0.0);
    for c in &asm.contacts {
        zc[c.i] += 1;
        zc[c.j] += 1;
        // Virial r_ij,a f_ij,b with f_ij = f n_ij.
        w_tr += c.f * c.r;
        w_xy += c.f * c.rij[0] * c.rij[1] / c.r;
    }
    let aff = asm.affine(v);
    let max_iter = params.cg_max_iter.unwrap_or((20 * 3 * nb).max(1000));
    let solve = |xi: &[[f64; 3]], what: &'static str| {
        cg::solve(&asm.h, xi, params.cg_tol, max_iter)
            .map_err(|source| ModulusError::Cg { what, source })
    };
    let (us, cg_shear) = solve(&asm.xi_shear, "shear")?;
    let (ub, cg_bulk) = solve(&asm.xi_bulk, "bulk")?;

    let g_affine = aff.g_born + aff.g_prestress;
    let g_nonaffine = quad(&asm.xi_shear, &us) / v;
    let k_affine = aff.k_born + aff.k_prestress;
    let k_nonaffine = quad(&asm.xi_bulk, &ub) / (9.0 * v);

    let mut u_shear = vec![[0.0; 3]; n];
    let mut u_bulk = vec![[0.0; 3]; n];
    for i in 0..n {
        if let Some(a) = asm.index[i] {
            u_shear[i] = us[a].map(|x| -x);
            u_bulk[i] = ub[a].map(|x| -x);
        }
    }
    let moduli = Moduli {
        n,
        phi: sys.phi(),
        l: sys.space.l,
        law,
        delta: law.delta(),
        k,
        pressure: w_tr / (3.0 * v),
        shear_stress: -w_xy / v,
        contacts: asm.contacts.len(),
        backbone_contacts: asm.backbone_contacts.len(),
        rattlers: n - nb,
        z: asm.z,
        min_overlap: aff.min_overlap,
        max_overlap: aff.max_overlap,
        max_force,
        g_born: aff.g_born,
        g_prestress: aff.g_prestress,
        g_affine,
        g_nonaffine,
        g_lr: g_affine - g_nonaffine,
        k_born: aff.k_born,
        k_prestress: aff.k_prestress,
        k_affine,
        k_nonaffine,
        k_lr: k_affine - k_nonaffine,
        cg_shear,
        cg_bulk,
    };
    Ok((
        moduli,
        Fields {
            u_shear,
            u_bulk,
            rattler: asm.rattler,
            z: zc,
        },
    ))
}
