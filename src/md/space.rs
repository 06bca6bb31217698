//! The cubic periodic box with Lees–Edwards boundaries.
//!
//! The primary cell is `[0, L)³`. Its periodic image displaced by one box length in `y`
//! is also displaced by the image offset `Δx = offset` in `x` (Lees–Edwards). For simple
//! shear `x += γ y` the offset is `offset₀ + γ(t)·L`, where `offset₀` is the tilt a
//! configuration was read with (zero for a fresh packing). This is the same geometry as a
//! LAMMPS triclinic box with tilt `xy = offset`: LAMMPS keeps atoms inside the tilted cell,
//! granshear keeps them in the orthogonal cell; both describe the same periodic lattice of
//! images, so configurations map onto each other by shifts of whole box lengths in `x`.
//!
//! Every function here works for offsets of any size (with γ₀ = 1 the strain reaches 2,
//! i.e. offsets of two box lengths), because the `y` image count is fixed first and the
//! `x` shift by `n_y·offset` is applied before the `x` image is chosen.

/// Box geometry: edge `l` and the current Lees–Edwards image offset (not reduced).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LeBox {
    pub l: f64,
    pub offset: f64,
}

/// Image counts `(n_x, n_y, n_z)` of the image of `j` that is nearest to `i`: that image
/// sits at `r_j + (n_x L + n_y offset, n_y L, n_z L)`.
pub type Image = [i32; 3];

impl LeBox {
    pub fn new(l: f64) -> Self {
        Self { l, offset: 0.0 }
    }

    pub fn volume(&self) -> f64 {
        self.l * self.l * self.l
    }

    /// The image offset reduced into `[-L/2, L/2)`: the LAMMPS tilt factor of the same box.
    pub fn reduced_offset(&self) -> f64 {
        reduce_offset(self.offset, self.l)
    }

    /// The shift vector of image `n` under the current offset.
    #[inline]
    pub fn shift(&self, n: Image) -> [f64; 3] {
        [
            n[0] as f64 * self.l + n[1] as f64 * self.offset,
            n[1] as f64 * self.l,
            n[2] as f64 * self.l,
        ]
    }

    /// Minimum-image separation `r_i − r_j` under the Lees–Edwards offset, and the image of
    /// `j` it belongs to. The `y` image is fixed first, since it decides the `x` shift.
    #[inline]
    pub fn min_image(&self, ri: [f64; 3], rj: [f64; 3]) -> ([f64; 3], Image) {
        let l = self.l;
        let mut dy = ri[1] - rj[1];
        let ny = (dy / l).round();
        dy -= ny * l;
        let mut dx = ri[0] - rj[0] - ny * self.offset;
        let nx = (dx / l).round();
        dx -= nx * l;
        let mut dz = ri[2] - rj[2];
        let nz = (dz / l).round();
        dz -= nz * l;
        ([dx, dy, dz], [nx as i32, ny as i32, nz as i32])
    }

    /// Map a position into the primary cell `[0, L)³`; returns the `y` image count that was
    /// removed (an atom that left through the top, `y ≥ L`, comes back with `n_y = +1`),
    /// which a lab-frame integrator needs to shift the velocity by `n_y·γ̇·L`.
    #[inline]
    pub fn wrap(&self, r: &mut [f64; 3]) -> i32 {
        self.wrap_counted(r)[1]
    }

    /// [`Self::wrap`], returning the whole image removed: the new position is the old one
    /// minus [`Self::shift`]`(n)` (up to the rounding of the subtractions), so that a list
    /// of image pairs can follow the wrap by integer arithmetic alone.
    #[inline]
    pub fn wrap_counted(&self, r: &mut [f64; 3]) -> Image {
        let l = self.l;
        let mut ny = (r[1] / l).floor();
        r[1] -= ny * l;
        // Round-off can leave a coordinate exactly at L: one image more. For y this must
        // be known before the x shift, which it decides.
        if r[1] >= l {
            r[1] -= l;
            ny += 1.0;
        }
        r[0] -= ny * self.offset;
        let mut nx = (r[0] / l).floor();
        r[0] -= nx * l;
        if r[0] >= l {
            r[0] -= l;
            nx += 1.0;
        }
        let mut nz = (r[2] / l).floor();
        r[2] -= nz * l;
        if r[2] >= l {
            r[2] -= l;
            nz += 1.0;
        }
        // A tiny negative coordinate whose image rounds to exactly L has been taken back
        // to L − L = 0 above; anything still negative is rounding below zero.
        for c in r.iter_mut() {
            if *c < 0.0 {
                *c = 0.0;
            }
        }
        [nx as i32, ny as i32, nz as i32]
    }
}

/// Reduce an image offset into `[-L/2, L/2)`; images of the box are unchanged by this.
pub fn reduce_offset(offset: f64, l: f64) -> f64 {
    let r = offset - (offset / l).round() * l;
    if r >= 0.5 * l {
        r - l
    } else {
        r
    }
}

/// Cube edge for `n` spheres of the given diameters at volume fraction `phi`:
/// `φ = Σ (π/6) d³ / L³`.
pub fn box_edge(diameters: &[f64], phi: f64) -> f64 {
    let vs: f64 = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d * d * d)
        .sum();
    (vs / phi).cbrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a 64-bit LCG (no dependency for a test).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut rng = seed;
        move || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn min_image_with_large_offsets_matches_brute_force() {
        let l = 5.0;
        let mut next = uniform(12345);
        for &offset in &[0.0, 1.3, -2.4, 7.7, 10.0, -12.6] {
            let b = LeBox { l, offset };
            for _ in 0..2000 {
                let ri = [next() * l, next() * l, next() * l];
                let rj = [next() * l, next() * l, next() * l];
                let (d, n) = b.min_image(ri, rj);
                // Brute force over a generous range of images.
                let mut best = f64::INFINITY;
                for ny in -2..=2 {
                    for nx in -5..=5 {
                        for nz in -1..=1 {
                            let s = b.shift([nx, ny, nz]);
                            let e = [
                                ri[0] - rj[0] - s[0],
                                ri[1] - rj[1] - s[1],
                                ri[2] - rj[2] - s[2],
                            ];
                            best = best.min(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
                        }
                    }
                }
                let got = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                // The y-first rule is the true minimum whenever |dy| decides the row, which
                // holds for all pairs closer than L/2 (the only ones that can interact).
                if best < 0.24 * l * l {
                    assert!(
                        (got - best).abs() < 1e-9,
                        "offset {offset}: {got} vs {best}"
                    );
                }
                let s = b.shift(n);
                let e = [
                    ri[0] - rj[0] - s[0],
                    ri[1] - rj[1] - s[1],
                    ri[2] - rj[2] - s[2],
                ];
                for c in 0..3 {
                    assert!((e[c] - d[c]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn wrap_keeps_the_image_lattice() {
        let b = LeBox {
            l: 4.0,
            offset: 9.3,
        };
        let r0 = [3.9, 4.5, -0.1];
        let mut r = r0;
        let ny = b.wrap(&mut r);
        assert_eq!(ny, 1);
        assert!(r.iter().all(|&c| (0.0..4.0).contains(&c)));
        let (d, _) = b.min_image(r, r0);
        assert!(d.iter().all(|c| c.abs() < 1e-12), "{d:?}");
    }

    /// The image `wrap_counted` reports is the one it removed, at any offset, including
    /// coordinates that round to exactly L (where the y count decides the x shift).
    #[test]
    fn wrap_counted_reports_the_image_removed() {
        let mut next = uniform(99);
        let l = 4.0;
        for &offset in &[0.0, 1.3, -2.4, 7.7, -12.6] {
            let b = LeBox { l, offset };
            let mut starts: Vec<[f64; 3]> = (0..2000)
                .map(|_| [next() * 5.0 * l - 2.0 * l, next() * 3.0 * l - l, next() * l])
                .collect();
            // y just below 0: y + L rounds to L.
            starts.push([1.0, -1e-17, 1.0]);
            starts.push([-1e-17, 2.0, -1e-17]);
            for r0 in starts {
                let mut r = r0;
                let n = b.wrap_counted(&mut r);
                assert!(r.iter().all(|&c| (0.0..l).contains(&c)), "{r0:?} -> {r:?}");
                let s = b.shift(n);
                for c in 0..3 {
                    assert!(
                        (r0[c] - s[c] - r[c]).abs() < 1e-12,
                        "{r0:?} -> {r:?}, n {n:?}"
                    );
                }
                let mut r2 = r0;
                assert_eq!(b.wrap(&mut r2), n[1]);
                assert_eq!(r2.map(f64::to_bits), r.map(f64::to_bits));
            }
        }
    }

    #[test]
    fn reduced_offset_range() {
        for &o in &[0.0, 2.0, 2.5, -2.5, 9.9, -13.1] {
            let r = reduce_offset(o, 5.0);
            assert!((-2.5..2.5).contains(&r));
            let k = (o - r) / 5.0;
            assert!((k - k.round()).abs() < 1e-12);
        }
    }
}
