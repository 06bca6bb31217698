//! LAMMPS text dump files (OVITO and LAMMPS' `read_dump` open them): one frame per
//! snapshot, triclinic box bounds with the Lees–Edwards tilt, atoms in the tilted cell.

use std::io::Write;

use crate::io::data::{fmt17, to_tilted_cell};
use crate::md::system::System;

/// Extra per-atom columns to append to a frame (name, values).
pub type Columns<'a> = &'a [(&'a str, &'a [f64])];

/// Write one frame: `id type diameter x y z` plus lab velocities `vx vy vz` if given, plus
/// any extra columns.
pub fn write_frame(
    w: &mut dyn Write,
    timestep: u64,
    sys: &System,
    velocities: Option<&[[f64; 3]]>,
    extra: Columns<'_>,
) -> std::io::Result<()> {
    let l = sys.space.l;
    let xy = sys.space.reduced_offset();
    writeln!(w, "ITEM: TIMESTEP")?;
    writeln!(w, "{timestep}")?;
    writeln!(w, "ITEM: NUMBER OF ATOMS")?;
    writeln!(w, "{}", sys.n())?;
    writeln!(w, "ITEM: BOX BOUNDS xy xz yz pp pp pp")?;
    writeln!(
        w,
        "{} {} {}",
        fmt17(xy.min(0.0)),
        fmt17(l + xy.max(0.0)),
        fmt17(xy)
    )?;
    writeln!(w, "0 {} 0", fmt17(l))?;
    writeln!(w, "0 {} 0", fmt17(l))?;
    write!(w, "ITEM: ATOMS id type diameter x y z")?;
    if velocities.is_some() {
        write!(w, " vx vy vz")?;
    }
    for (name, _) in extra {
        write!(w, " {name}")?;
    }
    writeln!(w)?;
    for i in 0..sys.n() {
        let r = to_tilted_cell(sys.pos[i], l, xy);
        write!(
            w,
            "{} {} {} {} {} {}",
            i + 1,
            sys.species[i] + 1,
            fmt17(sys.diam[i]),
            fmt17(r[0]),
            fmt17(r[1]),
            fmt17(r[2])
        )?;
        if let Some(v) = velocities {
            write!(
                w,
                " {} {} {}",
                fmt17(v[i][0]),
                fmt17(v[i][1]),
                fmt17(v[i][2])
            )?;
        }
        for (_, col) in extra {
            write!(w, " {}", fmt17(col[i]))?;
        }
        writeln!(w)?;
    }
    Ok(())
}

/// One frame of a LAMMPS text dump.
#[derive(Debug, Clone)]
pub struct DumpFrame {
    pub timestep: u64,
    /// Box: lo and hi of each axis (the `xlo xhi` of the frame, not the bounding box) and
    /// the tilts (0 for an orthogonal box).
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub xy: f64,
    pub xz: f64,
    pub yz: f64,
    /// The BOX BOUNDS line named tilts (`xy xz yz`).
    pub triclinic: bool,
    /// Boundary flags of the BOX BOUNDS line (`pp pp pp` for a fully periodic box; empty
    /// when the line names none, as old dumps do).
    pub boundary: Vec<String>,
    /// Column names of the ATOMS line.
    pub columns: Vec<String>,
    /// Line number of the ATOMS line (for messages about its columns).
    pub atoms_line: usize,
    /// Rows sorted by atom id (column `id`), values in column order.
    pub rows: Vec<Vec<f64>>,
}

impl DumpFrame {
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// True when every boundary is periodic (`pp pp pp`, or no flags given).
    pub fn periodic(&self) -> bool {
        self.boundary.iter().all(|b| b == "pp")
    }

    /// Positions from `x y z` (or unwrapped `xu yu zu`, or scaled `xs ys zs`), relative to
    /// the box corner `lo`.
    pub fn positions(&self) -> Option<Vec<[f64; 3]>> {
        let l = [
            self.hi[0] - self.lo[0],
            self.hi[1] - self.lo[1],
            self.hi[2] - self.lo[2],
        ];
        for [x, y, z] in [["x", "y", "z"], ["xu", "yu", "zu"]] {
            if let (Some(a), Some(b), Some(c)) = (self.column(x), self.column(y), self.column(z)) {
                return Some(
                    self.rows
                        .iter()
                        .map(|r| [r[a] - self.lo[0], r[b] - self.lo[1], r[c] - self.lo[2]])
                        .collect(),
                );
            }
        }
        if let (Some(a), Some(b), Some(c)) =
            (self.column("xs"), self.column("ys"), self.column("zs"))
        {
            return Some(
                self.rows
                    .iter()
                    .map(|r| {
                        [
                            r[a] * l[0] + r[b] * self.xy + r[c] * self.xz,
                            r[b] * l[1] + r[c] * self.yz,
                            r[c] * l[2],
                        ]
                    })
                    .collect(),
            );
        }
        None
    }
}

#[derive(Debug, thiserror::Error)]
#[error("dump file {path}, line {line}: {msg}")]
pub struct DumpError {
    pub path: String,
    pub line: usize,
    pub msg: String,
}

/// Read every frame of a LAMMPS text dump (`dump custom` / `atom`, orthogonal or
/// triclinic box). Triclinic bounds are converted back from LAMMPS' bounding-box form.
pub fn read_dump(path: &std::path::Path) -> Result<Vec<DumpFrame>, DumpError> {
    let text = std::fs::read_to_string(path).map_err(|e| DumpError {
        path: path.display().to_string(),
        line: 0,
        msg: e.to_string(),
    })?;
    parse_dump(&text, &path.display().to_string())
}

/// The one LAMMPS dump parser of granshear (runs, `lammps analyze`, `contacts`). Checked
/// before anything is sized: the atom count against the lines that follow; every value
/// finite; box edges > 0; `id` (when present) a unique integer in 0 ..= 2^53; `type` an
/// integer; `diameter`/`radius` > 0. At least one frame.
pub fn parse_dump(text: &str, origin: &str) -> Result<Vec<DumpFrame>, DumpError> {
    let err = |line: usize, msg: String| DumpError {
        path: origin.to_string(),
        line,
        msg,
    };
    let lines: Vec<&str> = text.lines().collect();
    let mut k = 0usize;
    let mut frames = Vec::new();
    let expect = |k: usize, what: &str| -> Result<(), DumpError> {
        match lines.get(k) {
            Some(l) if l.trim_start().starts_with(what) => Ok(()),
            Some(l) => Err(err(
                k + 1,
                format!("expected `{what}`, found `{}`", l.trim()),
            )),
            None => Err(err(k + 1, format!("file ends where `{what}` was expected"))),
        }
    };
    let nums = |k: usize| -> Result<Vec<f64>, DumpError> {
        lines
            .get(k)
            .ok_or_else(|| err(k + 1, "unexpected end of file".into()))?
            .split_whitespace()
            .map(|t| {
                t.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| err(k + 1, format!("`{t}`: allowed a finite number")))
            })
            .collect()
    };
    let integer = |k: usize, what: &str| -> Result<u64, DumpError> {
        let l = lines
            .get(k)
            .ok_or_else(|| err(k + 1, format!("file ends where the {what} was expected")))?
            .trim();
        l.parse::<u64>()
            .map_err(|_| err(k + 1, format!("{what} `{l}`: allowed an integer >= 0")))
    };
    while k < lines.len() {
        if lines[k].trim().is_empty() {
            k += 1;
            continue;
        }
        expect(k, "ITEM: TIMESTEP")?;
        let timestep = integer(k + 1, "timestep")?;
        expect(k + 2, "ITEM: NUMBER OF ATOMS")?;
        let n = integer(k + 3, "atom count")?;
        // The count must be backed by lines before it sizes anything.
        let left = lines.len().saturating_sub(k + 9);
        if n > left as u64 {
            return Err(err(
                k + 4,
                format!("atom count {n}: allowed 0 ..= {left}, the lines left after ITEM: ATOMS (truncated file?)"),
            ));
        }
        let n = n as usize;
        expect(k + 4, "ITEM: BOX BOUNDS")?;
        let head: Vec<&str> = lines[k + 4].split_whitespace().skip(3).collect();
        let triclinic = head.first() == Some(&"xy");
        let boundary: Vec<String> = head
            .iter()
            .skip(if triclinic { 3 } else { 0 })
            .map(|s| s.to_string())
            .collect();
        let want = if triclinic { 3 } else { 2 };
        let b: Vec<Vec<f64>> = (0..3).map(|a| nums(k + 5 + a)).collect::<Result<_, _>>()?;
        for (a, row) in b.iter().enumerate() {
            if row.len() != want {
                return Err(err(
                    k + 6 + a,
                    format!(
                        "box bounds line has {} numbers: allowed {want} (lo hi{})",
                        row.len(),
                        if triclinic { " tilt" } else { "" }
                    ),
                ));
            }
        }
        let (mut lo, mut hi) = ([b[0][0], b[1][0], b[2][0]], [b[0][1], b[1][1], b[2][1]]);
        let (mut xy, mut xz, mut yz) = (0.0, 0.0, 0.0);
        if triclinic {
            (xy, xz, yz) = (b[0][2], b[1][2], b[2][2]);
            // LAMMPS writes the bounding box of a triclinic cell.
            lo[0] -= 0.0f64.min(xy).min(xz).min(xy + xz);
            hi[0] -= 0.0f64.max(xy).max(xz).max(xy + xz);
            lo[1] -= 0.0f64.min(yz);
            hi[1] -= 0.0f64.max(yz);
        }
        for a in 0..3 {
            let len = hi[a] - lo[a];
            if !(len.is_finite() && len > 0.0) {
                return Err(err(
                    k + 6 + a,
                    format!(
                        "box edge {} = {len}: allowed a finite number > 0",
                        ["lx", "ly", "lz"][a]
                    ),
                ));
            }
        }
        expect(k + 8, "ITEM: ATOMS")?;
        let columns: Vec<String> = lines[k + 8]
            .split_whitespace()
            .skip(2)
            .map(String::from)
            .collect();
        let col = |name: &str| columns.iter().position(|c| c == name);
        let (id_col, type_col) = (col("id"), col("type"));
        let size_col = col("diameter").or(col("radius"));
        let mut rows = Vec::with_capacity(n);
        let mut ids = std::collections::HashSet::new();
        for a in 0..n {
            let ln = k + 10 + a;
            let toks: Vec<&str> = lines[k + 9 + a].split_whitespace().collect();
            if toks.len() != columns.len() {
                return Err(err(
                    ln,
                    format!(
                        "{} values for the {} columns of ITEM: ATOMS (line {})",
                        toks.len(),
                        columns.len(),
                        k + 9
                    ),
                ));
            }
            let r = toks
                .iter()
                .zip(&columns)
                .map(|(t, c)| {
                    t.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            err(ln, format!("column `{c}` = `{t}`: allowed a finite number"))
                        })
                })
                .collect::<Result<Vec<f64>, _>>()?;
            if let Some(c) = id_col {
                let id = r[c];
                if !(id >= 0.0 && id.fract() == 0.0 && id <= 9_007_199_254_740_992.0) {
                    return Err(err(
                        ln,
                        format!("id {id}: allowed an integer in 0 ..= 2^53"),
                    ));
                }
                if !ids.insert(id as u64) {
                    return Err(err(ln, format!("atom id {id} appears twice in the frame")));
                }
            }
            if let Some(c) = type_col {
                if r[c].fract() != 0.0 {
                    return Err(err(ln, format!("type {}: allowed an integer", r[c])));
                }
            }
            if let Some(c) = size_col {
                if r[c] <= 0.0 {
                    return Err(err(ln, format!("{} {}: allowed > 0", columns[c], r[c])));
                }
            }
            rows.push(r);
        }
        if let Some(c) = id_col {
            rows.sort_by(|a, b| a[c].total_cmp(&b[c]));
        }
        frames.push(DumpFrame {
            timestep,
            lo,
            hi,
            xy,
            xz,
            yz,
            triclinic,
            boundary,
            columns,
            atoms_line: k + 9,
            rows,
        });
        k += 9 + n;
    }
    if frames.is_empty() {
        return Err(err(1, "no frames (expected `ITEM: TIMESTEP`)".into()));
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::md::space::LeBox;

    #[test]
    fn frame_round_trips_with_tilt() {
        let sys = System {
            space: LeBox {
                l: 4.0,
                offset: 5.5,
            },
            pos: vec![[0.1, 0.2, 0.3], [3.9, 3.8, 1.0]],
            mom: vec![[0.0; 3]; 2],
            frame: crate::md::system::MomentumFrame::Peculiar,
            diam: vec![1.0, 0.7],
            species: vec![1, 0],
            species_diameters: vec![0.7, 1.0],
            mass: 1.0,
        };
        let mut buf = Vec::new();
        write_frame(&mut buf, 7, &sys, None, &[("flag", &[1.0, 0.0])]).unwrap();
        let f = parse_dump(std::str::from_utf8(&buf).unwrap(), "mem").unwrap();
        assert_eq!(f.len(), 1);
        let fr = &f[0];
        assert_eq!(fr.timestep, 7);
        assert!((fr.xy - sys.space.reduced_offset()).abs() < 1e-15);
        assert!((fr.hi[0] - fr.lo[0] - 4.0).abs() < 1e-15);
        let pos = fr.positions().unwrap();
        for (a, b) in pos.iter().zip(&sys.pos) {
            let (d, _) = sys.space.min_image(*a, *b);
            assert!(d.iter().all(|c| c.abs() < 1e-14), "{a:?} vs {b:?}");
        }
        assert_eq!(fr.rows[0][fr.column("flag").unwrap()], 1.0);
    }
}
