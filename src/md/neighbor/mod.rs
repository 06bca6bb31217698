//! Cell list + Verlet list with a skin, under Lees–Edwards boundaries.
//!
//! **Layout.** A half list (each pair once, stored in the row of the smaller id), in rows
//! packed per chunk: the grains of chunk `c` (`CHUNK` of them) own the slots
//! `[c·W, (c + 1)·W)` of one flat array, `W` the largest number of pairs of any chunk in
//! this build, and within a chunk the rows follow each other with no gap: row `i` occupies
//! `[row_start[i], row_start[i] + count[i])`. A chunk holds ~64 × 4.7 pairs (φ = 0.66,
//! skin 0.1) and chunks differ little, so few slots stay unused, where padding every row
//! to the longest row (the layout before, ELL) left about two thirds unused: the
//! pair-force array a step writes and reads is smaller and its rows sit next to each
//! other, while the chunks stay of equal size for the parallel loops. The build fills rows at a padded width first
//! (scratch) and packs them afterwards. Each slot is one `u32` packing the neighbour id and the image code,
//! `(j << 5) | code`, code = (n_x+1) + 3(n_y+1) + 9(n_z+1) for the image of `j` at
//! `r_j + (n_x L + n_y·offset, n_y L, n_z L)`. Rows are sorted by `j`. Storing the image
//! means the pair loop needs no rounding: it subtracts one of 27 shift vectors, which are
//! recomputed each step from the current offset.
//!
//! **Why a half list with a transposed index.** Determinism under rayon requires that each
//! grain's force be summed in an order independent of the thread count. The force kernel
//! therefore computes each pair force once into its slot (rows in parallel), and then each
//! grain gathers its own force: first `−f` from the pairs where it is the larger id (the
//! "column" index built here, ascending partner id), then `+f` from its own row (ascending
//! partner id). The sum runs over neighbours in ascending id, whatever the thread count
//! and whenever the list was built (slots of non-touching pairs hold exact zeros). This
//! costs one pair evaluation per contact, like a serial newton-on half list, plus a cheap
//! gather pass, instead of the doubled pair work of a full list.
//!
//! **Scan.** The binning also copies the grains' coordinates and diameters into cell
//! order ([`CellData`]), so that the candidates of a stretch of cells (one to three cells
//! along x, ~8 grains) are read as contiguous runs rather than gathered one by one. Where
//! the CPU has AVX-512 (and `GRANSHEAR_KERNEL` is not `scalar` or `avx2`), the runs are
//! tested eight candidates at a time (`avx512`), each lane evaluating the scalar test
//! [`near`] with the same operations in the same order, and the kept slots are packed by a
//! register compress: the same list slot for slot (tested). A build tests ~75 candidates
//! per grain to keep ~4.7; at N = 16000 on one thread a build took 331 ns per grain before
//! and 250 after (BENCHMARKS.md §1, "AMD B, evening"). The AVX-512 scan also sorts each
//! row of up to 16 slots in one register (a bitonic network, no data-dependent branch),
//! which took a build from ~260 to ~240 ns per grain, about what skipping the sort
//! altogether saved.
//!
//! **Rebuild criterion.** Positions are wrapped into the primary cell only at a build
//! (as LAMMPS does), so between builds they are continuous. With `δ_i = r_i − r_i(b) −
//! Δγ y_i(b) e_x` the non-affine displacement since the build and `Δγ` the strain since the
//! build (the change of the image offset over L), the separation of any stored image pair
//! changes by `δ_i − δ_j + Δγ y_ij(b) e_x`. A pair that was farther than `d_ij + skin` at the
//! build cannot touch now as long as `2 max|δ| (1 + |Δγ|) + |Δγ| d_max < skin`; the list is
//! rebuilt as soon as that fails. The affine part is subtracted so that large strains
//! (γ₀ = 1 sweeps the offset over two box lengths) do not force a rebuild every few steps,
//! while the change of the image offset still enters through the `|Δγ|` terms.
//!
//! **Wraps between builds.** An integrator that must wrap at times of its own (the
//! LAMMPS-order one wraps when LAMMPS re-neighbours, which is more often than this list
//! goes stale: its trigger counts the streaming motion) can keep the list through a wrap
//! ([`NeighborList::rewrap`]). A grain moved by the image `n` (`r → r − s(n)`) keeps its
//! pairs if each stored image `c` of a pair `(i, j)` becomes `c − n_i + n_j`; only the
//! rows and columns of wrapped grains change. Its reference position moves by the same
//! image at the offset of the build, `s(n)` evaluated there, which leaves `δ_i` unchanged
//! (the `n_y` offset terms cancel against `Δγ n_y L`). Where such an integrator's list goes
//! stale between two of its wraps, [`NeighborList::build_unwrapped`] builds from wrapped
//! copies and moves the images back (`c + m_i − m_j`) onto the positions as they are.
//! Relabelled images stay in −1..=1 when every grain lies within `skin/2` of the primary
//! cell (LAMMPS' trigger sees to that) and `L > 2 (d_max + 2 skin)` ([`NeighborList::follows_wraps`]):
//! the y and z images of a pair closer than the cut-off then differ by at most one box,
//! and the x image, shifted by at most half a box by the reduced offset, too. The frame
//! of the stored images (the offset they refer to) is moved to the wrap's offset, so the
//! shifts have the bits of a list built there; `rewrap` refuses, and the caller builds,
//! when the reduced offset changes its whole box lengths (γ₀ = 1).

use rayon::prelude::*;

use crate::md::space::{Image, LeBox};
use crate::md::system::System;

use crate::md::par;
pub use crate::md::par::{CHUNK, MIN_TASK_CHUNKS};

#[cfg(target_arch = "x86_64")]
mod avx512;

/// Row width of a first build (a guess; the width adapts), and the margin added when a row
/// outgrows the width, so that a slowly denser list does not refill at every build.
const DEFAULT_WIDTH: usize = 16;
const WIDTH_MARGIN: usize = 4;

/// Spare slots after the `w` of a scratch row: the scan writes every candidate to the
/// next free slot, and the AVX-512 scan stores eight at a time, so a row needs room for
/// eight slots past its last kept one.
const SLACK: usize = 8;

/// How the rows are filled: the scalar scan, or the same tests eight candidates at a time.
/// Both list the same slots (tested). AVX-512 where the CPU has it, unless the process's
/// `GRANSHEAR_KERNEL` is `scalar` or `avx2` (read once, as `KernelPath::default`); an
/// engine's own `kernel` field chooses its pair loop only, not the scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scan {
    Scalar,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Scan {
    fn default_for_cpu() -> Self {
        #[cfg(target_arch = "x86_64")]
        if crate::md::forces::KernelPath::default() == crate::md::forces::KernelPath::Auto
            && avx512::available()
        {
            return Scan::Avx512;
        }
        Scan::Scalar
    }
}

/// One candidate's distance test, the expression every scan evaluates (the AVX-512 scan
/// per lane, with the same operations in the same order and no fused multiply–add).
/// `shift` is `(n_y·offset, n_x L, n_y L, n_z L)` of the candidate's image.
#[inline(always)]
fn near(ri: [f64; 3], di: f64, rj: [f64; 3], dj: f64, shift: [f64; 4], skin: f64) -> bool {
    let mut dx = ri[0] - rj[0] - shift[0];
    dx -= shift[1];
    let dy = ri[1] - rj[1] - shift[2];
    let dz = ri[2] - rj[2] - shift[3];
    let rc = 0.5 * (di + dj) + skin;
    dx * dx + dy * dy + dz * dz < rc * rc
}

#[derive(Debug, thiserror::Error)]
pub enum NeighborError {
    #[error(
        "box edge L = {l} is too small for the neighbour cut-off {cut} (largest diameter plus skin): need L > 2 × cut-off, i.e. more grains or a smaller skin"
    )]
    BoxTooSmall { l: f64, cut: f64 },
    #[error(
        "a grain lies more than half the skin outside the box of edge L = {l} at a build that must not wrap it (LAMMPS-order stepping): the re-neighbour test let it stray; this is a bug"
    )]
    FarOutside { l: f64 },
}

/// A stored slot's neighbour `j` and image code (a slot packs `j << 5 | code`, [`code_of`]).
/// Every reader of the list decodes through here, so the packing lives in one place.
#[inline(always)]
pub fn slot_parts(v: u32) -> (usize, usize) {
    ((v >> 5) as usize, (v & 31) as usize)
}

/// Decode an image code.
#[inline]
pub fn image_of(code: u32) -> Image {
    let c = code as i32;
    [c % 3 - 1, (c / 3) % 3 - 1, c / 9 - 1]
}

/// Encode an image (inverse of [`image_of`]).
#[inline]
pub fn code_of(n: Image) -> u32 {
    ((n[0] + 1) + 3 * (n[1] + 1) + 9 * (n[2] + 1)) as u32
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct NeighborList {
    pub skin: f64,
    /// Row width of the padded fill (scratch), adapted from build to build.
    width: usize,
    /// Slots per chunk of the packed layout.
    chunk_width: usize,
    count: Vec<u32>,
    row_start: Vec<u32>,
    slots: Vec<u32>,
    #[serde(skip)]
    scratch: Vec<u32>,
    col_start: Vec<u32>,
    col_slot: Vec<u32>,
    ref_pos: Vec<[f64; 3]>,
    /// The offset at the build (the rebuild test's reference).
    ref_offset: f64,
    /// The frame of the stored images: the offset `table_offset` it was set at and that
    /// offset reduced into [-L/2, L/2) (`off_ref`); the shifts are `off_ref + (offset −
    /// table_offset)`. A build sets it; [`Self::rewrap`] moves it to the offset of the
    /// wrap, so that the shifts have the bits of a list built there.
    off_ref: f64,
    table_offset: f64,
    d_max: f64,
    built: bool,
    /// Number of builds so far.
    pub builds: u64,
    /// Which build of the process this list holds (0: not built here, e.g. read from a
    /// checkpoint). Caches of per-slot data key on it, so that a cache is never reused
    /// for another list's slots.
    #[serde(skip)]
    generation: u64,
    cell_start: Vec<u32>,
    /// The grains in cell order (ascending id within a cell) with their coordinates and
    /// diameters: the candidates of a stretch of cells are read as contiguous runs (eight
    /// at a time by the AVX-512 scan) instead of one gather per candidate.
    #[serde(skip)]
    cell_data: CellData,
    cell_of: Vec<u32>,
    wrapped: Vec<(u32, Image)>,
    /// Scratch of [`Self::build_unwrapped`] (the positions as they were) and of
    /// [`Self::rewrap`] (the wrapped positions of the grains in `wrapped`).
    #[serde(skip)]
    held: Vec<[f64; 3]>,
    /// Scratch of the relabelling: the slots a wrap touches, with their image change.
    #[serde(skip)]
    moves: Vec<(u32, Image)>,
}

impl NeighborList {
    pub fn new(skin: f64) -> Self {
        Self {
            skin,
            width: 0,
            chunk_width: 1,
            count: Vec::new(),
            row_start: Vec::new(),
            slots: Vec::new(),
            scratch: Vec::new(),
            col_start: Vec::new(),
            col_slot: Vec::new(),
            ref_pos: Vec::new(),
            ref_offset: 0.0,
            off_ref: 0.0,
            table_offset: 0.0,
            d_max: 0.0,
            built: false,
            builds: 0,
            generation: 0,
            cell_start: Vec::new(),
            cell_data: CellData::default(),
            cell_of: Vec::new(),
            wrapped: Vec::new(),
            held: Vec::new(),
            moves: Vec::new(),
        }
    }

    /// A process-wide unique id of the build this list holds, 0 when it was not built in
    /// this process (then it names no build, and a cache keyed on it must be refilled).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Slots per chunk of [`CHUNK`] grains (module docs, layout).
    pub fn chunk_width(&self) -> usize {
        self.chunk_width
    }
    /// First slot of each grain's row.
    pub fn row_starts(&self) -> &[u32] {
        &self.row_start
    }
    pub fn counts(&self) -> &[u32] {
        &self.count
    }
    pub fn slots(&self) -> &[u32] {
        &self.slots
    }
    pub fn col_start(&self) -> &[u32] {
        &self.col_start
    }
    pub fn col_slots(&self) -> &[u32] {
        &self.col_slot
    }

    /// Number of stored pairs.
    pub fn len(&self) -> usize {
        self.count.iter().map(|&c| c as usize).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The 27 image shift vectors under the box's current offset, indexed by image code.
    pub fn shift_table(&self, space: &LeBox) -> [[f64; 3]; 27] {
        let off = self.off_ref + (space.offset - self.table_offset);
        let l = space.l;
        let mut t = [[0.0; 3]; 27];
        for (c, s) in t.iter_mut().enumerate() {
            let n = image_of(c as u32);
            *s = [
                n[0] as f64 * l + n[1] as f64 * off,
                n[1] as f64 * l,
                n[2] as f64 * l,
            ];
        }
        t
    }

    /// The y image count of each code, as f64 (the kernel multiplies it by the image velocity).
    pub fn image_y_table() -> [f64; 27] {
        let mut t = [0.0; 27];
        for (c, s) in t.iter_mut().enumerate() {
            *s = image_of(c as u32)[1] as f64;
        }
        t
    }

    /// Grain i's stored slots, each `j << 5 | image code` (decode with [`slot_parts`] and
    /// [`image_of`]`(v & 31)`): the raw rows, for loops where [`Self::pairs`]' decoding per
    /// pair shows in a profile.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        let b = self.row_start[i] as usize;
        &self.slots[b..b + self.count[i] as usize]
    }

    /// All stored pairs `(i, j, image of j)`, i < j.
    pub fn pairs(&self) -> impl Iterator<Item = (usize, usize, Image)> + '_ {
        (0..self.count.len()).flat_map(move |i| {
            let c = self.count[i] as usize;
            let b = self.row_start[i] as usize;
            self.slots[b..b + c].iter().map(move |&v| {
                let (j, c) = slot_parts(v);
                (i, j, image_of(c as u32))
            })
        })
    }

    /// Squared non-affine displacement of a grain at `a` that was at `b` at the last build,
    /// `dg` the strain since ([`Self::displacement_reference`]).
    #[inline(always)]
    pub fn disp2(a: &[f64; 3], b: &[f64; 3], dg: f64) -> f64 {
        let dx = a[0] - b[0] - dg * b[1];
        let dy = a[1] - b[1];
        let dz = a[2] - b[2];
        dx * dx + dy * dy + dz * dz
    }

    /// Largest squared non-affine displacement since the last build.
    fn max_disp2(&self, sys: &System) -> f64 {
        let dg = (sys.space.offset - self.ref_offset) / sys.space.l;
        let doms = par::domains(sys.n().div_ceil(CHUNK));
        if doms.len() > 1 {
            // Each domain reads the grains it moved (`par`, "Domains"); a maximum is
            // exact in any order.
            let found = std::sync::Mutex::new(0.0f64);
            par::on_domains(doms.len(), |d| {
                let g = par::grains(&doms[d], sys.n());
                let mut m: f64 = 0.0;
                for (a, b) in sys.pos[g.clone()].iter().zip(&self.ref_pos[g]) {
                    m = m.max(Self::disp2(a, b, dg));
                }
                let mut f = found.lock().unwrap_or_else(|e| e.into_inner());
                *f = f.max(m);
            });
            return found.into_inner().unwrap_or_else(|e| e.into_inner());
        }
        par::chunks(&sys.pos)
            .zip(self.ref_pos.par_chunks(CHUNK))
            .map(|(p, r)| {
                let mut m: f64 = 0.0;
                for (a, b) in p.iter().zip(r) {
                    m = m.max(Self::disp2(a, b, dg));
                }
                m
            })
            .reduce(|| 0.0, f64::max)
    }

    /// The positions of the last build and the strain since (for [`Self::disp2`]), for a
    /// caller that sweeps the positions anyway and measures the displacement on the way
    /// ([`Self::needs_rebuild_given`]); `None` where the list must be rebuilt in any case.
    pub fn displacement_reference(&self, sys: &System) -> Option<(&[[f64; 3]], f64)> {
        (self.built && self.ref_pos.len() == sys.n()).then(|| {
            let dg = (sys.space.offset - self.ref_offset) / sys.space.l;
            (&self.ref_pos[..], dg)
        })
    }

    /// Whether the list must be rebuilt before the next force evaluation.
    pub fn needs_rebuild(&self, sys: &System) -> bool {
        if !self.built || self.ref_pos.len() != sys.n() {
            return true;
        }
        self.needs_rebuild_given(sys, self.max_disp2(sys))
    }

    /// [`Self::needs_rebuild`] with the largest squared displacement `max_disp2` measured
    /// by the caller on the current positions against [`Self::displacement_reference`]
    /// (one sweep fewer per step; the same answer).
    pub fn needs_rebuild_given(&self, sys: &System, max_disp2: f64) -> bool {
        if !self.built || self.ref_pos.len() != sys.n() {
            return true;
        }
        let dg = ((sys.space.offset - self.ref_offset) / sys.space.l).abs();
        let m = max_disp2.sqrt();
        2.0 * m * (1.0 + dg) + dg * self.d_max >= self.skin
    }

    /// Grains moved to another image by the last build or [`Self::rewrap`], with the
    /// image removed (`LeBox::wrap_counted`; `n_y = +1`: left through the top). A lab-frame
    /// integrator needs the y counts for LAMMPS' `remap v`; peculiar momenta are unchanged
    /// by a wrap.
    pub fn wrapped(&self) -> &[(u32, Image)] {
        &self.wrapped
    }

    /// [`Self::needs_rebuild_given`] for a list whose reference positions have followed
    /// wraps ([`Self::rewrap`], [`Self::build_unwrapped`]): each such shift by a box vector
    /// rounds by an ulp of L, so the displacement is taken 1e-12 L larger than measured.
    pub fn needs_rebuild_lagged(&self, sys: &System, max_disp2: f64) -> bool {
        let m = max_disp2.sqrt() + 1e-12 * sys.space.l;
        self.needs_rebuild_given(sys, m * m)
    }

    /// Whether the list can follow wraps that are not its own builds ([`Self::rewrap`],
    /// [`Self::build_unwrapped`]) for grains that never stray more than `skin/2` outside
    /// the primary cell: then every relabelled image lies in −1..=1 (module docs, wraps
    /// between builds). False before the first build.
    pub fn follows_wraps(&self, l: f64) -> bool {
        self.built && l > 2.0 * (self.d_max + 2.0 * self.skin)
    }

    /// The whole box lengths `k` that reducing `offset` to `reduced` removed.
    fn frame_k(offset: f64, reduced: f64, l: f64) -> i32 {
        ((offset - reduced) / l).round() as i32
    }

    /// Wrap every grain into the primary cell as a build would (the same positions, bit
    /// for bit, and the same [`Self::wrapped`]), but keep the list: the images of the
    /// pairs of each wrapped grain, and its reference position, follow the wrap, so the
    /// pairs, their order and [`Self::needs_rebuild_given`] are unchanged (module docs).
    /// For an integrator whose wrap times are fixed by something else (LAMMPS'
    /// re-neighbouring) while the list is still valid. Returns false, and moves no grain
    /// and changes no image, where the reduced offset has changed its whole box lengths
    /// since the images' frame was set, or an image would leave −1..=1: then the caller
    /// builds.
    pub fn rewrap(&mut self, sys: &mut System) -> bool {
        if !self.built || self.ref_pos.len() != sys.n() {
            return false;
        }
        let space = sys.space;
        let l = space.l;
        let reduced = space.reduced_offset();
        // The frame of a list built now must be the stored one but for its offset.
        if Self::frame_k(space.offset, reduced, l)
            != Self::frame_k(self.table_offset, self.off_ref, l)
        {
            return false;
        }
        // Grains whose wrap changes any bit (a whole image, or a coordinate rounded onto
        // the cell's edge), wrapped as a build wraps them. A coordinate in [0, inner) has
        // c/L < 1 after rounding and is left alone by the wrap, bit for bit; only the
        // grains near or outside a face take the wrap itself.
        let inner = l * (1.0 - 1e-9);
        self.wrapped.clear();
        self.held.clear();
        let mut rounded = Vec::new();
        for (i, r) in sys.pos.iter().enumerate() {
            if r.iter().all(|&c| (0.0..inner).contains(&c)) {
                continue;
            }
            let mut w = *r;
            let n = space.wrap_counted(&mut w);
            if n != [0, 0, 0] {
                self.wrapped.push((i as u32, n));
                self.held.push(w);
            } else if w.map(f64::to_bits) != r.map(f64::to_bits) {
                rounded.push((i, w));
            }
        }
        if !self.relabel(l, -1) {
            self.wrapped.clear();
            return false;
        }
        for (&(i, _), w) in self.wrapped.iter().zip(&self.held) {
            sys.pos[i as usize] = *w;
        }
        for (i, w) in rounded {
            sys.pos[i] = w;
        }
        // The reference moves by the same image, at the offset of the build, which keeps
        // the non-affine displacement (module docs).
        for &(i, n) in &self.wrapped {
            let r = &mut self.ref_pos[i as usize];
            r[0] -= n[0] as f64 * l + n[1] as f64 * self.ref_offset;
            r[1] -= n[1] as f64 * l;
            r[2] -= n[2] as f64 * l;
        }
        self.off_ref = reduced;
        self.table_offset = space.offset;
        true
    }

    /// A build that leaves the positions where they are: the list is built from wrapped
    /// copies and its images are then moved back onto the grains' own positions, which
    /// become the reference. For an integrator that must not wrap now (LAMMPS wraps only
    /// when it re-neighbours) but whose list has gone stale; the positions must lie within
    /// `skin/2` of the primary cell and [`Self::follows_wraps`] must hold (module docs).
    /// [`Self::wrapped`] is empty afterwards: nothing was wrapped.
    pub fn build_unwrapped(&mut self, sys: &mut System) -> Result<(), NeighborError> {
        self.held.clear();
        self.held.extend_from_slice(&sys.pos);
        let frame = self.built.then_some((self.off_ref, self.table_offset));
        if let Err(e) = self.build(sys) {
            std::mem::swap(&mut sys.pos, &mut self.held);
            return Err(e);
        }
        let l = sys.space.l;
        std::mem::swap(&mut sys.pos, &mut self.held);
        let moved_back = self.relabel(l, 1);
        self.wrapped.clear();
        if !moved_back {
            self.built = false;
            return Err(NeighborError::FarOutside { l });
        }
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(&sys.pos);
        // Keep the frame of the stored images where it was (the last wrap's), so that the
        // shifts keep their bits, unless its whole box lengths differ from the new one's.
        if let Some((off, at)) = frame {
            if Self::frame_k(at, off, l) == Self::frame_k(self.table_offset, self.off_ref, l) {
                self.off_ref = off;
                self.table_offset = at;
            }
        }
        Ok(())
    }

    /// Add `sign·(m_i − m_j)` to the image of every stored pair `(i, j)`, `m_i` the image
    /// [`Self::wrapped`] lists for grain `i` (zero for the others) in the frame of the
    /// stored images, whose shifts use the reduced offset: `(n_x + k n_y, n_y, n_z)`, `k L`
    /// the whole box lengths the reduction removed. Returns false, and changes nothing,
    /// where an image would leave −1..=1. Only the rows and columns of the wrapped grains
    /// are visited.
    fn relabel(&mut self, l: f64, sign: i32) -> bool {
        let k = Self::frame_k(self.table_offset, self.off_ref, l);
        self.moves.clear();
        for &(i, n) in &self.wrapped {
            let m = [n[0] + k * n[1], n[1], n[2]];
            let i = i as usize;
            let row = self.row_start[i] as usize;
            let up = m.map(|c| sign * c);
            for s in row..row + self.count[i] as usize {
                self.moves.push((s as u32, up));
            }
            let down = m.map(|c| -sign * c);
            for &s in &self.col_slot[self.col_start[i] as usize..self.col_start[i + 1] as usize] {
                self.moves.push((s, down));
            }
        }
        // A pair of two moved grains comes twice: merge.
        self.moves.sort_unstable_by_key(|&(s, _)| s);
        let mut out = 0;
        for k in 0..self.moves.len() {
            if out > 0 && self.moves[out - 1].0 == self.moves[k].0 {
                let d = self.moves[k].1;
                for c in 0..3 {
                    self.moves[out - 1].1[c] += d[c];
                }
            } else {
                self.moves[out] = self.moves[k];
                out += 1;
            }
        }
        self.moves.truncate(out);
        for e in self.moves.iter_mut() {
            let (_, code) = slot_parts(self.slots[e.0 as usize]);
            let n = image_of(code as u32);
            let new = [n[0] + e.1[0], n[1] + e.1[1], n[2] + e.1[2]];
            if new.iter().any(|c| c.abs() > 1) {
                return false;
            }
            e.1 = new;
        }
        for &(s, n) in &self.moves {
            let v = &mut self.slots[s as usize];
            *v = (*v & !31) | code_of(n);
        }
        true
    }

    /// Wrap all positions into the primary cell and build the list.
    pub fn build(&mut self, sys: &mut System) -> Result<(), NeighborError> {
        self.build_by(sys, true, Scan::default_for_cpu())
    }

    /// [`Self::build`], by the cell search where the box holds at least three cells per
    /// edge (`cells`), with the scan `how`, else by testing every pair: all list the same
    /// slots (tested).
    fn build_by(&mut self, sys: &mut System, cells: bool, how: Scan) -> Result<(), NeighborError> {
        let space = sys.space;
        let l = space.l;
        self.wrapped.clear();
        for (i, r) in sys.pos.iter_mut().enumerate() {
            let n = space.wrap_counted(r);
            if n != [0, 0, 0] {
                self.wrapped.push((i as u32, n));
            }
        }
        let n = sys.n();
        self.d_max = sys.max_diameter();
        let cut = self.d_max + self.skin;
        if l <= 2.0 * cut {
            return Err(NeighborError::BoxTooSmall { l, cut });
        }
        let off = space.reduced_offset();
        // Cells no smaller than the cut-off, and no more of them than 8 per grain: a dilute
        // box (a hostile data file: L = 1e6) must not size a huge cell array.
        let ncell = ((l / cut).floor() as usize).min(((8 * n) as f64).cbrt() as usize);
        let brute = !cells || ncell < 3;
        if !brute {
            self.bin(sys, ncell);
        }
        let skin = self.skin;
        let half_l = 0.5 * l;
        let pos = &sys.pos;
        let diam = &sys.diam;
        let cells = CellView {
            ncell,
            cs: l / ncell as f64,
            start: &self.cell_start,
            cell_of: &self.cell_of,
        };
        // Candidates come cell row by cell row with their x image known from the cell
        // (`for_each_candidate`), so the test is the distance alone ([`near`]). Its
        // arithmetic is the same expression, in the same order, as a nearest-image search
        // would evaluate for every pair it can list, so the list does not depend on how
        // candidates are found.
        // The candidates of grain `i` into `row`, which holds `w + SLACK` slots: the first
        // `w` accepted ones are kept, and the count of all accepted ones is returned. Every
        // candidate is written to the next free slot (the first spare one once `w` are
        // taken) and kept by advancing the count, so the loop has no branch on the test:
        // about one candidate in eight passes it, too irregular to predict.
        let data = &self.cell_data;
        let scan = |i: usize, row: &mut [u32]| -> usize {
            let ri = pos[i];
            let di = diam[i];
            let w = row.len() - SLACK;
            let mut m = 0usize;
            if brute {
                for j in i + 1..n {
                    let dy = ri[1] - pos[j][1];
                    let ny = (dy / l).round() as i32;
                    let dz = ri[2] - pos[j][2];
                    let nz = (dz / l).round() as i32;
                    // |dx| < 1.5 L (positions in [0, L), reduced offset in [-L/2, L/2]),
                    // so comparisons find the nearest x image without a call to `round`.
                    let dx = ri[0] - pos[j][0] - ny as f64 * off;
                    let nx = if dx > half_l {
                        1
                    } else if dx < -half_l {
                        -1
                    } else {
                        0
                    };
                    let shift = image_shift(nx, ny, nz, off, l);
                    row[m.min(w)] = ((j as u32) << 5) | code_of([nx, ny, nz]);
                    m += near(ri, di, pos[j], diam[j], shift, skin) as usize;
                }
                return m;
            }
            #[cfg(target_arch = "x86_64")]
            if how == Scan::Avx512 {
                let p = avx512::Probe {
                    i,
                    ri,
                    di,
                    skin,
                    off,
                    l,
                    cut,
                };
                // SAFETY: `Scan::Avx512` is only chosen where the CPU has AVX-512 F and
                // VL, `data` holds the cells binned for `cells`, and `row` has `SLACK`
                // slots past `w`.
                return unsafe { avx512::scan_grain(&cells, data, p, row, w) };
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = how;
            cells.for_each_candidate(i, ri, off, cut, |run, nx, ny, nz| {
                // The shifts are hoisted out of the loop but enter each difference as the
                // same products as ever.
                let shift = image_shift(nx, ny, nz, off, l);
                let code = code_of([nx, ny, nz]);
                let (atoms, x, y, z, d) = data.slices(run);
                for k in 0..atoms.len() {
                    let j = atoms[k];
                    let ok = near(ri, di, [x[k], y[k], z[k]], d[k], shift, skin);
                    debug_assert!(
                        !ok || {
                            let dx = ri[0] - x[k] - shift[0] - shift[1];
                            dx.abs() <= half_l * (1.0 + 1e-12)
                        },
                        "x image not nearest"
                    );
                    row[m.min(w)] = (j << 5) | code;
                    m += (ok & (j as usize > i)) as usize;
                }
            });
            m
        };

        // Fill each row and sort it by neighbour id, at the width of the last build; only
        // when a row outgrows it is the width raised (with a margin) and the fill redone.
        self.count.resize(n, 0);
        let mut w = if self.width == 0 {
            DEFAULT_WIDTH
        } else {
            self.width
        };
        loop {
            // Rows of w + SLACK: the spare slots of `scan`.
            self.scratch.resize(n * (w + SLACK), 0);
            let longest = par::rows_mut(&mut self.scratch, w + SLACK)
                .zip(self.count.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, (rows, cnt))| {
                    let mut longest = 0usize;
                    for (k, (row, out)) in
                        rows.chunks_mut(w + SLACK).zip(cnt.iter_mut()).enumerate()
                    {
                        let m = scan(c * CHUNK + k, row);
                        if m <= w {
                            sort_row(how, &mut row[..m]);
                        }
                        *out = m as u32;
                        longest = longest.max(m);
                    }
                    longest
                })
                .reduce(|| 0, usize::max);
            if longest <= w {
                break;
            }
            w = longest + WIDTH_MARGIN;
        }
        self.width = w;
        // Pack the rows chunk by chunk (module docs, layout).
        let nchunks = n.div_ceil(CHUNK);
        self.row_start.resize(n, 0);
        let mut cw = 1usize;
        for (cnt, rs) in self
            .count
            .chunks(CHUNK)
            .zip(self.row_start.chunks_mut(CHUNK))
        {
            let mut at = 0usize;
            for (&m, r) in cnt.iter().zip(rs.iter_mut()) {
                *r = at as u32;
                at += m as usize;
            }
            cw = cw.max(at);
        }
        for (c, rs) in self.row_start.chunks_mut(CHUNK).enumerate() {
            for r in rs {
                *r += (c * cw) as u32;
            }
        }
        self.chunk_width = cw;
        self.slots.resize(nchunks * cw, 0);
        self.slots
            .par_chunks_mut(cw)
            .zip(self.scratch.par_chunks(CHUNK * (w + SLACK)))
            .zip(self.count.par_chunks(CHUNK))
            .with_min_len(MIN_TASK_CHUNKS)
            .for_each(|((out, rows), cnt)| {
                let mut at = 0usize;
                for (row, &m) in rows.chunks(w + SLACK).zip(cnt) {
                    let m = m as usize;
                    out[at..at + m].copy_from_slice(&row[..m]);
                    at += m;
                }
            });
        // Column (transposed) index, ascending row id within each column.
        self.col_start.clear();
        self.col_start.resize(n + 1, 0);
        for i in 0..n {
            let b = self.row_start[i] as usize;
            for &v in &self.slots[b..b + self.count[i] as usize] {
                self.col_start[slot_parts(v).0 + 1] += 1;
            }
        }
        for i in 0..n {
            self.col_start[i + 1] += self.col_start[i];
        }
        let total = self.col_start[n] as usize;
        self.col_slot.resize(total, 0);
        let mut fill: Vec<u32> = self.col_start[..n].to_vec();
        for i in 0..n {
            let b = self.row_start[i] as usize;
            for (s, &v) in self.slots[b..b + self.count[i] as usize].iter().enumerate() {
                let j = slot_parts(v).0;
                self.col_slot[fill[j] as usize] = (b + s) as u32;
                fill[j] += 1;
            }
        }
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(&sys.pos);
        self.ref_offset = space.offset;
        self.off_ref = off;
        self.table_offset = space.offset;
        self.built = true;
        self.builds += 1;
        static BUILDS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        self.generation = BUILDS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        Ok(())
    }

    /// Counting sort of the grains into cells (ascending id within a cell).
    fn bin(&mut self, sys: &System, ncell: usize) {
        let l = sys.space.l;
        let cs = l / ncell as f64;
        let nc3 = ncell * ncell * ncell;
        let idx = |x: f64| ((x / cs) as usize).min(ncell - 1);
        self.cell_of.clear();
        self.cell_of.extend(
            sys.pos
                .iter()
                .map(|r| (idx(r[0]) + ncell * (idx(r[1]) + ncell * idx(r[2]))) as u32),
        );
        self.cell_start.clear();
        self.cell_start.resize(nc3 + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..nc3 {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        let atoms = &mut self.cell_data.atoms;
        atoms.resize(sys.n(), 0);
        let mut fill: Vec<u32> = self.cell_start[..nc3].to_vec();
        for (i, &c) in self.cell_of.iter().enumerate() {
            atoms[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        self.cell_data.fill_coordinates(sys);
    }
}

/// Sort a row's slots ascending: in one AVX-512 register where the scan is AVX-512's and
/// the row holds at most 16 slots (almost all: ~4.7 on average at φ = 0.66, skin 0.1),
/// else by `sort_unstable`; integers, so the same result either way.
#[inline(always)]
fn sort_row(how: Scan, row: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if how == Scan::Avx512 && row.len() <= 16 {
        // SAFETY: `Scan::Avx512` is only chosen where the CPU has AVX-512 F; ≤ 16 slots.
        unsafe { avx512::sort16(row) };
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = how;
    row.sort_unstable();
}

/// `(n_y·offset, n_x L, n_y L, n_z L)`: the shift of image `(n_x, n_y, n_z)` as [`near`]
/// subtracts it.
#[inline(always)]
fn image_shift(nx: i32, ny: i32, nz: i32, off: f64, l: f64) -> [f64; 4] {
    [ny as f64 * off, nx as f64 * l, ny as f64 * l, nz as f64 * l]
}

/// The grains in cell order (ids, x, y, z, diameters), one array each.
#[derive(Debug, Clone, Default)]
pub(super) struct CellData {
    atoms: Vec<u32>,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    d: Vec<f64>,
}

/// The five arrays of one run of [`CellData`], all of the same length.
pub(super) type Run<'a> = (&'a [u32], &'a [f64], &'a [f64], &'a [f64], &'a [f64]);

impl CellData {
    /// The coordinates and diameters of `atoms` (set by the binning).
    fn fill_coordinates(&mut self, sys: &System) {
        let atoms = &self.atoms;
        for (c, v) in [&mut self.x, &mut self.y, &mut self.z]
            .into_iter()
            .enumerate()
        {
            v.clear();
            v.extend(atoms.iter().map(|&a| sys.pos[a as usize][c]));
        }
        self.d.clear();
        self.d.extend(atoms.iter().map(|&a| sys.diam[a as usize]));
    }

    #[inline(always)]
    pub(super) fn slices(&self, r: std::ops::Range<usize>) -> Run<'_> {
        (
            &self.atoms[r.clone()],
            &self.x[r.clone()],
            &self.y[r.clone()],
            &self.z[r.clone()],
            &self.d[r],
        )
    }
}

pub(super) struct CellView<'a> {
    ncell: usize,
    cs: f64,
    start: &'a [u32],
    cell_of: &'a [u32],
}

impl CellView<'_> {
    /// Every grain `j` in the cells that can hold an image within `cut` of grain `i`, as
    /// runs (index ranges into [`CellData`]) of grains sharing the x, y and z image counts
    /// of their cells. Across the y boundary the row of cells is displaced by the image
    /// offset, so the x range is located from `x_i` shifted by `n_y·offset` rather than
    /// from the cell index. Cells along x are consecutive in the cell order, so each
    /// stretch of the range that does not cross the x boundary is one run: no loop per
    /// cell, and the x image of every candidate is that of its stretch.
    /// The range spans fewer than `ncell` cells (L > 2 cut), so no grain comes twice, and
    /// a grain within `cut` of `i` lies in the range at its nearest image.
    #[inline(always)]
    pub(super) fn for_each_candidate(
        &self,
        i: usize,
        ri: [f64; 3],
        off: f64,
        cut: f64,
        mut f: impl FnMut(std::ops::Range<usize>, i32, i32, i32),
    ) {
        let nc = self.ncell as i64;
        let bias = (4 * nc) as f64;
        let c = self.cell_of[i] as i64;
        let cy = (c / nc) % nc;
        let cz = c / (nc * nc);
        // The x range depends on the row only through n_y: the stretches (first cell, last
        // cell, x image) for n_y = −1, 0, +1, each found once, when a row first needs it.
        let mut stretches: [Option<Stretches>; 3] = [None; 3];
        let mut find = |ny: i32| {
            *stretches[(ny + 1) as usize].get_or_insert_with(|| {
                let xc = ri[0] - ny as f64 * off;
                // floor of arguments above −4 nc, by truncation of a shifted value (no
                // call to `floor`); |xc| < 1.5 L keeps them there.
                let lo = ((xc - cut) / self.cs + bias) as i64 - 4 * nc;
                let hi = ((xc + cut) / self.cs + bias) as i64 - 4 * nc;
                // lo ≥ −nc and hi < 2 nc: at most two of the images −1, 0, +1 occur.
                let mut out = [(0, 0, 0); 2];
                let mut k = 0;
                for nx in -1..=1i64 {
                    let a = lo.max(nx * nc);
                    let b = hi.min(nx * nc + nc - 1);
                    if a <= b {
                        out[k] = (a - nx * nc, b - nx * nc, nx as i32);
                        k += 1;
                    }
                }
                (out, k)
            })
        };
        for dz in -1..=1 {
            let (z, nz) = wrap_cell(cz + dz, nc);
            for dy in -1..=1 {
                let (y, ny) = wrap_cell(cy + dy, nc);
                let row = nc * (y + nc * z);
                let (st, k) = find(ny);
                for &(a, b, nx) in &st[..k] {
                    let first = self.start[(row + a) as usize] as usize;
                    let last = self.start[(row + b + 1) as usize] as usize;
                    f(first..last, nx, ny, nz);
                }
            }
        }
    }
}

/// Up to two stretches of a cell row's x range, `(first cell, last cell, x image)`, and
/// how many there are.
type Stretches = ([(i64, i64, i32); 2], usize);

#[inline]
fn wrap_cell(c: i64, nc: i64) -> (i64, i32) {
    if c < 0 {
        (c + nc, -1)
    } else if c >= nc {
        (c - nc, 1)
    } else {
        (c, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cell search takes each candidate's x image from its cell, the brute force from
    /// the nearest image, and the AVX-512 scan tests eight candidates at once: the lists
    /// must agree slot for slot (same bits of every distance test), including pairs across
    /// the sheared y boundary at any offset, and rows that outgrow the width of the first
    /// fill (the default width is far below the 60-odd pairs of a skin of 1.5).
    #[test]
    fn cell_search_lists_the_same_slots_on_every_path() {
        let mix = [0.7, 0.8, 0.9, 1.0];
        #[cfg(target_arch = "x86_64")]
        let wide = avx512::available();
        #[cfg(not(target_arch = "x86_64"))]
        let wide = false;
        if !wide {
            eprintln!("no AVX-512 on this CPU: the AVX-512 scan is not compared");
        }
        let mut outgrew = false;
        for (n, phi, skin, gamma) in [
            (400, 0.66, 0.1, 0.0),
            (400, 0.66, 0.1, 0.31),
            (1000, 0.62, 0.3, -0.77),
            (300, 0.5, 0.05, 1.5),
            (2000, 0.64, 1.5, 0.12),
        ] {
            let mut sys = crate::prep::random_system(n, phi, &mix, 11);
            sys.space.offset = gamma * sys.space.l;
            let mut by_cells = NeighborList::new(skin);
            by_cells.build_by(&mut sys, true, Scan::Scalar).unwrap();
            let mut by_pairs = NeighborList::new(skin);
            by_pairs.build_by(&mut sys, false, Scan::Scalar).unwrap();
            let ncell = (sys.space.l / (sys.max_diameter() + skin)).floor();
            assert!(
                ncell >= 3.0,
                "n {n}: {ncell} cells per edge, no cell search"
            );
            assert!(by_cells.len() > n, "n {n}: too few pairs to test anything");
            assert_eq!(by_cells.counts(), by_pairs.counts(), "n {n}, gamma {gamma}");
            outgrew |= by_cells
                .counts()
                .iter()
                .any(|&c| c as usize > DEFAULT_WIDTH);
            assert_eq!(by_cells.slots(), by_pairs.slots(), "n {n}, gamma {gamma}");
            #[cfg(target_arch = "x86_64")]
            if wide {
                let mut by_simd = NeighborList::new(skin);
                by_simd.build_by(&mut sys, true, Scan::Avx512).unwrap();
                assert_eq!(by_simd.counts(), by_cells.counts(), "n {n}, gamma {gamma}");
                assert_eq!(by_simd.slots(), by_cells.slots(), "n {n}, gamma {gamma}");
            }
        }
        assert!(outgrew, "no row outgrew the first fill's width");
    }
}
