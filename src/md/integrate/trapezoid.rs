//! SLLOD leapfrog with a time-centred (trapezoidal) dashpot.
//!
//! The explicit integrators hand the dashpot (Eq. Fdis) the half-step-old velocity
//! `v_{n−1/2}`, which makes the dissipation first order in Δt (two-grain restitution
//! 0.0105–0.0176 at Δt = 0.2 against the exact e^(−π) = 0.0432) and bounds the stable step
//! by `γΔt < 2`, `ω²Δt² + 2γΔt < 4`. Here the dashpot sees the time-centred velocity
//! `v_n = (v_{n−1/2} + v_{n+1/2})/2`, which is second order on a persistent contact and,
//! for a mode `ẍ + γẋ + ω²x = 0`, stable iff `ω²Δt² < 4` whatever γ (the characteristic
//! polynomial `(1 + γΔt/2) z² − (2 − ω²Δt²) z + (1 − γΔt/2)` has both roots inside the unit
//! circle exactly then). Only the paper's velocity damping `−η v_n n` (Eq. Fdis) is
//! supported: its force is linear in the velocities, so each step is one linear solve.
//!
//! One step from `r_n`, `p_{n−1/2}` (peculiar momenta, as in `sllod.rs`):
//!
//! 1. Elastic forces `F_n` from `r_n` (dashpot off), contacts `c = (i, j, n_c, r_ij)`.
//! 2. Half the SLLOD rotation `p_x −= (Δγ_kick/2) p_y` (exact for `ṗ_x = −γ̇ p_y`, since
//!    p_y does not change under it): `p*`.
//! 3. Kick with the time-centred dashpot. With the dashpot matrix
//!    `C = Σ_c η (e_i − e_j)(e_i − e_j)ᵀ ⊗ n_c n_cᵀ` and the streaming part of the relative
//!    normal velocity at the centred rate `γ̇_c = (γ̇_{n−1/2} + γ̇_{n+1/2})/2`, the new
//!    momenta `u` solve the sparse SPD system
//!    `(I + Δt/(2m) C) u = p* + Δt F_n − Δt/(2m) C p* − Δt η Σ_c ±n_c (n_c,x y_ij γ̇_c)`,
//!    i.e. `(M + Δt/2·C) v = r` in velocities, by conjugate gradients.
//! 4. The other half of the SLLOD rotation with the new `p_y`: `p_{n+1/2}`. Steps 2–4
//!    together apply the SLLOD term `−(Δγ/2)(p_y,old + p_y,new)` of `sllod.rs`; the
//!    dashpot's midpoint differs from `(p_{n−1/2} + p_{n+1/2})/2` by `O(Δγ Δp)`.
//! 5. Observables and drift exactly as in `sllod.rs` (so an affine configuration without
//!    peculiar forces stays exactly affine); the virial includes the dashpot forces of the
//!    solve.
//!
//! **Determinism.** Every parallel loop uses the chunking of `md::par`; each contact's
//! scalar is computed independently, each grain gathers its contacts in contact order,
//! and every dot product of CG is summed within fixed chunks whose partials are added in
//! chunk order. The iterates, hence the stopping step, are bit-identical for any thread
//! count.

use crate::md::engine::DashpotVelocity;
use rayon::prelude::*;

use super::{add_outer, StepObs, StrainPath};
use crate::md::engine::Engine;
use crate::md::forces::touching;
use crate::md::neighbor::slot_parts;
use crate::md::neighbor::NeighborError;
use crate::md::par::{self, CHUNK, MIN_TASK_CHUNKS};

/// CG stops when `|r| ≤ CG_TOL |b|` (b: right-hand side, of the size of the momenta).
const CG_TOL: f64 = 1e-13;
/// A cap far above what the system needs (its condition number is at most
/// `1 + Δt λ_max(C)/(2m)`, a few tens at η = 10, Δt = 0.5).
const CG_MAX_ITER: usize = 2000;

/// Fewest contact chunks a parallel task over contacts takes: a grain has about three
/// contacts of its own (half its Z), so this splits the contact loops at the same system
/// size as the grain loops ([`MIN_TASK_CHUNKS`]); below it, waking a second thread for a
/// pass of a few microseconds costs more than the pass.
const CONTACT_MIN_CHUNKS: usize = 3 * MIN_TASK_CHUNKS;

/// One touching pair for the solve.
#[derive(Debug, Clone, Copy, Default)]
struct Pair {
    i: u32,
    j: u32,
    n: [f64; 3],
    rij: [f64; 3],
}

/// The trapezoidal-dashpot SLLOD leapfrog (module docs). Holds per-step scratch and the
/// CG work counters (the cost the accuracy study charts).
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct TrapezoidLeapfrog {
    /// CG iterations summed over all steps taken.
    pub cg_iterations: u64,
    /// Steps taken.
    pub steps: u64,
    /// Largest relative CG residual `|r|/|b|` at exit seen so far.
    pub worst_residual: f64,
    #[serde(skip)]
    s: Box<Scratch>,
}

#[derive(Debug, Default, Clone)]
struct Scratch {
    pairs: Vec<Pair>,
    /// Per contact scalar of the pair pass.
    sc: Vec<f64>,
    /// Incidence: grain i's contacts are `inc[inc_start[i]..inc_start[i+1]]`, each
    /// `2·c + (1 if i is the pair's j)`, in contact order.
    inc_start: Vec<u32>,
    inc: Vec<u32>,
    /// Per incidence entry (same order as `inc`): the other grain and the pair's normal,
    /// so the CG product runs grain by grain over contiguous memory.
    inc_j: Vec<u32>,
    inc_n: Vec<[f64; 3]>,
    fill: Vec<u32>,
    old: Vec<[f64; 3]>,
    b: Vec<[f64; 3]>,
    r: Vec<[f64; 3]>,
    d: Vec<[f64; 3]>,
    q: Vec<[f64; 3]>,
    /// Preconditioned residual `M⁻¹ r`.
    z: Vec<[f64; 3]>,
    /// Inverse of each grain's 3×3 diagonal block `I + k Σ_{c ∋ i} n_c n_cᵀ` (xx, yy, zz,
    /// xy, xz, yz): the block-Jacobi preconditioner.
    dinv: Vec<[f64; 6]>,
    /// The last solve's correction `u − b` per grain (the dashpot's impulse), the start
    /// of the next solve; empty before the first.
    corr: Vec<[f64; 3]>,
    dots: Vec<f64>,
    dots2: Vec<f64>,
    kin: Vec<[f64; 6]>,
    vir: Vec<[f64; 6]>,
}

impl TrapezoidLeapfrog {
    pub fn new() -> Self {
        Self::default()
    }

    /// Mean CG iterations per step so far.
    pub fn mean_cg_iterations(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.cg_iterations as f64 / self.steps as f64
        }
    }

    /// Advance the engine from step `n` to `n + 1` under `sched`. Returns the observables
    /// at t_n.
    pub fn step(
        &mut self,
        eng: &mut Engine,
        sched: &impl StrainPath,
        n: u64,
    ) -> Result<StepObs, NeighborError> {
        let dt = sched.dt();
        let nf = n as f64;
        let [g_n, rate_n, _] = sched.eval(nf);
        eng.set_strain(g_n);
        eng.refresh_neighbors()?;
        let mut pair = eng.compute_forces(DashpotVelocity::Off);
        let g_next = sched.strain(nf + 1.0);
        let rate_old = if n == 0 {
            rate_n
        } else {
            (g_n - sched.strain(nf - 1.0)) / dt
        };
        let rate_c = 0.5 * (rate_old + (g_next - g_n) / dt);
        let dg_kick = sched.strain(nf + 0.5) - sched.strain(nf - 0.5);
        let dg_drift = g_next - g_n;
        let m = eng.sys.mass;
        let inv_m = 1.0 / m;
        let eta = eng.ff.eta;
        let n_atoms = eng.sys.n();
        let s = &mut self.s;
        gather_contacts(eng, s);
        let nc = s.pairs.len();

        // Keep p_{n−1/2} in `old`; p* (half SLLOD rotation) in place.
        s.old.clear();
        s.old.extend_from_slice(&eng.sys.mom);
        s.b.resize(n_atoms, [0.0; 3]);
        s.r.resize(n_atoms, [0.0; 3]);
        s.d.resize(n_atoms, [0.0; 3]);
        s.q.resize(n_atoms, [0.0; 3]);
        s.sc.resize(nc, 0.0);
        let half = 0.5 * dg_kick;
        for p in eng.sys.mom.iter_mut() {
            p[0] -= half * p[1];
        }
        // Right-hand side: b = p* + Δt F − Δt η Σ ±n (n·(p*_i − p*_j)/(2m) + γ̇_c y n_x).
        let kd = dt * eta * 0.5 * inv_m;
        pair_pass(&s.pairs, &eng.sys.mom, kd, dt * eta * rate_c, &mut s.sc);
        {
            let (mom, force) = (&eng.sys.mom, &eng.force);
            gather(&s.inc_start, &s.inc, &s.pairs, &s.sc, -1.0, &mut s.b, |i| {
                let (p, f) = (mom[i], force[i]);
                [p[0] + dt * f[0], p[1] + dt * f[1], p[2] + dt * f[2]]
            });
        }
        // Solve (I + kd Σ ...) u = b, u in eng.sys.mom, starting from b plus the last
        // step's dashpot impulse (which changes by O(Δt) between steps).
        if s.corr.len() == n_atoms {
            for ((u, b), c) in eng.sys.mom.iter_mut().zip(&s.b).zip(&s.corr) {
                *u = [b[0] + c[0], b[1] + c[1], b[2] + c[2]];
            }
        } else {
            eng.sys.mom.copy_from_slice(&s.b);
        }
        let (its, res) = cg(s, &mut eng.sys.mom, kd);
        s.corr.resize(n_atoms, [0.0; 3]);
        for ((c, u), b) in s.corr.iter_mut().zip(&eng.sys.mom).zip(&s.b) {
            *c = [u[0] - b[0], u[1] - b[1], u[2] - b[2]];
        }
        self.cg_iterations += its as u64;
        self.steps += 1;
        self.worst_residual = self.worst_residual.max(res);

        // Dashpot forces of the solve: scalar η (n·(p* + u)_ij/(2m) + γ̇_c y n_x) per
        // contact. p* is recovered from p_{n−1/2} (in `old`).
        for (o, b) in s.old.iter().zip(s.b.iter_mut()) {
            *b = [o[0] - half * o[1], o[1], o[2]];
        }
        for (b, u) in s.b.iter_mut().zip(&eng.sys.mom) {
            *b = [b[0] + u[0], b[1] + u[1], b[2] + u[2]];
        }
        pair_pass(&s.pairs, &s.b, 0.5 * eta * inv_m, eta * rate_c, &mut s.sc);
        s.vir.resize(nc.div_ceil(CHUNK), [0.0; 6]);
        s.pairs
            .par_chunks(CHUNK)
            .zip(s.sc.par_chunks(CHUNK))
            .zip(s.vir.par_iter_mut())
            .with_min_len(CONTACT_MIN_CHUNKS)
            .for_each(|((pc, sc), v)| {
                let mut w = [0.0; 6];
                for (p, &f) in pc.iter().zip(sc) {
                    let fv = [-f * p.n[0], -f * p.n[1], -f * p.n[2]];
                    add_outer(&mut w, &p.rij, &fv);
                }
                *v = w;
            });
        for v in &s.vir {
            for c in 0..6 {
                pair.virial[c] += v[c];
            }
        }
        // Total force (elastic + dashpot) for anyone reading `eng.force` after the step.
        {
            let (inc_start, inc, pairs, sc) = (&s.inc_start, &s.inc, &s.pairs, &s.sc);
            par::chunks_mut(&mut eng.force)
                .enumerate()
                .for_each(|(c, fch)| {
                    for (k, f) in fch.iter_mut().enumerate() {
                        let i = c * CHUNK + k;
                        let a = incident(inc_start, inc, pairs, sc, i);
                        f[0] -= a[0];
                        f[1] -= a[1];
                        f[2] -= a[2];
                    }
                });
        }

        // Second half of the SLLOD rotation, observables, drift (as in sllod.rs).
        s.kin.resize(n_atoms.div_ceil(CHUNK), [0.0; 6]);
        par::chunks_mut(&mut eng.sys.mom)
            .zip(eng.sys.pos.par_chunks_mut(CHUNK))
            .zip(s.old.par_chunks(CHUNK))
            .zip(s.kin.par_iter_mut())
            .for_each(|(((pc, rc), oc), part)| {
                par::mark_worker();
                let mut k = [0.0; 6];
                for ((p, r), old) in pc.iter_mut().zip(rc.iter_mut()).zip(oc) {
                    p[0] -= half * p[1];
                    let h = [
                        0.5 * (old[0] + p[0]),
                        0.5 * (old[1] + p[1]),
                        0.5 * (old[2] + p[2]),
                    ];
                    add_outer(&mut k, &h, &h);
                    let y_new = r[1] + dt * p[1] * inv_m;
                    r[0] += dt * p[0] * inv_m + dg_drift * 0.5 * (r[1] + y_new);
                    r[1] = y_new;
                    r[2] += dt * p[2] * inv_m;
                }
                *part = k;
            });
        let mut kin = [0.0; 6];
        for p in &s.kin {
            for c in 0..6 {
                kin[c] += p[c] * inv_m;
            }
        }
        eng.set_strain(g_next);
        Ok(StepObs {
            step: n,
            t: nf * dt,
            gamma: g_n,
            gamma_dot: rate_n,
            pair,
            kinetic: kin,
            volume: eng.sys.space.volume(),
            n: n_atoms,
        })
    }
}

/// Touching pairs of the current neighbour list and the grain→contact incidence, into
/// reused buffers. The pairs are [`crate::md::forces::touching_pairs`]'s, in its order and
/// with its bits (tested), but gathered by a plain loop over the raw rows: through the
/// iterator the whole trapezoid step took 1.19–1.35× as long (examples/trapezoid_timing,
/// N = 1000, ωτ = 0.1, Δt 0.02–0.2; docs/physics.md).
fn gather_contacts(eng: &Engine, s: &mut Scratch) {
    let sys = &eng.sys;
    let nl = &eng.nl;
    let shift = nl.shift_table(&sys.space);
    let n = sys.n();
    s.pairs.clear();
    for i in 0..n {
        let (pi, di) = (sys.pos[i], sys.diam[i]);
        for &v in nl.row(i) {
            let (j, c) = slot_parts(v);
            let (sh, pj) = (shift[c], sys.pos[j]);
            let rij = [
                pi[0] - pj[0] - sh[0],
                pi[1] - pj[1] - sh[1],
                pi[2] - pj[2] - sh[2],
            ];
            let rsq = rij[0] * rij[0] + rij[1] * rij[1] + rij[2] * rij[2];
            if touching(rsq, 0.5 * (di + sys.diam[j])) {
                let inv = 1.0 / rsq.sqrt();
                s.pairs.push(Pair {
                    i: i as u32,
                    j: j as u32,
                    n: [rij[0] * inv, rij[1] * inv, rij[2] * inv],
                    rij,
                });
            }
        }
    }
    s.inc_start.clear();
    s.inc_start.resize(n + 1, 0);
    for p in &s.pairs {
        s.inc_start[p.i as usize + 1] += 1;
        s.inc_start[p.j as usize + 1] += 1;
    }
    for a in 0..n {
        s.inc_start[a + 1] += s.inc_start[a];
    }
    s.fill.clear();
    s.fill.extend_from_slice(&s.inc_start[..n]);
    let ni = 2 * s.pairs.len();
    s.inc.resize(ni, 0);
    s.inc_j.resize(ni, 0);
    s.inc_n.resize(ni, [0.0; 3]);
    for (c, p) in s.pairs.iter().enumerate() {
        let (i, j) = (p.i as usize, p.j as usize);
        let (a, b) = (s.fill[i] as usize, s.fill[j] as usize);
        s.inc[a] = 2 * c as u32;
        s.inc_j[a] = p.j;
        s.inc_n[a] = p.n;
        s.inc[b] = 2 * c as u32 + 1;
        s.inc_j[b] = p.i;
        s.inc_n[b] = p.n;
        s.fill[i] += 1;
        s.fill[j] += 1;
    }
}

/// `q_i = x_i + k Σ_{c ∋ i} (n_c·(x_i − x_other)) n_c`: the CG product `A x`, grain by
/// grain. Bit for bit [`pair_pass`] (g = 0) then [`gather`] (sign +1): the j side's
/// `n·(x_j − x_i)` is exactly `−n·(x_i − x_j)`, and each grain sums in contact order.
fn apply(
    inc_start: &[u32],
    inc_j: &[u32],
    inc_n: &[[f64; 3]],
    x: &[[f64; 3]],
    k: f64,
    q: &mut [[f64; 3]],
) {
    par::chunks_mut(q).enumerate().for_each(|(c, qch)| {
        par::mark_worker();
        for (kk, out) in qch.iter_mut().enumerate() {
            let i = c * CHUNK + kk;
            let xi = x[i];
            let mut a = [0.0; 3];
            let (lo, hi) = (inc_start[i] as usize, inc_start[i + 1] as usize);
            for (&j, n) in inc_j[lo..hi].iter().zip(&inc_n[lo..hi]) {
                let xj = &x[j as usize];
                let dn = n[0] * (xi[0] - xj[0]) + n[1] * (xi[1] - xj[1]) + n[2] * (xi[2] - xj[2]);
                let v = k * dn;
                a[0] += v * n[0];
                a[1] += v * n[1];
                a[2] += v * n[2];
            }
            *out = [xi[0] + a[0], xi[1] + a[1], xi[2] + a[2]];
        }
    });
}

/// Per contact `sc_c = k n_c·(x_i − x_j) + g n_c,x y_ij`.
fn pair_pass(pairs: &[Pair], x: &[[f64; 3]], k: f64, g: f64, sc: &mut [f64]) {
    pairs
        .par_chunks(CHUNK)
        .zip(sc.par_chunks_mut(CHUNK))
        .with_min_len(CONTACT_MIN_CHUNKS)
        .for_each(|(pc, scc)| {
            par::mark_worker();
            for (p, o) in pc.iter().zip(scc.iter_mut()) {
                let (a, b) = (&x[p.i as usize], &x[p.j as usize]);
                let dn = p.n[0] * (a[0] - b[0]) + p.n[1] * (a[1] - b[1]) + p.n[2] * (a[2] - b[2]);
                *o = k * dn + g * p.n[0] * p.rij[1];
            }
        });
}

/// `Σ_{c ∋ i} ± sc_c n_c` (+ for the pair's i, − for its j), in contact order.
#[inline]
fn incident(inc_start: &[u32], inc: &[u32], pairs: &[Pair], sc: &[f64], i: usize) -> [f64; 3] {
    let mut a = [0.0; 3];
    for &e in &inc[inc_start[i] as usize..inc_start[i + 1] as usize] {
        let p = &pairs[(e >> 1) as usize];
        let v = if e & 1 == 0 {
            sc[(e >> 1) as usize]
        } else {
            -sc[(e >> 1) as usize]
        };
        a[0] += v * p.n[0];
        a[1] += v * p.n[1];
        a[2] += v * p.n[2];
    }
    a
}

/// `y_i = base(i) + sign Σ_{c ∋ i} ± sc_c n_c`.
fn gather(
    inc_start: &[u32],
    inc: &[u32],
    pairs: &[Pair],
    sc: &[f64],
    sign: f64,
    y: &mut [[f64; 3]],
    base: impl Fn(usize) -> [f64; 3] + Sync,
) {
    par::chunks_mut(y).enumerate().for_each(|(c, ych)| {
        par::mark_worker();
        for (k, out) in ych.iter_mut().enumerate() {
            let i = c * CHUNK + k;
            let a = incident(inc_start, inc, pairs, sc, i);
            let b = base(i);
            *out = [b[0] + sign * a[0], b[1] + sign * a[1], b[2] + sign * a[2]];
        }
    });
}

/// `Σ a·b` over grains, chunk partials added in chunk order.
fn dot(a: &[[f64; 3]], b: &[[f64; 3]], parts: &mut Vec<f64>) -> f64 {
    parts.resize(a.len().div_ceil(CHUNK), 0.0);
    par::chunks(a)
        .zip(b.par_chunks(CHUNK))
        .zip(parts.par_iter_mut())
        .for_each(|((ac, bc), o)| {
            *o = ac
                .iter()
                .zip(bc)
                .map(|(x, y)| x[0] * y[0] + x[1] * y[1] + x[2] * y[2])
                .sum();
        });
    parts.iter().sum()
}

/// `Σ a·b` and `Σ a·c` over grains in one sweep, chunk partials added in chunk order.
fn dot2(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    c: &[[f64; 3]],
    p1: &mut Vec<f64>,
    p2: &mut Vec<f64>,
) -> (f64, f64) {
    let nch = a.len().div_ceil(CHUNK);
    p1.resize(nch, 0.0);
    p2.resize(nch, 0.0);
    par::chunks(a)
        .zip(b.par_chunks(CHUNK))
        .zip(c.par_chunks(CHUNK))
        .zip(p1.par_iter_mut().zip(p2.par_iter_mut()))
        .for_each(|(((ac, bc), cc), (o1, o2))| {
            let (mut s1, mut s2) = (0.0, 0.0);
            for ((x, y), w) in ac.iter().zip(bc).zip(cc) {
                s1 += x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
                s2 += x[0] * w[0] + x[1] * w[1] + x[2] * w[2];
            }
            *o1 = s1;
            *o2 = s2;
        });
    (p1.iter().sum(), p2.iter().sum())
}

/// The inverse of each grain's diagonal block `I + k Σ_{c ∋ i} n_c n_cᵀ` (symmetric,
/// eigenvalues ≥ 1, so the adjugate formula is well conditioned).
fn block_inverses(inc_start: &[u32], inc_n: &[[f64; 3]], k: f64, dinv: &mut [[f64; 6]]) {
    par::chunks_mut(dinv).enumerate().for_each(|(c, ch)| {
        for (kk, out) in ch.iter_mut().enumerate() {
            let i = c * CHUNK + kk;
            let mut a = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
            for n in &inc_n[inc_start[i] as usize..inc_start[i + 1] as usize] {
                a[0] += k * n[0] * n[0];
                a[1] += k * n[1] * n[1];
                a[2] += k * n[2] * n[2];
                a[3] += k * n[0] * n[1];
                a[4] += k * n[0] * n[2];
                a[5] += k * n[1] * n[2];
            }
            let [xx, yy, zz, xy, xz, yz] = a;
            let c00 = yy * zz - yz * yz;
            let c01 = xz * yz - xy * zz;
            let c02 = xy * yz - xz * yy;
            let det = xx * c00 + xy * c01 + xz * c02;
            let inv = 1.0 / det;
            *out = [
                c00 * inv,
                (xx * zz - xz * xz) * inv,
                (xx * yy - xy * xy) * inv,
                c01 * inv,
                c02 * inv,
                (xy * xz - xx * yz) * inv,
            ];
        }
    });
}

/// `z = M⁻¹ r` for the block-Jacobi preconditioner.
fn precondition(dinv: &[[f64; 6]], r: &[[f64; 3]], z: &mut [[f64; 3]]) {
    par::chunks_mut(z)
        .zip(r.par_chunks(CHUNK))
        .zip(dinv.par_chunks(CHUNK))
        .for_each(|((zc, rc), dc)| {
            for ((z, r), m) in zc.iter_mut().zip(rc).zip(dc) {
                *z = [
                    m[0] * r[0] + m[3] * r[1] + m[4] * r[2],
                    m[3] * r[0] + m[1] * r[1] + m[5] * r[2],
                    m[4] * r[0] + m[5] * r[1] + m[2] * r[2],
                ];
            }
        });
}

/// Block-Jacobi preconditioned conjugate gradients for
/// `(I + k Σ_c (e_i − e_j)(e_i − e_j)ᵀ ⊗ n nᵀ) u = s.b`, `u` holding the start vector;
/// stops when `|r| ≤ CG_TOL |b|`. Returns (iterations, |r|/|b|).
fn cg(s: &mut Scratch, u: &mut [[f64; 3]], k: f64) -> (usize, f64) {
    let Scratch {
        pairs,
        inc_start,
        inc_j,
        inc_n,
        b,
        r,
        d,
        q,
        z,
        dinv,
        dots,
        dots2,
        ..
    } = s;
    let bb = dot(b, b, dots);
    if bb == 0.0 || pairs.is_empty() {
        // A = I (or b = 0): the solution is b, whatever the start vector.
        u.copy_from_slice(b);
        return (0, 0.0);
    }
    let tol2 = CG_TOL * CG_TOL * bb;
    // r = b − A u.
    apply(inc_start, inc_j, inc_n, u, k, q);
    for ((ri, bi), qi) in r.iter_mut().zip(b.iter()).zip(q.iter()) {
        *ri = [bi[0] - qi[0], bi[1] - qi[1], bi[2] - qi[2]];
    }
    let mut rr = dot(r, r, dots);
    if rr <= tol2 {
        return (0, (rr / bb).sqrt());
    }
    dinv.resize(u.len(), [0.0; 6]);
    z.resize(u.len(), [0.0; 3]);
    block_inverses(inc_start, inc_n, k, dinv);
    precondition(dinv, r, z);
    d.copy_from_slice(z);
    let mut rz = dot(r, z, dots);
    let mut it = 0;
    while rr > tol2 && it < CG_MAX_ITER {
        apply(inc_start, inc_j, inc_n, d, k, q);
        let dq = dot(d, q, dots);
        let alpha = rz / dq;
        for ((ui, di), (ri, qi)) in u.iter_mut().zip(d.iter()).zip(r.iter_mut().zip(q.iter())) {
            for c in 0..3 {
                ui[c] += alpha * di[c];
                ri[c] -= alpha * qi[c];
            }
        }
        precondition(dinv, r, z);
        let (rr_new, rz_new) = dot2(r, r, z, dots, dots2);
        let beta = rz_new / rz;
        rr = rr_new;
        rz = rz_new;
        for (di, zi) in d.iter_mut().zip(z.iter()) {
            for c in 0..3 {
                di[c] = zi[c] + beta * di[c];
            }
        }
        it += 1;
    }
    (it, (rr / bb).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::md::contact::Normal;
    use crate::md::forces::{touching_pairs, ForceField};

    /// A random dense packing (overlapping, so that most listed pairs touch) and its
    /// contacts gathered into the scratch.
    fn contacts() -> (Engine, Scratch) {
        let sys = crate::prep::random_system(400, 0.70, &[0.7, 0.8, 0.9, 1.0], 7);
        let mut eng = Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, 1.0), 0.2);
        eng.refresh_neighbors().unwrap();
        let mut s = Scratch::default();
        gather_contacts(&eng, &mut s);
        (eng, s)
    }

    fn vector(n: usize, seed: u64) -> Vec<[f64; 3]> {
        use rand::{Rng, SeedableRng};
        let mut r = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                [
                    r.gen_range(-1.0..1.0),
                    r.gen_range(-1.0..1.0),
                    r.gen_range(-1.0..1.0),
                ]
            })
            .collect()
    }

    /// The contacts are every touching pair (against a brute-force minimum-image search and,
    /// bit for bit, against `touching_pairs`), and the incidence lists each contact once under both of its grains, with the other
    /// grain and the contact's normal.
    #[test]
    fn contacts_are_the_touching_pairs_and_incidence_is_complete() {
        let (eng, s) = contacts();
        let sys = &eng.sys;
        let mut brute = Vec::new();
        for i in 0..sys.n() {
            for j in i + 1..sys.n() {
                let (r, _) = sys.space.min_image(sys.pos[i], sys.pos[j]);
                let rsq = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                if crate::md::forces::touching(rsq, 0.5 * (sys.diam[i] + sys.diam[j])) {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        let mut got: Vec<_> = s.pairs.iter().map(|p| (p.i, p.j)).collect();
        got.sort_unstable();
        assert!(
            brute.len() > 400,
            "a dense packing ({} contacts)",
            brute.len()
        );
        assert_eq!(got, brute);
        for (c, p) in s.pairs.iter().enumerate() {
            for (a, other, side) in [(p.i, p.j, 0), (p.j, p.i, 1)] {
                let r = s.inc_start[a as usize] as usize..s.inc_start[a as usize + 1] as usize;
                let k = r
                    .clone()
                    .find(|&k| s.inc[k] == 2 * c as u32 + side)
                    .expect("contact listed under its grain");
                assert_eq!(s.inc_j[k], other);
                assert_eq!(s.inc_n[k].map(f64::to_bits), p.n.map(f64::to_bits));
            }
        }
        assert_eq!(s.inc.len(), 2 * s.pairs.len());
        // The raw-row loop is `touching_pairs` bit for bit (pairs, r_ij).
        let t: Vec<_> = touching_pairs(sys, &eng.nl).collect();
        assert_eq!(t.len(), s.pairs.len());
        for (a, b) in t.iter().zip(&s.pairs) {
            assert_eq!((a.i as u32, a.j as u32), (b.i, b.j));
            assert_eq!(a.rij.map(f64::to_bits), b.rij.map(f64::to_bits));
        }
    }

    /// The grain-centred product equals the contact pass + gather it replaced, bit for bit.
    #[test]
    fn grain_centred_product_is_pair_pass_then_gather() {
        let (eng, mut s) = contacts();
        let n = eng.sys.n();
        let x = vector(n, 3);
        let k = 0.1;
        let mut q1 = vec![[0.0; 3]; n];
        apply(&s.inc_start, &s.inc_j, &s.inc_n, &x, k, &mut q1);
        s.sc.resize(s.pairs.len(), 0.0);
        pair_pass(&s.pairs, &x, k, 0.0, &mut s.sc);
        let mut q2 = vec![[0.0; 3]; n];
        gather(&s.inc_start, &s.inc, &s.pairs, &s.sc, 1.0, &mut q2, |i| {
            x[i]
        });
        assert!(q1 != x, "the product does something");
        for (a, b) in q1.iter().zip(&q2) {
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
        }
    }

    /// Each block inverse times its block is the identity; PCG from any start vector
    /// reaches the solution of the explicit product (|A u − b| ≤ 1e-13 |b|).
    #[test]
    fn block_jacobi_pcg_solves_from_any_start() {
        let (eng, mut s) = contacts();
        let n = eng.sys.n();
        let k = 0.3;
        let mut dinv = vec![[0.0; 6]; n];
        block_inverses(&s.inc_start, &s.inc_n, k, &mut dinv);
        let mut worst: f64 = 0.0;
        for (i, m) in dinv.iter().enumerate() {
            let mut a = [[0.0; 3]; 3];
            (0..3).for_each(|c| a[c][c] = 1.0);
            for nn in &s.inc_n[s.inc_start[i] as usize..s.inc_start[i + 1] as usize] {
                for r in 0..3 {
                    for c in 0..3 {
                        a[r][c] += k * nn[r] * nn[c];
                    }
                }
            }
            let mi = [[m[0], m[3], m[4]], [m[3], m[1], m[5]], [m[4], m[5], m[2]]];
            for r in 0..3 {
                for c in 0..3 {
                    let v: f64 = (0..3).map(|t| a[r][t] * mi[t][c]).sum();
                    worst = worst.max((v - if r == c { 1.0 } else { 0.0 }).abs());
                }
            }
        }
        println!("block inverses: worst |D D^-1 - I| {worst:e}");
        // Measured: 4.4e-16.
        assert!(worst < 5e-14, "block inverse error {worst:e}");
        let b = vector(n, 5);
        s.b = b.clone();
        s.r.resize(n, [0.0; 3]);
        s.d.resize(n, [0.0; 3]);
        s.q.resize(n, [0.0; 3]);
        for start in [b.clone(), vector(n, 9)] {
            let mut u = start;
            let (its, res) = cg(&mut s, &mut u, k);
            let mut au = vec![[0.0; 3]; n];
            apply(&s.inc_start, &s.inc_j, &s.inc_n, &u, k, &mut au);
            let (mut e2, mut b2) = (0.0, 0.0);
            for (x, y) in au.iter().zip(&b) {
                for c in 0..3 {
                    e2 += (x[c] - y[c]).powi(2);
                    b2 += y[c] * y[c];
                }
            }
            let rel = (e2 / b2).sqrt();
            println!("PCG: {its} iterations, recursive residual {res:e}, true {rel:e}");
            assert!(its > 0 && its < 60, "{its} iterations");
            // Measured: 4.4e-14 and 4.8e-14 (24 and 25 iterations).
            assert!(rel < 5e-12, "true residual {rel:e}");
        }
    }
}
