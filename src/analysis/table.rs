//! The run table: one CSV row per run, the single schema shared by the engine's summaries,
//! sweeps, LAMMPS ingestion and the fits (`granshear fit scaling|jamming TABLE`).
//!
//! Units are reduced (m = k = d0 = 1): stresses and moduli in k d0^(Δ−2), frequencies in
//! 1/τ with τ = sqrt(m d0^(1−Δ)/k). The writer puts the unit of each dimensional column in
//! brackets in the header (`g_storage[k d0^(Delta-2)]`); the reader matches columns by name,
//! in any order, after stripping such brackets. A column not in [`RUN_COLUMNS`] is an error
//! (a misspelt optional column would otherwise be silently lost), and so is every row whose
//! value lies outside the allowed range given there.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{column_key, AnalysisError};
use crate::io::atomic::write_atomic;

/// Whether a column must be present and whether its cells may be empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// Column required, every cell filled.
    Required,
    /// Column required, an empty cell means "not measured" (e.g. G′ of a static run).
    Measured,
    /// Column may be absent; empty cells allowed.
    Optional,
}

/// One column of the schema.
#[derive(Debug, Clone, Copy)]
pub struct ColumnSpec {
    pub name: &'static str,
    /// Unit in reduced units; "" for dimensionless.
    pub unit: &'static str,
    pub presence: Presence,
    /// Allowed values, as printed in errors and docs.
    pub allowed: &'static str,
    pub doc: &'static str,
}

/// The run-table schema, in the order the writer emits it.
pub const RUN_COLUMNS: &[ColumnSpec] = &[
    ColumnSpec {
        name: "phi",
        unit: "",
        presence: Presence::Required,
        allowed: "0 < phi < 1",
        doc: "volume fraction φ",
    },
    ColumnSpec {
        name: "gamma0",
        unit: "",
        presence: Presence::Required,
        allowed: "0 <= gamma0 <= 10",
        doc: "strain amplitude γ0 of γ(t) = γ0(1 − cos ωt); 0 for an unsheared (static) run",
    },
    ColumnSpec {
        name: "delta",
        unit: "",
        presence: Presence::Required,
        allowed: "1 <= delta <= 2.5",
        doc: "contact exponent Δ (1 linear spring, 1.5 Hertz)",
    },
    ColumnSpec {
        name: "n",
        unit: "",
        presence: Presence::Required,
        allowed: "integer >= 1",
        doc: "number of grains N",
    },
    ColumnSpec {
        name: "seed",
        unit: "",
        presence: Presence::Required,
        allowed: "integer 0 ..= 2^64-1",
        doc: "seed of the initial configuration (one sample = one seed)",
    },
    ColumnSpec {
        name: "omega",
        unit: "1/tau",
        presence: Presence::Required,
        allowed: "finite, >= 0",
        doc: "angular frequency ω of the oscillatory shear",
    },
    ColumnSpec {
        name: "protocol",
        unit: "",
        presence: Presence::Required,
        allowed: "non-empty, letters digits _ . -",
        doc: "strain protocol name, e.g. cosine (γ = γ0(1 − cos ωt)) or sine",
    },
    ColumnSpec {
        name: "g_storage",
        unit: "k d0^(Delta-2)",
        presence: Presence::Measured,
        allowed: "finite or empty",
        doc: "storage modulus G′ = G of Eq. (G:def), cycle average",
    },
    ColumnSpec {
        name: "g_loss",
        unit: "k d0^(Delta-2)",
        presence: Presence::Measured,
        allowed: "finite or empty",
        doc: "loss modulus G″",
    },
    ColumnSpec {
        name: "pressure",
        unit: "k d0^(Delta-2)",
        presence: Presence::Measured,
        allowed: "finite or empty (may be slightly negative: dissipative virial)",
        doc: "pressure P of Eq. (P:calc), cycle average",
    },
    ColumnSpec {
        name: "z",
        unit: "",
        presence: Presence::Measured,
        allowed: "0 <= z <= 30 or empty",
        doc: "mean coordination number Z (contacts per grain)",
    },
    ColumnSpec {
        name: "g_storage_err",
        unit: "k d0^(Delta-2)",
        presence: Presence::Optional,
        allowed: "finite, >= 0, or empty",
        doc: "standard error of G′ (over cycles); used as fit weight with --weighted",
    },
    ColumnSpec {
        name: "cycles",
        unit: "",
        presence: Presence::Optional,
        allowed: "integer >= 0 or empty",
        doc: "number of cycles averaged",
    },
    ColumnSpec {
        name: "source",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas, or empty",
        doc: "who produced the row: granshear, lammps, synthetic …",
    },
    ColumnSpec {
        name: "contact_model",
        unit: "",
        presence: Presence::Optional,
        allowed: "NORMAL/DAMPING (md::contact registry names) or empty",
        doc: "contact model, e.g. hooke/velocity (docs/models.md)",
    },
    ColumnSpec {
        name: "contact_coeffs",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas, or empty",
        doc: "its coefficients, e.g. k = 1; eta = 1",
    },
];

/// One run. Public and plain so that the engine can fill and serialise it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    pub phi: f64,
    pub gamma0: f64,
    pub delta: f64,
    pub n: u64,
    pub seed: u64,
    /// [1/τ]
    pub omega: f64,
    pub protocol: String,
    /// [k d0^(Δ−2)]
    pub g_storage: Option<f64>,
    /// [k d0^(Δ−2)]
    pub g_loss: Option<f64>,
    /// [k d0^(Δ−2)]
    pub pressure: Option<f64>,
    pub z: Option<f64>,
    /// [k d0^(Δ−2)]
    pub g_storage_err: Option<f64>,
    pub cycles: Option<u64>,
    pub source: Option<String>,
    pub contact_model: Option<String>,
    pub contact_coeffs: Option<String>,
}

impl RunRow {
    /// A row with the required fields and nothing measured yet.
    pub fn new(
        phi: f64,
        gamma0: f64,
        delta: f64,
        n: u64,
        seed: u64,
        omega: f64,
        protocol: &str,
    ) -> Self {
        Self {
            phi,
            gamma0,
            delta,
            n,
            seed,
            omega,
            protocol: protocol.to_string(),
            g_storage: None,
            g_loss: None,
            pressure: None,
            z: None,
            g_storage_err: None,
            cycles: None,
            source: None,
            contact_model: None,
            contact_coeffs: None,
        }
    }

    /// Check every field against [`RUN_COLUMNS`]; Err((column, message)).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let chk = |ok: bool, col: &'static str, v: String| -> Result<(), (&'static str, String)> {
            if ok {
                Ok(())
            } else {
                Err((
                    col,
                    format!("value {v} is outside the allowed range: {}", allowed(col)),
                ))
            }
        };
        chk(
            self.phi > 0.0 && self.phi < 1.0,
            "phi",
            self.phi.to_string(),
        )?;
        chk(
            (0.0..=10.0).contains(&self.gamma0),
            "gamma0",
            self.gamma0.to_string(),
        )?;
        chk(
            (1.0..=2.5).contains(&self.delta),
            "delta",
            self.delta.to_string(),
        )?;
        chk(self.n >= 1, "n", self.n.to_string())?;
        chk(
            self.omega.is_finite() && self.omega >= 0.0,
            "omega",
            self.omega.to_string(),
        )?;
        chk(
            !self.protocol.is_empty()
                && self
                    .protocol
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c)),
            "protocol",
            format!("{:?}", self.protocol),
        )?;
        let finite = |v: Option<f64>| v.is_none_or(f64::is_finite);
        chk(
            finite(self.g_storage),
            "g_storage",
            format!("{:?}", self.g_storage),
        )?;
        chk(finite(self.g_loss), "g_loss", format!("{:?}", self.g_loss))?;
        chk(
            finite(self.pressure),
            "pressure",
            format!("{:?}", self.pressure),
        )?;
        chk(
            self.z.is_none_or(|z| (0.0..=30.0).contains(&z)),
            "z",
            format!("{:?}", self.z),
        )?;
        chk(
            self.g_storage_err.is_none_or(|e| e.is_finite() && e >= 0.0),
            "g_storage_err",
            format!("{:?}", self.g_storage_err),
        )?;
        chk(
            self.source
                .as_ref()
                .is_none_or(|s| !s.contains([',', '\n', '"'])),
            "source",
            format!("{:?}", self.source),
        )?;
        for (col, v) in [
            ("contact_model", &self.contact_model),
            ("contact_coeffs", &self.contact_coeffs),
        ] {
            chk(
                v.as_ref().is_none_or(|s| !s.contains([',', '\n', '"'])),
                col,
                format!("{v:?}"),
            )?;
        }
        Ok(())
    }
}

fn allowed(col: &str) -> &'static str {
    RUN_COLUMNS
        .iter()
        .find(|c| c.name == col)
        .map_or("", |c| c.allowed)
}

/// Header name as written: `name` or `name[unit]`.
fn header_name(c: &ColumnSpec) -> String {
    if c.unit.is_empty() {
        c.name.to_string()
    } else {
        format!("{}[{}]", c.name, c.unit)
    }
}

/// The header line the writer emits (without newline).
pub fn run_table_header() -> String {
    RUN_COLUMNS
        .iter()
        .map(header_name)
        .collect::<Vec<_>>()
        .join(",")
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:e}"))
}

/// Write rows atomically (the file is complete or absent). Every row is validated first.
pub fn write_run_table(path: &Path, rows: &[RunRow]) -> Result<(), AnalysisError> {
    for (i, r) in rows.iter().enumerate() {
        r.validate().map_err(|(column, msg)| AnalysisError::Field {
            path: path.display().to_string(),
            line: i as u64 + 2,
            column: column.to_string(),
            msg,
        })?;
    }
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "{}", run_table_header())?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{:e},{},{},{},{},{},{},{},{},{},{}",
                r.phi,
                r.gamma0,
                r.delta,
                r.n,
                r.seed,
                r.omega,
                r.protocol,
                opt(r.g_storage),
                opt(r.g_loss),
                opt(r.pressure),
                r.z.map_or(String::new(), |z| z.to_string()),
                opt(r.g_storage_err),
                r.cycles.map_or(String::new(), |c| c.to_string()),
                r.source.clone().unwrap_or_default(),
                r.contact_model.clone().unwrap_or_default(),
                r.contact_coeffs.clone().unwrap_or_default()
            )?;
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

/// Read and validate a run table from a file.
pub fn read_run_table(path: &Path) -> Result<Vec<RunRow>, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_run_table(&text, &path.display().to_string())
}

/// Parse and validate a run table; `label` names the source in errors. Lines starting with
/// `#` are comments.
pub fn parse_run_table(text: &str, label: &str) -> Result<Vec<RunRow>, AnalysisError> {
    let fmt_err = |msg: String| AnalysisError::Format {
        path: label.to_string(),
        msg,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| fmt_err(format!("cannot read the header row: {e}")))?
        .clone();
    if headers.iter().all(|h| h.is_empty()) {
        return Err(fmt_err("empty file: expected a header row".into()));
    }
    let mut index: HashMap<&'static str, usize> = HashMap::new();
    for (i, h) in headers.iter().enumerate() {
        let key = column_key(h);
        let Some(spec) = RUN_COLUMNS.iter().find(|c| c.name == key) else {
            return Err(fmt_err(format!(
                "unknown column `{h}` (header field {}); allowed columns: {}",
                i + 1,
                RUN_COLUMNS
                    .iter()
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        if index.insert(spec.name, i).is_some() {
            return Err(fmt_err(format!(
                "column `{}` appears twice in the header",
                spec.name
            )));
        }
    }
    for c in RUN_COLUMNS {
        if c.presence != Presence::Optional && !index.contains_key(c.name) {
            return Err(fmt_err(format!(
                "missing required column `{}` ({}); the header must contain: {}",
                c.name,
                c.doc,
                RUN_COLUMNS
                    .iter()
                    .filter(|c| c.presence != Presence::Optional)
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    }
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| fmt_err(format!("malformed CSV: {e}")))?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != headers.len() {
            return Err(AnalysisError::Format {
                path: label.to_string(),
                msg: format!(
                    "line {line}: {} fields, but the header has {}",
                    rec.len(),
                    headers.len()
                ),
            });
        }
        let field_err = |column: &str, msg: String| AnalysisError::Field {
            path: label.to_string(),
            line,
            column: column.to_string(),
            msg,
        };
        let cell = |name: &str| index.get(name).map(|&i| rec.get(i).unwrap_or(""));
        let num = |name: &'static str| -> Result<Option<f64>, AnalysisError> {
            match cell(name) {
                None | Some("") => Ok(None),
                Some(s) => s.parse::<f64>().map(Some).map_err(|_| {
                    field_err(
                        name,
                        format!("`{s}` is not a number; allowed: {}", allowed(name)),
                    )
                }),
            }
        };
        let int = |name: &'static str| -> Result<Option<u64>, AnalysisError> {
            match cell(name) {
                None | Some("") => Ok(None),
                Some(s) => s.parse::<u64>().map(Some).map_err(|_| {
                    field_err(
                        name,
                        format!(
                            "`{s}` is not a non-negative integer; allowed: {}",
                            allowed(name)
                        ),
                    )
                }),
            }
        };
        let req_num = |name: &'static str| -> Result<f64, AnalysisError> {
            num(name)?
                .ok_or_else(|| field_err(name, format!("empty cell; required: {}", allowed(name))))
        };
        let req_int = |name: &'static str| -> Result<u64, AnalysisError> {
            int(name)?
                .ok_or_else(|| field_err(name, format!("empty cell; required: {}", allowed(name))))
        };
        let protocol = cell("protocol").unwrap_or("").to_string();
        let source = cell("source").filter(|s| !s.is_empty()).map(str::to_string);
        let row = RunRow {
            phi: req_num("phi")?,
            gamma0: req_num("gamma0")?,
            delta: req_num("delta")?,
            n: req_int("n")?,
            seed: req_int("seed")?,
            omega: req_num("omega")?,
            protocol,
            g_storage: num("g_storage")?,
            g_loss: num("g_loss")?,
            pressure: num("pressure")?,
            z: num("z")?,
            g_storage_err: num("g_storage_err")?,
            cycles: int("cycles")?,
            source,
            contact_model: cell("contact_model")
                .filter(|s| !s.is_empty())
                .map(str::to_string),
            contact_coeffs: cell("contact_coeffs")
                .filter(|s| !s.is_empty())
                .map(str::to_string),
        };
        row.validate().map_err(|(col, msg)| field_err(col, msg))?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(fmt_err("no data rows after the header".into()));
    }
    Ok(rows)
}

/// The distinct values of a key over rows, sorted (used to insist on one Δ per fit).
pub fn distinct(rows: &[RunRow], key: impl Fn(&RunRow) -> f64) -> Vec<f64> {
    let mut v: Vec<f64> = rows.iter().map(key).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}
