//! LAMMPS data files, `atom_style sphere`: the exchange format between granshear, LAMMPS
//! and any other packing source.
//!
//! Written: `id type diameter density x y z` with density `m/(π/6 d³)` (equal masses, as
//! LAMMPS needs them per atom for `atom_style sphere`), a triclinic tilt `xy` equal to the
//! Lees–Edwards offset reduced into [−L/2, L/2), atoms mapped into the tilted cell, every
//! number with 17 significant digits so that a round trip is lossless, and optionally a
//! `Velocities` section of lab-frame velocities.
//!
//! Read: the same, plus what LAMMPS' own `write_data` adds — comments, blank lines,
//! image flags after the coordinates, a `Velocities` section with angular velocities, and
//! sections granshear does not need (`Masses`, `Pair Coeffs`, ...), which are skipped.
//! The box must be cubic with only an `xy` tilt and all masses equal.

use std::collections::HashMap;
use std::path::Path;

use crate::io::atomic::write_atomic;
use crate::md::space::LeBox;
use crate::md::system::System;

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("cannot read data file {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("data file {path}, line {line}: {msg}")]
    Format {
        path: String,
        line: usize,
        msg: String,
    },
    #[error("data file {path}: {msg}")]
    Content { path: String, msg: String },
}

/// (type index, diameter, density, position, line number) of one atom line.
type AtomRow = (u32, f64, f64, [f64; 3], usize);

/// A configuration read from a data file.
#[derive(Debug, Clone)]
pub struct DataFile {
    pub system: System,
    /// Lab-frame velocities, if the file had a Velocities section.
    pub velocities: Option<Vec<[f64; 3]>>,
    pub title: String,
}

/// Format a float with 17 significant digits in LAMMPS' `%.17g` style.
pub fn fmt17(v: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    let e = v.abs().log10().floor() as i32;
    if (-5..17).contains(&e) {
        let decimals = (16 - e).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.16e}")
    }
}

/// Position of grain `r` (in the orthogonal cell) mapped into LAMMPS' tilted cell with
/// tilt `xy`: shift x by whole box lengths until `0 ≤ x − xy·y/L < L`.
pub fn to_tilted_cell(r: [f64; 3], l: f64, xy: f64) -> [f64; 3] {
    let s = r[0] - xy * r[1] / l;
    let x = r[0] - (s / l).floor() * l;
    [x, r[1], r[2]]
}

/// Write a data file. `velocities` are lab-frame.
pub fn write_data(
    path: &Path,
    sys: &System,
    velocities: Option<&[[f64; 3]]>,
    title: &str,
) -> std::io::Result<()> {
    let l = sys.space.l;
    let xy = sys.space.reduced_offset();
    let ntypes = sys.species_diameters.len();
    write_atomic(path, |w| {
        writeln!(w, "LAMMPS data file: {}", title.replace('\n', " "))?;
        writeln!(w)?;
        writeln!(w, "{} atoms", sys.n())?;
        writeln!(w, "{ntypes} atom types")?;
        writeln!(w)?;
        writeln!(w, "0 {} xlo xhi", fmt17(l))?;
        writeln!(w, "0 {} ylo yhi", fmt17(l))?;
        writeln!(w, "0 {} zlo zhi", fmt17(l))?;
        writeln!(w, "{} 0 0 xy xz yz", fmt17(xy))?;
        writeln!(w)?;
        writeln!(w, "Atoms # sphere")?;
        writeln!(w)?;
        for i in 0..sys.n() {
            let d = sys.diam[i];
            let dens = sys.mass / (std::f64::consts::PI / 6.0 * d * d * d);
            let r = to_tilted_cell(sys.pos[i], l, xy);
            writeln!(
                w,
                "{} {} {} {} {} {} {}",
                i + 1,
                sys.species[i] + 1,
                fmt17(d),
                fmt17(dens),
                fmt17(r[0]),
                fmt17(r[1]),
                fmt17(r[2])
            )?;
        }
        if let Some(v) = velocities {
            writeln!(w)?;
            writeln!(w, "Velocities")?;
            writeln!(w)?;
            for (i, v) in v.iter().enumerate() {
                writeln!(
                    w,
                    "{} {} {} {} 0 0 0",
                    i + 1,
                    fmt17(v[0]),
                    fmt17(v[1]),
                    fmt17(v[2])
                )?;
            }
        }
        Ok(())
    })
}

fn is_number(tok: &str) -> bool {
    tok.parse::<f64>().is_ok()
}

/// Read a LAMMPS data file (module docs for what is accepted).
pub fn read_data(path: &Path) -> Result<DataFile, DataError> {
    let text = std::fs::read_to_string(path).map_err(|source| DataError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse_data(&text, &path.display().to_string())
}

pub fn parse_data(text: &str, origin: &str) -> Result<DataFile, DataError> {
    let fmt_err = |line: usize, msg: String| DataError::Format {
        path: origin.to_string(),
        line,
        msg,
    };
    let content = |msg: String| DataError::Content {
        path: origin.to_string(),
        msg,
    };
    let mut lines = text.lines().enumerate().peekable();
    let title = lines
        .next()
        .map(|(_, l)| l.trim().to_string())
        .unwrap_or_default();
    let mut natoms: Option<(usize, usize)> = None;
    let mut ntypes: Option<usize> = None;
    let mut lo_hi = [[0.0f64; 2]; 3];
    let mut have = [false; 3];
    let mut tilt = [0.0f64; 3];
    // Header.
    let mut section: Option<(usize, String)> = None;
    for (ln, raw) in lines.by_ref() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let toks: Vec<&str> = line.split_whitespace().collect();
        if !is_number(toks[0]) {
            section = Some((ln + 1, raw.trim().to_string()));
            break;
        }
        let num = |k: usize| -> Result<f64, DataError> {
            toks.get(k)
                .and_then(|t| t.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    fmt_err(
                        ln + 1,
                        format!("field {} of `{line}`: allowed a finite number", k + 1),
                    )
                })
        };
        let rest = toks[1..].join(" ");
        let rest2 = toks.get(2..).map(|t| t.join(" ")).unwrap_or_default();
        if rest == "atoms" {
            natoms = Some((
                toks[0].parse().map_err(|_| {
                    fmt_err(
                        ln + 1,
                        format!("atom count `{}`: allowed an integer >= 1", toks[0]),
                    )
                })?,
                ln + 1,
            ));
        } else if rest == "atom types" {
            ntypes = Some(
                toks[0]
                    .parse()
                    .map_err(|_| fmt_err(ln + 1, format!("bad type count `{}`", toks[0])))?,
            );
        } else if rest2 == "xlo xhi" || rest2 == "ylo yhi" || rest2 == "zlo zhi" {
            let a = ["xlo xhi", "ylo yhi", "zlo zhi"]
                .iter()
                .position(|s| *s == rest2)
                .unwrap();
            lo_hi[a] = [num(0)?, num(1)?];
            have[a] = true;
        } else if toks.len() >= 6 && toks[3..6].join(" ") == "xy xz yz" {
            tilt = [num(0)?, num(1)?, num(2)?];
        } else if toks.len() >= 2 && (toks[1..].iter().all(|t| !is_number(t))) {
            // Other counts (bonds, bond types, extra ... per atom): irrelevant for spheres.
            let n: f64 = num(0)?;
            if n != 0.0
                && (rest.contains("bond")
                    || rest.contains("angle")
                    || rest.contains("dihedral")
                    || rest.contains("improper"))
            {
                return Err(fmt_err(
                    ln + 1,
                    format!("`{line}`: granshear reads granular spheres only, without bonds"),
                ));
            }
        } else {
            return Err(fmt_err(
                ln + 1,
                format!("unrecognised header line `{line}`"),
            ));
        }
    }
    let (natoms, natoms_line) =
        natoms.ok_or_else(|| content("header has no `N atoms` line".into()))?;
    let ntypes = ntypes.ok_or_else(|| content("header has no `N atom types` line".into()))?;
    if natoms < 1 {
        return Err(fmt_err(
            natoms_line,
            format!("`{natoms} atoms`: allowed 1 ..= the number of atom lines"),
        ));
    }
    // The count must be backed by content before it sizes anything: one atom per line.
    let nlines = text.lines().count();
    if natoms > nlines {
        return Err(fmt_err(
            natoms_line,
            format!("`{natoms} atoms`, but the file has only {nlines} lines: allowed 1 ..= {nlines} (one atom per line; truncated file?)"),
        ));
    }
    if !(1..=1000).contains(&ntypes) {
        return Err(content(format!(
            "`{ntypes} atom types`: allowed 1 ..= 1000"
        )));
    }
    for (a, name) in ["xlo xhi", "ylo yhi", "zlo zhi"].iter().enumerate() {
        if !have[a] {
            return Err(content(format!("header has no `{name}` line")));
        }
    }
    let len = [
        lo_hi[0][1] - lo_hi[0][0],
        lo_hi[1][1] - lo_hi[1][0],
        lo_hi[2][1] - lo_hi[2][0],
    ];
    let l = len[0];
    if l.is_nan() || l <= 0.0 || (len[1] - l).abs() > 1e-12 * l || (len[2] - l).abs() > 1e-12 * l {
        return Err(content(format!(
            "box edges {} x {} x {}: granshear needs a cubic box (equal edges, > 0)",
            len[0], len[1], len[2]
        )));
    }
    if tilt[0].abs() > 100.0 * l {
        return Err(content(format!(
            "tilt xy = {:e}: allowed |xy| <= 100 L = {}",
            tilt[0],
            100.0 * l
        )));
    }
    if tilt[1] != 0.0 || tilt[2] != 0.0 {
        return Err(content(format!(
            "tilt xz = {}, yz = {}: only an xy tilt (simple shear) is allowed",
            tilt[1], tilt[2]
        )));
    }
    // Sections.
    let mut atoms: Vec<Option<AtomRow>> = vec![None; natoms];
    let mut vel: Option<Vec<Option<[f64; 3]>>> = None;
    let mut seen_sections: HashMap<String, usize> = HashMap::new();
    while let Some((hdr_line, hdr)) = section.take() {
        let name = hdr.split('#').next().unwrap_or("").trim().to_string();
        if let Some(first) = seen_sections.insert(name.clone(), hdr_line) {
            return Err(fmt_err(
                hdr_line,
                format!(
                    "section `{name}` appears a second time (first at line {first}): allowed once"
                ),
            ));
        }
        let style = hdr.split('#').nth(1).map(|s| s.trim().to_string());
        let mut rows: Vec<(usize, Vec<&str>)> = Vec::new();
        for (ln, raw) in lines.by_ref() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let toks: Vec<&str> = line.split_whitespace().collect();
            if !is_number(toks[0]) {
                section = Some((ln + 1, raw.trim().to_string()));
                break;
            }
            rows.push((ln + 1, toks));
        }
        match name.as_str() {
            "Atoms" => {
                if let Some(s) = &style {
                    if !s.is_empty() && s != "sphere" {
                        return Err(fmt_err(
                            hdr_line,
                            format!("Atoms section of style `{s}`: only `sphere` is supported"),
                        ));
                    }
                }
                if rows.len() != natoms {
                    return Err(content(format!(
                        "Atoms section has {} lines, header says {natoms} atoms",
                        rows.len()
                    )));
                }
                for (ln, t) in rows {
                    if t.len() != 7 && t.len() != 10 {
                        return Err(fmt_err(ln, format!(
                            "sphere atom line needs `id type diameter density x y z [ix iy iz]`, got {} fields",
                            t.len()
                        )));
                    }
                    let f = |k: usize| -> Result<f64, DataError> {
                        t[k].parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite())
                            .ok_or_else(|| {
                                fmt_err(
                                    ln,
                                    format!("field {} = `{}` is not a finite number", k + 1, t[k]),
                                )
                            })
                    };
                    let id: usize = t[0].parse().map_err(|_| {
                        fmt_err(ln, format!("atom id `{}` is not an integer", t[0]))
                    })?;
                    if id < 1 || id > natoms {
                        return Err(fmt_err(ln, format!("atom id {id}: allowed 1 ..= {natoms}")));
                    }
                    let ty: u32 = t[1].parse().map_err(|_| {
                        fmt_err(ln, format!("atom type `{}` is not an integer", t[1]))
                    })?;
                    if ty < 1 || ty as usize > ntypes {
                        return Err(fmt_err(
                            ln,
                            format!("atom type {ty}: allowed 1 ..= {ntypes}"),
                        ));
                    }
                    let d = f(2)?;
                    if d <= 0.0 {
                        return Err(fmt_err(ln, format!("diameter {d}: allowed > 0")));
                    }
                    let dens = f(3)?;
                    if dens <= 0.0 {
                        return Err(fmt_err(ln, format!("density {dens}: allowed > 0")));
                    }
                    let r = [
                        f(4)? - lo_hi[0][0],
                        f(5)? - lo_hi[1][0],
                        f(6)? - lo_hi[2][0],
                    ];
                    // Periodic images are fine (LAMMPS remaps them), garbage is not.
                    for (a, &x) in r.iter().enumerate() {
                        let reach = 100.0 * l + tilt[0].abs();
                        if !(-reach..=l + reach).contains(&x) {
                            return Err(fmt_err(
                                ln,
                                format!(
                                    "field {} ({}) = {}: allowed within 100 box lengths of the box, {} ..= {}",
                                    a + 5,
                                    ["x", "y", "z"][a],
                                    t[a + 4],
                                    lo_hi[a][0] - reach,
                                    lo_hi[a][1] + reach
                                ),
                            ));
                        }
                    }
                    if atoms[id - 1].is_some() {
                        return Err(fmt_err(ln, format!("atom id {id} appears twice")));
                    }
                    atoms[id - 1] = Some((ty - 1, d, dens, r, ln));
                }
            }
            "Velocities" => {
                let mut v = vec![None; natoms];
                for (ln, t) in rows {
                    if t.len() < 4 {
                        return Err(fmt_err(
                            ln,
                            "velocity line needs `id vx vy vz [wx wy wz]`".into(),
                        ));
                    }
                    let id: usize = t[0].parse().map_err(|_| {
                        fmt_err(ln, format!("atom id `{}` is not an integer", t[0]))
                    })?;
                    if id < 1 || id > natoms {
                        return Err(fmt_err(ln, format!("atom id {id}: allowed 1 ..= {natoms}")));
                    }
                    let mut c = [0.0; 3];
                    for k in 0..3 {
                        c[k] = t[k + 1]
                            .parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite())
                            .ok_or_else(|| {
                                fmt_err(
                                    ln,
                                    format!("velocity `{}` is not a finite number", t[k + 1]),
                                )
                            })?;
                    }
                    if t.len() >= 7 {
                        for k in 4..7 {
                            let w: f64 = t[k].parse().unwrap_or(f64::NAN);
                            if w != 0.0 {
                                return Err(fmt_err(ln, format!("angular velocity {} of atom {id}: granshear grains do not rotate (allowed 0)", t[k])));
                            }
                        }
                    }
                    if v[id - 1].is_some() {
                        return Err(fmt_err(
                            ln,
                            format!("atom id {id} appears twice in Velocities"),
                        ));
                    }
                    v[id - 1] = Some(c);
                }
                vel = Some(v);
            }
            "Masses" | "Pair Coeffs" | "PairIJ Coeffs" => {}
            other => {
                return Err(fmt_err(hdr_line, format!("unsupported section `{other}` (allowed: Atoms, Velocities, Masses, Pair Coeffs, PairIJ Coeffs)")));
            }
        }
    }
    if !seen_sections.contains_key("Atoms") {
        return Err(content(
            "no `Atoms` section: a data file needs `Atoms # sphere` with one line per atom".into(),
        ));
    }
    let mut pos = Vec::with_capacity(natoms);
    let mut diam = Vec::with_capacity(natoms);
    let mut species = Vec::with_capacity(natoms);
    let mut type_d: HashMap<u32, f64> = HashMap::new();
    let mut mass0: Option<f64> = None;
    for (i, a) in atoms.iter().enumerate() {
        let (ty, d, dens, r, ln) = a.ok_or_else(|| {
            content(format!(
                "atom id {} is missing from the Atoms section",
                i + 1
            ))
        })?;
        let m = dens * std::f64::consts::PI / 6.0 * d * d * d;
        if !(m.is_finite() && m > 0.0) {
            return Err(fmt_err(
                ln,
                format!(
                    "mass density*pi/6*diameter^3 = {m} of atom {}: allowed a finite number > 0",
                    i + 1
                ),
            ));
        }
        match mass0 {
            None => mass0 = Some(m),
            Some(m0) if (m - m0).abs() > 1e-9 * m0 => {
                return Err(content(format!(
                    "atom {} has mass {m} but atom 1 has {m0}: granshear grains all have the same mass (density = m/(pi/6 d^3))",
                    i + 1
                )))
            }
            _ => {}
        }
        if let Some(&d0) = type_d.get(&ty) {
            if d0 != d {
                return Err(content(format!(
                    "atom type {} has diameters {d0} and {d}: each type must be one species of one diameter",
                    ty + 1
                )));
            }
        } else {
            type_d.insert(ty, d);
        }
        pos.push(r);
        diam.push(d);
        species.push(ty);
    }
    let mut species_diameters = vec![0.0; ntypes];
    for t in 0..ntypes as u32 {
        species_diameters[t as usize] = type_d.get(&t).copied().unwrap_or(0.0);
    }
    let velocities = match vel {
        None => None,
        Some(v) => Some(
            v.into_iter()
                .enumerate()
                .map(|(i, x)| {
                    x.ok_or_else(|| content(format!("Velocities section lacks atom id {}", i + 1)))
                })
                .collect::<Result<Vec<_>, _>>()?,
        ),
    };
    let system = System {
        space: LeBox { l, offset: tilt[0] },
        pos,
        mom: vec![[0.0; 3]; natoms],
        frame: crate::md::system::MomentumFrame::Peculiar,
        diam,
        species,
        species_diameters,
        mass: mass0.unwrap_or(1.0),
    };
    Ok(DataFile {
        system,
        velocities,
        title,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmt17_round_trips() {
        for &v in &[
            1.0,
            -0.1,
            1.0 / 3.0,
            5.079123456789012e-3,
            1e-300,
            6.02e23,
            123456.789,
            -2.5e-7,
        ] {
            let s = fmt17(v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        assert_eq!(fmt17(0.5), "0.5");
    }

    #[test]
    fn tilted_cell_mapping_is_an_image_shift() {
        let r = to_tilted_cell([0.1, 4.0, 1.0], 5.0, 2.0);
        let s = r[0] - 2.0 * r[1] / 5.0;
        assert!((0.0..5.0).contains(&s));
        assert!(((r[0] - 0.1) / 5.0 - ((r[0] - 0.1) / 5.0).round()).abs() < 1e-12);
    }
}
