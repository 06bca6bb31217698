//! The pair loop of `avx2`, eight slots at a time with AVX-512 (F and VL), for CPUs that
//! have it (Intel since Skylake-SP, AMD since Zen 4); bit-identical to the scalar kernel and
//! to the AVX2 loop for the same reasons (`avx2` module docs): each lane performs the
//! scalar kernel's IEEE operations in the same order with no fused multiply–add, `sqrt`
//! and division are correctly rounded, and every sum over pairs is added lane by lane in
//! slot order. Masked-off lanes hold `+0.0` (zero-masking moves), as the AVX2 loop's `and`
//! gives. `tests/simd.rs` compares this loop, the AVX2 loop and the scalar one bit for bit.
//!
//! **Layout.** As the AVX2 loop: one stream of slots per chunk, cut into groups of eight
//! whatever row they belong to, with the per-build `owner` and `dij` arrays. Each lane's
//! separation is formed on a 256-bit `[x, y, z, −v_img]` row, as there; two rows share a
//! 512-bit register and one 8 × 4 transpose (four unpacks, four 128-bit block shuffles)
//! makes coordinate vectors of eight pairs. The forces go back to the three-double slots
//! with six two-source permutes and three stores.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

use super::avx2::{decode, rel_row, sep_row, ChunkIn};
use super::PairSums;

/// Whether this CPU runs the AVX-512 loop (F and VL; checked once by std, then cached).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vl")
}

/// Two 256-bit rows into one register, `a` low.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn pair_rows(a: __m256d, b: __m256d) -> __m512d {
    _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(a), b)
}

/// Eight rows `[x, y, z, w]`, passed as `[R0|R2]`, `[R1|R3]`, `[R4|R6]`, `[R5|R7]`, into
/// four columns of eight in lane order 0 … 7.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn transpose(
    a: __m512d,
    b: __m512d,
    c: __m512d,
    d: __m512d,
) -> (__m512d, __m512d, __m512d, __m512d) {
    // Per 128-bit block: t0 = [x0 x1 | z0 z1 | x2 x3 | z2 z3], t1 the same for y, w.
    let t0 = _mm512_unpacklo_pd(a, b);
    let t1 = _mm512_unpackhi_pd(a, b);
    let t2 = _mm512_unpacklo_pd(c, d);
    let t3 = _mm512_unpackhi_pd(c, d);
    (
        _mm512_shuffle_f64x2::<0x88>(t0, t2),
        _mm512_shuffle_f64x2::<0x88>(t1, t3),
        _mm512_shuffle_f64x2::<0xDD>(t0, t2),
        _mm512_shuffle_f64x2::<0xDD>(t1, t3),
    )
}

/// The inverse of [`transpose`]: four columns into the rows `[R0|R2]`, `[R1|R3]`,
/// `[R4|R6]`, `[R5|R7]`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn untranspose(
    x: __m512d,
    y: __m512d,
    z: __m512d,
    w: __m512d,
) -> (__m512d, __m512d, __m512d, __m512d) {
    let lo = _mm512_set_epi64(11, 10, 3, 2, 9, 8, 1, 0);
    let hi = _mm512_set_epi64(15, 14, 7, 6, 13, 12, 5, 4);
    let t0 = _mm512_permutex2var_pd(x, lo, z);
    let t1 = _mm512_permutex2var_pd(y, lo, w);
    let t2 = _mm512_permutex2var_pd(x, hi, z);
    let t3 = _mm512_permutex2var_pd(y, hi, w);
    (
        _mm512_unpacklo_pd(t0, t1),
        _mm512_unpackhi_pd(t0, t1),
        _mm512_unpacklo_pd(t2, t3),
        _mm512_unpackhi_pd(t2, t3),
    )
}

/// The eight 256-bit rows of [`untranspose`]'s output, in lane order.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn rows((a, b, c, d): (__m512d, __m512d, __m512d, __m512d)) -> [__m256d; 8] {
    let lo = |v| _mm512_castpd512_pd256(v);
    let hi = |v| _mm512_extractf64x4_pd::<1>(v);
    [lo(a), lo(b), hi(a), hi(b), lo(c), lo(d), hi(c), hi(d)]
}

/// Columns of eight x, y, z into the 24 doubles of eight `[x, y, z]` in lane order:
/// `[x0 y0 z0 x1 y1 z1 x2 y2]`, `[z2 x3 y3 z3 x4 y4 z4 x5]`, `[y5 z5 x6 y6 z6 x7 y7 z7]`.
/// Each is two two-source permutes (indices 0–7 pick from the first source, 8–15 from the
/// second; `_mm512_set_epi64` lists lanes from 7 down to 0): x and y first, then z into
/// the places left.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn interleave(x: __m512d, y: __m512d, z: __m512d) -> (__m512d, __m512d, __m512d) {
    let xy0 = _mm512_permutex2var_pd(x, _mm512_set_epi64(10, 2, 0, 9, 1, 0, 8, 0), y);
    let xy1 = _mm512_permutex2var_pd(x, _mm512_set_epi64(5, 0, 12, 4, 0, 11, 3, 0), y);
    let xy2 = _mm512_permutex2var_pd(x, _mm512_set_epi64(0, 15, 7, 0, 14, 6, 0, 13), y);
    (
        _mm512_permutex2var_pd(xy0, _mm512_set_epi64(7, 6, 9, 4, 3, 8, 1, 0), z),
        _mm512_permutex2var_pd(xy1, _mm512_set_epi64(7, 12, 5, 4, 11, 2, 1, 10), z),
        _mm512_permutex2var_pd(xy2, _mm512_set_epi64(15, 6, 5, 14, 3, 2, 13, 0), z),
    )
}

#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn lanes(v: __m512d) -> [f64; 8] {
    let mut a = [0.0; 8];
    _mm512_storeu_pd(a.as_mut_ptr(), v);
    a
}

/// The running sums of one chunk, each added to in slot order (`avx2` module docs).
struct Acc {
    /// `[W_xx, W_yy, W_zz, W_xy]`.
    w: __m256d,
    wxz: f64,
    wyz: f64,
    energy: f64,
    contacts: u64,
    maxo: __m512d,
}

/// One group of eight slots from `s`, of which the first `live` are in use (`ALL8`: 8);
/// `SUMS`, `FULL`, `DAMP` as in the AVX2 loop's `group`.
///
/// # Safety
/// As [`chunk`]; `s + live` ≤ the chunk's slot count, and with `live` < 8 the lanes past it
/// repeat slot `s`.
#[inline]
#[target_feature(enable = "avx512f,avx512vl")]
unsafe fn group<
    const HERTZ: bool,
    const SUMS: bool,
    const FULL: bool,
    const DAMP: bool,
    const ALL8: bool,
>(
    a: &ChunkIn<'_>,
    s: usize,
    live: usize,
    pf: &mut [[f64; 3]],
    tf: &mut [bool],
    acc: &mut Acc,
) {
    let live = if ALL8 { 8 } else { live };
    let one = _mm512_set1_pd(1.0);
    let k = _mm512_set1_pd(a.k);
    let c = _mm512_set1_pd(a.c);
    let inv_m = _mm512_set1_pd(a.inv_m);
    let srate = _mm512_set1_pd(a.srate);
    let ecoef = _mm512_set1_pd(if HERTZ { 0.4 } else { 0.5 });
    let q = |l: usize| if l < live { s + l } else { s };
    let (ii, jj, cc) = decode::<8>(a, s, live);
    let sep = |l: usize| sep_row(a, ii[l], jj[l], cc[l]);
    let rel = |l: usize| rel_row(a, ii[l], jj[l]);
    let (dx, dy, dz, neg_vimg) = transpose(
        pair_rows(sep(0), sep(2)),
        pair_rows(sep(1), sep(3)),
        pair_rows(sep(4), sep(6)),
        pair_rows(sep(5), sep(7)),
    );
    let dij = if ALL8 {
        _mm512_loadu_pd(a.dij.as_ptr().add(s))
    } else {
        let d = |l: usize| *a.dij.get_unchecked(q(l));
        _mm512_set_pd(d(7), d(6), d(5), d(4), d(3), d(2), d(1), d(0))
    };

    let rsq = _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
        _mm512_mul_pd(dz, dz),
    );
    let touch = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(rsq, _mm512_mul_pd(dij, dij));
    let mask: __mmask8 = if ALL8 {
        touch
    } else {
        touch & ((1u32 << live) - 1) as u8
    };

    let r = _mm512_sqrt_pd(rsq);
    let rinv = _mm512_div_pd(one, r);
    let nx = _mm512_mul_pd(dx, rinv);
    let ny = _mm512_mul_pd(dy, rinv);
    let nz = _mm512_mul_pd(dz, rinv);
    let overlap = _mm512_sub_pd(dij, r);
    let kd = _mm512_mul_pd(k, overlap);
    let (f_el, e_el) = if HERTZ {
        let sq = _mm512_sqrt_pd(overlap);
        (
            _mm512_mul_pd(kd, sq),
            _mm512_mul_pd(
                _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(ecoef, k), overlap), overlap),
                sq,
            ),
        )
    } else {
        (
            kd,
            _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(ecoef, k), overlap), overlap),
        )
    };
    let fmag = if DAMP {
        let (ux, uy, uz, _) = transpose(
            pair_rows(rel(0), rel(2)),
            pair_rows(rel(1), rel(3)),
            pair_rows(rel(4), rel(6)),
            pair_rows(rel(5), rel(7)),
        );
        let vx = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(ux, inv_m), _mm512_mul_pd(srate, dy)),
            neg_vimg,
        );
        let vy = _mm512_mul_pd(uy, inv_m);
        let vz = _mm512_mul_pd(uz, inv_m);
        let vn = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(vx, nx), _mm512_mul_pd(vy, ny)),
            _mm512_mul_pd(vz, nz),
        );
        _mm512_sub_pd(f_el, _mm512_mul_pd(c, vn))
    } else {
        f_el
    };
    let fx = _mm512_maskz_mov_pd(mask, _mm512_mul_pd(fmag, nx));
    let fy = _mm512_maskz_mov_pd(mask, _mm512_mul_pd(fmag, ny));
    let fz = _mm512_maskz_mov_pd(mask, _mm512_mul_pd(fmag, nz));

    // Forces into the slots' `[f64; 3]`: eight slots are 24 consecutive doubles, built
    // from the three columns by two-source permutes (indices 0–7 pick from the first
    // source, 8–15 from the second).
    let p = pf.as_mut_ptr().add(s) as *mut f64;
    let (out0, out1, out2) = interleave(fx, fy, fz);
    if ALL8 {
        _mm512_storeu_pd(p, out0);
        _mm512_storeu_pd(p.add(8), out1);
        _mm512_storeu_pd(p.add(16), out2);
    } else {
        // The first `3 live` doubles of the 24.
        let n = 3 * live;
        let m = |from: usize| -> __mmask8 {
            let k = n.saturating_sub(from).min(8);
            ((1u32 << k) - 1) as u8
        };
        _mm512_mask_storeu_pd(p, m(0), out0);
        _mm512_mask_storeu_pd(p.add(8), m(8), out1);
        _mm512_mask_storeu_pd(p.add(16), m(16), out2);
    }
    if FULL {
        for l in 0..live {
            *tf.get_unchecked_mut(s + l) = mask >> l & 1 == 1;
        }
    }

    acc.contacts += mask.count_ones() as u64;
    acc.maxo = _mm512_max_pd(acc.maxo, _mm512_maskz_mov_pd(mask, overlap));
    if !SUMS {
        return;
    }
    // Per lane, `[W_xx, W_yy, W_zz, W_xy]` of its pair as one row, added in slot order.
    let w = rows(untranspose(
        _mm512_maskz_mov_pd(mask, _mm512_mul_pd(dx, fx)),
        _mm512_maskz_mov_pd(mask, _mm512_mul_pd(dy, fy)),
        _mm512_maskz_mov_pd(mask, _mm512_mul_pd(dz, fz)),
        _mm512_maskz_mov_pd(mask, _mm512_mul_pd(dx, fy)),
    ));
    for row in w {
        acc.w = _mm256_add_pd(acc.w, row);
    }
    let te = lanes(_mm512_maskz_mov_pd(mask, e_el));
    for e in te {
        acc.energy += e;
    }
    if FULL {
        let txz = lanes(_mm512_maskz_mov_pd(mask, _mm512_mul_pd(dx, fz)));
        let tyz = lanes(_mm512_maskz_mov_pd(mask, _mm512_mul_pd(dy, fz)));
        for l in 0..8 {
            acc.wxz += txz[l];
            acc.wyz += tyz[l];
        }
    }
}

/// One chunk's pair forces, touching flags and partial sums, as `avx2::chunk`.
///
/// # Safety
/// The CPU must support AVX-512 F and VL ([`available`]); otherwise as `avx2::chunk`.
#[target_feature(enable = "avx512f,avx512vl")]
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
        contacts: 0,
        maxo: _mm512_setzero_pd(),
    };
    let total = a.total;
    debug_assert!(total <= a.slots.len() && total <= a.owner.len() && total <= a.dij.len());
    debug_assert!(total <= pf.len() && (!FULL || total <= tf.len()));
    let mut s = 0usize;
    while s + 8 <= total {
        group::<HERTZ, SUMS, FULL, DAMP, true>(a, s, 8, pf, tf, &mut acc);
        s += 8;
    }
    if s < total {
        group::<HERTZ, SUMS, FULL, DAMP, false>(a, s, total - s, pf, tf, &mut acc);
    }
    let mo = lanes(acc.maxo);
    let mut w = [0.0; 4];
    _mm256_storeu_pd(w.as_mut_ptr(), acc.w);
    PairSums {
        virial: [w[0], w[1], w[2], w[3], acc.wxz, acc.wyz],
        energy: acc.energy,
        contacts: acc.contacts,
        max_overlap: mo.iter().fold(0.0f64, |m, &x| m.max(x)),
    }
}
