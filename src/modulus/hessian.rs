//! The contact network of a packing, its Hessian and the mixed strain derivatives.
//!
//! With pair energy `φ(r) = k δ^{1+Δ}/(1+Δ)`, δ = d_ij − r, one has `φ′ = −f`, `f = k δ^Δ`
//! (Eq. Fel, the normal sub-model's force) and `φ″ = k Δ δ^{Δ−1}` (its stiffness); the
//! damping sub-model plays no part in a static Hessian. The
//! 3×3 block of one contact is
//!
//! `K_ij = ∂(φ′ n_ij)/∂r_ij = φ″ n nᵀ + (φ′/r)(I − n nᵀ) = (φ″ + f/r) n nᵀ − (f/r) I`,
//!
//! and the Hessian of `U = Σ_contacts φ` is `H_ii = Σ_j K_ij`, `H_ij = −K_ij` (i ≠ j).
//! The separation `r_ij = r_i − r_j − s(n)` uses the stored Lees–Edwards image of `j`
//! (`s(n) = (n_x L + n_y·offset, n_y L, n_z L)`), so contacts across the sheared boundary
//! enter with their true geometry and the same blocks as any other contact.
//!
//! **Mixed derivatives.** Under simple shear `x += γ y` (positions and image offset, as the
//! engine shears: the offset grows by γL), every separation changes by `γ y_ij e_x`
//! whatever image it uses; under isotropic compression `r → (1 + ε) r` (box included) by
//! `ε r_ij`. The force on grain i is `F_i = −∂U/∂r_i = −Σ_j φ′ n_ij`, so
//!
//! `Ξ_i = ∂²U/∂r_i∂γ = Σ_j K_ij (y_ij e_x)`,  `Ξ^K_i = ∂²U/∂r_i∂ε = Σ_j K_ij r_ij = Σ_j φ″ r_ij`
//!
//! (the last because `K r = φ″ r n`). Both sum to zero over the grains (each contact adds
//! ± the same vector), i.e. they are orthogonal to global translations.

use crate::md::forces::{touching_pairs, ForceField};
use crate::md::neighbor::NeighborList;
use crate::md::system::System;

/// One touching pair with its geometry and law values.
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    /// Grain ids, i < j.
    pub i: usize,
    pub j: usize,
    /// Separation `r_i − r_j − s(image of j)`.
    pub rij: [f64; 3],
    /// Distance |r_ij|.
    pub r: f64,
    /// Overlap δ = d_ij − r > 0.
    pub overlap: f64,
    /// Force magnitude f = k δ^Δ.
    pub f: f64,
    /// Stiffness φ″ = k Δ δ^{Δ−1}.
    pub stiffness: f64,
}

impl Contact {
    /// The 3×3 block `K = (φ″ + f/r) n nᵀ − (f/r) I` (module docs).
    pub fn block(&self) -> [[f64; 3]; 3] {
        let n = [
            self.rij[0] / self.r,
            self.rij[1] / self.r,
            self.rij[2] / self.r,
        ];
        let a = self.stiffness + self.f / self.r;
        let b = self.f / self.r;
        let mut k = [[0.0; 3]; 3];
        for p in 0..3 {
            for q in 0..3 {
                k[p][q] = a * n[p] * n[q] - if p == q { b } else { 0.0 };
            }
        }
        k
    }
}

/// All touching pairs (δ > 0) of the stored neighbour list, in list order (ascending i,
/// then j). The list must be current for the positions (`Engine::refresh_neighbors`).
pub fn contacts(sys: &System, nl: &NeighborList, ff: &ForceField) -> Vec<Contact> {
    let law = ff.model.normal;
    touching_pairs(sys, nl)
        .map(|t| {
            let (i, j) = (t.i, t.j);
            let r = t.rsq.sqrt();
            let overlap = t.dij - r;
            let (k, _) = ff.pair_coeffs(sys.species[i], sys.species[j]);
            let r_eff = ForceField::r_eff(sys.diam[i], sys.diam[j]);
            Contact {
                i,
                j,
                rij: t.rij,
                r,
                overlap,
                f: law.force(k, overlap, r_eff),
                stiffness: law.stiffness(k, overlap, r_eff),
            }
        })
        .collect()
}

/// A symmetric sparse matrix of 3×3 blocks in compressed rows, over the `n` grains of
/// the rigid backbone (rattlers removed). Row `a` holds its diagonal block and its
/// off-diagonal blocks in ascending column order.
#[derive(Debug, Clone)]
pub struct BlockCsr {
    pub n: usize,
    pub diag: Vec<[[f64; 3]; 3]>,
    pub row_start: Vec<usize>,
    pub cols: Vec<usize>,
    pub blocks: Vec<[[f64; 3]; 3]>,
}

impl BlockCsr {
    /// Assemble `H` from contacts given in backbone indices `(a, b, K)`, a ≠ b.
    pub fn assemble(n: usize, entries: &[(usize, usize, [[f64; 3]; 3])]) -> Self {
        let mut diag = vec![[[0.0; 3]; 3]; n];
        let mut count = vec![0usize; n + 1];
        for &(a, b, _) in entries {
            count[a + 1] += 1;
            count[b + 1] += 1;
        }
        for a in 0..n {
            count[a + 1] += count[a];
        }
        let row_start = count;
        let total = row_start[n];
        let mut cols = vec![0usize; total];
        let mut blocks = vec![[[0.0; 3]; 3]; total];
        let mut fill = row_start[..n].to_vec();
        for &(a, b, k) in entries {
            for p in 0..3 {
                for q in 0..3 {
                    diag[a][p][q] += k[p][q];
                    diag[b][p][q] += k[p][q];
                }
            }
            let neg = k.map(|row| row.map(|v| -v));
            cols[fill[a]] = b;
            blocks[fill[a]] = neg;
            fill[a] += 1;
            cols[fill[b]] = a;
            blocks[fill[b]] = neg;
            fill[b] += 1;
        }
        // Ascending columns within each row (a fixed summation order).
        for a in 0..n {
            let (s, e) = (row_start[a], row_start[a + 1]);
            let mut idx: Vec<usize> = (s..e).collect();
            idx.sort_by_key(|&t| cols[t]);
            let c: Vec<usize> = idx.iter().map(|&t| cols[t]).collect();
            let b: Vec<[[f64; 3]; 3]> = idx.iter().map(|&t| blocks[t]).collect();
            cols[s..e].copy_from_slice(&c);
            blocks[s..e].copy_from_slice(&b);
        }
        Self {
            n,
            diag,
            row_start,
            cols,
            blocks,
        }
    }

    /// `y = H x` (each row summed in a fixed order, so the result does not depend on the
    /// thread count).
    pub fn matvec(&self, x: &[[f64; 3]], y: &mut [[f64; 3]]) {
        use rayon::prelude::*;
        const ROWS: usize = 256;
        y.par_chunks_mut(ROWS)
            .enumerate()
            .with_min_len(4)
            .for_each(|(c, ych)| {
                for (kk, out) in ych.iter_mut().enumerate() {
                    let a = c * ROWS + kk;
                    let mut s = mul(&self.diag[a], &x[a]);
                    for t in self.row_start[a]..self.row_start[a + 1] {
                        let v = mul(&self.blocks[t], &x[self.cols[t]]);
                        s[0] += v[0];
                        s[1] += v[1];
                        s[2] += v[2];
                    }
                    *out = s;
                }
            });
    }

    /// The dense 3n × 3n matrix (row-major), for checks on small systems.
    pub fn to_dense(&self) -> Vec<f64> {
        let m = 3 * self.n;
        let mut d = vec![0.0; m * m];
        for a in 0..self.n {
            for p in 0..3 {
                for q in 0..3 {
                    d[(3 * a + p) * m + 3 * a + q] += self.diag[a][p][q];
                }
            }
            for t in self.row_start[a]..self.row_start[a + 1] {
                let b = self.cols[t];
                for p in 0..3 {
                    for q in 0..3 {
                        d[(3 * a + p) * m + 3 * b + q] += self.blocks[t][p][q];
                    }
                }
            }
        }
        d
    }
}

#[inline(always)]
fn mul(k: &[[f64; 3]; 3], x: &[f64; 3]) -> [f64; 3] {
    [
        k[0][0] * x[0] + k[0][1] * x[1] + k[0][2] * x[2],
        k[1][0] * x[0] + k[1][1] * x[1] + k[1][2] * x[2],
        k[2][0] * x[0] + k[2][1] * x[1] + k[2][2] * x[2],
    ]
}
