//! Reader of stress traces such as the engine's `trace.csv` (or a LAMMPS thermo log turned
//! into CSV): columns are found by name, not by position.
//!
//! Accepted layout:
//! - comma-separated; blank lines and lines starting with `#` are skipped, except that
//! - the header is the first line whose fields (after an optional leading `#`) name the
//!   required columns; so both `t,gamma,gamma_dot,S,P` and `# t [tau], gamma, gamma_dot,
//!   S [k d0^(Delta-2)], P [k d0^(Delta-2)]` work;
//! - a name may carry a unit in brackets, which is stripped before matching (`S[k d0^(Delta-2)]`);
//!   matching is case-insensitive, with aliases: time → t, strain → gamma,
//!   gammadot/shear_rate → gamma_dot, stress/shear_stress → S, pressure → P;
//! - required: `t`, the stress column (`S` or the one named by the caller), and `gamma_dot`
//!   or `gamma` (the sign of the driving); other columns are ignored.
//!
//! Every value must be a finite number and `t` must increase strictly; anything else is an
//! error naming the line and the column.

use std::path::Path;

use super::{column_key, AnalysisError};

/// A stress trace, one entry per sample.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time [τ].
    pub t: Vec<f64>,
    /// Strain γ, if the file has it.
    pub gamma: Option<Vec<f64>>,
    /// Strain rate γ̇ [1/τ], if the file has it.
    pub gamma_dot: Option<Vec<f64>>,
    /// Shear stress S [k d0^(Δ−2)] (sign as in Eq. S:calc).
    pub stress: Vec<f64>,
    /// Pressure P [k d0^(Δ−2)], if present.
    pub pressure: Option<Vec<f64>>,
}

fn canonical(key: &str) -> &str {
    match key {
        "time" => "t",
        "strain" => "gamma",
        "gammadot" | "shear_rate" | "gdot" => "gamma_dot",
        "stress" | "shear_stress" => "s",
        "pressure" => "p",
        k => k,
    }
}

/// Read a trace from a file; `stress_column` picks the stress column by name (default `S`),
/// `negate` flips its sign (e.g. for a LAMMPS `pxy`, which is −S).
pub fn read_trace(
    path: &Path,
    stress_column: Option<&str>,
    negate: bool,
) -> Result<Trace, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_trace(&text, &path.display().to_string(), stress_column, negate)
}

pub fn parse_trace(
    text: &str,
    label: &str,
    stress_column: Option<&str>,
    negate: bool,
) -> Result<Trace, AnalysisError> {
    let stress_key = stress_column.map_or_else(
        || "s".to_string(),
        |s| canonical(&column_key(s)).to_string(),
    );
    let mut cols: Option<Vec<String>> = None;
    let mut idx = [None::<usize>; 5]; // t, gamma, gamma_dot, S, P
    let mut data: [Vec<f64>; 5] = Default::default();
    let fmt_err = |msg: String| AnalysisError::Format {
        path: label.to_string(),
        msg,
    };
    for (ln, raw) in text.lines().enumerate() {
        let line_no = ln as u64 + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let Some(names) = &cols else {
            // Looking for the header.
            let body = line.trim_start_matches('#').trim();
            let keys: Vec<String> = body
                .split(',')
                .map(|f| canonical(&column_key(f)).to_string())
                .collect();
            if keys.iter().any(|k| k == &stress_key) && keys.iter().any(|k| k == "t") {
                let find = |k: &str| keys.iter().position(|x| x == k);
                idx = [
                    find("t"),
                    find("gamma"),
                    find("gamma_dot"),
                    find(&stress_key),
                    find("p"),
                ];
                if idx[1].is_none() && idx[2].is_none() {
                    return Err(fmt_err(format!(
                        "line {line_no}: header has no `gamma_dot` or `gamma` column (needed for the sign of the driving); found: {body}"
                    )));
                }
                cols = Some(keys);
                continue;
            }
            if line.starts_with('#') {
                continue;
            }
            return Err(fmt_err(format!(
                "line {line_no}: expected a header naming the columns `t`, `{}` and `gamma_dot` (or `gamma`), found `{line}`",
                stress_column.unwrap_or("S")
            )));
        };
        if line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(fmt_err(format!(
                "line {line_no}: {} fields, but the header has {}",
                fields.len(),
                names.len()
            )));
        }
        for (k, i) in idx.iter().enumerate() {
            if let Some(i) = *i {
                let s = fields[i];
                let v: f64 = s
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| AnalysisError::Field {
                        path: label.to_string(),
                        line: line_no,
                        column: names[i].clone(),
                        msg: format!("`{s}` is not a finite number"),
                    })?;
                data[k].push(v);
            }
        }
        let n = data[0].len();
        if n >= 2 && data[0][n - 1] <= data[0][n - 2] {
            return Err(AnalysisError::Field {
                path: label.to_string(),
                line: line_no,
                column: "t".into(),
                msg: format!(
                    "time must increase strictly ({} after {})",
                    data[0][n - 1],
                    data[0][n - 2]
                ),
            });
        }
    }
    if cols.is_none() {
        return Err(fmt_err(format!(
            "no header row naming the columns `t`, `{}` and `gamma_dot` (or `gamma`)",
            stress_column.unwrap_or("S")
        )));
    }
    if data[0].len() < 3 {
        return Err(fmt_err(format!(
            "only {} data rows; need at least 3",
            data[0].len()
        )));
    }
    let [t, gamma, gamma_dot, mut stress, p] = data;
    if negate {
        stress.iter_mut().for_each(|s| *s = -*s);
    }
    let some = |v: Vec<f64>, i: Option<usize>| i.map(|_| v);
    Ok(Trace {
        t,
        gamma: some(gamma, idx[1]),
        gamma_dot: some(gamma_dot, idx[2]),
        stress,
        pressure: some(p, idx[4]),
    })
}
