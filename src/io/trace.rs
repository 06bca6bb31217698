//! `trace.csv` and `cycles.csv`: the per-sample and per-cycle tables of a run.
//!
//! Both start with `#` comment lines stating the units and conventions, then one header
//! row whose names carry their unit in brackets (`S[k*d0^(Delta-2)]`), then data at full
//! precision (17 significant digits).

use crate::shear::observables::Stress;
use std::io::Write;
use std::path::Path;

use crate::io::atomic::AtomicFile;
use crate::io::data::fmt17;
use crate::md::integrate::StepObs;
use crate::shear::cycles::CycleResult;

pub const UNITS_NOTE: &str = "# units: reduced, m = k = d0 = 1, tau = sqrt(m d0^(1-Delta)/k); stress in k*d0^(Delta-2), energy in k*d0^(1+Delta)\n\
# stress: P_ab = V^-1 [sum_{i<j} r_ij,a f_ij,b + sum_i p_i,a p_i,b / m], V = L^3, r_ij = r_i - r_j, f_ij force on i from j (elastic + dashpot), p peculiar momenta; S = -P_xy, P = (P_xx + P_yy + P_zz)/3 (as LAMMPS' -pxy and press)";

pub const TRACE_COLUMNS: &[&str] = &[
    "step",
    "t[tau]",
    "gamma[1]",
    "gamma_dot[1/tau]",
    "S[k*d0^(Delta-2)]",
    "P[k*d0^(Delta-2)]",
    "Pxx[k*d0^(Delta-2)]",
    "Pyy[k*d0^(Delta-2)]",
    "Pzz[k*d0^(Delta-2)]",
    "Pxy[k*d0^(Delta-2)]",
    "Pxz[k*d0^(Delta-2)]",
    "Pyz[k*d0^(Delta-2)]",
    "KE[k*d0^(1+Delta)]",
    "U[k*d0^(1+Delta)]",
    "Z[1]",
    "Z_all[1]",
    "contacts[1]",
    "max_overlap[d0]",
    "stage",
    "cycle",
];

/// Streaming writer of trace.csv (renamed into place on `finish`).
pub struct TraceWriter {
    file: AtomicFile,
}

impl TraceWriter {
    pub fn create(path: &Path, title: &str) -> std::io::Result<Self> {
        let mut file = AtomicFile::create(path)?;
        writeln!(file, "# {title}")?;
        writeln!(file, "{UNITS_NOTE}")?;
        writeln!(file, "# Z: mean contact number without rattlers (grains with < 4 contacts, removed iteratively); Z_all = 2 contacts / N")?;
        writeln!(file, "{}", TRACE_COLUMNS.join(","))?;
        Ok(Self { file })
    }

    pub fn row(&mut self, o: &StepObs, z: f64, stage: usize, cycle: u64) -> std::io::Result<()> {
        let p = Stress::of(o).tensor();
        let vals = [
            o.t,
            o.gamma,
            o.gamma_dot,
            Stress::of(o).shear(),
            Stress::of(o).pressure(),
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            o.kinetic_energy(),
            o.pair.energy,
            z,
            o.z_all(),
        ];
        write!(self.file, "{}", o.step)?;
        for v in vals {
            write!(self.file, ",{}", fmt17(v))?;
        }
        writeln!(
            self.file,
            ",{},{},{},{}",
            o.pair.contacts,
            fmt17(o.pair.max_overlap),
            stage,
            cycle
        )
    }

    pub fn finish(self) -> std::io::Result<()> {
        self.file.commit()
    }
}

pub const CYCLE_COLUMNS: &[&str] = &[
    "stage",
    "cycle",
    "waveform",
    "gamma0[1]",
    "omega[1/tau]",
    "t_start[tau]",
    "G_storage[k*d0^(Delta-2)]",
    "G_loss[k*d0^(Delta-2)]",
    "P_mean[k*d0^(Delta-2)]",
    "S_mean[k*d0^(Delta-2)]",
    "Z_mean[1]",
    "Z_all_mean[1]",
    "warmup",
];

pub fn write_cycles(path: &Path, title: &str, cycles: &[CycleResult]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    writeln!(f, "# {title}")?;
    writeln!(f, "{UNITS_NOTE}")?;
    writeln!(f, "# G_storage = omega/(pi gamma0^2) int S (gamma - <gamma>) dt, G_loss = 1/(pi gamma0^2) int S gamma_dot dt over one whole cycle")?;
    writeln!(f, "{}", CYCLE_COLUMNS.join(","))?;
    for c in cycles {
        writeln!(
            f,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            c.stage,
            c.cycle,
            c.waveform,
            fmt17(c.gamma0),
            fmt17(c.omega),
            fmt17(c.t_start),
            fmt17(c.g_storage),
            fmt17(c.g_loss),
            fmt17(c.p_mean),
            fmt17(c.s_mean),
            if c.z_mean.is_nan() {
                "nan".into()
            } else {
                fmt17(c.z_mean)
            },
            fmt17(c.z_all_mean),
            c.warmup
        )?;
    }
    f.commit()
}

/// A numeric CSV table as granshear writes it (`#` comment lines, a header whose names
/// may carry a bracketed unit, which is stripped: `S[k*d0^(Delta-2)]` → `S`).
#[derive(Debug, Clone)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn col(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[k]).collect())
    }
}

pub fn read_table(path: &Path) -> Result<Table, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| format!("{}: no header row", path.display()))?;
    let columns: Vec<String> = header
        .split(',')
        .map(|c| c.split('[').next().unwrap_or("").trim().to_string())
        .collect();
    let mut rows = Vec::new();
    for (ln, l) in lines {
        let r: Result<Vec<f64>, _> = l.split(',').map(|t| t.trim().parse::<f64>()).collect();
        let r = r.map_err(|_| format!("{} line {}: not a numeric row", path.display(), ln + 1))?;
        if r.len() != columns.len() {
            return Err(format!(
                "{} line {}: {} fields for {} columns",
                path.display(),
                ln + 1,
                r.len(),
                columns.len()
            ));
        }
        rows.push(r);
    }
    Ok(Table { columns, rows })
}
