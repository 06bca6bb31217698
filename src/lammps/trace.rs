//! Reading the trace file the deck writes (`fix ave/time`, every number at %.17g):
//! a parameter line `# granshear LAMMPS trace: natoms N data … law … protocol … gamma0 …
//! omega … dt … steps …`, a column line `# step t gamma gammadot xy S P KE contacts Pxx
//! Pyy Pzz`, then one row per sample.

use std::collections::HashMap;
use std::path::Path;

use super::LammpsError;

/// One sample of the LAMMPS trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LammpsRow {
    pub step: u64,
    pub t: f64,
    pub gamma: f64,
    pub gamma_dot: f64,
    pub xy: f64,
    pub s: f64,
    pub p: f64,
    pub ke: f64,
    pub contacts: f64,
    pub pxx: f64,
    pub pyy: f64,
    pub pzz: f64,
}

#[derive(Debug, Clone)]
pub struct LammpsTrace {
    /// The parameter line as key → value.
    pub params: HashMap<String, String>,
    pub rows: Vec<LammpsRow>,
}

impl LammpsTrace {
    pub fn param(&self, key: &str) -> Option<&str> {
        self.params.get(key).map(|s| s.as_str())
    }
    pub fn param_f64(&self, key: &str) -> Option<f64> {
        self.param(key).and_then(|v| v.parse().ok())
    }
}

const COLUMNS: &str = "step t gamma gammadot xy S P KE contacts Pxx Pyy Pzz";

pub fn read_lammps_trace(path: &Path) -> Result<LammpsTrace, LammpsError> {
    let text = std::fs::read_to_string(path).map_err(|e| LammpsError::Trace {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    parse_lammps_trace(&text, &path.display().to_string())
}

/// Parse the text of a trace; `origin` names it in errors. Every value must be finite and
/// `step` a non-negative integer that increases from row to row.
pub fn parse_lammps_trace(text: &str, origin: &str) -> Result<LammpsTrace, LammpsError> {
    let err = |msg: String| LammpsError::Trace {
        path: origin.to_string(),
        msg,
    };
    let mut params = HashMap::new();
    let mut have_columns = false;
    let mut rows: Vec<LammpsRow> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() {
            continue;
        }
        if let Some(rest) = l.strip_prefix("# granshear LAMMPS trace:") {
            let toks: Vec<&str> = rest.split_whitespace().collect();
            for kv in toks.chunks(2) {
                if kv.len() == 2 {
                    params.insert(kv[0].to_string(), kv[1].to_string());
                }
            }
            continue;
        }
        if let Some(rest) = l.strip_prefix('#') {
            if rest.trim() == COLUMNS {
                have_columns = true;
            }
            continue;
        }
        if !have_columns {
            return Err(err(format!(
                "line {}: data before the column line `# {COLUMNS}`",
                ln + 1
            )));
        }
        let v: Vec<f64> = l
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| err(format!("line {}: not a row of numbers: `{l}`", ln + 1)))?;
        if v.len() != 12 {
            return Err(err(format!(
                "line {}: {} columns, expected 12 ({COLUMNS})",
                ln + 1,
                v.len()
            )));
        }
        let names: Vec<&str> = COLUMNS.split(' ').collect();
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(err(format!(
                "line {}, column `{}`: value {}: allowed a finite number",
                ln + 1,
                names[k],
                v[k]
            )));
        }
        if !(v[0] >= 0.0 && v[0].fract() == 0.0 && v[0] < 9.0e15) {
            return Err(err(format!(
                "line {}, column `step`: value {}: allowed an integer in 0 ..= 9e15",
                ln + 1,
                v[0]
            )));
        }
        let step = v[0] as u64;
        if let Some(prev) = rows.last() {
            if step <= prev.step {
                return Err(err(format!(
                    "line {}, column `step`: value {step}: allowed > {} (the previous row's step; steps increase)",
                    ln + 1,
                    prev.step
                )));
            }
        }
        rows.push(LammpsRow {
            step,
            t: v[1],
            gamma: v[2],
            gamma_dot: v[3],
            xy: v[4],
            s: v[5],
            p: v[6],
            ke: v[7],
            contacts: v[8],
            pxx: v[9],
            pyy: v[10],
            pzz: v[11],
        });
    }
    if params.is_empty() {
        return Err(err("no `# granshear LAMMPS trace:` parameter line (was it written by lammps_inputs/in.oscillatory_shear?)".into()));
    }
    if rows.is_empty() {
        return Err(err("no samples".into()));
    }
    Ok(LammpsTrace { params, rows })
}
