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

use crate::md::system::System;

/// Edge of the cells whose Morton order numbers the grains (d0): about one grain diameter,
/// so that a cell holds a grain or two.
pub const CELL: f64 = 1.0;

/// A renumbering of the grains: internal grain `k` is original grain `orig[k]`, and
/// original grain `o` is internal grain `internal[o]`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Reorder {
    orig: Vec<u32>,
    internal: Vec<u32>,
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

/// `out[k] = v[from[k]]`.
fn gather<T: Copy>(from: &[u32], v: &[T]) -> Vec<T> {
    from.iter().map(|&f| v[f as usize]).collect()
}

/// The system with every per-grain array gathered by `from`.
fn gather_system(from: &[u32], sys: &System) -> System {
    System {
        space: sys.space,
        pos: gather(from, &sys.pos),
        mom: gather(from, &sys.mom),
        frame: sys.frame,
        diam: gather(from, &sys.diam),
        species: gather(from, &sys.species),
        species_diameters: sys.species_diameters.clone(),
        mass: sys.mass,
    }
}

impl Reorder {
    /// Morton order of cells of edge about [`CELL`], ties by original id.
    pub fn spatial(sys: &System) -> Self {
        let l = sys.space.l;
        let nc = ((l / CELL).floor() as u32).clamp(1, 1024);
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
        let orig: Vec<u32> = keyed.into_iter().map(|(_, i)| i).collect();
        let mut internal = vec![0u32; orig.len()];
        for (k, &o) in orig.iter().enumerate() {
            internal[o as usize] = k as u32;
        }
        Self { orig, internal }
    }

    /// Per-grain values in original order from values in internal order.
    /// The original id of internal grain `k`.
    pub fn original_id(&self, k: usize) -> usize {
        self.orig[k] as usize
    }

    pub fn to_original<T: Copy>(&self, v: &[T]) -> Vec<T> {
        gather(&self.internal, v)
    }

    /// The system renumbered into internal order.
    pub fn system_to_internal(&self, sys: &System) -> System {
        gather_system(&self.orig, sys)
    }

    /// The system back in original order (for output).
    pub fn system_to_original(&self, sys: &System) -> System {
        gather_system(&self.internal, sys)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prep::random_system;

    #[test]
    fn renumbering_round_trips_and_is_local() {
        let sys = random_system(2000, 0.6, &[0.7, 0.8, 0.9, 1.0], 4);
        let o = Reorder::spatial(&sys);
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
        let ids: Vec<u32> = (0..2000).collect();
        assert_eq!(o.to_original(&gather(&o.orig, &ids)), ids);
    }
}
