//! LAMMPS text dump files (OVITO and LAMMPS' `read_dump` open them): one frame per
//! snapshot, triclinic box bounds with the Lees–Edwards tilt, atoms in the tilted cell.

use std::io::Write;

use crate::io::data::{fmt17, to_tilted_cell};
use crate::system::System;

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
