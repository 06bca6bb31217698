//! The two-grain stage of `granshear validate`: the first stage of every model's
//! cross-check against LAMMPS, before the small packing.
//!
//! 1. **Static force, every type pair**: two overlapping grains with a known overlap and
//!    relative velocity (normal and tangential parts) for each type pair of the default
//!    four-species mix (the configurations of tests/fixtures/lammps/make_fixtures.py, the
//!    ten pairs side by side in one box), `run 0` in LAMMPS; its force on every grain and
//!    its virial must equal granshear's
//!    contact force `(F_el(δ) − c_pre v_n) n_ij` (Eqs. Fel, Fdis, built from the registry's
//!    sub-models) and `Σ r_ij,a f_ij,b / V` (Eq. S:calc with V = L³), evaluated at the
//!    positions LAMMPS used (its triclinic setup moves coordinates by an ulp).
//! 2. **Head-on collision**: grains of types 1 and 4 approach each other along a direction
//!    off every axis and collide; both codes run the same data file (the oscillatory-shear
//!    deck at γ₀ = 1e-12, i.e. no shear to speak of, and granshear's LAMMPS-order mode) and
//!    their S, P and kinetic-energy traces and restitution coefficients are compared.
//!    Where a closed form exists (no damping: e = 1; Hooke with a constant damping
//!    prefactor c: e = exp(−πζ/√(1 − ζ²)), ζ = c/(2√(k m_eff))) it is reported beside.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{
    granshear_run, io_err, lammps_run, model_label, Amplitude, Case, Traces, ValidateError,
};
use crate::io::data::fmt17;
use crate::lammps::coeffs_include;
use crate::md::contact::{ContactSpec, ContactState, Damping, Normal};
use crate::run::scene::IntegratorKind;
use crate::shear::protocol::Waveform;

/// Diameters of LAMMPS types 1..4 (the default species mix).
pub const DIAMETERS: [f64; 4] = [0.7, 0.8, 0.9, 1.0];
/// Edge of the cubic periodic box of the two-grain files [d0].
pub const BOX: f64 = 6.0;
/// Time step of the collision [τ]: the collision lasts 40–200 steps.
pub const COLLISION_DT: f64 = 0.05;
/// Steps of the collision run (20 τ: every registered model's contact is over).
pub const COLLISION_STEPS: u64 = 400;
/// Approach speed |v_1 − v_2| [d0/τ] (slow enough that hertz/material at E = 1 stays
/// below the run's overlap limit, 0.3 of the smaller diameter).
pub const COLLISION_V0: f64 = 0.05;
/// Gap between the surfaces at t = 0 [d0]: 2.5 steps of approach, so that the step of
/// first contact is not decided by round-off.
pub const COLLISION_GAP: f64 = 0.00625;
/// LAMMPS types of the colliding grains (unequal sizes: R_eff is not trivial).
pub const COLLISION_TYPES: [u32; 2] = [1, 4];
/// Strain amplitude of the collision run: the deck and the scene need one; at 1e-12 the
/// shear changes nothing measurable, and both codes apply the same.
pub const COLLISION_GAMMA0: f64 = 1e-12;

/// Targets of the stage, ≈100× the largest value measured over the 18 registered models
/// (validation/REPORT.md, "Contact models"): static force and virial at LAMMPS' positions
/// (measured ≤ 4.1e-15 and ≤ 4.0e-16: round-off), the collision traces (measured
/// max|ΔS|/max|S| ≤ 7.7e-15, max|ΔP|/max|P| ≤ 6.7e-15, max|ΔKE|/KE₀ ≤ 1.4e-14) and the
/// restitution coefficient (|Δe| ≤ 6.9e-15).
pub const STATIC_TOL: f64 = 4e-13;
pub const COLLISION_TRACE_TOL: f64 = 1.5e-12;
pub const COLLISION_E_TOL: f64 = 7e-13;

/// The contact/species include file of the model for the four species.
fn coeffs_file(spec: &ContactSpec, dir: &Path) -> Result<std::path::PathBuf, ValidateError> {
    let p = dir.join("coeffs.in");
    crate::io::atomic::write_string_atomic(&p, &coeffs_include(spec, &DIAMETERS)?)
        .map_err(io_err(&p))?;
    Ok(p)
}

/// Text of a two-grain data file (the format granshear writes, lab velocities).
pub fn data_text(title: &str, types: [u32; 2], x: [[f64; 3]; 2], v: [[f64; 3]; 2]) -> String {
    grains_text(title, BOX, &types, &x, &v)
}

/// Text of a data file of `types.len()` grains in a cubic box of edge `l`.
pub fn grains_text(title: &str, l: f64, types: &[u32], x: &[[f64; 3]], v: &[[f64; 3]]) -> String {
    let mut s = format!(
        "{title} (units: lj reduced, m = k = d0 = 1)\n\n{} atoms\n4 atom types\n\n",
        types.len()
    );
    for ax in ["x", "y", "z"] {
        s += &format!("0 {} {ax}lo {ax}hi\n", fmt17(l));
    }
    s += "0 0 0 xy xz yz\n\nAtoms # sphere\n\n";
    for k in 0..types.len() {
        let d = DIAMETERS[types[k] as usize - 1];
        let rho = 1.0 / (std::f64::consts::PI / 6.0 * d * d * d);
        s += &format!(
            "{} {} {} {} {} {} {}\n",
            k + 1,
            types[k],
            fmt17(d),
            fmt17(rho),
            fmt17(x[k][0]),
            fmt17(x[k][1]),
            fmt17(x[k][2])
        );
    }
    s += "\nVelocities\n\n";
    for k in 0..types.len() {
        s += &format!(
            "{} {} {} {} 0 0 0\n",
            k + 1,
            fmt17(v[k][0]),
            fmt17(v[k][1]),
            fmt17(v[k][2])
        );
    }
    s
}

/// Type pairs (i ≤ j) of the four species, in the order 1-1, 1-2, …, 4-4.
pub fn type_pairs() -> Vec<[u32; 2]> {
    let mut v = Vec::new();
    for i in 1..=4 {
        for j in i..=4 {
            v.push([i, j]);
        }
    }
    v
}

/// The static configuration of type pair number `idx` (make_fixtures.py): grain 2 at
/// distance d_IJ − δ from grain 1 along n = (2, 3, 6)/7, overlap δ = 0.01 (1 + idx/4),
/// normal relative velocity −0.04 + 0.006 idx (approaching, then receding) and a
/// tangential one 0.02 that a frictionless contact must ignore.
pub fn static_config(pair: [u32; 2], idx: usize) -> ([[f64; 3]; 2], [[f64; 3]; 2]) {
    let n = [2.0 / 7.0, 3.0 / 7.0, 6.0 / 7.0];
    let s13 = 13f64.sqrt();
    let t = [3.0 / s13, -2.0 / s13, 0.0];
    let x1 = [2.0, 1.5, 1.25];
    let v1 = [0.01, -0.02, 0.03];
    let delta = 0.01 * (1.0 + 0.25 * idx as f64);
    let vn = -0.04 + 0.006 * idx as f64;
    let vt = 0.02;
    let r = 0.5 * (DIAMETERS[pair[0] as usize - 1] + DIAMETERS[pair[1] as usize - 1]) - delta;
    let x2 = [0, 1, 2].map(|a| x1[a] + r * n[a]);
    let v2 = [0, 1, 2].map(|a| v1[a] + vn * n[a] + vt * t[a]);
    ([x1, x2], [v1, v2])
}

/// `run 0` of a data file: per-atom dump and the virial.
pub const RUN0_DECK: &str = "\
units lj
atom_style sphere
boundary p p p
comm_modify vel yes
read_data ${data}
include ${coeffs}
compute pv all pressure NULL virial
thermo_style custom step c_pv[1] c_pv[2] c_pv[3] c_pv[4] c_pv[5] c_pv[6]
thermo_modify norm no format float %.17g
dump d all custom 1 forces.dump id type mass radius x y z vx vy vz fx fy fz
dump_modify d format float %.17g sort id
run 0
";

/// What LAMMPS reports for a `run 0`.
#[derive(Debug, Clone)]
pub struct Run0 {
    /// Per atom id: dump column → value.
    pub atoms: HashMap<usize, HashMap<String, f64>>,
    /// xx yy zz xy xz yz of `compute pressure NULL virial` (divided by V).
    pub virial: [f64; 6],
}

/// Run [`RUN0_DECK`] in `dir` on `data` with the include file `coeffs`.
pub fn run0(lmp: &Path, dir: &Path, data: &Path, coeffs: &Path) -> Result<Run0, ValidateError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let deck = dir.join("in.two_grain");
    std::fs::write(&deck, RUN0_DECK).map_err(io_err(&deck))?;
    let out = Command::new(lmp)
        .current_dir(dir)
        .args([
            "-in",
            "in.two_grain",
            "-log",
            "log.lammps",
            "-screen",
            "none",
        ])
        .args(["-nocite", "-var", "data"])
        .arg(data)
        .arg("-var")
        .arg("coeffs")
        .arg(coeffs)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|e| ValidateError::Other(format!("running {}: {e}", lmp.display())))?;
    let log = std::fs::read_to_string(dir.join("log.lammps")).unwrap_or_default();
    if !out.status.success() {
        return Err(ValidateError::Other(format!(
            "LAMMPS run 0 failed ({}) on {}:\n{}",
            out.status,
            data.display(),
            log.lines().rev().take(15).collect::<Vec<_>>().join("\n")
        )));
    }
    let bad = |what: &str| ValidateError::Other(format!("{}: {what}", dir.display()));
    let mut lines = log.lines();
    lines
        .find(|l| l.split_whitespace().next() == Some("Step"))
        .ok_or_else(|| bad("no thermo header in log.lammps"))?;
    let vals: Vec<f64> = lines
        .next()
        .ok_or_else(|| bad("no thermo line"))?
        .split_whitespace()
        .map(|s| s.parse().map_err(|_| bad("thermo line not numeric")))
        .collect::<Result<_, _>>()?;
    if vals.len() < 7 {
        return Err(bad("thermo line too short"));
    }
    let virial = [vals[1], vals[2], vals[3], vals[4], vals[5], vals[6]];
    let frames = crate::io::dump::read_dump(&dir.join("forces.dump"))
        .map_err(|e| ValidateError::Other(e.to_string()))?;
    let f = frames.first().ok_or_else(|| bad("empty dump"))?;
    let id = f.column("id").ok_or_else(|| bad("dump lacks id"))?;
    let atoms = f
        .rows
        .iter()
        .map(|r| {
            let m: HashMap<String, f64> =
                f.columns.iter().cloned().zip(r.iter().copied()).collect();
            (r[id] as usize, m)
        })
        .collect();
    Ok(Run0 { atoms, virial })
}

/// granshear's contact between grain 1 and grain 2.
#[derive(Debug, Clone, Copy)]
pub struct PairForce {
    /// Force on grain 1.
    pub f1: [f64; 3],
    /// Σ r_12,a f_1,b / V: xx yy zz xy xz yz.
    pub virial: [f64; 6],
    pub overlap: f64,
    /// (v_1 − v_2)·n_12.
    pub vn: f64,
}

/// The contact force of the model's registry entries (what the kernel computes, Eqs. Fel
/// and Fdis with the damping sub-model's prefactor) for `r12 = x_1 − x_2`, grains of
/// mass 1.
pub fn pair_force(
    spec: &ContactSpec,
    types: [u32; 2],
    r12: [f64; 3],
    v: [[f64; 3]; 2],
    volume: f64,
) -> PairForce {
    let d = types.map(|t| DIAMETERS[t as usize - 1]);
    let r = (r12[0] * r12[0] + r12[1] * r12[1] + r12[2] * r12[2]).sqrt();
    let n = r12.map(|c| c / r);
    let overlap = 0.5 * (d[0] + d[1]) - r;
    let vn: f64 = (0..3).map(|a| (v[0][a] - v[1][a]) * n[a]).sum();
    let (kn, c) = spec.kernel_coeffs(types[0] - 1, types[1] - 1);
    // R_eff = R_i R_j/(R_i + R_j), as the kernel.
    let r_eff = 0.5 * d[0] * d[1] / (d[0] + d[1]);
    let f_el = spec.model.normal.force(kn, overlap, r_eff);
    let st = ContactState {
        overlap,
        radius: (r_eff * overlap).sqrt(),
        f_el,
        m_eff: 0.5,
    };
    let fmag = f_el - spec.model.damping.prefactor(c, &st) * vn;
    let f1 = n.map(|c| fmag * c);
    let p = |a: usize, b: usize| r12[a] * f1[b] / volume;
    PairForce {
        f1,
        virial: [p(0, 0), p(1, 1), p(2, 2), p(0, 1), p(0, 2), p(1, 2)],
        overlap,
        vn,
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `a − b` under the minimum image of an untilted cubic box of edge `l`.
fn min_image(a: [f64; 3], b: [f64; 3], l: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| {
        let d = a[k] - b[k];
        d - (d / l).round() * l
    })
}

/// Result of the static check over every type pair.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StaticCheck {
    pub pairs: usize,
    /// Largest |f_LAMMPS − f_granshear|/|f| over both grains and every pair.
    pub max_rel_force: f64,
    /// |W_LAMMPS − W_granshear| / max|W| over the six components of the virial summed
    /// over the pairs.
    pub max_rel_virial: f64,
    /// The type pair of the largest force difference.
    pub worst_pair: [u32; 2],
}

/// Force difference of one `run 0` of two grains in the box of edge [`BOX`] (at LAMMPS'
/// positions and velocities): (force, virial).
pub fn compare_run0(spec: &ContactSpec, types: [u32; 2], res: &Run0) -> (f64, f64) {
    let (ef, exp) = compare_pair(spec, types, res, [1, 2], BOX);
    let vs = exp.virial.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let ev = (0..6)
        .map(|k| (res.virial[k] - exp.virial[k]).abs())
        .fold(0.0, f64::max)
        / vs;
    (ef, ev)
}

/// Force difference of the pair of atom ids `ids` in a `run 0` (box of edge `l`), and
/// granshear's contact.
fn compare_pair(
    spec: &ContactSpec,
    types: [u32; 2],
    res: &Run0,
    ids: [usize; 2],
    l: f64,
) -> (f64, PairForce) {
    let a = ids.map(|i| &res.atoms[&i]);
    let pos = a.map(|m| [m["x"], m["y"], m["z"]]);
    let vel = a.map(|m| [m["vx"], m["vy"], m["vz"]]);
    let f = a.map(|m| [m["fx"], m["fy"], m["fz"]]);
    let exp = pair_force(spec, types, min_image(pos[0], pos[1], l), vel, l * l * l);
    let scale = norm(&exp.f1);
    let e1 = norm(&[0, 1, 2].map(|k| f[0][k] - exp.f1[k])) / scale;
    let e2 = norm(&[0, 1, 2].map(|k| f[1][k] + exp.f1[k])) / scale;
    (e1.max(e2), exp)
}

/// Edge of the box holding all ten static pairs, 4 d0 apart (no contact between pairs).
const STATIC_BOX: f64 = 20.0;

/// The static check of one model: the ten type pairs of [`static_config`], each shifted
/// to its own place in one box, in ONE `run 0` (a LAMMPS start costs more than the
/// run). Forces are compared pair by pair, the virial as the sum over the pairs.
pub fn static_check(
    spec: &ContactSpec,
    lmp: &Path,
    dir: &Path,
) -> Result<StaticCheck, ValidateError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let coeffs = coeffs_file(spec, dir)?;
    let pairs = type_pairs();
    let (mut types, mut xs, mut vs) = (Vec::new(), Vec::new(), Vec::new());
    for (idx, pair) in pairs.iter().enumerate() {
        let (x, v) = static_config(*pair, idx);
        let shift = [4.0 * (idx % 5) as f64, 4.0 * (idx / 5) as f64, 0.0];
        for k in 0..2 {
            types.push(pair[k]);
            xs.push([0, 1, 2].map(|a| x[k][a] + shift[a]));
            vs.push(v[k]);
        }
    }
    let data = dir.join("static_pairs.data");
    let text = grains_text(
        "granshear two-grain check: the ten type pairs, 4 d0 apart",
        STATIC_BOX,
        &types,
        &xs,
        &vs,
    );
    std::fs::write(&data, text).map_err(io_err(&data))?;
    let res = run0(lmp, dir, &data, &coeffs)?;
    let mut out = StaticCheck {
        pairs: 0,
        max_rel_force: 0.0,
        max_rel_virial: 0.0,
        worst_pair: pairs[0],
    };
    let mut w = [0.0f64; 6];
    for (idx, pair) in pairs.iter().enumerate() {
        let (ef, exp) = compare_pair(spec, *pair, &res, [2 * idx + 1, 2 * idx + 2], STATIC_BOX);
        if ef > out.max_rel_force {
            out.worst_pair = *pair;
        }
        out.max_rel_force = out.max_rel_force.max(ef);
        for k in 0..6 {
            w[k] += exp.virial[k];
        }
        out.pairs += 1;
    }
    let scale = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    out.max_rel_virial = (0..6)
        .map(|k| (res.virial[k] - w[k]).abs())
        .fold(0.0, f64::max)
        / scale;
    Ok(out)
}

/// The collision run as a validation case (`kind` = two grains, N = 2).
pub fn collision_case(spec: &ContactSpec) -> Case {
    Case {
        name: format!("{}_two_grain", model_label(spec)),
        contact: spec.clone(),
        protocol: Waveform::Cosine,
        phi: 0.0,
        gamma0: COLLISION_GAMMA0,
        omega: 2.0 * std::f64::consts::PI / (COLLISION_STEPS as f64 * COLLISION_DT),
        n: 2,
        kind: Amplitude::TwoGrain,
        seeds: vec![1],
        convergence: false,
    }
}

/// The collision's data file text: the grains' surfaces [`COLLISION_GAP`] apart along
/// n = (2, 3, 6)/7, each moving towards the other at [`COLLISION_V0`]/2 (centre of mass
/// at rest, so the kinetic energy is that of the relative motion).
pub fn collision_data() -> String {
    let n = [2.0 / 7.0, 3.0 / 7.0, 6.0 / 7.0];
    let t = COLLISION_TYPES;
    let r0 = 0.5 * (DIAMETERS[t[0] as usize - 1] + DIAMETERS[t[1] as usize - 1]) + COLLISION_GAP;
    let c = 0.5 * BOX;
    let x1 = n.map(|a| c - 0.5 * r0 * a);
    let x2 = n.map(|a| c + 0.5 * r0 * a);
    let v1 = n.map(|a| 0.5 * COLLISION_V0 * a);
    let v2 = n.map(|a| -0.5 * COLLISION_V0 * a);
    data_text(
        "granshear two-grain collision: types 1 and 4, head-on along (2,3,6)/7",
        t,
        [x1, x2],
        [v1, v2],
    )
}

/// The restitution coefficient in closed form, where the model has one: 1 without
/// damping; for Hooke with a damping prefactor that does not depend on the overlap (the
/// damped linear oscillator) exp(−πζ/√(1 − ζ²)), ζ = c/(2√(k m_eff)), 0 when ζ ≥ 1.
pub fn closed_form_restitution(spec: &ContactSpec) -> Option<f64> {
    if spec.model.damping == Damping::None {
        return Some(1.0);
    }
    if spec.model.normal != Normal::Hooke {
        return None;
    }
    let t = COLLISION_TYPES;
    let (kn, c) = spec.kernel_coeffs(t[0] - 1, t[1] - 1);
    let m_eff = 0.5;
    let pre = |delta: f64| {
        spec.model.damping.prefactor(
            c,
            &ContactState {
                overlap: delta,
                radius: (0.2 * delta).sqrt(),
                f_el: kn * delta,
                m_eff,
            },
        )
    };
    let c0 = pre(1e-3);
    if (pre(0.1) - c0).abs() > 1e-14 * c0.abs() {
        return None;
    }
    let zeta = c0 / (2.0 * (kn * m_eff).sqrt());
    Some(if zeta >= 1.0 {
        0.0
    } else {
        (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
    })
}

/// Collision traces of both codes compared.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CollisionDiff {
    pub steps: usize,
    /// max|ΔS| / max|S|.
    pub ds_rel: f64,
    /// max|ΔP| / max|P|.
    pub dp_rel: f64,
    /// max|ΔKE| / KE(0).
    pub dke_rel: f64,
    /// √(KE_end/KE_0) of each code.
    pub e_lammps: f64,
    pub e_granshear: f64,
    pub de: f64,
    pub e_closed: Option<f64>,
    /// Steps with a nonzero virial (the contact) in LAMMPS' trace.
    pub contact_steps: usize,
}

/// Compare the collision traces of granshear (`g`) and LAMMPS (`l`).
pub fn compare_collision(g: &Traces, l: &Traces, e_closed: Option<f64>) -> CollisionDiff {
    let n = g.s.len().min(l.s.len());
    let maxabs = |v: &[f64]| v[..n].iter().fold(0.0f64, |a, &x| a.max(x.abs()));
    let maxdiff = |a: &[f64], b: &[f64]| (0..n).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max);
    let ke0 = l.ke[0];
    let e_l = (l.ke[n - 1] / ke0).sqrt();
    let e_g = (g.ke[n - 1] / g.ke[0]).sqrt();
    // P = (virial + kinetic)/V: the contact is where P differs from the kinetic part.
    let contact_steps = (0..n)
        .filter(|&k| {
            (l.p[k] - 2.0 * l.ke[k] / (3.0 * BOX * BOX * BOX)).abs() > 1e-12 * l.p[k].abs()
        })
        .count();
    CollisionDiff {
        steps: n,
        ds_rel: maxdiff(&g.s, &l.s) / maxabs(&l.s),
        dp_rel: maxdiff(&g.p, &l.p) / maxabs(&l.p),
        dke_rel: maxdiff(&g.ke, &l.ke) / ke0,
        e_lammps: e_l,
        e_granshear: e_g,
        de: (e_l - e_g).abs(),
        e_closed,
        contact_steps,
    }
}

impl CollisionDiff {
    pub fn pass(&self) -> bool {
        self.ds_rel <= COLLISION_TRACE_TOL
            && self.dp_rel <= COLLISION_TRACE_TOL
            && self.dke_rel <= COLLISION_TRACE_TOL
            && self.de <= COLLISION_E_TOL
    }
}

/// The two-grain stage of one model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TwoGrainResult {
    pub model: String,
    pub coeffs: String,
    pub static_check: StaticCheck,
    pub collision: CollisionDiff,
    pub pass: bool,
    pub wall_s: f64,
}

/// Run both parts of the stage for `spec` in `work`.
pub fn run_stage(
    spec: &ContactSpec,
    lmp: &Path,
    work: &Path,
) -> Result<TwoGrainResult, ValidateError> {
    let t0 = Instant::now();
    let case = collision_case(spec);
    let dir = work.join(&case.name);
    let st = static_check(spec, lmp, &dir.join("static"))?;
    let (g, l) = collision_runs(&case, lmp, &dir.join("collision"))?;
    let col = compare_collision(&g, &l, closed_form_restitution(spec));
    let pass = st.max_rel_force <= STATIC_TOL && st.max_rel_virial <= STATIC_TOL && col.pass();
    Ok(TwoGrainResult {
        model: spec.model.to_string(),
        coeffs: spec.coeffs_in_words(),
        static_check: st,
        collision: col,
        pass,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// The collision in both codes (granshear's LAMMPS-order mode): (granshear, LAMMPS).
pub fn collision_runs(
    case: &Case,
    lmp: &Path,
    dir: &Path,
) -> Result<(Traces, Traces), ValidateError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let data = dir.join("collision.data");
    std::fs::write(&data, collision_data()).map_err(io_err(&data))?;
    let coeffs = coeffs_file(&case.contact, dir)?;
    let l = lammps_run(
        case,
        &data,
        &coeffs,
        COLLISION_DT,
        true,
        &dir.join("lammps"),
        lmp,
    )?;
    let g = granshear_run(
        case,
        &data,
        COLLISION_DT,
        IntegratorKind::Lammps,
        true,
        &dir.join("lammps_mode"),
    )?;
    Ok((g.0, l.0))
}
