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

use super::atomic::write_atomic;

/// Why a run table could not be read or written: the file, the line and the column.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line}, column `{column}`: {msg}")]
    Field {
        path: String,
        line: u64,
        column: String,
        msg: String,
    },
    #[error("{path}: {msg}")]
    Format { path: String, msg: String },
}

impl TableError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        TableError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Strip a bracketed unit from a column name and normalise it for matching:
/// `"S [k d0^(Delta-2)]"` → `"s"`, `" gamma_dot[1/tau]"` → `"gamma_dot"`. Every CSV reader
/// of the project matches columns through it.
pub fn column_key(name: &str) -> String {
    let name = name.trim().trim_start_matches('\u{feff}');
    let base = match name.find('[') {
        Some(i) if name.trim_end().ends_with(']') => &name[..i],
        _ => name,
    };
    base.trim().to_ascii_lowercase()
}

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
        name: "phi_nominal",
        unit: "",
        presence: Presence::Optional,
        allowed: "0 < phi_nominal < 1 or empty",
        doc: "the scene's requested φ, the key that groups samples (seeds) of one state point; `phi` is measured from the packing and carries float noise; empty for a packing read from a file",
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

/// Columns a sweep adds to the run table (`granshear sweep collect`): who made each row and
/// how. Not results, so the reader accepts them and leaves them out of [`RunRow`].
pub const PROVENANCE_COLUMNS: &[ColumnSpec] = &[
    ColumnSpec {
        name: "run_id",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas",
        doc: "the run's folder name under the sweep's runs/",
    },
    ColumnSpec {
        name: "sample",
        unit: "",
        presence: Presence::Optional,
        allowed: "integer >= 0",
        doc: "the sweep's seeds-axis value (seed is the packing's own seed)",
    },
    ColumnSpec {
        name: "packing",
        unit: "",
        presence: Presence::Optional,
        allowed: "fresh or sequence",
        doc: "fresh: one packing per gamma0 point; sequence: one packing through the amplitudes",
    },
    ColumnSpec {
        name: "contact_model",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas",
        doc: "normal law / damping, e.g. hooke/velocity",
    },
    ColumnSpec {
        name: "preparation",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas",
        doc: "preparation protocol: fire, damped or file",
    },
    ColumnSpec {
        name: "commit",
        unit: "",
        presence: Presence::Optional,
        allowed: "any text without commas",
        doc: "git commit of the engine's source (+dirty: uncommitted changes), or unknown",
    },
    ColumnSpec {
        name: "threads",
        unit: "",
        presence: Presence::Optional,
        allowed: "integer >= 1",
        doc: "engine threads of the run (results do not depend on it)",
    },
];

/// Rounding of the measured φ that stands in for `phi_nominal` where a table lacks it: far
/// above the float noise of a packing's measured φ (~1e-15) and far below any φ grid
/// spacing (≥ 1e-4), so samples of one state point share a key and different points do not.
pub const PHI_GROUP_DECIMALS: i32 = 9;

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
    /// The scene's nominal φ (None: not recorded, or a packing read from a file).
    pub phi_nominal: Option<f64>,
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
            phi_nominal: None,
            contact_model: None,
            contact_coeffs: None,
        }
    }

    /// The φ that groups samples into a state point: `phi_nominal`, else the measured φ
    /// rounded to [`PHI_GROUP_DECIMALS`] decimals (so float noise does not split a cell).
    pub fn phi_group(&self) -> f64 {
        self.phi_nominal.unwrap_or_else(|| {
            let f = 10f64.powi(PHI_GROUP_DECIMALS);
            (self.phi * f).round() / f
        })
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
            self.phi_nominal.is_none_or(|p| p > 0.0 && p < 1.0),
            "phi_nominal",
            format!("{:?}", self.phi_nominal),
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
pub fn write_run_table(path: &Path, rows: &[RunRow]) -> Result<(), TableError> {
    for (i, r) in rows.iter().enumerate() {
        r.validate().map_err(|(column, msg)| TableError::Field {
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
                "{},{},{},{},{},{:e},{},{},{},{},{},{},{},{},{},{},{}",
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
                r.phi_nominal.map_or(String::new(), |p| p.to_string()),
                r.contact_model.clone().unwrap_or_default(),
                r.contact_coeffs.clone().unwrap_or_default()
            )?;
        }
        Ok(())
    })
    .map_err(|e| TableError::io(path, e))
}

/// Read and validate a run table from a file.
pub fn read_run_table(path: &Path) -> Result<Vec<RunRow>, TableError> {
    let text = std::fs::read_to_string(path).map_err(|e| TableError::io(path, e))?;
    parse_run_table(&text, &path.display().to_string())
}

/// Read several run tables and concatenate their rows (a sweep's `*/runs.csv`).
pub fn read_run_tables(paths: &[impl AsRef<Path>]) -> Result<Vec<RunRow>, TableError> {
    let mut rows = Vec::new();
    for p in paths {
        rows.extend(read_run_table(p.as_ref())?);
    }
    Ok(rows)
}

/// Column index of each name in a header record, checked against [`RUN_COLUMNS`].
fn parse_header(
    h: &csv::StringRecord,
    where_: &str,
    fmt_err: &dyn Fn(String) -> TableError,
) -> Result<HashMap<&'static str, usize>, TableError> {
    let mut index: HashMap<&'static str, usize> = HashMap::new();
    for (i, name) in h.iter().enumerate() {
        let key = column_key(name);
        let Some(spec) = RUN_COLUMNS.iter().find(|c| c.name == key) else {
            if PROVENANCE_COLUMNS.iter().any(|c| c.name == key) {
                continue;
            }
            return Err(fmt_err(format!(
                "{where_}unknown column `{name}` (header field {}); allowed columns: {}",
                i + 1,
                RUN_COLUMNS
                    .iter()
                    .chain(PROVENANCE_COLUMNS)
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        if index.insert(spec.name, i).is_some() {
            return Err(fmt_err(format!(
                "{where_}column `{}` appears twice in the header",
                spec.name
            )));
        }
    }
    for c in RUN_COLUMNS {
        if c.presence != Presence::Optional && !index.contains_key(c.name) {
            return Err(fmt_err(format!(
                "{where_}missing required column `{}` ({}); the header must contain: {}",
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
    Ok(index)
}

/// A record is a (repeated) header if its first field names a column: `cat */runs.csv`
/// repeats the header before each file's rows, and the files may differ in their columns
/// (an older table without `phi_nominal`), so each header re-maps the rows below it.
fn is_header(rec: &csv::StringRecord) -> bool {
    rec.get(0).is_some_and(|f| {
        let k = column_key(f);
        f.parse::<f64>().is_err() && RUN_COLUMNS.iter().any(|c| c.name == k)
    })
}

/// Parse and validate a run table; `label` names the source in errors. Lines starting with
/// `#` are comments. A header line may repeat further down (concatenated tables); each one
/// applies to the rows after it.
pub fn parse_run_table(text: &str, label: &str) -> Result<Vec<RunRow>, TableError> {
    let fmt_err = |msg: String| TableError::Format {
        path: label.to_string(),
        msg,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .has_headers(false)
        .from_reader(text.as_bytes());
    let mut header: Option<(HashMap<&'static str, usize>, usize)> = None;
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = match rec {
            Ok(r) => r,
            Err(e) if header.is_none() => {
                return Err(fmt_err(format!("cannot read the header row: {e}")))
            }
            Err(e) => return Err(fmt_err(format!("malformed CSV: {e}"))),
        };
        let line = rec.position().map_or(0, |p| p.line());
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        if header.is_none() || is_header(&rec) {
            let where_ = if header.is_none() {
                String::new()
            } else {
                format!("line {line} (a repeated header): ")
            };
            header = Some((parse_header(&rec, &where_, &fmt_err)?, rec.len()));
            continue;
        }
        let (index, width) = header.as_ref().expect("header parsed");
        if rec.len() != *width {
            return Err(TableError::Format {
                path: label.to_string(),
                msg: format!(
                    "line {line}: {} fields, but the header has {width}",
                    rec.len(),
                ),
            });
        }
        let field_err = |column: &str, msg: String| TableError::Field {
            path: label.to_string(),
            line,
            column: column.to_string(),
            msg,
        };
        let cell = |name: &str| index.get(name).map(|&i| rec.get(i).unwrap_or(""));
        let num = |name: &'static str| -> Result<Option<f64>, TableError> {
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
        let int = |name: &'static str| -> Result<Option<u64>, TableError> {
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
        let req_num = |name: &'static str| -> Result<f64, TableError> {
            num(name)?
                .ok_or_else(|| field_err(name, format!("empty cell; required: {}", allowed(name))))
        };
        let req_int = |name: &'static str| -> Result<u64, TableError> {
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
            phi_nominal: num("phi_nominal")?,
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
    if header.is_none() {
        return Err(fmt_err("empty file: expected a header row".into()));
    }
    if rows.is_empty() {
        return Err(fmt_err("no data rows after the header".into()));
    }
    Ok(rows)
}

/// How many rows lack `phi_nominal` (their cells are keyed by the rounded measured φ).
pub fn rows_without_nominal_phi(rows: &[RunRow]) -> usize {
    rows.iter().filter(|r| r.phi_nominal.is_none()).count()
}

/// The distinct values of a key over rows, sorted (used to insist on one Δ per fit).
pub fn distinct(rows: &[RunRow], key: impl Fn(&RunRow) -> f64) -> Vec<f64> {
    let mut v: Vec<f64> = rows.iter().map(key).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}
