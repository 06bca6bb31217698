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
//!
//! **Three paths, one answer.** The paper's models (Hooke or Hertz, velocity damping or
//! none, uniform coefficients) run eight pairs at a time with AVX-512 where the CPU has it
//! (`avx512`), else four at a time with AVX2 (`avx2`); every other model, a per-type-pair
//! table, or [`KernelPath::Scalar`] runs the generic scalar kernel. All give the same bits
//! (`avx2` module docs, tests/simd.rs), so a result does not depend on the CPU a run lands
//! on.

use std::any::TypeId;
use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use crate::md::contact::damping::{none::NoDamping, velocity::Velocity};
use crate::md::contact::normal::{hertz::Hertz, hooke::Hooke};
use crate::md::contact::{
    ContactModel, ContactSpec, ContactState, DampingLaw, ModelVisitor, Normal, NormalLaw, SpecError,
};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod domain;
#[cfg(target_arch = "x86_64")]
mod gather;
use crate::md::neighbor::{slot_parts, NeighborList, CHUNK, MIN_TASK_CHUNKS};
use crate::md::par;
use crate::md::system::System;

/// The force field: a contact model with its kernel coefficients.
///
/// `k` and `eta` are the kernel coefficients `(kn, c)` of the global coefficients (for the
/// paper's models exactly k and η); `table` holds them per species pair when the scene
/// gives `pair_coeff`-style overrides, and is `None` otherwise, so that uniform
/// coefficients take the fast path with no lookup per pair.
#[derive(Debug, Clone)]
pub struct ForceField {
    pub model: ContactModel,
    pub k: f64,
    pub eta: f64,
    pub table: Option<Arc<PairTable>>,
    /// The coefficients as the user gave them (deck writer, outputs).
    pub spec: Arc<ContactSpec>,
}

/// Kernel coefficients `(kn, c)` for every ordered species pair, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PairTable {
    pub species: usize,
    pub coeffs: Vec<(f64, f64)>,
}

impl ForceField {
    /// The paper's law: normal model with stiffness k, velocity damping η.
    pub fn paper(normal: Normal, k: f64, eta: f64) -> Self {
        Self::uniform(ContactSpec::paper(normal, k, eta))
    }

    /// A spec without pair overrides (their presence is ignored: use `from_spec`).
    fn uniform(spec: ContactSpec) -> Self {
        let (k, eta) = spec.kernel_coeffs(0, 0);
        Self {
            model: spec.model,
            k,
            eta,
            table: None,
            spec: Arc::new(spec),
        }
    }

    /// The force field of a validated spec for a system of `species` species; a pair
    /// override naming a type above `species` is an error.
    pub fn from_spec(spec: &ContactSpec, species: usize) -> Result<Self, SpecError> {
        spec.validate("contact")?;
        for (i, p) in spec.pairs.iter().enumerate() {
            if p.types.iter().any(|&t| t == 0 || t as usize > species) {
                return Err(SpecError::Range {
                    field: format!("contact.pair[{i}].types"),
                    value: format!("{:?}", p.types),
                    allowed: format!("two LAMMPS types in 1..={species}"),
                });
            }
        }
        let mut ff = Self::uniform(spec.clone());
        if !spec.pairs.is_empty() {
            let mut coeffs = Vec::with_capacity(species * species);
            for si in 0..species as u32 {
                for sj in 0..species as u32 {
                    coeffs.push(spec.kernel_coeffs(si, sj));
                }
            }
            ff.table = Some(Arc::new(PairTable { species, coeffs }));
        }
        Ok(ff)
    }

    /// Kernel coefficients `(kn, c)` of one species pair (0-based).
    pub fn pair_coeffs(&self, si: u32, sj: u32) -> (f64, f64) {
        match &self.table {
            None => (self.k, self.eta),
            Some(t) => t.coeffs[si as usize * t.species + sj as usize],
        }
    }

    /// `R_eff = R_i R_j/(R_i + R_j)` of two diameters.
    #[inline(always)]
    pub fn r_eff(di: f64, dj: f64) -> f64 {
        0.5 * di * dj / (di + dj)
    }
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
    /// Elastic energy `Σ_contacts E_el(δ)` of the normal sub-model.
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

/// Which pair loop a force evaluation may use (module docs). All give the same bits;
/// `Scalar` and `Avx2` exist to show that (tests/simd.rs) and to time one against another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelPath {
    /// The widest SIMD loop the model and the CPU allow (AVX-512, AVX2), else the scalar one.
    Auto,
    /// The AVX2 loop where the model and the CPU allow it, even on a CPU with AVX-512.
    Avx2,
    /// Always the generic scalar loop.
    Scalar,
}

impl Default for KernelPath {
    /// `Auto`, unless the environment variable `GRANSHEAR_KERNEL` is `scalar` or `avx2`
    /// (read once per process; for benchmarks of one path against another).
    fn default() -> Self {
        static FROM_ENV: OnceLock<KernelPath> = OnceLock::new();
        *FROM_ENV.get_or_init(|| match std::env::var("GRANSHEAR_KERNEL") {
            Ok(v) if v.eq_ignore_ascii_case("scalar") => KernelPath::Scalar,
            Ok(v) if v.eq_ignore_ascii_case("avx2") => KernelPath::Avx2,
            _ => KernelPath::Auto,
        })
    }
}

/// The pair loop an evaluation of `ff` under `path` runs: `"avx512"`, `"avx2"` or
/// `"scalar"`.
pub fn kernel_in_use(ff: &ForceField, path: KernelPath) -> &'static str {
    struct Probe<'a>(&'a ForceField, KernelPath);
    impl ModelVisitor for Probe<'_> {
        type Output = &'static str;
        fn visit<N: NormalLaw, D: DampingLaw>(self) -> &'static str {
            match simd_law::<N, D>(self.0, self.1, 1.0) {
                Some((_, _, true)) => "avx512",
                Some((_, _, false)) => "avx2",
                None => "scalar",
            }
        }
    }
    ff.model.visit(Probe(ff, path))
}

/// `Some((hertz, damping prefactor, wide))` when the evaluation takes a SIMD loop, the
/// AVX-512 one if `wide`, else the AVX2 one.
fn simd_law<N: NormalLaw, D: DampingLaw>(
    ff: &ForceField,
    path: KernelPath,
    damp_scale: f64,
) -> Option<(bool, f64, bool)> {
    #[cfg(target_arch = "x86_64")]
    {
        if path == KernelPath::Scalar || ff.table.is_some() || !avx2::available() {
            return None;
        }
        let wide = path == KernelPath::Auto && avx512::available();
        let hertz = TypeId::of::<N>() == TypeId::of::<Hertz>();
        if !hertz && TypeId::of::<N>() != TypeId::of::<Hooke>() {
            return None;
        }
        // The prefactors of `Velocity` (c) and `NoDamping` (0), as the scalar kernel
        // forms them from `Uniform(k, η · scale)`.
        let c = if TypeId::of::<D>() == TypeId::of::<Velocity>() {
            ff.eta * damp_scale
        } else if TypeId::of::<D>() == TypeId::of::<NoDamping>() {
            0.0
        } else {
            return None;
        };
        Some((hertz, c, wide))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (ff, path, damp_scale);
        None
    }
}

/// Scratch memory of the force evaluation, kept between steps (no allocation per step).
#[derive(Debug, Default, Clone)]
pub struct ForceWorkspace {
    pair_f: Vec<[f64; 3]>,
    /// Packed `[x, y, z, 0]` positions and momenta (the SIMD loops' inputs, per step).
    pos4: Vec<[f64; 4]>,
    mom4: Vec<[f64; 4]>,
    /// Per slot: `4 i` for the grain `i` whose row holds it (its offset in `pos4`).
    /// This and the next four are per build: they depend on the list alone.
    owner: Vec<u32>,
    /// Per slot: the contact distance `0.5 (d_i + d_j)` (the AVX2 loop's).
    pair_d: Vec<f64>,
    /// The neighbour build (`NeighborList::generation`) that `owner` and `pair_d`
    /// describe, and each chunk's slot count in it; 0: none.
    slot_gen: u64,
    chunk_total: Vec<usize>,
    /// The SIMD gather's entries (`gather::GatherPlan`), per build.
    #[cfg(target_arch = "x86_64")]
    plan: gather::GatherPlan,
    partials: Vec<PairSums>,
    /// Per slot: whether the pair touched ([`touching`]) at the last [`Detail::Full`]
    /// evaluation.
    touch: Vec<bool>,
    /// Whether `touch` describes the last evaluation (false after a lean one).
    touch_valid: bool,
    /// The exchanges of an evaluation on domains (`domain`), and whether `plan` has its
    /// cross entries pointed at them (then only the domain evaluation may read it).
    #[cfg(target_arch = "x86_64")]
    domains: domain::DomainPlan,
    #[cfg(target_arch = "x86_64")]
    plan_remapped: bool,
}

/// How much of the pair sums one evaluation computes. Every result the step loop needs at
/// every step (forces, `W_xx, W_yy, W_zz, W_xy` for S and P, the energy and largest overlap
/// for the failure checks, the contact count for the cycle integrals) is computed either
/// way, bit for bit the same; only sample steps need the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detail {
    /// Everything: also `W_xz`, `W_yz` and the touching flags behind
    /// `ForceWorkspace::last_contacts`.
    #[default]
    Full,
    /// Without `W_xz`, `W_yz` (returned as NaN, so that a reader that should not be
    /// reading them shows it) and without touching flags.
    Lean,
    /// Forces, the contact count and the largest overlap only: the whole virial and the
    /// elastic energy are not formed (NaN). For minimisers (FIRE), which read nothing else
    /// and spend most of their time in this loop; the forces have the bits of `Full`'s.
    Forces,
}

/// Compute contact forces on every grain into `force` and return the pair sums. The
/// damping prefactor is multiplied by `damp_scale` (0 switches it off, as FIRE needs).
#[allow(clippy::too_many_arguments)]
pub fn compute(
    ff: &ForceField,
    damp_scale: f64,
    detail: Detail,
    path: KernelPath,
    sys: &System,
    dash: Dashpot<'_>,
    nl: &NeighborList,
    ws: &mut ForceWorkspace,
    force: &mut [[f64; 3]],
) -> PairSums {
    let mut sums = ff.model.visit(Kernel {
        ff,
        damp_scale,
        detail,
        path,
        sys,
        dash,
        nl,
        ws,
        force,
    });
    if detail == Detail::Forces {
        // Both paths skip or discard them alike, so their results keep the same bits.
        sums.virial = [f64::NAN; 6];
        sums.energy = f64::NAN;
    }
    sums
}

/// The arguments of one force evaluation, handed to the monomorphised kernel.
struct Kernel<'a, 'b> {
    ff: &'a ForceField,
    damp_scale: f64,
    detail: Detail,
    path: KernelPath,
    sys: &'a System,
    dash: Dashpot<'a>,
    nl: &'a NeighborList,
    ws: &'b mut ForceWorkspace,
    force: &'b mut [[f64; 3]],
}

impl ModelVisitor for Kernel<'_, '_> {
    type Output = PairSums;
    fn visit<N: NormalLaw, D: DampingLaw>(self) -> PairSums {
        let Kernel {
            ff,
            damp_scale,
            detail,
            path,
            sys,
            dash,
            nl,
            ws,
            force,
        } = self;
        let full = detail == Detail::Full;
        ws.touch_valid = full;
        #[cfg(target_arch = "x86_64")]
        if let Some((hertz, c, wide)) = simd_law::<N, D>(ff, path, damp_scale) {
            // No dashpot (c = 0: none in the model, or switched off) reads no momenta
            // (`avx2::group`); `Forces` forms no virial or energy.
            let damp = c != 0.0;
            let run = if hertz {
                avx2_variant::<true>(detail, damp)
            } else {
                avx2_variant::<false>(detail, damp)
            };
            return run(ff.k, c, wide, sys, dash, nl, ws, force);
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = path;
        match (&ff.table, full) {
            (None, true) => compute_model::<N, D, _, true>(
                Uniform(ff.k, ff.eta * damp_scale),
                sys,
                dash,
                nl,
                ws,
                force,
            ),
            (None, false) => compute_model::<N, D, _, false>(
                Uniform(ff.k, ff.eta * damp_scale),
                sys,
                dash,
                nl,
                ws,
                force,
            ),
            (Some(t), true) => {
                compute_model::<N, D, _, true>(Table::of(t, damp_scale), sys, dash, nl, ws, force)
            }
            (Some(t), false) => {
                compute_model::<N, D, _, false>(Table::of(t, damp_scale), sys, dash, nl, ws, force)
            }
        }
    }
}

/// Where the kernel takes a pair's coefficients from.
trait Coeffs: Sync {
    /// Whether the coefficients depend on the pair's species (else no species load).
    const PER_PAIR: bool;
    fn get(&self, si: u32, sj: u32) -> (f64, f64);
}

/// One `(kn, c)` for every pair: the fast path.
struct Uniform(f64, f64);

impl Coeffs for Uniform {
    const PER_PAIR: bool = false;
    #[inline(always)]
    fn get(&self, _si: u32, _sj: u32) -> (f64, f64) {
        (self.0, self.1)
    }
}

struct Table<'a> {
    species: usize,
    coeffs: &'a [(f64, f64)],
    damp_scale: f64,
}

impl<'a> Table<'a> {
    fn of(t: &'a PairTable, damp_scale: f64) -> Self {
        Self {
            species: t.species,
            coeffs: &t.coeffs,
            damp_scale,
        }
    }
}

impl Coeffs for Table<'_> {
    const PER_PAIR: bool = true;
    #[inline(always)]
    fn get(&self, si: u32, sj: u32) -> (f64, f64) {
        let (k, c) = self.coeffs[si as usize * self.species + sj as usize];
        (k, c * self.damp_scale)
    }
}

/// The one kernel: monomorphised per contact model, coefficient source and detail, so
/// that the uniform fast path has no species load and a lean step no extra sums.
fn compute_model<N: NormalLaw, D: DampingLaw, C: Coeffs, const FULL: bool>(
    co: C,
    sys: &System,
    dash: Dashpot<'_>,
    nl: &NeighborList,
    ws: &mut ForceWorkspace,
    force: &mut [[f64; 3]],
) -> PairSums {
    let n = sys.n();
    let cw = nl.chunk_width();
    let img = image_table(sys, nl, dash.image_vx);
    ws.size_for(n, cw, 0);
    let pos = &sys.pos;
    let diam = &sys.diam;
    let mom = dash.mom;
    let inv_m = 1.0 / sys.mass;
    let m_eff = 0.5 * sys.mass;
    let species = &sys.species;
    let srate = dash.stream_rate;
    let co = &co;

    // Pass 1: pair forces into slots, chunk partial sums.
    ws.pair_f
        .par_chunks_mut(cw)
        .zip(nl.slots().par_chunks(cw))
        .zip(nl.counts().par_chunks(CHUNK))
        .zip(nl.row_starts().par_chunks(CHUNK))
        .zip(ws.partials.par_iter_mut())
        .zip(ws.touch.par_chunks_mut(cw))
        .enumerate()
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(c, (((((pf, sl), cnt), rs), part), tf))| {
            par::mark_worker();
            let (mut wxx, mut wyy, mut wzz, mut wxy, mut wxz, mut wyz) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let (mut energy, mut contacts, mut max_overlap) = (0.0, 0u64, 0.0f64);
            if !FULL {
                (wxz, wyz) = (f64::NAN, f64::NAN);
            }
            for (kk, &m) in cnt.iter().enumerate() {
                let i = c * CHUNK + kk;
                let ri = pos[i];
                let pi = mom[i];
                let di = diam[i];
                let si = if C::PER_PAIR { species[i] } else { 0 };
                let base = rs[kk] as usize - c * cw;
                let m = m as usize;
                for (s, (&v, f)) in sl[base..base + m]
                    .iter()
                    .zip(pf[base..base + m].iter_mut())
                    .enumerate()
                {
                    let (j, c) = slot_parts(v);
                    let sh = &img[c];
                    let rj = &pos[j];
                    let dx = ri[0] - rj[0] - sh[0];
                    let dy = ri[1] - rj[1] - sh[1];
                    let dz = ri[2] - rj[2] - sh[2];
                    let rsq = dx * dx + dy * dy + dz * dz;
                    let dij = 0.5 * (di + diam[j]);
                    let t = touching(rsq, dij);
                    if FULL {
                        tf[base + s] = t;
                    }
                    if !t {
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
                    let sj = if C::PER_PAIR { species[j] } else { 0 };
                    let (k, eta) = co.get(si, sj);
                    let r_eff = if N::USES_RADIUS || D::USES_RADIUS {
                        ForceField::r_eff(di, diam[j])
                    } else {
                        0.0
                    };
                    let f_el = N::force(k, overlap, r_eff);
                    let st = ContactState {
                        overlap,
                        radius: if D::USES_RADIUS {
                            (r_eff * overlap).sqrt()
                        } else {
                            0.0
                        },
                        f_el,
                        m_eff,
                    };
                    let fmag = f_el - D::prefactor(eta, &st) * vn;
                    let (fx, fy, fz) = (fmag * nx, fmag * nyv, fmag * nz);
                    *f = [fx, fy, fz];
                    wxx += dx * fx;
                    wyy += dy * fy;
                    wzz += dz * fz;
                    wxy += dx * fy;
                    if FULL {
                        wxz += dx * fz;
                        wyz += dy * fz;
                    }
                    energy += N::energy(k, overlap, r_eff);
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

    gather(ws, nl, force, false);
    sum_partials(ws)
}

/// Per image code: shift of the image (x, y, z) and its extra x velocity, padded to 32
/// entries so that `code & 31` indexes without a bounds check.
fn image_table(sys: &System, nl: &NeighborList, image_vx: f64) -> [[f64; 4]; 32] {
    let shift = nl.shift_table(&sys.space);
    let ny_tab = NeighborList::image_y_table();
    let mut img = [[0.0f64; 4]; 32];
    for c in 0..27 {
        img[c] = [shift[c][0], shift[c][1], shift[c][2], ny_tab[c] * image_vx];
    }
    img
}

/// Pass 2: each grain gathers its force from the slots in ascending neighbour id (with
/// `simd`, the branch-free streams of `gather`, three components per AVX2 operation: the
/// same operations per component, in the same order).
fn gather(ws: &ForceWorkspace, nl: &NeighborList, force: &mut [[f64; 3]], simd: bool) {
    let pair_f = &ws.pair_f;
    let col_start = nl.col_start();
    let col_slot = nl.col_slots();
    let counts = nl.counts();
    let row_start = nl.row_starts();
    force
        .par_chunks_mut(CHUNK)
        .enumerate()
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(c, fch)| {
            #[cfg(target_arch = "x86_64")]
            if simd {
                // SAFETY: only called after `simd_law` checked AVX2 and `label_slots`
                // filled the plan for this list; `pair_f` ends in the two zero slots
                // whose first the plan pads with, and every entry names a slot below them.
                unsafe { gather::chunk(fch, ws.plan.chunk(c), pair_f.as_flattened()) };
                return;
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = simd;
            for (kk, f) in fch.iter_mut().enumerate() {
                let i = c * CHUNK + kk;
                let mut s = [0.0; 3];
                for &slot in &col_slot[col_start[i] as usize..col_start[i + 1] as usize] {
                    let p = &pair_f[slot as usize];
                    s[0] -= p[0];
                    s[1] -= p[1];
                    s[2] -= p[2];
                }
                let base = row_start[i] as usize;
                for p in &pair_f[base..base + counts[i] as usize] {
                    s[0] += p[0];
                    s[1] += p[1];
                    s[2] += p[2];
                }
                *f = s;
            }
        });
}

/// The chunk partials in chunk order.
fn sum_partials(ws: &ForceWorkspace) -> PairSums {
    let mut total = PairSums::default();
    for p in &ws.partials {
        total.add(p);
    }
    total
}

/// One [`compute_avx2`] instantiation: what `detail` forms (`SUMS`, `FULL`) and whether
/// the dashpot is read (`DAMP`).
#[cfg(target_arch = "x86_64")]
type Avx2Fn = fn(
    f64,
    f64,
    bool,
    &System,
    Dashpot<'_>,
    &NeighborList,
    &mut ForceWorkspace,
    &mut [[f64; 3]],
) -> PairSums;

/// The [`compute_avx2`] of one law for `detail` and `damp` (a non-zero dashpot prefactor).
#[cfg(target_arch = "x86_64")]
fn avx2_variant<const HERTZ: bool>(detail: Detail, damp: bool) -> Avx2Fn {
    match (detail, damp) {
        (Detail::Full, false) => compute_avx2::<HERTZ, true, true, false>,
        (Detail::Full, true) => compute_avx2::<HERTZ, true, true, true>,
        (Detail::Lean, false) => compute_avx2::<HERTZ, true, false, false>,
        (Detail::Lean, true) => compute_avx2::<HERTZ, true, false, true>,
        (Detail::Forces, false) => compute_avx2::<HERTZ, false, false, false>,
        (Detail::Forces, true) => compute_avx2::<HERTZ, false, false, true>,
    }
}

/// [`compute_model`] for the paper's laws with uniform coefficients (`simd_law`), pass 1
/// on the AVX-512 loop if `wide`, else the AVX2 one; the same bits.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
fn compute_avx2<const HERTZ: bool, const SUMS: bool, const FULL: bool, const DAMP: bool>(
    k: f64,
    c: f64,
    wide: bool,
    sys: &System,
    dash: Dashpot<'_>,
    nl: &NeighborList,
    ws: &mut ForceWorkspace,
    force: &mut [[f64; 3]],
) -> PairSums {
    let n = sys.n();
    let cw = nl.chunk_width();
    let img = image_table(sys, nl, dash.image_vx);
    let doms = par::domains(n.div_ceil(CHUNK));
    if doms.len() > 1 {
        if nl.generation() == 0
            || ws.slot_gen != nl.generation()
            || !ws.plan_remapped
            || !ws.domains.is_for(nl, &doms)
        {
            ws.size_for(n, cw, 0);
            label_slots(sys, nl, ws);
            ws.domains.make(nl, n, &doms, &ws.chunk_total, &mut ws.plan);
            ws.plan_remapped = true;
        }
        ws.size_for(n, cw, ws.domains.ghost_slots());
        check_slot_scratch(ws, nl, n);
        let inp = domain::Inputs {
            sys,
            mom: dash.mom,
            nl,
            owner: &ws.owner,
            pair_d: &ws.pair_d,
            chunk_total: &ws.chunk_total,
            img: &img,
            k,
            c,
            inv_m: 1.0 / sys.mass,
            srate: dash.stream_rate,
            wide,
        };
        // SAFETY: `simd_law` checked AVX2 (and AVX-512 where `wide`); `label_slots` and
        // `DomainPlan::make` ran for this list and these domains; `size_for` gave
        // `pair_f` the rows, the zero slots and the plan's regions.
        unsafe {
            domain::evaluate::<HERTZ, SUMS, FULL, DAMP>(
                &mut ws.domains,
                &inp,
                &ws.plan,
                &mut ws.pair_f,
                &mut ws.touch,
                &mut ws.partials,
                force,
            )
        };
        return sum_partials(ws);
    }
    ws.size_for(n, cw, 0);
    if nl.generation() == 0 || ws.slot_gen != nl.generation() || ws.plan_remapped {
        label_slots(sys, nl, ws);
        ws.plan_remapped = false;
    }
    check_slot_scratch(ws, nl, n);
    ws.pos4.resize(n, [0.0; 4]);
    ws.mom4.resize(n, [0.0; 4]);
    // Without a dashpot the loop reads no momenta, so none are packed (`mom4` is stale).
    ws.pos4
        .par_chunks_mut(CHUNK)
        .zip(ws.mom4.par_chunks_mut(CHUNK))
        .zip(sys.pos.par_chunks(CHUNK))
        .zip(dash.mom.par_chunks(CHUNK))
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(((p4, m4), p), m)| {
            for (a, b) in p4.iter_mut().zip(p) {
                *a = [b[0], b[1], b[2], 0.0];
            }
            if DAMP {
                for (a, b) in m4.iter_mut().zip(m) {
                    *a = [b[0], b[1], b[2], 0.0];
                }
            }
        });
    let (pos4, mom4) = (&ws.pos4, &ws.mom4);
    let img = &img;
    let (inv_m, srate) = (1.0 / sys.mass, dash.stream_rate);
    ws.pair_f
        .par_chunks_mut(cw)
        .zip(nl.slots().par_chunks(cw))
        .zip(ws.partials.par_iter_mut())
        .zip(ws.touch.par_chunks_mut(cw))
        .zip(ws.owner.par_chunks(cw))
        .zip(ws.pair_d.par_chunks(cw))
        .zip(ws.chunk_total.par_iter())
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|((((((pf, sl), part), tf), ow), dij), &total)| {
            par::mark_worker();
            let inp = avx2::ChunkIn {
                total,
                slots: sl,
                owner: ow,
                dij,
                pos4,
                mom4,
                img,
                k,
                c,
                inv_m,
                srate,
            };
            // SAFETY: `simd_law` checked AVX2, and AVX-512 where `wide`; the list's slots
            // index the system, and `label_slots` wrote `owner`, `pair_d` and the totals
            // for this list.
            *part = unsafe {
                if wide {
                    avx512::chunk::<HERTZ, SUMS, FULL, DAMP>(&inp, pf, tf)
                } else {
                    avx2::chunk::<HERTZ, SUMS, FULL, DAMP>(&inp, pf, tf)
                }
            };
        });
    gather(ws, nl, force, true);
    sum_partials(ws)
}

/// The unsafe loops index by the per-slot scratch unchecked: its shapes must be this list's.
#[cfg(target_arch = "x86_64")]
fn check_slot_scratch(ws: &ForceWorkspace, nl: &NeighborList, n: usize) {
    assert!(
        ws.chunk_total.len() == n.div_ceil(CHUNK)
            && ws.owner.len() == nl.slots().len()
            && ws.pair_d.len() == nl.slots().len()
            && ws.plan.covers(n),
        "per-slot scratch of another neighbour list"
    );
}

/// The AVX2 loop's per-build inputs: each slot's row within its chunk, its contact
/// distance, and each chunk's slot count, for the list `nl` (keyed on its generation).
#[cfg(target_arch = "x86_64")]
fn label_slots(sys: &System, nl: &NeighborList, ws: &mut ForceWorkspace) {
    let n = sys.n();
    let cw = nl.chunk_width();
    let nchunks = n.div_ceil(CHUNK);
    ws.owner.resize(nchunks * cw, 0);
    ws.pair_d.resize(nchunks * cw, 0.0);
    ws.chunk_total.resize(nchunks, 0);
    let diam = &sys.diam;
    ws.owner
        .par_chunks_mut(cw)
        .zip(ws.pair_d.par_chunks_mut(cw))
        .zip(ws.chunk_total.par_iter_mut())
        .zip(nl.slots().par_chunks(cw))
        .zip(nl.counts().par_chunks(CHUNK))
        .zip(nl.row_starts().par_chunks(CHUNK))
        .enumerate()
        .with_min_len(MIN_TASK_CHUNKS)
        .for_each(|(ci, (((((ow, dij), total), sl), cnt), rs))| {
            *total = avx2::label_rows(ci * CHUNK, cnt, rs, ci * cw, ow);
            avx2::contact_distances(*total, sl, ow, diam, dij);
        });
    ws.plan.fill(nl, n, 3 * nchunks * cw);
    ws.slot_gen = nl.generation();
}

/// Whether a stored pair touches: overlap `δ = d_ij − r > 0`, i.e. `r² < d_ij²`. Touching
/// is geometry, not force: a pair whose spring and dashpot cancel exactly still touches.
/// Every contact count, contact list and Hessian of the crate decides with this one test.
#[inline(always)]
pub fn touching(rsq: f64, dij: f64) -> bool {
    rsq < dij * dij
}

/// One touching pair of the current configuration, with its geometry.
#[derive(Debug, Clone, Copy)]
pub struct Touch {
    /// Grain ids, i < j.
    pub i: usize,
    pub j: usize,
    /// Separation `r_i − r_j − s(image of j)`.
    pub rij: [f64; 3],
    /// `|r_ij|²`.
    pub rsq: f64,
    /// Contact distance `d_ij = (d_i + d_j)/2`.
    pub dij: f64,
}

/// All touching pairs ([`touching`]) of the stored neighbour list, in list order
/// (ascending i, then j), read from the raw rows. The list must be current for the
/// positions. The trapezoid's contact gather runs on this every step.
pub fn touching_pairs<'a>(
    sys: &'a System,
    nl: &'a NeighborList,
) -> impl Iterator<Item = Touch> + 'a {
    let shift = nl.shift_table(&sys.space);
    (0..sys.n()).flat_map(move |i| {
        let (pi, di) = (sys.pos[i], sys.diam[i]);
        nl.row(i).iter().filter_map(move |&v| {
            let (j, c) = slot_parts(v);
            let (sh, pj) = (shift[c], sys.pos[j]);
            let rij = [
                pi[0] - pj[0] - sh[0],
                pi[1] - pj[1] - sh[1],
                pi[2] - pj[2] - sh[2],
            ];
            let rsq = rij[0] * rij[0] + rij[1] * rij[1] + rij[2] * rij[2];
            let dij = 0.5 * (di + sys.diam[j]);
            touching(rsq, dij).then_some(Touch {
                i,
                j,
                rij,
                rsq,
                dij,
            })
        })
    })
}

/// The touching pairs `(i, j)`, i < j, of the current configuration ([`touching_pairs`]).
pub fn contact_pairs(sys: &System, nl: &NeighborList) -> Vec<(usize, usize)> {
    touching_pairs(sys, nl).map(|t| (t.i, t.j)).collect()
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
    /// Size the slot arrays of both loops for `n` grains at chunk width `cw`.
    fn size_for(&mut self, n: usize, cw: usize, ghost_slots: usize) {
        let nchunks = n.div_ceil(CHUNK);
        // Two zero slots after the rows: the SIMD gather reads four doubles from a slot's
        // three, and pads its streams with the first (`gather::GatherPlan`). A shorter
        // list leaves old forces there, so they are zeroed each time. On domains, the
        // regions of the shared pair forces follow (`domain`), written before every read.
        let rows = nchunks * cw;
        self.pair_f.resize(rows + 2 + ghost_slots, [0.0; 3]);
        self.pair_f[rows..rows + 2].fill([0.0; 3]);
        // Sized in either detail (the zips want its shape), written only by a full one.
        self.touch.resize(nchunks * cw, false);
        self.partials.resize(nchunks, PairSums::default());
    }

    /// The touching pairs ([`touching`]) of the last force evaluation, i < j, in list
    /// order. Valid until the neighbour list is rebuilt, so it describes the configuration
    /// the forces were computed for even after the integrator has moved the grains on.
    ///
    /// # Panics
    /// If the last evaluation was [`Detail::Lean`] (it records no flags).
    pub fn last_contacts(&self, nl: &NeighborList) -> Vec<(usize, usize)> {
        assert!(
            self.touch_valid,
            "last_contacts after a lean force evaluation (Detail::Lean records no contacts)"
        );
        let mut out = Vec::new();
        for (i, (&c, &b)) in nl.counts().iter().zip(nl.row_starts()).enumerate() {
            for s in b as usize..b as usize + c as usize {
                if self.touch[s] {
                    out.push((i, slot_parts(nl.slots()[s]).0));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::md::contact::Normal;
    use crate::md::engine::{DashpotVelocity, Engine};
    use crate::md::space::LeBox;
    use crate::md::system::MomentumFrame;

    /// Two unit grains at separation 1/2 (overlap 1/2, normal +x exactly), separating at
    /// relative normal speed 1/2: with k = η = 1 the spring force kδ = 1/2 and the dashpot
    /// force −η v_n = −1/2 cancel exactly, and the pair must still count as touching.
    #[test]
    fn a_pair_whose_spring_and_dashpot_cancel_still_touches() {
        let sys = System {
            space: LeBox::new(10.0),
            pos: vec![[2.5, 2.0, 2.0], [2.0, 2.0, 2.0]],
            mom: vec![[0.25, 0.0, 0.0], [-0.25, 0.0, 0.0]],
            frame: MomentumFrame::Peculiar,
            diam: vec![1.0, 1.0],
            species: vec![0, 0],
            species_diameters: vec![1.0],
            mass: 1.0,
        };
        let mut eng = Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, 1.0), 0.2);
        eng.refresh_neighbors().expect("list builds");
        let pair = eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.0 });
        assert_eq!(eng.force, vec![[0.0; 3]; 2], "forces must cancel exactly");
        assert_eq!(pair.contacts, 1);
        assert_eq!(pair.max_overlap, 0.5);
        assert_eq!(eng.last_contacts(), vec![(0, 1)]);
        assert_eq!(contact_pairs(&eng.sys, &eng.nl), vec![(0, 1)]);
        let cs = crate::modulus::hessian::contacts(&eng.sys, &eng.nl, &eng.ff);
        assert_eq!((cs.len(), cs[0].i, cs[0].j, cs[0].overlap), (1, 0, 1, 0.5));
        // Without the dashpot the same pair pushes: the cancellation was the dashpot's.
        eng.compute_forces(DashpotVelocity::Off);
        assert_eq!(eng.force[0], [0.5, 0.0, 0.0]);
    }

    /// The AVX2 loop keeps per-slot data of the last list it saw (row labels, contact
    /// distances, the scaled column index), keyed on the list's build. One workspace
    /// used in turn with two lists, with a list read back from a checkpoint (no build
    /// id) and with a rebuilt list must give, bit for bit, what a fresh workspace gives.
    #[test]
    fn a_workspace_shared_by_several_lists_gives_a_fresh_ones_bits() {
        let ff = ForceField::paper(Normal::Hooke, 1.0, 1.0);
        let make = |seed: u64| {
            let mut sys = crate::prep::random_system(300, 0.55, &[0.7, 0.8, 0.9, 1.0], seed);
            for (i, p) in sys.mom.iter_mut().enumerate() {
                let x = i as f64;
                *p = [(0.37 * x).sin(), (0.61 * x).cos(), (0.23 * x).sin()];
            }
            let mut nl = NeighborList::new(0.2);
            nl.build(&mut sys).expect("list builds");
            (sys, nl)
        };
        let eval = |sys: &System, nl: &NeighborList, ws: &mut ForceWorkspace| {
            let dash = Dashpot {
                mom: &sys.mom,
                stream_rate: 0.01,
                image_vx: 0.01 * sys.space.l,
            };
            let mut f = vec![[0.0; 3]; sys.n()];
            let sums = compute(
                &ff,
                1.0,
                Detail::Full,
                KernelPath::Auto,
                sys,
                dash,
                nl,
                ws,
                &mut f,
            );
            (f, sums)
        };
        let fresh = |sys: &System, nl: &NeighborList| eval(sys, nl, &mut ForceWorkspace::default());
        let (a, nl_a) = make(1);
        let (mut b, mut nl_b) = make(2);
        let mut ws = ForceWorkspace::default();
        for (sys, nl) in [(&a, &nl_a), (&b, &nl_b), (&a, &nl_a)] {
            assert_eq!(eval(sys, nl, &mut ws), fresh(sys, nl));
        }
        // A list as a checkpoint restores it: no build id, so the workspace must refill.
        let restored: NeighborList =
            bincode::deserialize(&bincode::serialize(&nl_b).expect("serialises")).expect("reads");
        assert_eq!(restored.generation(), 0);
        assert_eq!(eval(&b, &restored, &mut ws), fresh(&b, &nl_b));
        assert_eq!(fresh(&b, &restored), fresh(&b, &nl_b));
        // A rebuild of the same list after the grains moved is another build.
        for p in b.pos.iter_mut() {
            p[0] += 0.05;
        }
        let before = nl_b.generation();
        nl_b.build(&mut b).expect("list builds");
        assert_ne!(nl_b.generation(), before);
        assert_eq!(eval(&b, &nl_b, &mut ws), fresh(&b, &nl_b));
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            assert_eq!(
                kernel_in_use(&ff, KernelPath::Auto),
                if avx512::available() {
                    "avx512"
                } else {
                    "avx2"
                },
                "the test must take a SIMD loop"
            );
        }
    }

    #[test]
    #[should_panic(expected = "lean")]
    fn contacts_after_a_lean_evaluation_are_refused() {
        let sys = crate::prep::random_system(64, 0.5, &[1.0], 1);
        let mut eng = Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, 1.0), 0.2);
        eng.refresh_neighbors().expect("list builds");
        eng.detail = Detail::Lean;
        eng.compute_forces(DashpotVelocity::Off);
        let _ = eng.last_contacts();
    }
}
