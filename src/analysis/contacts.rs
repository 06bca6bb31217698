//! Contact-network breakdown (Fig. conf): which contacts of the γ = 0 configuration are
//! broken at a later strain, and a LAMMPS dump with a per-grain "lost a contact" flag for
//! OVITO.
//!
//! Inputs, independent of the engine:
//! - a contact CSV, one row per contact: `snapshot,gamma,i,j` (snapshot index ≥ 0, its strain
//!   γ, grain ids i ≠ j; a row with empty i and j records a snapshot without contacts); the
//!   snapshot with the smallest index is the reference;
//! - or LAMMPS text dumps (`ITEM: TIMESTEP`, `NUMBER OF ATOMS`, `BOX BOUNDS` orthogonal
//!   `pp pp pp` or triclinic `xy xz yz pp pp pp`, `ATOMS` with columns `id`, `type`,
//!   `diameter` (or `radius`) and `x y z`, `xu yu zu` or scaled `xs ys zs`, in any order).
//!   Contacts are computed from positions: grains i, j touch if r_ij < (d_i + d_j)/2, with
//!   r_ij the minimum image under the box tilt (fractional coordinates rounded, valid while
//!   the largest diameter is below half of every perpendicular box width), found with a cell
//!   list in fractional coordinates. The strain of a dump frame is taken as γ = xy/ly (the
//!   Lees–Edwards tilt of a box that started orthogonal).
//!
//! The broken fraction is |C0 \ C(γ)| / |C0| for the reference contact set C0.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Write;
use std::path::Path;

use super::{column_key, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::io::dump::DumpFrame;
use crate::plot::{write_figure, Panel, Series, Style};

/// A periodic (possibly triclinic) LAMMPS box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBox {
    pub lo: [f64; 3],
    /// Edge lengths lx, ly, lz.
    pub len: [f64; 3],
    pub xy: f64,
    pub xz: f64,
    pub yz: f64,
    pub triclinic: bool,
}

impl SimBox {
    /// Fractional coordinates of a Cartesian point.
    pub fn to_frac(&self, r: [f64; 3]) -> [f64; 3] {
        let [lx, ly, lz] = self.len;
        let d = [r[0] - self.lo[0], r[1] - self.lo[1], r[2] - self.lo[2]];
        let sz = d[2] / lz;
        let sy = (d[1] - self.yz * sz) / ly;
        let sx = (d[0] - self.xy * sy - self.xz * sz) / lx;
        [sx, sy, sz]
    }
    pub fn to_cart_delta(&self, s: [f64; 3]) -> [f64; 3] {
        let [lx, ly, lz] = self.len;
        [
            lx * s[0] + self.xy * s[1] + self.xz * s[2],
            ly * s[1] + self.yz * s[2],
            lz * s[2],
        ]
    }
    /// Perpendicular widths of the box along its three lattice directions.
    pub fn widths(&self) -> [f64; 3] {
        let a = [self.len[0], 0.0, 0.0];
        let b = [self.xy, self.len[1], 0.0];
        let c = [self.xz, self.yz, self.len[2]];
        let cross = |u: [f64; 3], v: [f64; 3]| {
            [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ]
        };
        let norm = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let vol = self.len[0] * self.len[1] * self.len[2];
        [
            vol / norm(cross(b, c)),
            vol / norm(cross(c, a)),
            vol / norm(cross(a, b)),
        ]
    }
    /// Strain of the frame, xy/ly.
    pub fn gamma(&self) -> f64 {
        self.xy / self.len[1]
    }
    fn bounds_text(&self) -> String {
        let [lx, ly, lz] = self.len;
        let (xlo, ylo, zlo) = (self.lo[0], self.lo[1], self.lo[2]);
        if self.triclinic {
            let (xy, xz, yz) = (self.xy, self.xz, self.yz);
            let xlo_b = xlo + 0f64.min(xy).min(xz).min(xy + xz);
            let xhi_b = xlo + lx + 0f64.max(xy).max(xz).max(xy + xz);
            let ylo_b = ylo + 0f64.min(yz);
            let yhi_b = ylo + ly + 0f64.max(yz);
            format!("ITEM: BOX BOUNDS xy xz yz pp pp pp\n{xlo_b:.16e} {xhi_b:.16e} {xy:.16e}\n{ylo_b:.16e} {yhi_b:.16e} {xz:.16e}\n{zlo:.16e} {:.16e} {yz:.16e}\n", zlo + lz)
        } else {
            format!("ITEM: BOX BOUNDS pp pp pp\n{xlo:.16e} {:.16e}\n{ylo:.16e} {:.16e}\n{zlo:.16e} {:.16e}\n", xlo + lx, ylo + ly, zlo + lz)
        }
    }
}

/// One dump frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub timestep: u64,
    pub sim_box: SimBox,
    pub ids: Vec<u64>,
    pub types: Vec<i64>,
    pub diameters: Vec<f64>,
    pub pos: Vec<[f64; 3]>,
}

pub fn read_dump(path: &Path) -> Result<Vec<Frame>, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_dump(&text, &path.display().to_string())
}

/// Parse all frames of a LAMMPS text dump with granshear's one dump parser
/// ([`crate::io::dump::parse_dump`]) and take what the breakdown needs from each.
pub fn parse_dump(text: &str, label: &str) -> Result<Vec<Frame>, AnalysisError> {
    let frames = crate::io::dump::parse_dump(text, label).map_err(|e| AnalysisError::Format {
        path: label.to_string(),
        msg: format!("line {}: {}", e.line, e.msg),
    })?;
    frames_of_dump(&frames, label)
}

/// The breakdown's view of parsed dump frames: a fully periodic box and the columns `id`,
/// `diameter` (or `radius`), positions; `type` optional (1 without it).
pub fn frames_of_dump(frames: &[DumpFrame], label: &str) -> Result<Vec<Frame>, AnalysisError> {
    let err = |line: usize, msg: String| AnalysisError::Format {
        path: label.to_string(),
        msg: format!("line {line}: {msg}"),
    };
    frames
        .iter()
        .map(|f| {
            if !f.periodic() {
                return Err(err(
                    f.atoms_line - 4,
                    format!(
                        "boundary `{}`: only fully periodic boxes (pp pp pp) are supported",
                        f.boundary.join(" ")
                    ),
                ));
            }
            let cols: Vec<String> = f.columns.iter().map(|c| column_key(c)).collect();
            let find = |n: &str| cols.iter().position(|c| c == n);
            let id_c =
                find("id").ok_or_else(|| err(f.atoms_line, "ATOMS needs an `id` column".into()))?;
            let (d_c, scale) = match (find("diameter"), find("radius")) {
                (Some(c), _) => (c, 1.0),
                (None, Some(c)) => (c, 2.0),
                _ => {
                    return Err(err(
                        f.atoms_line,
                        "ATOMS needs a `diameter` (or `radius`) column".into(),
                    ))
                }
            };
            let pos = f.positions().ok_or_else(|| {
                err(
                    f.atoms_line,
                    "ATOMS needs position columns x y z (or xu yu zu, or xs ys zs)".into(),
                )
            })?;
            let ty_c = find("type");
            let sim_box = SimBox {
                lo: f.lo,
                len: [0, 1, 2].map(|a| f.hi[a] - f.lo[a]),
                xy: f.xy,
                xz: f.xz,
                yz: f.yz,
                triclinic: f.triclinic,
            };
            Ok(Frame {
                timestep: f.timestep,
                sim_box,
                ids: f.rows.iter().map(|r| r[id_c] as u64).collect(),
                types: f
                    .rows
                    .iter()
                    .map(|r| ty_c.map_or(1, |c| r[c] as i64))
                    .collect(),
                diameters: f.rows.iter().map(|r| r[d_c] * scale).collect(),
                pos: pos
                    .iter()
                    .map(|p| [p[0] + f.lo[0], p[1] + f.lo[1], p[2] + f.lo[2]])
                    .collect(),
            })
        })
        .collect()
}

/// Contacts of a frame as sorted (id_i, id_j), id_i < id_j.
pub fn frame_contacts(fr: &Frame) -> Result<Vec<(u64, u64)>, AnalysisError> {
    let n = fr.ids.len();
    if n < 2 {
        return Ok(Vec::new());
    }
    let dmax = fr.diameters.iter().copied().fold(0.0, f64::max);
    let w = fr.sim_box.widths();
    if w.iter().any(|&x| dmax >= 0.5 * x) {
        return Err(AnalysisError::Data(format!(
            "largest diameter {dmax} is not below half the box widths {w:?}; minimum image undefined"
        )));
    }
    let frac: Vec<[f64; 3]> = fr
        .pos
        .iter()
        .map(|&r| {
            let s = fr.sim_box.to_frac(r);
            [
                s[0] - s[0].floor(),
                s[1] - s[1].floor(),
                s[2] - s[2].floor(),
            ]
        })
        .collect();
    // At most about one cell per grain along each axis: a huge box of few grains must not
    // size a huge cell array.
    let cap = ((n as f64).cbrt().ceil() as usize).clamp(3, 200);
    let nc: [usize; 3] = [0, 1, 2].map(|k| ((w[k] / dmax).floor() as usize).clamp(1, cap));
    let mut out = Vec::new();
    let test = |a: usize, b: usize, out: &mut Vec<(u64, u64)>| {
        let mut ds = [
            frac[b][0] - frac[a][0],
            frac[b][1] - frac[a][1],
            frac[b][2] - frac[a][2],
        ];
        for v in &mut ds {
            *v -= v.round();
        }
        let d = fr.sim_box.to_cart_delta(ds);
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let dij = 0.5 * (fr.diameters[a] + fr.diameters[b]);
        if r2 < dij * dij {
            let (x, y) = (fr.ids[a], fr.ids[b]);
            out.push((x.min(y), x.max(y)));
        }
    };
    if nc.iter().any(|&c| c < 3) {
        for a in 0..n {
            for b in a + 1..n {
                test(a, b, &mut out);
            }
        }
    } else {
        let cell_of = |s: [f64; 3]| -> [usize; 3] {
            [0, 1, 2].map(|k| ((s[k] * nc[k] as f64) as usize).min(nc[k] - 1))
        };
        let flat = |c: [usize; 3]| (c[0] * nc[1] + c[1]) * nc[2] + c[2];
        let mut cells: Vec<Vec<usize>> = vec![Vec::new(); nc[0] * nc[1] * nc[2]];
        for (a, s) in frac.iter().enumerate() {
            cells[flat(cell_of(*s))].push(a);
        }
        for (a, s) in frac.iter().enumerate() {
            let c = cell_of(*s);
            for dx in [nc[0] - 1, 0, 1] {
                for dy in [nc[1] - 1, 0, 1] {
                    for dz in [nc[2] - 1, 0, 1] {
                        let cc = [
                            (c[0] + dx) % nc[0],
                            (c[1] + dy) % nc[1],
                            (c[2] + dz) % nc[2],
                        ];
                        for &b in &cells[flat(cc)] {
                            if b > a {
                                test(a, b, &mut out);
                            }
                        }
                    }
                }
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// One later configuration compared with the reference.
#[derive(Debug, Clone)]
pub struct Breakdown {
    /// Snapshot index (contact CSV) or timestep (dump).
    pub label: u64,
    pub gamma: f64,
    pub reference_contacts: usize,
    pub contacts: usize,
    pub broken: usize,
    /// Grains that lost at least one reference contact, per id (count of lost contacts).
    pub lost: HashMap<u64, u32>,
    pub grains: usize,
}

impl Breakdown {
    pub fn fraction_broken(&self) -> f64 {
        self.broken as f64 / self.reference_contacts.max(1) as f64
    }
}

/// Compare a later contact set with the reference set.
pub fn compare(
    reference: &[(u64, u64)],
    now: &[(u64, u64)],
    label: u64,
    gamma: f64,
    grains: usize,
) -> Breakdown {
    let now_set: HashSet<(u64, u64)> = now.iter().copied().collect();
    let mut lost: HashMap<u64, u32> = HashMap::new();
    let mut broken = 0;
    for &(i, j) in reference {
        if !now_set.contains(&(i, j)) {
            broken += 1;
            *lost.entry(i).or_default() += 1;
            *lost.entry(j).or_default() += 1;
        }
    }
    Breakdown {
        label,
        gamma,
        reference_contacts: reference.len(),
        contacts: now.len(),
        broken,
        lost,
        grains,
    }
}

/// A snapshot of the contact CSV.
#[derive(Debug, Clone)]
pub struct ContactSnapshot {
    pub snapshot: u64,
    pub gamma: f64,
    pub pairs: Vec<(u64, u64)>,
}

pub fn read_contact_csv(path: &Path) -> Result<Vec<ContactSnapshot>, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_contact_csv(&text, &path.display().to_string())
}

/// Parse `snapshot,gamma,i,j` rows (header required, `#` comments, columns by name).
pub fn parse_contact_csv(text: &str, label: &str) -> Result<Vec<ContactSnapshot>, AnalysisError> {
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let fmt = |msg: String| AnalysisError::Format {
        path: label.to_string(),
        msg,
    };
    let headers = rdr
        .headers()
        .map_err(|e| fmt(format!("cannot read the header: {e}")))?
        .clone();
    let keys: Vec<String> = headers.iter().map(column_key).collect();
    let col = |n: &str| {
        keys.iter().position(|k| k == n).ok_or_else(|| {
            fmt(format!(
                "missing column `{n}`; the contact CSV needs snapshot,gamma,i,j"
            ))
        })
    };
    let (cs, cg, ci, cj) = (col("snapshot")?, col("gamma")?, col("i")?, col("j")?);
    let mut snaps: BTreeMap<u64, ContactSnapshot> = BTreeMap::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| fmt(format!("malformed CSV: {e}")))?;
        let line = rec.position().map_or(0, |p| p.line());
        let ferr = |c: &str, msg: String| AnalysisError::Field {
            path: label.to_string(),
            line,
            column: c.to_string(),
            msg,
        };
        let get = |k: usize| rec.get(k).unwrap_or("");
        let s: u64 = get(cs).parse().map_err(|_| {
            ferr(
                "snapshot",
                format!("`{}` is not a non-negative integer", get(cs)),
            )
        })?;
        let g: f64 = get(cg)
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| ferr("gamma", format!("`{}` is not a finite number", get(cg))))?;
        let e = snaps.entry(s).or_insert(ContactSnapshot {
            snapshot: s,
            gamma: g,
            pairs: Vec::new(),
        });
        if e.gamma != g {
            return Err(ferr(
                "gamma",
                format!(
                    "snapshot {s} has gamma {g} here but {} on an earlier row",
                    e.gamma
                ),
            ));
        }
        if get(ci).is_empty() && get(cj).is_empty() {
            continue;
        }
        let i: u64 = get(ci).parse().map_err(|_| {
            ferr(
                "i",
                format!("`{}` is not a non-negative integer grain id", get(ci)),
            )
        })?;
        let j: u64 = get(cj).parse().map_err(|_| {
            ferr(
                "j",
                format!("`{}` is not a non-negative integer grain id", get(cj)),
            )
        })?;
        if i == j {
            return Err(ferr(
                "j",
                format!("a grain cannot touch itself (i = j = {i})"),
            ));
        }
        e.pairs.push((i.min(j), i.max(j)));
    }
    if snaps.len() < 2 {
        return Err(fmt(format!(
            "{} snapshot(s); need the reference and at least one later one",
            snaps.len()
        )));
    }
    Ok(snaps
        .into_values()
        .map(|mut s| {
            s.pairs.sort_unstable();
            s.pairs.dedup();
            s
        })
        .collect())
}

/// Breakdown of every later snapshot against the first (smallest index).
pub fn analyse_snapshots(snaps: &[ContactSnapshot]) -> Vec<Breakdown> {
    let grains = snaps[0]
        .pairs
        .iter()
        .flat_map(|&(i, j)| [i, j])
        .collect::<HashSet<_>>()
        .len();
    snaps[1..]
        .iter()
        .map(|s| compare(&snaps[0].pairs, &s.pairs, s.snapshot, s.gamma, grains))
        .collect()
}

/// Breakdown of later dump frames against a reference frame.
pub fn analyse_frames(reference: &Frame, later: &[Frame]) -> Result<Vec<Breakdown>, AnalysisError> {
    let c0 = frame_contacts(reference)?;
    later
        .iter()
        .map(|f| {
            Ok(compare(
                &c0,
                &frame_contacts(f)?,
                f.timestep,
                f.sim_box.gamma(),
                f.ids.len(),
            ))
        })
        .collect()
}

pub fn write_breakdown_csv(path: &Path, rows: &[Breakdown]) -> Result<(), AnalysisError> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "label,gamma,reference_contacts,contacts,broken,fraction_broken,grains_lost_contact,fraction_grains_lost")?;
        for b in rows {
            writeln!(w, "{},{:e},{},{},{},{:.6},{},{:.6}", b.label, b.gamma, b.reference_contacts, b.contacts, b.broken, b.fraction_broken(), b.lost.len(), b.lost.len() as f64 / b.grains.max(1) as f64)?;
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

/// LAMMPS dump of `frame` with per-grain `lost` (0/1: lost at least one reference contact)
/// and `nlost` (how many), for OVITO.
pub fn write_flag_dump(path: &Path, frame: &Frame, b: &Breakdown) -> Result<(), AnalysisError> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(
            w,
            "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}",
            frame.timestep,
            frame.ids.len()
        )?;
        write!(w, "{}", frame.sim_box.bounds_text())?;
        writeln!(w, "ITEM: ATOMS id type diameter x y z lost nlost")?;
        for k in 0..frame.ids.len() {
            let n = b.lost.get(&frame.ids[k]).copied().unwrap_or(0);
            let r = frame.pos[k];
            writeln!(
                w,
                "{} {} {} {:.10e} {:.10e} {:.10e} {} {}",
                frame.ids[k],
                frame.types[k],
                frame.diameters[k],
                r[0],
                r[1],
                r[2],
                u8::from(n > 0),
                n
            )?;
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

/// Split rows (in snapshot order) into monotonic strain branches: under γ = γ0(1 − cos ωt)
/// the strain rises and falls, and one γ axis would lay the unloading on top of the loading.
/// Returns (first row, last row, +1 rising / −1 falling) per branch.
pub fn strain_branches(rows: &[Breakdown]) -> Vec<(usize, usize, i8)> {
    let mut out: Vec<(usize, usize, i8)> = Vec::new();
    for k in 1..rows.len() {
        let d = (rows[k].gamma - rows[k - 1].gamma).signum() as i8;
        match out.last_mut() {
            Some(b) if b.2 == d || d == 0 => b.1 = k,
            _ => out.push((k - 1, k, if d == 0 { 1 } else { d })),
        }
    }
    if out.is_empty() && !rows.is_empty() {
        out.push((0, rows.len() - 1, 1));
    }
    out
}

/// Broken fraction against γ, one series per loading / unloading branch, and against the
/// snapshot, where the order of the branches shows.
pub fn figure(path: &Path, rows: &[Breakdown]) -> Result<(), AnalysisError> {
    let mut by_gamma = Panel::new(
        "gamma = 0 contacts broken (Fig. conf)",
        "gamma",
        "fraction broken",
    )
    .legend_outside();
    if rows.iter().all(|b| b.gamma > 0.0) && !rows.is_empty() {
        by_gamma = by_gamma.log_x();
    }
    let branches = strain_branches(rows);
    let (mut n_up, mut n_down) = (0, 0);
    for (k, &(a, b, d)) in branches.iter().enumerate() {
        let name = if d > 0 {
            n_up += 1;
            format!("loading {n_up} (gamma rising)")
        } else {
            n_down += 1;
            format!("unloading {n_down} (gamma falling)")
        };
        let pts = |f: &dyn Fn(&Breakdown) -> f64| -> Vec<(f64, f64)> {
            rows[a..=b].iter().map(|r| (r.gamma, f(r))).collect()
        };
        by_gamma.push(
            Series::new(
                format!("contacts, {name}"),
                pts(&|r| r.fraction_broken()),
                Style::LinePoints,
            )
            .with_color(2 * k),
        );
        by_gamma.push(
            Series::new(
                format!("grains, {name}"),
                pts(&|r| r.lost.len() as f64 / r.grains.max(1) as f64),
                Style::LinePoints,
            )
            .with_color(2 * k + 1),
        );
    }
    let mut by_snap = Panel::new(
        "in snapshot order",
        "snapshot (index or timestep)",
        "fraction",
    )
    .legend_outside();
    by_snap.push(Series::new(
        "contacts broken",
        rows.iter()
            .map(|b| (b.label as f64, b.fraction_broken()))
            .collect(),
        Style::LinePoints,
    ));
    by_snap.push(Series::new(
        "grains that lost a contact",
        rows.iter()
            .map(|b| (b.label as f64, b.lost.len() as f64 / b.grains.max(1) as f64))
            .collect(),
        Style::LinePoints,
    ));
    write_figure(path, &[by_gamma, by_snap], 1, (1000, 420))?;
    Ok(())
}
