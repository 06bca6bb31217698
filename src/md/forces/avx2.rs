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
//! owner of each slot (its row) is written into a scratch array first. Positions and
//! momenta are packed as `[x, y, z, 0]` so that one 256-bit load brings a grain and a 4 × 4
//! transpose turns four pairs into coordinate vectors.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

use super::PairSums;
use crate::md::neighbor::slot_parts;

/// Read-only inputs of one chunk.
pub(super) struct ChunkIn<'a> {
    /// First grain of the chunk (`chunk index × CHUNK`).
    pub first: usize,
    /// Pairs per row of the chunk's grains, and each row's first slot (absolute).
    pub counts: &'a [u32],
    pub starts: &'a [u32],
    /// The chunk's first slot (`chunk index × chunk width`).
    pub slot0: usize,
    /// The chunk's slots, `(j << 5) | image code`.
    pub slots: &'a [u32],
    pub pos4: &'a [[f64; 4]],
    pub mom4: &'a [[f64; 4]],
    pub diam: &'a [f64],
    /// Per image code: shift (x, y, z) and the image's extra x velocity.
    pub img: &'a [[f64; 4]; 32],
    pub k: f64,
    /// Damping prefactor (η × scale for velocity damping, 0 for none).
    pub c: f64,
    pub inv_m: f64,
    pub srate: f64,
}

/// Spare bytes per chunk of the owner scratch: rows are labelled eight slots at a time.
pub(super) const OWNER_PAD: usize = 16;

/// Whether this CPU runs the AVX2 path (checked once by std, then a cached load).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2")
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

/// One chunk's pair forces into `pf` (chunk-relative slots), touching flags into `tf`
/// when `FULL`, and its partial sums. `owner` is scratch of at least the chunk's slot
/// count.
///
/// # Safety
/// The CPU must support AVX2 ([`available`]); slot ids and image codes must be valid for
/// `pos4`, `mom4`, `diam` (as the neighbour list guarantees).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn chunk<const HERTZ: bool, const FULL: bool>(
    a: &ChunkIn<'_>,
    pf: &mut [[f64; 3]],
    tf: &mut [bool],
    owner: &mut [u8],
) -> PairSums {
    let mut total = 0usize;
    for (kk, (&m, &b)) in a.counts.iter().zip(a.starts).enumerate() {
        let (b, m) = (b as usize - a.slot0, m as usize);
        debug_assert_eq!(b, total, "rows of a chunk are contiguous");
        // Eight labels per store (a row is ~5 slots: a call to memset per row cost more
        // than the row's labels); the overshoot is relabelled by the next row or unused.
        debug_assert!(b + m + 8 <= owner.len());
        let word = u64::from_ne_bytes([kk as u8; 8]);
        let mut q = b;
        while q < b + m {
            std::ptr::write_unaligned(owner.as_mut_ptr().add(q) as *mut u64, word);
            q += 8;
        }
        total = b + m;
    }
    let (mut wxx, mut wyy, mut wzz, mut wxy, mut wxz, mut wyz) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut energy = 0.0f64;
    let mut contacts = 0u64;
    let mut maxo = _mm256_setzero_pd();
    if !FULL {
        (wxz, wyz) = (f64::NAN, f64::NAN);
    }
    let half = _mm256_set1_pd(0.5);
    let one = _mm256_set1_pd(1.0);
    let k = _mm256_set1_pd(a.k);
    let c = _mm256_set1_pd(a.c);
    let inv_m = _mm256_set1_pd(a.inv_m);
    let srate = _mm256_set1_pd(a.srate);
    let ecoef = _mm256_set1_pd(if HERTZ { 0.4 } else { 0.5 });
    let zero = _mm256_setzero_pd();
    let pos = a.pos4.as_ptr() as *const f64;
    let mom = a.mom4.as_ptr() as *const f64;
    let img = a.img.as_ptr() as *const f64;

    let mut s = 0usize;
    while s < total {
        let live = (total - s).min(4);
        // Lanes past the end repeat the first slot of the group and are masked out.
        let mut ii = [0usize; 4];
        let mut jj = [0usize; 4];
        let mut cc = [0usize; 4];
        for l in 0..4 {
            let q = if l < live { s + l } else { s };
            let v = *a.slots.get_unchecked(q);
            (jj[l], cc[l]) = slot_parts(v);
            ii[l] = a.first + *owner.get_unchecked(q) as usize;
        }
        let sep = |l: usize| {
            let pi = _mm256_loadu_pd(pos.add(4 * ii[l]));
            let pj = _mm256_loadu_pd(pos.add(4 * jj[l]));
            let sh = _mm256_loadu_pd(img.add(4 * cc[l]));
            _mm256_sub_pd(_mm256_sub_pd(pi, pj), sh)
        };
        let rel = |l: usize| {
            let pi = _mm256_loadu_pd(mom.add(4 * ii[l]));
            let pj = _mm256_loadu_pd(mom.add(4 * jj[l]));
            _mm256_sub_pd(pi, pj)
        };
        let (dx, dy, dz, neg_vimg) = transpose(sep(0), sep(1), sep(2), sep(3));
        let (ux, uy, uz, _) = transpose(rel(0), rel(1), rel(2), rel(3));
        let d = |v: usize| *a.diam.get_unchecked(v);
        let di = _mm256_set_pd(d(ii[3]), d(ii[2]), d(ii[1]), d(ii[0]));
        let dj = _mm256_set_pd(d(jj[3]), d(jj[2]), d(jj[1]), d(jj[0]));

        let rsq = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
            _mm256_mul_pd(dz, dz),
        );
        let dij = _mm256_mul_pd(half, _mm256_add_pd(di, dj));
        let touch = _mm256_cmp_pd::<_CMP_LT_OQ>(rsq, _mm256_mul_pd(dij, dij));
        let valid = _mm256_castsi256_pd(_mm256_cmpgt_epi64(
            _mm256_set1_epi64x(live as i64),
            _mm256_set_epi64x(3, 2, 1, 0),
        ));
        let mask = _mm256_and_pd(touch, valid);
        let bits = _mm256_movemask_pd(mask) as u32;

        let r = _mm256_sqrt_pd(rsq);
        let rinv = _mm256_div_pd(one, r);
        let nx = _mm256_mul_pd(dx, rinv);
        let ny = _mm256_mul_pd(dy, rinv);
        let nz = _mm256_mul_pd(dz, rinv);
        let overlap = _mm256_sub_pd(dij, r);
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
        let fmag = _mm256_sub_pd(f_el, _mm256_mul_pd(c, vn));
        let fx = _mm256_and_pd(mask, _mm256_mul_pd(fmag, nx));
        let fy = _mm256_and_pd(mask, _mm256_mul_pd(fmag, ny));
        let fz = _mm256_and_pd(mask, _mm256_mul_pd(fmag, nz));

        let (r0, r1, r2, r3) = transpose(fx, fy, fz, zero);
        for (l, row) in [r0, r1, r2, r3].into_iter().enumerate().take(live) {
            let p = pf.as_mut_ptr().add(s + l) as *mut f64;
            _mm_storeu_pd(p, _mm256_castpd256_pd128(row));
            _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(row));
            if FULL {
                *tf.get_unchecked_mut(s + l) = bits >> l & 1 == 1;
            }
        }

        let txx = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dx, fx)));
        let tyy = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dy, fy)));
        let tzz = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dz, fz)));
        let txy = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dx, fy)));
        let te = lanes(_mm256_and_pd(mask, e_el));
        for l in 0..4 {
            wxx += txx[l];
            wyy += tyy[l];
            wzz += tzz[l];
            wxy += txy[l];
            energy += te[l];
        }
        if FULL {
            let txz = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dx, fz)));
            let tyz = lanes(_mm256_and_pd(mask, _mm256_mul_pd(dy, fz)));
            for l in 0..4 {
                wxz += txz[l];
                wyz += tyz[l];
            }
        }
        contacts += bits.count_ones() as u64;
        maxo = _mm256_max_pd(maxo, _mm256_and_pd(mask, overlap));
        s += 4;
    }
    let mo = lanes(maxo);
    PairSums {
        virial: [wxx, wyy, wzz, wxy, wxz, wyz],
        energy,
        contacts,
        max_overlap: mo[0].max(mo[1]).max(mo[2]).max(mo[3]),
    }
}

/// Pass 2 for one chunk of grains starting at `first` (`super::gather`): per grain, minus
/// the column slots, then plus the row slots, in order, on `[x, y, z, ·]` vectors.
///
/// # Safety
/// AVX2 ([`available`]); `pair_f` has one spare slot after the last one any index names.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn gather(
    first: usize,
    out: &mut [[f64; 3]],
    col_start: &[u32],
    col_slot: &[u32],
    row_start: &[u32],
    counts: &[u32],
    pair_f: &[[f64; 3]],
) {
    let p = pair_f.as_ptr() as *const f64;
    for (kk, f) in out.iter_mut().enumerate() {
        let i = first + kk;
        let mut s = _mm256_setzero_pd();
        let (c0, c1) = (col_start[i] as usize, col_start[i + 1] as usize);
        for &slot in col_slot.get_unchecked(c0..c1) {
            s = _mm256_sub_pd(s, _mm256_loadu_pd(p.add(3 * slot as usize)));
        }
        let b = row_start[i] as usize;
        for q in b..b + counts[i] as usize {
            s = _mm256_add_pd(s, _mm256_loadu_pd(p.add(3 * q)));
        }
        let v = lanes(s);
        *f = [v[0], v[1], v[2]];
    }
}
