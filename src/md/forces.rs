//! The pair loop: contact forces (Eqs. Fel, Fdis), virial, elastic energy, contacts.
//!
//! **Which velocity the dashpot sees** is the caller's choice, passed as a [`Dashpot`]: a
//! per-grain momentum array plus two rates that restore the parts of the relative velocity
//! not contained in it. For grains `i`, `j` and the stored image of `j` with y image count
//! `n_y`, the relative velocity is
//!
//! `v_ij = (p_i − p_j)/m + stream_rate · y_ij e_x − n_y · image_vx e_x`,
//!
//! so peculiar momenta are used with `stream_rate = γ̇`, `image_vx = 0` (SLLOD: the
//! streaming velocity `γ̇ y` enters through the minimum-image separation `y_ij`), and lab
//! momenta with `stream_rate = 0`, `image_vx = γ̇ L` (LAMMPS with `remap v`: a ghost image
//! one box up moves `γ̇ L` faster in x). Either way the damping acts on the full relative
//! normal velocity, streaming part included.
//!
//! **Determinism.** Pair forces go into their list slot (rows in fixed chunks, in
//! parallel), and each grain then sums its own force over neighbours in ascending id (see
//! `neighbor`). Reductions (virial, energy, contacts) are summed within fixed chunks of
//! rows and the chunk partials are added in chunk order. Nothing depends on the number of
//! threads, so 1 and 2 threads give bit-identical trajectories.

use rayon::prelude::*;

use crate::md::contact::{ContactLaw, Hertz, Hooke, Law};
use crate::md::neighbor::{code_of, NeighborList, CHUNK, MIN_TASK_CHUNKS};
use crate::md::system::System;

/// Parameters of the force field.
#[derive(Debug, Clone, Copy)]
pub struct ForceField {
    pub law: ContactLaw,
    pub k: f64,
    pub eta: f64,
}

/// The velocity field the dashpot sees (module docs).
#[derive(Debug, Clone, Copy)]
pub struct Dashpot<'a> {
    pub mom: &'a [[f64; 3]],
    pub stream_rate: f64,
    pub image_vx: f64,
}

/// Sums over all contacts of one force evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairSums {
    /// Contact virial `W_ab = Σ_{i<j} r_ij,a f_ij,b` (elastic + dissipative), ordered
    /// xx, yy, zz, xy, xz, yz (symmetric for central forces).
    pub virial: [f64; 6],
    /// Elastic energy `Σ k δ^{1+Δ}/(1+Δ)`.
    pub energy: f64,
    /// Number of touching pairs (δ > 0).
    pub contacts: u64,
    /// Largest overlap δ.
    pub max_overlap: f64,
}

impl PairSums {
    fn add(&mut self, o: &PairSums) {
        for c in 0..6 {
            self.virial[c] += o.virial[c];
        }
        self.energy += o.energy;
        self.contacts += o.contacts;
        self.max_overlap = self.max_overlap.max(o.max_overlap);
    }
}

/// Scratch memory of the force evaluation, kept between steps (no allocation per step).
#[derive(Debug, Default, Clone)]
pub struct ForceWorkspace {
    pair_f: Vec<[f64; 3]>,
    partials: Vec<PairSums>,
}

/// Compute contact forces on every grain into `force` and return the pair sums.
pub fn compute(
    ff: &ForceField,
    sys: &System,
    dash: Dashpot<'_>,
    nl: &NeighborList,
    ws: &mut ForceWorkspace,
    force: &mut [[f64; 3]],
) -> PairSums {
    match ff.law {
        ContactLaw::Hooke => compute_law::<Hooke>(ff, sys, dash, nl, ws, force),
        ContactLaw::Hertz => compute_law::<Hertz>(ff, sys, dash, nl, ws, force),
    }
}

fn compute_law<L: Law>(
    ff: &ForceField,
    sys: &System,
    dash: Dashpot<'_>,
    nl: &NeighborList,
    ws: &mut ForceWorkspace,
    force: &mut [[f64; 3]],
) -> PairSums {
    let n = sys.n();
    let w = nl.width();
    // Per image code: shift of the image (x, y, z) and its extra x velocity, padded to 32
    // entries so that `code & 31` indexes without a bounds check.
    let shift = nl.shift_table(&sys.space);
    let ny_tab = NeighborList::image_y_table();
    let mut img = [[0.0f64; 4]; 32];
    for c in 0..27 {
        img[c] = [
            shift[c][0],
            shift[c][1],
            shift[c][2],
            ny_tab[c] * dash.image_vx,
        ];
    }
    ws.pair_f.resize(n * w, [0.0; 3]);
    let nchunks = n.div_ceil(CHUNK);
    ws.partials.resize(nchunks, PairSums::default());
    let pos = &sys.pos;
    let diam = &sys.diam;
    let mom = dash.mom;
    let inv_m = 1.0 / sys.mass;
    let (k, eta, srate) = (ff.k, ff.eta, dash.stream_rate);

    // Pass 1: pair forces into slots, chunk partial sums.
    ws.pair_f
        .par_chunks_mut(CHUNK * w)
        .zip(nl.slots().par_chunks(CHUNK * w))
        .zip(nl.counts().par_chunks(CHUNK))
        .zip(ws.partials.par_iter_mut())
        .enumerate()
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(c, (((pf, sl), cnt), part))| {
            let (mut wxx, mut wyy, mut wzz, mut wxy, mut wxz, mut wyz) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let (mut energy, mut contacts, mut max_overlap) = (0.0, 0u64, 0.0f64);
            for (kk, &m) in cnt.iter().enumerate() {
                let i = c * CHUNK + kk;
                let ri = pos[i];
                let pi = mom[i];
                let di = diam[i];
                let base = kk * w;
                let m = m as usize;
                for (&v, f) in sl[base..base + m].iter().zip(pf[base..base + m].iter_mut()) {
                    let j = (v >> 5) as usize;
                    let sh = &img[(v & 31) as usize];
                    let rj = &pos[j];
                    let dx = ri[0] - rj[0] - sh[0];
                    let dy = ri[1] - rj[1] - sh[1];
                    let dz = ri[2] - rj[2] - sh[2];
                    let rsq = dx * dx + dy * dy + dz * dz;
                    let dij = 0.5 * (di + diam[j]);
                    if rsq >= dij * dij {
                        *f = [0.0; 3];
                        continue;
                    }
                    let r = rsq.sqrt();
                    let rinv = 1.0 / r;
                    let (nx, nyv, nz) = (dx * rinv, dy * rinv, dz * rinv);
                    let overlap = dij - r;
                    let pj = &mom[j];
                    let vx = (pi[0] - pj[0]) * inv_m + srate * dy - sh[3];
                    let vy = (pi[1] - pj[1]) * inv_m;
                    let vz = (pi[2] - pj[2]) * inv_m;
                    let vn = vx * nx + vy * nyv + vz * nz;
                    let fmag = L::force(k, overlap) - eta * vn;
                    let (fx, fy, fz) = (fmag * nx, fmag * nyv, fmag * nz);
                    *f = [fx, fy, fz];
                    wxx += dx * fx;
                    wyy += dy * fy;
                    wzz += dz * fz;
                    wxy += dx * fy;
                    wxz += dx * fz;
                    wyz += dy * fz;
                    energy += L::energy(k, overlap);
                    contacts += 1;
                    max_overlap = max_overlap.max(overlap);
                }
            }
            *part = PairSums {
                virial: [wxx, wyy, wzz, wxy, wxz, wyz],
                energy,
                contacts,
                max_overlap,
            };
        });

    // Pass 2: each grain gathers its force in ascending neighbour id.
    let pair_f = &ws.pair_f;
    let col_start = nl.col_start();
    let col_slot = nl.col_slots();
    let counts = nl.counts();
    force
        .par_chunks_mut(CHUNK)
        .enumerate()
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(c, fch)| {
            for (kk, f) in fch.iter_mut().enumerate() {
                let i = c * CHUNK + kk;
                let mut s = [0.0; 3];
                for &slot in &col_slot[col_start[i] as usize..col_start[i + 1] as usize] {
                    let p = &pair_f[slot as usize];
                    s[0] -= p[0];
                    s[1] -= p[1];
                    s[2] -= p[2];
                }
                let base = i * w;
                for p in &pair_f[base..base + counts[i] as usize] {
                    s[0] += p[0];
                    s[1] += p[1];
                    s[2] += p[2];
                }
                *f = s;
            }
        });

    let mut total = PairSums::default();
    for p in &ws.partials {
        total.add(p);
    }
    total
}

/// The touching pairs `(i, j)`, i < j, of the current configuration.
pub fn contact_pairs(sys: &System, nl: &NeighborList) -> Vec<(usize, usize)> {
    let shift = nl.shift_table(&sys.space);
    nl.pairs()
        .filter(|&(i, j, img)| {
            let sh = shift[code_of(img) as usize];
            let d = [
                sys.pos[i][0] - sys.pos[j][0] - sh[0],
                sys.pos[i][1] - sys.pos[j][1] - sh[1],
                sys.pos[i][2] - sys.pos[j][2] - sh[2],
            ];
            let dij = 0.5 * (sys.diam[i] + sys.diam[j]);
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < dij * dij
        })
        .map(|(i, j, _)| (i, j))
        .collect()
}

/// The contact network without rattlers: grains with fewer than `d + 1 = 4` contacts are
/// removed, repeatedly, since removing one can leave a neighbour under-coordinated.
/// Returns (rattler flags, mean contact number Z of the remaining grains; 0 if none remain).
pub fn rattlers_and_z(n: usize, contacts: &[(usize, usize)]) -> (Vec<bool>, f64) {
    let mut rattler = vec![false; n];
    let mut z = vec![0u32; n];
    loop {
        z.iter_mut().for_each(|v| *v = 0);
        for &(i, j) in contacts {
            if !rattler[i] && !rattler[j] {
                z[i] += 1;
                z[j] += 1;
            }
        }
        let mut changed = false;
        for i in 0..n {
            if !rattler[i] && z[i] < 4 {
                rattler[i] = true;
                changed = true;
            }
        }
        if !changed {
            let kept = rattler.iter().filter(|r| !**r).count();
            let zsum: u64 = z.iter().map(|&v| v as u64).sum();
            let zmean = if kept > 0 {
                zsum as f64 / kept as f64
            } else {
                0.0
            };
            return (rattler, zmean);
        }
    }
}

impl ForceWorkspace {
    /// The touching pairs of the last force evaluation (slots holding a force), i < j.
    /// Valid until the neighbour list is rebuilt, so it describes the configuration the
    /// forces were computed for even after the integrator has moved the grains on.
    pub fn last_contacts(&self, nl: &NeighborList) -> Vec<(usize, usize)> {
        let w = nl.width();
        let mut out = Vec::new();
        for (i, &c) in nl.counts().iter().enumerate() {
            for s in i * w..i * w + c as usize {
                if self.pair_f[s] != [0.0; 3] {
                    out.push((i, (nl.slots()[s] >> 5) as usize));
                }
            }
        }
        out
    }
}
