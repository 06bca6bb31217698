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
    /// the tilt xy (0 for an orthogonal box).
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub xy: f64,
    /// Column names of the ATOMS line.
    pub columns: Vec<String>,
    /// Rows sorted by atom id (column `id`), values in column order.
    pub rows: Vec<Vec<f64>>,
}

impl DumpFrame {
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Positions from `x y z` (or scaled `xs ys zs`, or unwrapped `xu yu zu`).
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
                    .map(|r| [r[a] * l[0] + r[b] * self.xy, r[b] * l[1], r[c] * l[2]])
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
                    .map_err(|_| err(k + 1, format!("`{t}` is not a number")))
            })
            .collect()
    };
    while k < lines.len() {
        if lines[k].trim().is_empty() {
            k += 1;
            continue;
        }
        expect(k, "ITEM: TIMESTEP")?;
        let ts = nums(k + 1)?;
        let timestep = *ts
            .first()
            .ok_or_else(|| err(k + 2, "missing timestep".into()))? as u64;
        expect(k + 2, "ITEM: NUMBER OF ATOMS")?;
        let n = *nums(k + 3)?
            .first()
            .ok_or_else(|| err(k + 4, "missing atom count".into()))? as usize;
        expect(k + 4, "ITEM: BOX BOUNDS")?;
        let triclinic = lines[k + 4].contains("xy");
        let b: Vec<Vec<f64>> = (0..3).map(|a| nums(k + 5 + a)).collect::<Result<_, _>>()?;
        for (a, row) in b.iter().enumerate() {
            if row.len() < 2 || (triclinic && row.len() < 3) {
                return Err(err(k + 6 + a, "box bounds line needs lo hi [tilt]".into()));
            }
        }
        let (mut lo, mut hi, mut xy) = (
            [b[0][0], b[1][0], b[2][0]],
            [b[0][1], b[1][1], b[2][1]],
            0.0,
        );
        if triclinic {
            xy = b[0][2];
            let (xz, yz) = (b[1][2], b[2][2]);
            lo[0] -= 0.0f64.min(xy).min(xz).min(xy + xz);
            hi[0] -= 0.0f64.max(xy).max(xz).max(xy + xz);
            lo[1] -= 0.0f64.min(yz);
            hi[1] -= 0.0f64.max(yz);
        }
        expect(k + 8, "ITEM: ATOMS")?;
        let columns: Vec<String> = lines[k + 8]
            .split_whitespace()
            .skip(2)
            .map(String::from)
            .collect();
        let id_col = columns.iter().position(|c| c == "id");
        let mut rows = Vec::with_capacity(n);
        for a in 0..n {
            let r = nums(k + 9 + a)?;
            if r.len() != columns.len() {
                return Err(err(
                    k + 10 + a,
                    format!("{} values for {} columns", r.len(), columns.len()),
                ));
            }
            rows.push(r);
        }
        if let Some(c) = id_col {
            rows.sort_by(|a, b| a[c].partial_cmp(&b[c]).unwrap_or(std::cmp::Ordering::Equal));
        }
        frames.push(DumpFrame {
            timestep,
            lo,
            hi,
            xy,
            columns,
            rows,
        });
        k += 9 + n;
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
