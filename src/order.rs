//! Memory order of the grains.
//!
//! The force loop reads each neighbour's position, momentum and diameter by index. In a
//! random packing the ids are in random spatial order, so neighbours lie anywhere in memory
//! and every thread streams through all of it. Before shearing, the run therefore renumbers
//! the grains internally along a Morton (Z-order) curve of cells about one diameter wide, so
//! that grains close in space are close in memory; under shear the contact network deforms
//! but neighbours stay neighbours, so the order keeps its value through a run.
//!
//! The renumbering is internal: every file a run writes (dump frames, `final.data`) lists
//! the grains under their original ids, in the original order. It is computed serially from
//! the positions, so it is the same for any thread count; it changes only the order of
//! floating-point sums, i.e. results at round-off level (`neighbor.sort = false` turns it
//! off).

use crate::system::System;

/// A renumbering of the grains: internal grain `k` is original grain `orig[k]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reorder {
    orig: Vec<u32>,
}

/// Spread the low 10 bits of `v` to every third bit (Morton interleave).
fn spread3(v: u32) -> u64 {
    let mut x = (v & 0x3ff) as u64;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

impl Reorder {
    /// The identity (no renumbering) for `n` grains.
    pub fn identity(n: usize) -> Self {
        Self {
            orig: (0..n as u32).collect(),
        }
    }

    /// Morton order of cells of edge about `cell` (d0), ties by original id.
    pub fn spatial(sys: &System, cell: f64) -> Self {
        let l = sys.space.l;
        let nc = ((l / cell).floor() as u32).clamp(1, 1024);
        let cs = l / nc as f64;
        let idx = |x: f64| ((x.rem_euclid(l) / cs) as u32).min(nc - 1);
        let mut keyed: Vec<(u64, u32)> = sys
            .pos
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let key =
                    spread3(idx(r[0])) | (spread3(idx(r[1])) << 1) | (spread3(idx(r[2])) << 2);
                (key, i as u32)
            })
            .collect();
        keyed.sort_unstable();
        Self {
            orig: keyed.into_iter().map(|(_, i)| i).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.orig.len()
    }

    pub fn is_empty(&self) -> bool {
        self.orig.is_empty()
    }

    /// Per-grain values in internal order from values in original order.
    pub fn to_internal<T: Copy>(&self, v: &[T]) -> Vec<T> {
        self.orig.iter().map(|&o| v[o as usize]).collect()
    }

    /// Per-grain values in original order from values in internal order.
    pub fn to_original<T: Copy + Default>(&self, v: &[T]) -> Vec<T> {
        let mut out = vec![T::default(); v.len()];
        for (k, &o) in self.orig.iter().enumerate() {
            out[o as usize] = v[k];
        }
        out
    }

    /// The system renumbered into internal order.
    pub fn system_to_internal(&self, sys: &System) -> System {
        System {
            space: sys.space,
            pos: self.to_internal(&sys.pos),
            mom: self.to_internal(&sys.mom),
            diam: self.to_internal(&sys.diam),
            species: self.to_internal(&sys.species),
            species_diameters: sys.species_diameters.clone(),
            mass: sys.mass,
        }
    }

    /// The system back in original order (for output).
    pub fn system_to_original(&self, sys: &System) -> System {
        System {
            space: sys.space,
            pos: self.to_original(&sys.pos),
            mom: self.to_original(&sys.mom),
            diam: self.to_original(&sys.diam),
            species: self.to_original(&sys.species),
            species_diameters: sys.species_diameters.clone(),
            mass: sys.mass,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prepare::random_system;

    #[test]
    fn renumbering_round_trips_and_is_local() {
        let sys = random_system(2000, 0.6, &[0.7, 0.8, 0.9, 1.0], 4);
        let o = Reorder::spatial(&sys, 1.0);
        let mut seen = o.orig.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..2000).collect::<Vec<u32>>(), "not a permutation");
        let back = o.system_to_original(&o.system_to_internal(&sys));
        assert_eq!(back.pos, sys.pos);
        assert_eq!(back.diam, sys.diam);
        assert_eq!(back.species, sys.species);
        // Consecutive grains in internal order are close in space: the mean distance
        // between index neighbours is far below that of the random original order.
        let mean_step = |s: &System| {
            let mut t = 0.0;
            for w in s.pos.windows(2) {
                let d: f64 = (0..3).map(|c| (w[1][c] - w[0][c]).powi(2)).sum();
                t += d.sqrt();
            }
            t / (s.n() - 1) as f64
        };
        let inner = o.system_to_internal(&sys);
        assert!(
            mean_step(&inner) < 0.25 * mean_step(&sys),
            "{} vs {}",
            mean_step(&inner),
            mean_step(&sys)
        );
        assert_eq!(
            Reorder::identity(5).to_internal(&[1, 2, 3, 4, 5]),
            [1, 2, 3, 4, 5]
        );
    }
}
