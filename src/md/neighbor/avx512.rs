//! The neighbour scan's distance test eight candidates at a time (AVX-512 F and VL), for
//! CPUs that have it. Each lane performs [`super::near`]'s IEEE operations in the same
//! order, with separate multiplies and adds (no fused multiply–add), so each lane's
//! verdict is the scalar one; the kept slots are packed in candidate order by a
//! register compress and stored eight at once, where the scalar scan stores every
//! candidate and advances by its verdict. The list is therefore the same slot for slot
//! (`cell_search_lists_the_same_slots_on_every_path`).
//!
//! Why it pays: a build tests ~75 candidates per grain (27 cells of ~2.7 grains at
//! φ = 0.66), ~4.7 of which are kept, and the scalar loop spends most of a build on them.

use std::arch::x86_64::*;

use super::{code_of, image_shift, CellData, CellView};

/// Whether this CPU runs the AVX-512 scan (F and VL; checked once by std, then cached).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vl")
}

/// The grain whose row is filled and what its tests need.
pub(super) struct Probe {
    pub i: usize,
    pub ri: [f64; 3],
    pub di: f64,
    pub skin: f64,
    /// The reduced image offset and the box edge, for [`image_shift`].
    pub off: f64,
    pub l: f64,
    /// The cut-off of the cell search.
    pub cut: f64,
}

/// Fill grain `p.i`'s row from the candidates of the cell search: every candidate that
/// is [`super::near`] and has `j > i` is appended as `j << 5 | code`, in candidate order,
/// writing no slot at or past `w + 8` (the first `w` kept ones stay, as in the scalar
/// scan). Returns the count of kept candidates, which may exceed `w`.
///
/// # Safety
/// The CPU must have AVX-512 F and VL ([`available`]), `data` must hold the cells of
/// `cells`, and `row` must hold at least `w + 8` slots.
#[target_feature(enable = "avx512f,avx512vl")]
pub(super) unsafe fn scan_grain(
    cells: &CellView<'_>,
    data: &CellData,
    p: Probe,
    row: &mut [u32],
    w: usize,
) -> usize {
    debug_assert!(row.len() >= w + 8);
    let xi = _mm512_set1_pd(p.ri[0]);
    let yi = _mm512_set1_pd(p.ri[1]);
    let zi = _mm512_set1_pd(p.ri[2]);
    let di = _mm512_set1_pd(p.di);
    let half = _mm512_set1_pd(0.5);
    let skin = _mm512_set1_pd(p.skin);
    let ii = _mm256_set1_epi32(p.i as i32);
    let out = row.as_mut_ptr();
    let mut m = 0usize;
    cells.for_each_candidate(p.i, p.ri, p.off, p.cut, |run, nx, ny, nz| {
        let [s0, s1, s2, s3] = image_shift(nx, ny, nz, p.off, p.l).map(|v| _mm512_set1_pd(v));
        let code = _mm256_set1_epi32(code_of([nx, ny, nz]) as i32);
        let (atoms, x, y, z, d) = data.slices(run);
        let len = atoms.len();
        let mut k = 0;
        while k < len {
            let rest = len - k;
            let lanes: __mmask8 = if rest >= 8 { 0xff } else { (1u8 << rest) - 1 };
            // SAFETY (all loads and the store): masked loads read no element past the
            // run (masked-off lanes are not read and do not fault), k < len keeps each
            // address in it, and min(m, w) + 8 ≤ w + 8 slots of `row`.
            unsafe {
                let xj = _mm512_maskz_loadu_pd(lanes, x.as_ptr().add(k));
                let yj = _mm512_maskz_loadu_pd(lanes, y.as_ptr().add(k));
                let zj = _mm512_maskz_loadu_pd(lanes, z.as_ptr().add(k));
                let dj = _mm512_maskz_loadu_pd(lanes, d.as_ptr().add(k));
                let js = _mm256_maskz_loadu_epi32(lanes, atoms.as_ptr().add(k) as *const i32);
                let dx = _mm512_sub_pd(_mm512_sub_pd(_mm512_sub_pd(xi, xj), s0), s1);
                let dy = _mm512_sub_pd(_mm512_sub_pd(yi, yj), s2);
                let dz = _mm512_sub_pd(_mm512_sub_pd(zi, zj), s3);
                let rc = _mm512_add_pd(_mm512_mul_pd(half, _mm512_add_pd(di, dj)), skin);
                let r2 = _mm512_add_pd(
                    _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                    _mm512_mul_pd(dz, dz),
                );
                let near = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, r2, _mm512_mul_pd(rc, rc));
                let keep = _mm256_mask_cmpgt_epu32_mask(near, js, ii);
                let slots = _mm256_or_si256(_mm256_slli_epi32::<5>(js), code);
                let packed = _mm256_maskz_compress_epi32(keep, slots);
                _mm256_storeu_si256(out.add(m.min(w)) as *mut __m256i, packed);
                m += keep.count_ones() as usize;
            }
            k += 8;
        }
    });
    m
}

/// The compare-exchange stages `(k, j)` of a bitonic sort of 16 lanes.
const STAGES: [(u32, u32); 10] = [
    (2, 1),
    (4, 2),
    (4, 1),
    (8, 4),
    (8, 2),
    (8, 1),
    (16, 8),
    (16, 4),
    (16, 2),
    (16, 1),
];

/// Per stage, the lanes that take the larger of their pair (lane `i` pairs with `i ^ j`;
/// in a block of `k` lanes sorted upwards the lower lane takes the smaller).
const TAKE_MAX: [u16; 10] = {
    let mut out = [0u16; 10];
    let mut s = 0;
    while s < 10 {
        let (k, j) = STAGES[s];
        let mut i = 0u32;
        while i < 16 {
            if ((i & j) == 0) != ((i & k) == 0) {
                out[s] |= 1 << i;
            }
            i += 1;
        }
        s += 1;
    }
    out
};

/// Sort `row` (at most 16 slots) ascending in one register by a bitonic network: the row
/// sort of a build, with no data-dependent branch (std's `sort_unstable` of these short
/// rows cost 35–43 ns per grain and build, BENCHMARKS.md §1). Integers, so the result is the
/// one of any sort (tested against the scalar scan's `sort_unstable`).
///
/// # Safety
/// The CPU must have AVX-512 F ([`available`]), and `row.len() ≤ 16`.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn sort16(row: &mut [u32]) {
    debug_assert!(row.len() <= 16);
    let lanes = ((1u32 << row.len()) - 1) as __mmask16;
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    // Lanes past the row hold u32::MAX, which sorts last (a slot is below 2^32 − 1).
    // SAFETY: masked load and store touch the row's slots only.
    let mut v = unsafe {
        _mm512_mask_loadu_epi32(_mm512_set1_epi32(-1), lanes, row.as_ptr() as *const i32)
    };
    for (&(_, j), &take_max) in STAGES.iter().zip(&TAKE_MAX) {
        let other =
            _mm512_permutexvar_epi32(_mm512_xor_si512(iota, _mm512_set1_epi32(j as i32)), v);
        let lo = _mm512_min_epu32(v, other);
        let hi = _mm512_max_epu32(v, other);
        v = _mm512_mask_blend_epi32(take_max, lo, hi);
    }
    unsafe { _mm512_mask_storeu_epi32(row.as_mut_ptr() as *mut i32, lanes, v) };
}
