//! The pair loop of the paper's models (Hooke or Hertz normal force, velocity damping or
//! none, one set of coefficients) four slots at a time with AVX2, bit-identical to the
//! scalar kernel in `super`.
//!
//! **Why the bits agree.** Every lane performs the scalar kernel's IEEE operations on the
//! same operands in the same order (no fused multiply–add: Rust never contracts `a * b + c`,
//! and the intrinsics used here are separate multiplies and adds), and `sqrt` and division
//! are correctly rounded in both. The sums over pairs (virial, energy) are added lane by
//! lane in slot order, exactly the scalar loop's order; a pair that does not touch adds an
//! exact `+0.0`, which leaves any partial sum unchanged since a sum that starts at `+0.0`
//! can never be `−0.0`. The largest overlap is a maximum, which does not depend on order.
//! The one operation written differently is the image velocity: the scalar kernel
//! subtracts it, here it rides in the fourth lane of the separation as `0 − v` and is added;
//! the two can differ only in the sign of a zero relative x velocity, which cannot change
//! the normal force `f_el − c v_n` of a touching pair (`f_el > 0`). `tests/simd.rs` checks
//! forces, sums and whole trajectories bit for bit against the scalar path.
//!
//! **Layout.** The slots of a chunk of rows are contiguous (`neighbor` module docs), so the
//! chunk is one stream of pairs cut into groups of four whatever row they belong to; the
//! grain whose row holds each slot and the pair's contact distance are written into
//! scratch arrays once per neighbour build ([`label_rows`], [`contact_distances`]), not
//! once per step: they depend on the list alone. Positions and
//! momenta are packed as `[x, y, z, 0]` so that one 256-bit load brings a grain and a 4 × 4
//! transpose turns four pairs into coordinate vectors.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

use super::PairSums;
use crate::md::neighbor::slot_parts;

/// Read-only inputs of one chunk.
pub(super) struct ChunkIn<'a> {
    /// Slots of the chunk in use (the sum of its rows' pair counts).
    pub total: usize,
    /// The chunk's slots, `(j << 5) | image code`.
    pub slots: &'a [u32],
    /// Per slot of the chunk: `4 i` for its row's grain `i` (the offset of `i` in
    /// `pos4`, `mom4`; [`label_rows`]) and the pair's contact distance `0.5 (d_i + d_j)`
    /// ([`contact_distances`]), both per build.
    pub owner: &'a [u32],
    pub dij: &'a [f64],
    pub pos4: &'a [[f64; 4]],
    pub mom4: &'a [[f64; 4]],
    /// Per image code: shift (x, y, z) and the image's extra x velocity.
    pub img: &'a [[f64; 4]; 32],
    pub k: f64,
    /// Damping prefactor (η × scale for velocity damping, 0 for none).
    pub c: f64,
    pub inv_m: f64,
    pub srate: f64,
}

/// Whether this CPU runs the AVX2 path (checked once by std, then a cached load).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

/// Label each slot of one chunk (grains from `first`) with `4 i`, `i` the grain whose row
/// holds it; returns the chunk's slot count. Once per build.
pub(super) fn label_rows(
    first: usize,
    counts: &[u32],
    starts: &[u32],
    slot0: usize,
    owner: &mut [u32],
) -> usize {
    let mut total = 0usize;
    for (kk, (&m, &b)) in counts.iter().zip(starts).enumerate() {
        let (b, m) = (b as usize - slot0, m as usize);
        debug_assert_eq!(b, total, "rows of a chunk are contiguous");
        owner[b..b + m].fill(4 * (first + kk) as u32);
        total = b + m;
    }
    total
}

/// Each slot's contact distance `0.5 (d_i + d_j)`, the scalar kernel's expression, so the
/// AVX2 loop reads one vector where it gathered eight diameters. Once per build.
pub(super) fn contact_distances(
    total: usize,
    slots: &[u32],
    owner: &[u32],
    diam: &[f64],
    dij: &mut [f64],
) {
    for q in 0..total {
        let (j, _) = slot_parts(slots[q]);
        dij[q] = 0.5 * (diam[owner[q] as usize / 4] + diam[j]);
    }
}

/// Four rows `[x, y, z, w]` into four columns.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn transpose(
    r0: __m256d,
    r1: __m256d,
    r2: __m256d,
    r3: __m256d,
) -> (__m256d, __m256d, __m256d, __m256d) {
    let t0 = _mm256_unpacklo_pd(r0, r1);
    let t1 = _mm256_unpackhi_pd(r0, r1);
    let t2 = _mm256_unpacklo_pd(r2, r3);
    let t3 = _mm256_unpackhi_pd(r2, r3);
    (
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    )
}

#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lanes(v: __m256d) -> [f64; 4] {
    let mut a = [0.0; 4];
    _mm256_storeu_pd(a.as_mut_ptr(), v);
    a
}

/// Per lane of a group of `L` slots from `s`, of which the first `live` are in use (lanes
/// past it repeat slot `s`): the row grain's and the neighbour's offsets in `pos4`,
/// `mom4` (in doubles) and the image code. Shared by this loop and `avx512`'s.
///
/// # Safety
/// `s + live` ≤ the chunk's slot count, `live ≥ 1`.
#[inline(always)]
pub(super) unsafe fn decode<const L: usize>(
    a: &ChunkIn<'_>,
    s: usize,
    live: usize,
) -> ([usize; L], [usize; L], [usize; L]) {
    let mut ii = [0usize; L];
    let mut jj = [0usize; L];
    let mut cc = [0usize; L];
    for l in 0..L {
        let q = if l < live { s + l } else { s };
        let (j, c) = slot_parts(*a.slots.get_unchecked(q));
        (ii[l], jj[l], cc[l]) = (*a.owner.get_unchecked(q) as usize, 4 * j, c);
    }
    (ii, jj, cc)
}

/// One pair's separation row `[x_i − x_j − shift, …, −v_img]` from [`decode`]'s offsets.
///
/// # Safety
/// AVX2; offsets valid for `pos4` and the image table.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn sep_row(a: &ChunkIn<'_>, i: usize, j: usize, c: usize) -> __m256d {
    let pos = a.pos4.as_ptr() as *const f64;
    let pi = _mm256_loadu_pd(pos.add(i));
    let pj = _mm256_loadu_pd(pos.add(j));
    let sh = _mm256_loadu_pd((a.img.as_ptr() as *const f64).add(4 * c));
    _mm256_sub_pd(_mm256_sub_pd(pi, pj), sh)
}

/// One pair's momentum difference row `[p_i − p_j, 0]` from [`decode`]'s offsets.
///
/// # Safety
/// AVX2; offsets valid for `mom4`.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn rel_row(a: &ChunkIn<'_>, i: usize, j: usize) -> __m256d {
    let mom = a.mom4.as_ptr() as *const f64;
    _mm256_sub_pd(_mm256_loadu_pd(mom.add(i)), _mm256_loadu_pd(mom.add(j)))
}

/// The running sums of one chunk. Each is added to in slot order (module docs).
struct Acc {
    /// `[W_xx, W_yy, W_zz, W_xy]`.
    w: __m256d,
    wxz: f64,
    wyz: f64,
    energy: f64,
    /// Per lane: minus the number of touching pairs (a true mask lane is −1 as an integer).
    neg_contacts: __m256i,
    maxo: __m256d,
}

/// One group of four slots from `s`, of which the first `live` are in use (`ALL4`: 4, as in
/// every group but a chunk's last, which lets the compiler drop the lane tests).
///
/// `SUMS`: form the virial and the elastic energy (a minimiser reads neither); `FULL` (which
/// implies `SUMS`): also `W_xz`, `W_yz` and the touching flags. `DAMP`: the prefactor `c`
/// is not zero. Without it the momenta are not read and the force is `f_el` itself, which
/// has the bits of `f_el − 0 · v_n` for any finite `v_n`: `0 · v_n` is a zero and
/// `f_el − (±0) = f_el` for `f_el > 0`, and `+0` for `f_el = +0`.
///
/// # Safety
/// As [`chunk`]; `s + live` ≤ the chunk's slot count, and with `live` < 4 the lanes past it
/// repeat slot `s`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn group<
    const HERTZ: bool,
    const SUMS: bool,
    const FULL: bool,
    const DAMP: bool,
    const ALL4: bool,
>(
    a: &ChunkIn<'_>,
    s: usize,
    live: usize,
    pf: &mut [[f64; 3]],
    tf: &mut [bool],
    acc: &mut Acc,
) {
    let live = if ALL4 { 4 } else { live };
    let one = _mm256_set1_pd(1.0);
    let k = _mm256_set1_pd(a.k);
    let c = _mm256_set1_pd(a.c);
    let inv_m = _mm256_set1_pd(a.inv_m);
    let srate = _mm256_set1_pd(a.srate);
    let ecoef = _mm256_set1_pd(if HERTZ { 0.4 } else { 0.5 });
    let zero = _mm256_setzero_pd();
    let q = |l: usize| if l < live { s + l } else { s };
    let (ii, jj, cc) = decode::<4>(a, s, live);
    let sep = |l: usize| sep_row(a, ii[l], jj[l], cc[l]);
    let rel = |l: usize| rel_row(a, ii[l], jj[l]);
    let (dx, dy, dz, neg_vimg) = transpose(sep(0), sep(1), sep(2), sep(3));
    // `0.5 (d_i + d_j)` per slot; lanes past `live` take slot `s`'s, as they take its pair.
    let dij = if ALL4 {
        _mm256_loadu_pd(a.dij.as_ptr().add(s))
    } else {
        let d = |l: usize| *a.dij.get_unchecked(q(l));
        _mm256_set_pd(d(3), d(2), d(1), d(0))
    };

    let rsq = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
        _mm256_mul_pd(dz, dz),
    );
    let touch = _mm256_cmp_pd::<_CMP_LT_OQ>(rsq, _mm256_mul_pd(dij, dij));
    let mask = if ALL4 {
        touch
    } else {
        let valid = _mm256_castsi256_pd(_mm256_cmpgt_epi64(
            _mm256_set1_epi64x(live as i64),
            _mm256_set_epi64x(3, 2, 1, 0),
        ));
        _mm256_and_pd(touch, valid)
    };

    let r = _mm256_sqrt_pd(rsq);
    let rinv = _mm256_div_pd(one, r);
    let nx = _mm256_mul_pd(dx, rinv);
    let ny = _mm256_mul_pd(dy, rinv);
    let nz = _mm256_mul_pd(dz, rinv);
    let overlap = _mm256_sub_pd(dij, r);
    let kd = _mm256_mul_pd(k, overlap);
    let (f_el, e_el) = if HERTZ {
        let sq = _mm256_sqrt_pd(overlap);
        (
            _mm256_mul_pd(kd, sq),
            _mm256_mul_pd(
                _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(ecoef, k), overlap), overlap),
                sq,
            ),
        )
    } else {
        (
            kd,
            _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(ecoef, k), overlap), overlap),
        )
    };
    let fmag = if DAMP {
        let (ux, uy, uz, _) = transpose(rel(0), rel(1), rel(2), rel(3));
        let vx = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(ux, inv_m), _mm256_mul_pd(srate, dy)),
            neg_vimg,
        );
        let vy = _mm256_mul_pd(uy, inv_m);
        let vz = _mm256_mul_pd(uz, inv_m);
        let vn = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(vx, nx), _mm256_mul_pd(vy, ny)),
            _mm256_mul_pd(vz, nz),
        );
        _mm256_sub_pd(f_el, _mm256_mul_pd(c, vn))
    } else {
        f_el
    };
    let fx = _mm256_and_pd(mask, _mm256_mul_pd(fmag, nx));
    let fy = _mm256_and_pd(mask, _mm256_mul_pd(fmag, ny));
    let fz = _mm256_and_pd(mask, _mm256_mul_pd(fmag, nz));

    let bits = _mm256_movemask_pd(mask) as u32;
    let (r0, r1, r2, r3) = transpose(fx, fy, fz, zero);
    for (l, row) in [r0, r1, r2, r3].into_iter().enumerate().take(live) {
        let p = pf.as_mut_ptr().add(s + l) as *mut f64;
        _mm_storeu_pd(p, _mm256_castpd256_pd128(row));
        _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(row));
        if FULL {
            *tf.get_unchecked_mut(s + l) = bits >> l & 1 == 1;
        }
    }

    acc.neg_contacts = _mm256_add_epi64(acc.neg_contacts, _mm256_castpd_si256(mask));
    acc.maxo = _mm256_max_pd(acc.maxo, _mm256_and_pd(mask, overlap));
    if !SUMS {
        return;
    }
    // Per lane, `[W_xx, W_yy, W_zz, W_xy]` of its pair as one row: each component is then
    // added in slot order, as in the scalar loop, four sums per vector add.
    let (w0, w1, w2, w3) = transpose(
        _mm256_and_pd(mask, _mm256_mul_pd(dx, fx)),
        _mm256_and_pd(mask, _mm256_mul_pd(dy, fy)),
        _mm256_and_pd(mask, _mm256_mul_pd(dz, fz)),
        _mm256_and_pd(mask, _mm256_mul_pd(dx, fy)),
    );
    acc.w = _mm256_add_pd(_mm256_add_pd(acc.w, w0), w1);
    acc.w = _mm256_add_pd(_mm256_add_pd(acc.w, w2), w3);
    let te = lanes(_mm256_and_pd(mask, e_el));
    for e in te {
        acc.energy += e;
    }
    if FULL {
        let txz = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dx, fz)));
        let tyz = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dy, fz)));
        for l in 0..4 {
            acc.wxz += txz[l];
            acc.wyz += tyz[l];
        }
    }
}

/// One chunk's pair forces into `pf` (chunk-relative slots), touching flags into `tf`
/// when `FULL`, and its partial sums (virial and energy zero without `SUMS`; [`group`]).
///
/// # Safety
/// The CPU must support AVX2 ([`available`]); slot ids and image codes must be valid for
/// `pos4`, `mom4` (as the neighbour list guarantees), and `owner`, `dij` must hold this
/// list's labels and distances for the chunk's `total` slots.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn chunk<
    const HERTZ: bool,
    const SUMS: bool,
    const FULL: bool,
    const DAMP: bool,
>(
    a: &ChunkIn<'_>,
    pf: &mut [[f64; 3]],
    tf: &mut [bool],
) -> PairSums {
    let mut acc = Acc {
        w: _mm256_setzero_pd(),
        wxz: if FULL { 0.0 } else { f64::NAN },
        wyz: if FULL { 0.0 } else { f64::NAN },
        energy: 0.0,
        neg_contacts: _mm256_setzero_si256(),
        maxo: _mm256_setzero_pd(),
    };
    let total = a.total;
    debug_assert!(total <= a.slots.len() && total <= a.owner.len() && total <= a.dij.len());
    let mut s = 0usize;
    while s + 4 <= total {
        group::<HERTZ, SUMS, FULL, DAMP, true>(a, s, 4, pf, tf, &mut acc);
        s += 4;
    }
    if s < total {
        group::<HERTZ, SUMS, FULL, DAMP, false>(a, s, total - s, pf, tf, &mut acc);
    }
    let mo = lanes(acc.maxo);
    let w = lanes(acc.w);
    let mut nc = [0i64; 4];
    _mm256_storeu_si256(nc.as_mut_ptr() as *mut __m256i, acc.neg_contacts);
    PairSums {
        virial: [w[0], w[1], w[2], w[3], acc.wxz, acc.wyz],
        energy: acc.energy,
        contacts: (-(nc[0] + nc[1] + nc[2] + nc[3])) as u64,
        max_overlap: mo[0].max(mo[1]).max(mo[2]).max(mo[3]),
    }
}
