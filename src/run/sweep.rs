//! Sweeps: one sweep file expands a scene template over φ, γ0, Δ, N, ω and seeds into many
//! independent runs, each the `granshear run` of its own expanded scene in its own folder.
//! The same folder is driven by a local pool of workers or by a Slurm job array, and either
//! can be killed at any moment and started again: nothing finished is run twice and nothing
//! half-written is ever read.
//!
//! Sweep folder `DIR`:
//! - `sweep.json`: the manifest, every run's id, packing kind, atom-steps and its scene as
//!   TOML text. Every execution (pool, Slurm task, resume) runs the scene parsed from here,
//!   so the runs cannot depend on which path started them.
//! - `runs/<id>/`: the run folder (the files of `granshear run`, plus `scene.toml`) and its
//!   state markers, each written atomically: `running.json` (an attempt began: pid, host,
//!   Slurm task), `done.json` (finished; provenance), `failed.json` (the engine stopped the
//!   run; its reason). Done wins over failed wins over running; a running marker whose
//!   process is gone means *interrupted*.
//! - `events.log`: one appended line per attempt start and per finish (audit trail; a finish
//!   line lost to a kill after the marker was written is appended, marked `recovered`, by
//!   the next local pool).
//! - `table.csv`: the collected run table, `timings.csv`, `failed.csv` (from [`collect`]).
//! - `slurm/array-E.sbatch`, `slurm/array-E.json`, `slurm/logs/`: emitted job arrays.
//!
//! The collected table holds no wall-clock time and no host name, so it is byte-identical
//! however the runs were scheduled, interrupted or resumed; timings go to `timings.csv`.

use std::fmt::Write as _;
use std::fs;
use std::io::Write;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::io::atomic::write_string_atomic;
use crate::io::table::column_key;
use crate::io::table::PROVENANCE_COLUMNS;
use crate::md::contact::Normal;
use crate::run::scene::{Scene, SceneError, ValidScene};
use crate::run::{self, Progress};
use crate::shear::protocol::Schedule;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("cannot read sweep file {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("sweep file {path}: {msg}")]
    Parse { path: String, msg: String },
    #[error("sweep file {path}: field `{field}` = {value}: allowed {allowed}")]
    Invalid {
        path: String,
        field: String,
        value: String,
        allowed: String,
    },
    #[error("sweep file {path}: the scene template")]
    Template {
        path: String,
        #[source]
        source: Box<SceneError>,
    },
    #[error("sweep file {path}: run {run} ({axes})")]
    Scene {
        path: String,
        run: String,
        axes: String,
        #[source]
        source: Box<SceneError>,
    },
    #[error("{path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    Folder { path: String, msg: String },
    #[error("sweep {dir} is incomplete: {} of {total} runs not finished: {}", missing.len(), missing.join(", "))]
    Incomplete {
        dir: String,
        total: usize,
        missing: Vec<String>,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn folder_err(path: &Path, msg: impl Into<String>) -> SweepError {
    SweepError::Folder {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

/// Whether a run's packing is prepared for it alone or shared by an amplitude sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Packing {
    /// One γ0 point, one packing of its own seed.
    Fresh,
    /// The appendix's amplitude sequence: one packing sheared through every γ0 in turn
    /// (one run, one stage per amplitude).
    Sequence,
}

impl Packing {
    pub fn name(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Sequence => "sequence",
        }
    }
}

/// One run of a sweep, as stored in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Folder name under `runs/`: index plus the axis values that vary.
    pub id: String,
    /// The seeds-axis value (the sample); the scene's `seed` is the packing's own seed.
    pub sample: u64,
    pub packing: Packing,
    /// Grains × shear steps (preparation not included).
    pub atom_steps: u64,
    /// The expanded scene as TOML text, exactly what the run executes.
    pub scene: String,
}

impl RunSpec {
    /// The scene of this run (parsed from the stored text; the same bytes on every path).
    pub fn scene(&self, origin: &Path) -> Result<ValidScene, SceneError> {
        Scene::from_toml(&self.scene, origin)
    }
}

/// The expanded sweep: what `sweep.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: u32,
    pub name: String,
    pub sequence: bool,
    pub runs: Vec<RunSpec>,
}

const MANIFEST_FORMAT: u32 = 1;

// ---------------------------------------------------------------- the sweep file

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepToml {
    name: String,
    /// A scene file path (relative to the sweep file) or an inline scene table.
    scene: toml::Value,
    #[serde(default)]
    sequence: bool,
    #[serde(default)]
    axes: toml::Table,
}

/// The axis values; `None` keeps the template's value.
#[derive(Debug, Default)]
struct Axes {
    phi: Option<Vec<f64>>,
    gamma0: Option<Vec<f64>>,
    delta: Option<Vec<f64>>,
    n: Option<Vec<u64>>,
    omega: Option<Vec<f64>>,
    seeds: Option<Vec<u64>>,
}

const AXES: &str = "phi, gamma0, delta, n, omega, seeds";
const REAL_AXIS: &str =
    "a non-empty list of numbers, or a grid { from, to, points >= 2, spacing = \"lin\" | \"log\" }";
const INT_AXIS: &str =
    "a non-empty list of integers >= 0, or a range { from, count >= 1, step >= 1 (default 1) }";

fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

struct Ctx<'a> {
    path: &'a str,
}

impl Ctx<'_> {
    fn invalid(
        &self,
        field: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> SweepError {
        SweepError::Invalid {
            path: self.path.to_string(),
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    fn real_axis(&self, name: &str, v: &toml::Value) -> Result<Vec<f64>, SweepError> {
        let field = format!("axes.{name}");
        let vals = match v {
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .map(|(i, x)| match x {
                    toml::Value::Float(f) => Ok(*f),
                    toml::Value::Integer(k) => Ok(*k as f64),
                    other => Err(self.invalid(format!("{field}[{i}]"), other, "a number")),
                })
                .collect::<Result<Vec<_>, _>>()?,
            toml::Value::Table(t) => {
                for k in t.keys() {
                    if !["from", "to", "points", "spacing"].contains(&k.as_str()) {
                        return Err(self.invalid(
                            format!("{field}.{k}"),
                            &t[k],
                            "no such key in a grid (from, to, points, spacing)",
                        ));
                    }
                }
                let num = |k: &str| -> Result<f64, SweepError> {
                    match t.get(k) {
                        Some(toml::Value::Float(f)) => Ok(*f),
                        Some(toml::Value::Integer(i)) => Ok(*i as f64),
                        Some(o) => Err(self.invalid(format!("{field}.{k}"), o, "a number")),
                        None => Err(self.invalid(format!("{field}.{k}"), "missing", "a number")),
                    }
                };
                let (from, to) = (num("from")?, num("to")?);
                let points = match t.get("points") {
                    Some(toml::Value::Integer(p)) if (2..=10_000).contains(p) => *p as usize,
                    Some(o) => {
                        return Err(self.invalid(format!("{field}.points"), o, "2 ..= 10000"))
                    }
                    None => {
                        return Err(self.invalid(
                            format!("{field}.points"),
                            "missing",
                            "2 ..= 10000",
                        ))
                    }
                };
                let log = match t.get("spacing") {
                    None => false,
                    Some(toml::Value::String(s)) if s == "lin" => false,
                    Some(toml::Value::String(s)) if s == "log" => true,
                    Some(o) => {
                        return Err(self.invalid(
                            format!("{field}.spacing"),
                            o,
                            "\"lin\" or \"log\"",
                        ))
                    }
                };
                if !(from.is_finite() && to.is_finite()) || (log && !(from > 0.0 && to > 0.0)) {
                    return Err(self.invalid(
                        format!("{field}.from/to"),
                        format!("{from}/{to}"),
                        "finite numbers (> 0 for spacing = \"log\")",
                    ));
                }
                let last = (points - 1) as f64;
                (0..points)
                    .map(|i| {
                        let s = i as f64 / last;
                        if i == points - 1 {
                            to
                        } else if log {
                            from * (to / from).powf(s)
                        } else {
                            from + (to - from) * s
                        }
                    })
                    .collect()
            }
            other => return Err(self.invalid(field, other, REAL_AXIS)),
        };
        if vals.is_empty() {
            return Err(self.invalid(field, "[]", REAL_AXIS));
        }
        for i in 0..vals.len() {
            if vals[..i].contains(&vals[i]) {
                return Err(self.invalid(
                    format!("{field}[{i}]"),
                    vals[i],
                    "distinct values (a repeated value would repeat a run)",
                ));
            }
        }
        Ok(vals)
    }

    fn int_axis(&self, name: &str, v: &toml::Value) -> Result<Vec<u64>, SweepError> {
        let field = format!("axes.{name}");
        let int = |f: String, x: &toml::Value| -> Result<u64, SweepError> {
            match x {
                toml::Value::Integer(k) if *k >= 0 => Ok(*k as u64),
                o => Err(self.invalid(f, o, "an integer >= 0")),
            }
        };
        let vals = match v {
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .map(|(i, x)| int(format!("{field}[{i}]"), x))
                .collect::<Result<Vec<_>, _>>()?,
            toml::Value::Table(t) => {
                for k in t.keys() {
                    if !["from", "count", "step"].contains(&k.as_str()) {
                        return Err(self.invalid(
                            format!("{field}.{k}"),
                            &t[k],
                            "no such key in a range (from, count, step)",
                        ));
                    }
                }
                let get = |k: &str| t.get(k).map(|x| int(format!("{field}.{k}"), x)).transpose();
                let from = get("from")?.ok_or_else(|| {
                    self.invalid(format!("{field}.from"), "missing", "an integer >= 0")
                })?;
                let count = get("count")?.ok_or_else(|| {
                    self.invalid(format!("{field}.count"), "missing", "1 ..= 100000")
                })?;
                if !(1..=100_000).contains(&count) {
                    return Err(self.invalid(format!("{field}.count"), count, "1 ..= 100000"));
                }
                let step = get("step")?.unwrap_or(1);
                if step == 0 {
                    return Err(self.invalid(format!("{field}.step"), 0, "an integer >= 1"));
                }
                (0..count)
                    .map(|i| {
                        i.checked_mul(step)
                            .and_then(|d| d.checked_add(from))
                            .ok_or_else(|| {
                                self.invalid(field.clone(), "range", "values below 2^63")
                            })
                    })
                    .collect::<Result<Vec<_>, _>>()?
            }
            other => return Err(self.invalid(field, other, INT_AXIS)),
        };
        if vals.is_empty() {
            return Err(self.invalid(field, "[]", INT_AXIS));
        }
        for i in 0..vals.len() {
            if vals[..i].contains(&vals[i]) {
                return Err(self.invalid(
                    format!("{field}[{i}]"),
                    vals[i],
                    "distinct values (a repeated value would repeat a run)",
                ));
            }
        }
        Ok(vals)
    }

    fn axes(&self, t: &toml::Table) -> Result<Axes, SweepError> {
        let mut a = Axes::default();
        for (k, v) in t {
            match k.as_str() {
                "phi" => a.phi = Some(self.real_axis(k, v)?),
                "gamma0" => a.gamma0 = Some(self.real_axis(k, v)?),
                "delta" => a.delta = Some(self.real_axis(k, v)?),
                "omega" => a.omega = Some(self.real_axis(k, v)?),
                "n" => a.n = Some(self.int_axis(k, v)?),
                "seeds" => a.seeds = Some(self.int_axis(k, v)?),
                _ => {
                    return Err(self.invalid(
                        format!("axes.{k}"),
                        v,
                        format!("one of the axes {AXES}"),
                    ))
                }
            }
        }
        Ok(a)
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
}

/// Read and expand a sweep file (TOML; unknown keys are errors).
///
/// Expansion order, outermost first: Δ, N, φ, ω, seed, γ0. Without `sequence`, each γ0
/// point of a sample is a run from a fresh packing with its own seed,
/// `seed = sample × (number of γ0 points) + index of γ0` (so `seed = sample` with at most
/// one γ0); with `sequence = true` each sample is one run whose stages are the γ0 axis in
/// the order given, on one packing of seed `sample` (the appendix's amplitude sequence).
pub fn load_sweep(path: &Path) -> Result<Manifest, SweepError> {
    let text = fs::read_to_string(path).map_err(|source| SweepError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse_sweep(&text, path)
}

/// [`load_sweep`] on text; `origin` names the file and anchors relative scene paths.
pub fn parse_sweep(text: &str, origin: &Path) -> Result<Manifest, SweepError> {
    let path = origin.display().to_string();
    let cx = Ctx { path: &path };
    let raw: SweepToml = toml::from_str(text).map_err(|e| SweepError::Parse {
        path: path.clone(),
        msg: e.message().to_string()
            + &e.span()
                .map(|sp| format!(" (at line {})", line_of(text, sp.start)))
                .unwrap_or_default(),
    })?;
    if !valid_name(&raw.name) {
        return Err(cx.invalid(
            "name",
            format!("{:?}", raw.name),
            "a non-empty name of letters, digits, '_', '-', '.'",
        ));
    }
    let base = origin.parent().unwrap_or(Path::new("."));
    let axes = cx.axes(&raw.axes)?;
    let template_err = |source| SweepError::Template {
        path: path.clone(),
        source: Box::new(source),
    };
    // The template as a TOML table, and the origin its relative paths resolve against.
    let (mut table, scene_origin) = match &raw.scene {
        toml::Value::String(p) => {
            let sp = base.join(p);
            let text = fs::read_to_string(&sp).map_err(|source| {
                template_err(SceneError::Read {
                    path: sp.display().to_string(),
                    source,
                })
            })?;
            let t: toml::Table = toml::from_str(&text).map_err(|e| {
                template_err(SceneError::Parse {
                    path: sp.display().to_string(),
                    msg: e.message().to_string(),
                })
            })?;
            (t, sp)
        }
        toml::Value::Table(t) => (t.clone(), base.join(format!("{path} [scene]"))),
        other => {
            return Err(cx.invalid(
                "scene",
                other,
                "a scene file path (relative to the sweep file) or an inline [scene] table",
            ))
        }
    };
    // Keys an axis sets need not be in the template: fill them with the axis' first value
    // so that the template validates as a scene (every run overrides them anyway).
    let real = |v: f64| toml::Value::Float(v);
    let int = |v: u64| toml::Value::Integer(v.min(i64::MAX as u64) as i64);
    if let Some(v) = &axes.n {
        table.insert("n".into(), int(v[0]));
    }
    if let Some(v) = &axes.phi {
        table.insert("phi".into(), real(v[0]));
    }
    if let Some(v) = &axes.delta {
        table.insert("delta".into(), real(v[0]));
    }
    if let Some(v) = &axes.seeds {
        table.insert("seed".into(), int(v[0]));
    }
    if let Some(toml::Value::Array(stages)) = table.get_mut("stage") {
        for st in stages.iter_mut() {
            if let toml::Value::Table(st) = st {
                if let Some(v) = &axes.gamma0 {
                    st.entry("gamma0").or_insert(real(v[0]));
                }
                if let Some(v) = &axes.omega {
                    st.entry("omega").or_insert(real(v[0]));
                }
            }
        }
    }
    let text = toml::to_string(&table).expect("a TOML table serialises");
    let template = Scene::from_toml(&text, &scene_origin)
        .map_err(template_err)?
        .scene()
        .clone();
    let nstages = template.stages.len();
    if raw.sequence {
        match &axes.gamma0 {
            Some(g) if g.len() < 2 => {
                return Err(cx.invalid(
                    "axes.gamma0",
                    format!("{g:?}"),
                    "at least two amplitudes with `sequence = true` (one packing sheared through them in order)",
                ))
            }
            Some(_) if nstages != 1 => {
                return Err(cx.invalid(
                    "scene.stage",
                    format!("{nstages} stages"),
                    "exactly one stage (the pattern of each amplitude's stage) with `sequence = true` and axes.gamma0; \
                     without axes.gamma0 the template's own stages are the sequence",
                ))
            }
            None if nstages < 2 => {
                return Err(cx.invalid(
                    "axes.gamma0",
                    "missing",
                    "the amplitudes of the sequence (or a template with at least two stages) with `sequence = true`",
                ))
            }
            _ => {}
        }
    } else if nstages > 1 {
        return Err(cx.invalid(
            "scene.stage",
            format!("{nstages} stages"),
            "one stage without `sequence = true` (every gamma0 point from a fresh packing); \
             several stages on one packing are an amplitude sequence: set `sequence = true`",
        ));
    }
    if (axes.n.is_some() || axes.phi.is_some())
        && template.preparation.method == crate::run::scene::PrepMethod::File
    {
        return Err(cx.invalid(
            "axes.n/phi",
            "given",
            "absent when the scene reads its packing from a file (preparation.method = \"file\")",
        ));
    }

    let deltas = axes.delta.clone().unwrap_or_else(|| vec![template.delta()]);
    let ns: Vec<Option<u64>> = axes.n.as_ref().map_or_else(
        || vec![template.n],
        |v| v.iter().map(|&x| Some(x)).collect(),
    );
    let phis: Vec<Option<f64>> = axes.phi.as_ref().map_or_else(
        || vec![template.phi],
        |v| v.iter().map(|&x| Some(x)).collect(),
    );
    let omegas: Vec<Option<f64>> = axes
        .omega
        .as_ref()
        .map_or_else(|| vec![None], |v| v.iter().map(|&x| Some(x)).collect());
    let samples = axes.seeds.clone().unwrap_or_else(|| vec![template.seed]);
    // Fresh: one run per γ0 point; sequence: the whole axis in one run.
    let gamma_points: Vec<Option<f64>> = match (&axes.gamma0, raw.sequence) {
        (Some(g), false) => g.iter().map(|&x| Some(x)).collect(),
        _ => vec![None],
    };
    let per_sample = gamma_points.len() as u64;

    let mut runs = Vec::new();
    for &delta in &deltas {
        for &n in &ns {
            for &phi in &phis {
                for &omega in &omegas {
                    for &sample in &samples {
                        for (j, &g) in gamma_points.iter().enumerate() {
                            let index = runs.len();
                            let mut sc = template.clone();
                            if axes.delta.is_some() {
                                sc.delta = Some(delta);
                            }
                            sc.n = n;
                            sc.phi = phi;
                            let seed = sample
                                .checked_mul(per_sample)
                                .and_then(|s| s.checked_add(j as u64))
                                .ok_or_else(|| {
                                    cx.invalid(
                                        "axes.seeds",
                                        sample,
                                        format!(
                                            "seeds with seed x {per_sample} (gamma0 points) + {j} below 2^64"
                                        ),
                                    )
                                })?;
                            sc.seed = seed;
                            if let (true, Some(amps)) = (raw.sequence, &axes.gamma0) {
                                let pat = template.stages[0].clone();
                                sc.stages = amps
                                    .iter()
                                    .map(|&g0| {
                                        let mut s = pat.clone();
                                        s.gamma0 = g0;
                                        s
                                    })
                                    .collect();
                            } else if let Some(g0) = g {
                                sc.stages[0].gamma0 = g0;
                            }
                            if let Some(w) = omega {
                                for s in &mut sc.stages {
                                    s.omega = w;
                                }
                            }
                            let mut parts = vec![format!("r{index:04}")];
                            let mut desc = Vec::new();
                            let mut tag = |short: &str, long: &str, len: usize, v: String| {
                                desc.push(format!("{long} = {v}"));
                                if len > 1 {
                                    parts.push(format!("{short}{v}"));
                                }
                            };
                            tag("D", "delta", deltas.len(), delta.to_string());
                            if let Some(n) = n {
                                tag("N", "n", ns.len(), n.to_string());
                            }
                            if let Some(phi) = phi {
                                tag("phi", "phi", phis.len(), phi.to_string());
                            }
                            if let Some(w) = omega {
                                tag("w", "omega", omegas.len(), w.to_string());
                            }
                            tag("s", "seed", samples.len(), sample.to_string());
                            if let Some(g0) = g {
                                tag("g", "gamma0", gamma_points.len(), g0.to_string());
                            }
                            let id = parts.join("-");
                            sc.name = format!("{}-{id}", raw.name);
                            sc.validate().map_err(|source| SweepError::Scene {
                                path: path.clone(),
                                run: id.clone(),
                                axes: desc.join(", "),
                                source: Box::new(source),
                            })?;
                            let sched = Schedule::new(sc.dt, &sc.stage_specs());
                            let grains = sc.n.unwrap_or(0);
                            runs.push(RunSpec {
                                id,
                                sample,
                                packing: if raw.sequence {
                                    Packing::Sequence
                                } else {
                                    Packing::Fresh
                                },
                                atom_steps: sched.total_steps().saturating_mul(grains),
                                scene: toml::to_string(&sc).expect("a scene serialises"),
                            });
                        }
                    }
                }
            }
        }
    }
    if runs.len() > 1_000_000 {
        return Err(cx.invalid("axes", runs.len(), "at most 1000000 runs"));
    }
    Ok(Manifest {
        format: MANIFEST_FORMAT,
        name: raw.name,
        sequence: raw.sequence,
        runs,
    })
}

// ---------------------------------------------------------------- the sweep folder

pub fn manifest_path(dir: &Path) -> PathBuf {
    dir.join("sweep.json")
}

pub fn run_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("runs").join(id)
}

fn manifest_text(m: &Manifest) -> String {
    serde_json::to_string_pretty(m).expect("manifest serialises") + "\n"
}

/// Create the sweep folder for `m`, or check that the folder already holds this very
/// sweep (resuming); a folder of another sweep is an error, never overwritten.
pub fn init_folder(dir: &Path, m: &Manifest) -> Result<(), SweepError> {
    let mp = manifest_path(dir);
    let text = manifest_text(m);
    match fs::read_to_string(&mp) {
        Ok(old) => {
            if old != text {
                let old_m: Result<Manifest, _> = serde_json::from_str(&old);
                let detail = match old_m {
                    Err(e) => format!("unreadable manifest ({e})"),
                    Ok(o) => {
                        if o.name != m.name {
                            format!("sweep \"{}\", not \"{}\"", o.name, m.name)
                        } else if o.runs.len() != m.runs.len() {
                            format!(
                                "{} runs, the sweep file now gives {}",
                                o.runs.len(),
                                m.runs.len()
                            )
                        } else {
                            let k = o
                                .runs
                                .iter()
                                .zip(&m.runs)
                                .position(|(a, b)| a.id != b.id || a.scene != b.scene)
                                .unwrap_or(0);
                            format!(
                                "run {} differs from the sweep file's {}",
                                o.runs[k].id, m.runs[k].id
                            )
                        }
                    }
                };
                return Err(folder_err(
                    &mp,
                    format!(
                        "this folder holds a different sweep ({detail}); use another output folder"
                    ),
                ));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            fs::create_dir_all(dir.join("runs")).map_err(io_err(dir))?;
            write_string_atomic(&mp, &text).map_err(io_err(&mp))
        }
        Err(e) => Err(io_err(&mp)(e)),
    }
}

/// Read `DIR/sweep.json`.
pub fn load_manifest(dir: &Path) -> Result<Manifest, SweepError> {
    let mp = manifest_path(dir);
    let text = fs::read_to_string(&mp).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            folder_err(&mp, "no sweep manifest here: not a sweep folder (made by `granshear sweep SWEEP.toml --out DIR`)")
        } else {
            io_err(&mp)(e)
        }
    })?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| folder_err(&mp, format!("malformed manifest: {e}")))?;
    if m.format != MANIFEST_FORMAT {
        return Err(folder_err(
            &mp,
            format!(
                "manifest format {} (this granshear reads {MANIFEST_FORMAT})",
                m.format
            ),
        ));
    }
    Ok(m)
}

/// Who ran an attempt, for the provenance columns and `sweep status`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Attempt {
    pub pid: u32,
    pub host: String,
    /// `git rev-parse HEAD` of the source tree the binary was built in, asked when the
    /// process starts ("+dirty" with uncommitted changes to tracked files; "unknown"
    /// without git or without that tree).
    pub commit: String,
    /// Engine threads of the run.
    pub threads: usize,
    /// Slurm job array id and task id, when run by `sweep run-task` under Slurm.
    pub slurm_job: Option<String>,
    pub slurm_task: Option<String>,
    pub started_unix: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DoneMarker {
    pub attempt: Attempt,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FailedMarker {
    pub attempt: Attempt,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum RunState {
    /// Never started.
    Pending,
    /// An attempt whose process is alive (or on another host, where it cannot be checked).
    Running {
        host: String,
        pid: u32,
    },
    /// An attempt began and its process is gone: redone (no engine checkpoints yet).
    Interrupted,
    Done,
    Failed {
        reason: String,
    },
}

impl RunState {
    pub fn label(&self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Running { .. } => "running",
            Self::Interrupted => "interrupted",
            Self::Done => "done",
            Self::Failed { .. } => "failed",
        }
    }
}

/// This host's short name.
pub fn host_name() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().split('.').next().unwrap_or("").to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

fn pid_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    // A reused pid would have to be another granshear to be mistaken for the attempt.
    fs::read(format!("/proc/{pid}/cmdline"))
        .map(|c| String::from_utf8_lossy(&c).contains("granshear"))
        .unwrap_or(false)
}

/// The state of one run from its markers.
pub fn run_state(dir: &Path, id: &str) -> RunState {
    let rd = run_dir(dir, id);
    if rd.join("done.json").is_file() {
        return RunState::Done;
    }
    if let Ok(t) = fs::read_to_string(rd.join("failed.json")) {
        let reason = serde_json::from_str::<FailedMarker>(&t)
            .map(|f| f.reason)
            .unwrap_or_else(|e| format!("(unreadable failed.json: {e})"));
        return RunState::Failed { reason };
    }
    match fs::read_to_string(rd.join("running.json")) {
        Ok(t) => match serde_json::from_str::<Attempt>(&t) {
            Ok(a) if a.host != host_name() || pid_alive(a.pid) => RunState::Running {
                host: a.host,
                pid: a.pid,
            },
            _ => RunState::Interrupted,
        },
        Err(_) if rd.exists() => RunState::Interrupted,
        Err(_) => RunState::Pending,
    }
}

/// The commit of the source tree this binary was built from, asked of git at run time
/// (the tree is `CARGO_MANIFEST_DIR`); "unknown" where git or the tree is missing.
pub fn source_commit() -> String {
    let dir = env!("CARGO_MANIFEST_DIR");
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(h) if !h.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{h}+dirty")
            } else {
                h
            }
        }
        _ => "unknown".into(),
    }
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Append one line to `events.log` (one write, so lines of concurrent workers never mix).
fn log_event(dir: &Path, line: &str) -> Result<(), SweepError> {
    let p = dir.join("events.log");
    let mut f = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&p)
        .map_err(io_err(&p))?;
    f.write_all(format!("{line}\n").as_bytes())
        .map_err(io_err(&p))
}

/// Complete the audit trail after a kill: a run's marker (`done.json`, `failed.json`) is
/// written before its finish line, so a kill between the two leaves a finished run whose
/// last event is its start. The marker is the truth; the missing line is appended here,
/// marked `recovered`, by the pool that holds the folder's lock (so no worker is writing).
fn reconcile_events(dir: &Path, m: &Manifest) -> Result<(), SweepError> {
    let log = fs::read_to_string(dir.join("events.log")).unwrap_or_default();
    let mut last: std::collections::HashMap<&str, &str> = std::collections::HashMap::new();
    for line in log.lines() {
        let mut it = line.split_whitespace();
        if let (Some(kind), Some(id)) = (it.next(), it.next()) {
            last.insert(id, kind);
        }
    }
    for r in &m.runs {
        let kind = match run_state(dir, &r.id) {
            RunState::Done => "done",
            RunState::Failed { .. } => "failed",
            _ => continue,
        };
        if last.get(r.id.as_str()) == Some(&"start") {
            let text = fs::read_to_string(run_dir(dir, &r.id).join(format!("{kind}.json")));
            let pid = text
                .ok()
                .and_then(|t| match kind {
                    "done" => serde_json::from_str::<DoneMarker>(&t)
                        .ok()
                        .map(|m| m.attempt.pid),
                    _ => serde_json::from_str::<FailedMarker>(&t)
                        .ok()
                        .map(|m| m.attempt.pid),
                })
                .map_or_else(|| "?".to_string(), |p| p.to_string());
            log_event(dir, &format!("{kind} {} pid={pid} recovered", r.id))?;
        }
    }
    Ok(())
}

/// What one attempt ended as.
#[derive(Debug, Clone)]
pub enum Outcome {
    Done { wall_s: f64 },
    Failed { reason: String },
}

/// Reports to a front end (the library never prints). Sent from worker threads.
#[derive(Debug, Clone)]
pub enum Event<'a> {
    Started {
        id: &'a str,
    },
    /// Shear atom-steps just completed by some run.
    Advance {
        atom_steps: u64,
    },
    Finished {
        id: &'a str,
        outcome: &'a Outcome,
    },
}

pub type OnEvent<'a> = &'a (dyn Fn(Event<'_>) + Sync);

/// Where the run would resume from after an interruption.
///
/// A run folder with an engine checkpoint (and the scene.toml it belongs to) continues
/// from it (`run::resume`: the same bytes as an uninterrupted run); any other interrupted
/// folder is cleared and the run redone from its scene. Returns whether to resume.
fn restart_point(rd: &Path) -> Result<bool, SweepError> {
    if rd.join(run::checkpoint::FILE).exists() && rd.join(run::checkpoint::SCENE_FILE).exists() {
        return Ok(true);
    }
    if rd.exists() {
        fs::remove_dir_all(rd).map_err(io_err(rd))?;
    }
    fs::create_dir_all(rd).map_err(io_err(rd))?;
    Ok(false)
}

fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let _ = write!(s, ": {c}");
        cur = c.source();
    }
    s
}

/// Execution context shared by every run of one process.
pub struct Executor<'a> {
    pub dir: &'a Path,
    pub threads: usize,
    pub commit: String,
    pub slurm_job: Option<String>,
    pub slurm_task: Option<String>,
}

impl Executor<'_> {
    /// Run one spec to completion (done or failed) in its own folder on `pool`.
    fn execute(
        &self,
        spec: &RunSpec,
        pool: &rayon::ThreadPool,
        on_event: OnEvent<'_>,
    ) -> Result<Outcome, SweepError> {
        let rd = run_dir(self.dir, &spec.id);
        let resume = restart_point(&rd)?;
        let scene_path = rd.join("scene.toml");
        if !resume {
            write_string_atomic(&scene_path, &spec.scene).map_err(io_err(&scene_path))?;
        }
        let attempt = Attempt {
            pid: std::process::id(),
            host: host_name(),
            commit: self.commit.clone(),
            threads: pool.current_num_threads(),
            slurm_job: self.slurm_job.clone(),
            slurm_task: self.slurm_task.clone(),
            started_unix: now_unix(),
        };
        let running = rd.join("running.json");
        write_string_atomic(
            &running,
            &(serde_json::to_string_pretty(&attempt).expect("serialises") + "\n"),
        )
        .map_err(io_err(&running))?;
        log_event(
            self.dir,
            &format!(
                "start {} pid={} host={} task={}",
                spec.id,
                attempt.pid,
                attempt.host,
                attempt.slurm_task.as_deref().unwrap_or("-")
            ),
        )?;
        on_event(Event::Started { id: &spec.id });
        let t0 = Instant::now();
        let result = match spec.scene(&scene_path) {
            Err(e) => Err(error_chain(&e)),
            Ok(scene) => {
                let grains = scene.n.unwrap_or(0);
                let mut last = 0u64;
                let mut progress = |p: Progress| {
                    if let Progress::Shear { step, .. } = p {
                        on_event(Event::Advance {
                            atom_steps: step.saturating_sub(last) * grains,
                        });
                        last = step;
                    }
                };
                match catch_unwind(AssertUnwindSafe(|| {
                    pool.install(|| {
                        if resume {
                            run::resume(&rd, &run::RunOptions::default(), &mut progress)
                        } else {
                            run::run(&scene, &rd, &mut progress)
                        }
                    })
                })) {
                    Ok(Ok(_)) => Ok(()),
                    Ok(Err(e)) => Err(error_chain(&e)),
                    Err(panic) => Err(format!(
                        "panic: {}",
                        panic
                            .downcast_ref::<&str>()
                            .map(|s| s.to_string())
                            .or_else(|| panic.downcast_ref::<String>().cloned())
                            .unwrap_or_else(|| "(no message)".into())
                    )),
                }
            }
        };
        let wall_s = t0.elapsed().as_secs_f64();
        let outcome = match result {
            Ok(()) => {
                let p = rd.join("done.json");
                let m = DoneMarker { attempt, wall_s };
                write_string_atomic(
                    &p,
                    &(serde_json::to_string_pretty(&m).expect("serialises") + "\n"),
                )
                .map_err(io_err(&p))?;
                log_event(self.dir, &format!("done {} pid={}", spec.id, m.attempt.pid))?;
                Outcome::Done { wall_s }
            }
            Err(reason) => {
                let p = rd.join("failed.json");
                let m = FailedMarker {
                    attempt,
                    reason: reason.clone(),
                };
                write_string_atomic(
                    &p,
                    &(serde_json::to_string_pretty(&m).expect("serialises") + "\n"),
                )
                .map_err(io_err(&p))?;
                log_event(
                    self.dir,
                    &format!("failed {} pid={}", spec.id, m.attempt.pid),
                )?;
                Outcome::Failed { reason }
            }
        };
        let _ = fs::remove_file(&running);
        on_event(Event::Finished {
            id: &spec.id,
            outcome: &outcome,
        });
        Ok(outcome)
    }
}

fn build_pool(threads: usize) -> Result<rayon::ThreadPool, SweepError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SweepError::Io {
            path: "thread pool".into(),
            source: std::io::Error::other(e.to_string()),
        })
}

/// The runs a scheduler should start now: not done, not running elsewhere, and not failed
/// unless `retry_failed`.
pub fn runs_to_do<'m>(dir: &Path, m: &'m Manifest, retry_failed: bool) -> Vec<&'m RunSpec> {
    m.runs
        .iter()
        .filter(|r| match run_state(dir, &r.id) {
            RunState::Done | RunState::Running { .. } => false,
            RunState::Failed { .. } => retry_failed,
            RunState::Pending | RunState::Interrupted => true,
        })
        .collect()
}

/// An exclusive claim on a sweep folder for one local pool (a stale claim of a killed
/// process is taken over). Released on drop.
pub struct FolderLock {
    path: PathBuf,
}

impl FolderLock {
    pub fn take(dir: &Path) -> Result<Self, SweepError> {
        let path = dir.join("pool.lock");
        let me = format!("{} {}\n", std::process::id(), host_name());
        loop {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(me.as_bytes()).map_err(io_err(&path))?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let held = fs::read_to_string(&path).unwrap_or_default();
                    let mut it = held.split_whitespace();
                    let pid: Option<u32> = it.next().and_then(|p| p.parse().ok());
                    let host = it.next().unwrap_or("").to_string();
                    if let Some(pid) = pid {
                        if (host != host_name() || pid_alive(pid)) && pid != std::process::id() {
                            return Err(folder_err(
                                dir,
                                format!("a sweep pool (pid {pid} on {host}) is already running in this folder; wait for it or stop it"),
                            ));
                        }
                    }
                    // Stale (its process is gone): take it over.
                    fs::remove_file(&path).map_err(io_err(&path))?;
                }
                Err(e) => return Err(io_err(&path)(e)),
            }
        }
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// Pool settings of the last local sweep, for `sweep status`'s estimate.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoolInfo {
    pub workers: usize,
    pub threads: usize,
}

/// Run every run still to do on `workers` workers of `threads` engine threads each.
/// Runs are handed out in manifest order; each is deterministic, so the results do not
/// depend on the worker count or on the order in which they finish.
pub fn run_pool(
    dir: &Path,
    m: &Manifest,
    workers: usize,
    threads: usize,
    retry_failed: bool,
    on_event: OnEvent<'_>,
) -> Result<Vec<(String, Outcome)>, SweepError> {
    let _lock = FolderLock::take(dir)?;
    reconcile_events(dir, m)?;
    let info = dir.join("pool.json");
    write_string_atomic(
        &info,
        &(serde_json::to_string(&PoolInfo { workers, threads }).expect("serialises") + "\n"),
    )
    .map_err(io_err(&info))?;
    let todo = runs_to_do(dir, m, retry_failed);
    let exec = Executor {
        dir,
        threads,
        commit: source_commit(),
        slurm_job: None,
        slurm_task: None,
    };
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, String, Outcome)>> = Mutex::new(Vec::new());
    let first_err: Mutex<Option<SweepError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..workers.max(1).min(todo.len().max(1)) {
            s.spawn(|| {
                let pool = match build_pool(threads) {
                    Ok(p) => p,
                    Err(e) => {
                        first_err.lock().expect("lock").get_or_insert(e);
                        return;
                    }
                };
                loop {
                    if first_err.lock().expect("lock").is_some() {
                        return;
                    }
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(spec) = todo.get(i) else { return };
                    match exec.execute(spec, &pool, on_event) {
                        Ok(o) => results.lock().expect("lock").push((i, spec.id.clone(), o)),
                        Err(e) => {
                            first_err.lock().expect("lock").get_or_insert(e);
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_err.into_inner().expect("lock") {
        return Err(e);
    }
    let mut r = results.into_inner().expect("lock");
    r.sort_by_key(|x| x.0);
    Ok(r.into_iter().map(|(_, id, o)| (id, o)).collect())
}

// ---------------------------------------------------------------- collect

/// The provenance columns a sweep adds to the run table, in order.
fn provenance() -> impl Iterator<Item = &'static str> {
    PROVENANCE_COLUMNS.iter().map(|c| c.name)
}

/// The contact model's name: the summary's own `contact_model` (or a scene `contact`
/// entry) once the model registry writes one, else the normal law of Δ with the viscous
/// dashpot on the normal velocity, the only damping today.
fn contact_model(summary: &serde_json::Value) -> Option<String> {
    if let Some(s) = summary.get("contact_model").and_then(|v| v.as_str()) {
        return Some(s.to_string());
    }
    // The run summary's contact spec (`md::contact` registry name).
    if let Some(s) = summary.pointer("/contact/model").and_then(|v| v.as_str()) {
        return Some(s.to_string());
    }
    match summary.pointer("/scene/contact") {
        Some(serde_json::Value::String(s)) => return Some(s.clone()),
        Some(serde_json::Value::Object(o)) => {
            let part = |k: &str| o.get(k).and_then(|v| v.as_str()).unwrap_or("?").to_string();
            return Some(format!("{}/{}", part("normal"), part("damping")));
        }
        _ => {}
    }
    let delta = summary.pointer("/scene/delta")?.as_f64()?;
    Some(format!("{}/velocity", Normal::from_delta(delta)?.name()))
}

/// A table cell: no commas, quotes or line breaks (provenance text is free-form).
fn cell(s: &str) -> String {
    s.chars()
        .map(|c| {
            if matches!(c, ',' | '"' | '\n' | '\r') {
                ';'
            } else {
                c
            }
        })
        .collect()
}

/// What [`collect`] found.
#[derive(Debug)]
pub struct Collected {
    pub table: PathBuf,
    pub rows: usize,
    pub done: usize,
    pub failed: Vec<(String, String)>,
}

/// Merge the finished runs into `DIR/table.csv` (run-table rows of every done run, in
/// manifest order, with the provenance columns), `DIR/timings.csv` and, if any run
/// failed, `DIR/failed.csv`. Fails, naming them, while any run is not finished.
pub fn collect(dir: &Path) -> Result<Collected, SweepError> {
    let m = load_manifest(dir)?;
    let states: Vec<RunState> = m.runs.iter().map(|r| run_state(dir, &r.id)).collect();
    let missing: Vec<String> = m
        .runs
        .iter()
        .zip(&states)
        .filter(|(_, s)| !matches!(s, RunState::Done | RunState::Failed { .. }))
        .map(|(r, s)| format!("{} ({})", r.id, s.label()))
        .collect();
    if !missing.is_empty() {
        return Err(SweepError::Incomplete {
            dir: dir.display().to_string(),
            total: m.runs.len(),
            missing,
        });
    }
    let mut header: Option<String> = None;
    let mut extra: Vec<&str> = Vec::new();
    let mut body = String::new();
    let mut timings = String::from(
        "# wall-clock times of the sweep's runs (not results; they vary from run to run)\n\
         run_id,host,threads,slurm_job,slurm_task,prepare_s[s],shear_s[s],total_s[s],atom_steps,atom_steps_per_s[1/s]\n",
    );
    let mut failed = Vec::new();
    let mut rows = 0;
    let mut done = 0;
    for (r, st) in m.runs.iter().zip(&states) {
        let rd = run_dir(dir, &r.id);
        if let RunState::Failed { reason } = st {
            failed.push((r.id.clone(), reason.clone()));
            continue;
        }
        done += 1;
        let read = |name: &str| {
            let p = rd.join(name);
            fs::read_to_string(&p).map_err(io_err(&p))
        };
        let runs_csv = read("runs.csv")?;
        let summary: serde_json::Value = serde_json::from_str(&read("summary.json")?)
            .map_err(|e| folder_err(&rd.join("summary.json"), format!("malformed: {e}")))?;
        let marker: DoneMarker = serde_json::from_str(&read("done.json")?)
            .map_err(|e| folder_err(&rd.join("done.json"), format!("malformed: {e}")))?;
        let mut lines = runs_csv.lines().filter(|l| !l.starts_with('#'));
        let h = lines
            .next()
            .ok_or_else(|| folder_err(&rd.join("runs.csv"), "empty run table"))?;
        match &header {
            None => {
                let have: Vec<String> = h.split(',').map(column_key).collect();
                extra = provenance()
                    .filter(|c| !have.iter().any(|k| k == c))
                    .collect();
                header = Some(h.to_string());
            }
            Some(h0) if h0 != h => {
                return Err(folder_err(
                    &rd.join("runs.csv"),
                    format!("run-table header differs from the first run's:\n  {h}\n  {h0}"),
                ))
            }
            Some(_) => {}
        }
        let threads = summary
            .pointer("/timing/threads")
            .and_then(|v| v.as_u64())
            .map_or(marker.attempt.threads, |t| t as usize);
        let prep = summary
            .pointer("/preparation/method")
            .and_then(|v| v.as_str())
            .unwrap_or("unknown");
        let model = contact_model(&summary).unwrap_or_else(|| "unknown".into());
        let value = |c: &str| -> String {
            match c {
                "run_id" => r.id.clone(),
                "sample" => r.sample.to_string(),
                "packing" => r.packing.name().into(),
                "contact_model" => cell(&model),
                "preparation" => cell(prep),
                "commit" => cell(&marker.attempt.commit),
                "threads" => threads.to_string(),
                _ => unreachable!("provenance column"),
            }
        };
        for l in lines.filter(|l| !l.trim().is_empty()) {
            let mut row = String::new();
            if extra.contains(&"run_id") {
                row.push_str(&r.id);
                row.push(',');
            }
            row.push_str(l);
            for c in extra.iter().filter(|&&c| c != "run_id") {
                row.push(',');
                row.push_str(&value(c));
            }
            body.push_str(&row);
            body.push('\n');
            rows += 1;
        }
        let t = |k: &str| {
            summary
                .pointer(&format!("/timing/{k}"))
                .map(|v| v.to_string())
                .unwrap_or_default()
        };
        let _ = writeln!(
            timings,
            "{},{},{},{},{},{},{},{},{},{}",
            r.id,
            cell(&marker.attempt.host),
            threads,
            marker.attempt.slurm_job.as_deref().unwrap_or(""),
            marker.attempt.slurm_task.as_deref().unwrap_or(""),
            t("prepare_s"),
            t("shear_s"),
            t("total_s"),
            r.atom_steps,
            t("atom_steps_per_s"),
        );
    }
    let table = dir.join("table.csv");
    let fp = dir.join("failed.csv");
    if let Some(h) = header {
        let mut text = String::new();
        if extra.contains(&"run_id") {
            text.push_str("run_id,");
        }
        text.push_str(&h);
        for c in extra.iter().filter(|&&c| c != "run_id") {
            text.push(',');
            text.push_str(c);
        }
        text.push('\n');
        text.push_str(&body);
        write_string_atomic(&table, &text).map_err(io_err(&table))?;
    } else {
        let _ = fs::remove_file(&table);
    }
    let tp = dir.join("timings.csv");
    write_string_atomic(&tp, &timings).map_err(io_err(&tp))?;
    if failed.is_empty() {
        let _ = fs::remove_file(&fp);
    } else {
        let mut text = String::from("run_id,reason\n");
        for (id, why) in &failed {
            let _ = writeln!(text, "{id},{}", cell(why));
        }
        write_string_atomic(&fp, &text).map_err(io_err(&fp))?;
    }
    Ok(Collected {
        table,
        rows,
        done,
        failed,
    })
}

// ---------------------------------------------------------------- status

#[derive(Debug)]
pub struct Status {
    pub total: usize,
    pub done: usize,
    pub failed: usize,
    pub running: Vec<(String, String, u32)>,
    /// Pending or interrupted.
    pub left: usize,
    /// Shear atom-steps of every run not done or failed (running ones counted whole).
    pub remaining_atom_steps: u64,
    /// Atom-steps per second of wall time per run (preparation included), over done runs.
    pub speed: Option<f64>,
    /// Concurrent runs assumed for the estimate: the last local pool's workers, else 1.
    pub workers: usize,
    pub eta_s: Option<f64>,
}

pub fn status(dir: &Path) -> Result<Status, SweepError> {
    let m = load_manifest(dir)?;
    let mut st = Status {
        total: m.runs.len(),
        done: 0,
        failed: 0,
        running: Vec::new(),
        left: 0,
        remaining_atom_steps: 0,
        speed: None,
        workers: 1,
        eta_s: None,
    };
    let (mut steps_done, mut wall_done) = (0u64, 0.0f64);
    for r in &m.runs {
        match run_state(dir, &r.id) {
            RunState::Done => {
                st.done += 1;
                if let Ok(t) = fs::read_to_string(run_dir(dir, &r.id).join("done.json")) {
                    if let Ok(d) = serde_json::from_str::<DoneMarker>(&t) {
                        steps_done += r.atom_steps;
                        wall_done += d.wall_s;
                    }
                }
            }
            RunState::Failed { .. } => st.failed += 1,
            RunState::Running { host, pid } => {
                st.running.push((r.id.clone(), host, pid));
                st.remaining_atom_steps += r.atom_steps;
            }
            RunState::Pending | RunState::Interrupted => {
                st.left += 1;
                st.remaining_atom_steps += r.atom_steps;
            }
        }
    }
    if let Ok(t) = fs::read_to_string(dir.join("pool.json")) {
        if let Ok(p) = serde_json::from_str::<PoolInfo>(&t) {
            st.workers = p.workers.max(1);
        }
    }
    if wall_done > 0.0 && steps_done > 0 {
        let v = steps_done as f64 / wall_done;
        st.speed = Some(v);
        st.eta_s = Some(st.remaining_atom_steps as f64 / (v * st.workers as f64));
    }
    Ok(st)
}

// ---------------------------------------------------------------- Slurm

/// One emitted job array: task `t` runs the runs `tasks[t]`, in order.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmArray {
    pub array: u32,
    pub threads: usize,
    pub partition: Option<String>,
    pub time_limit_s: u64,
    /// Atom-steps per second per run used for the time limit, and where it came from.
    pub speed: f64,
    pub speed_source: String,
    /// Whether the tasks run failed runs of their share again (`--retry-failed`).
    pub retry_failed: bool,
    pub tasks: Vec<Vec<String>>,
}

/// What a task did with one run of its share.
#[derive(Debug, Clone)]
pub enum TaskRun {
    Ran(Outcome),
    /// Not run: already done, failed earlier (without `--retry-failed`), or running in
    /// another live process.
    Skipped(&'static str),
}

pub struct SlurmOptions {
    pub partition: Option<String>,
    pub only_missing: bool,
    pub retry_failed: bool,
    pub runs_per_task: usize,
    pub threads: usize,
    /// Stated speed (atom-steps/s per run); else measured from this folder's done runs.
    pub speed: Option<f64>,
}

/// The speed assumed when none is stated or measured: well below what one thread does
/// here (README "Performance": 6–12e6 atom-steps/s), so the limit errs long.
pub const ASSUMED_SPEED: f64 = 1e6;

pub struct Emitted {
    pub script: PathBuf,
    pub array: SlurmArray,
}

fn slurm_time(s: u64) -> String {
    let m = s.div_ceil(60);
    format!("{}-{:02}:{:02}:00", m / 1440, (m / 60) % 24, m % 60)
}

fn array_path(dir: &Path, e: u32) -> PathBuf {
    dir.join("slurm").join(format!("array-{e}.json"))
}

/// Write `DIR/slurm/array-E.sbatch` (a job array, one task per `runs_per_task` runs) and
/// its share list `array-E.json`. `exe` is the granshear binary the tasks call.
pub fn emit_slurm(
    dir: &Path,
    m: &Manifest,
    exe: &Path,
    o: &SlurmOptions,
) -> Result<Emitted, SweepError> {
    let sd = dir.join("slurm");
    fs::create_dir_all(sd.join("logs")).map_err(io_err(&sd))?;
    let runs: Vec<&RunSpec> = if o.only_missing {
        runs_to_do(dir, m, o.retry_failed)
    } else {
        m.runs.iter().collect()
    };
    if runs.is_empty() {
        return Err(folder_err(
            dir,
            "no run is missing: every run is done, failed (see --retry-failed) or running",
        ));
    }
    if let Some(p) = &o.partition {
        if !valid_name(p) {
            return Err(folder_err(
                dir,
                format!(
                    "--partition {p:?}: allowed a partition name of letters, digits, '_', '-', '.'"
                ),
            ));
        }
    }
    let per = o.runs_per_task.max(1);
    let tasks: Vec<Vec<String>> = runs
        .chunks(per)
        .map(|c| c.iter().map(|r| r.id.clone()).collect())
        .collect();
    let (speed, speed_source) = match o.speed {
        Some(v) => (v, "stated (--speed)".to_string()),
        None => match status(dir)?.speed {
            Some(v) => (v, "measured on this folder's finished runs".to_string()),
            None => (
                ASSUMED_SPEED,
                "assumed (no run finished yet; pass --speed to state one)".to_string(),
            ),
        },
    };
    let steps_of = |ids: &Vec<String>| -> u64 {
        ids.iter()
            .map(|id| {
                m.runs
                    .iter()
                    .find(|r| &r.id == id)
                    .map_or(0, |r| r.atom_steps)
            })
            .sum()
    };
    let worst = tasks.iter().map(steps_of).max().unwrap_or(0);
    // Twice the estimate plus five minutes for start-up and preparation.
    let time_limit_s = (2.0 * worst as f64 / speed).ceil() as u64 + 300;
    let mut e = 1;
    while array_path(dir, e).exists() {
        e += 1;
    }
    let array = SlurmArray {
        array: e,
        threads: o.threads.max(1),
        partition: o.partition.clone(),
        time_limit_s,
        speed,
        speed_source,
        retry_failed: o.retry_failed,
        tasks,
    };
    let abs = |p: &Path| fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let dabs = abs(dir);
    let logs = dabs.join("slurm").join("logs");
    let mut s = String::new();
    let _ = writeln!(s, "#!/bin/bash");
    let _ = writeln!(
        s,
        "# granshear sweep \"{}\": job array {e}, {} tasks x <= {per} runs ({} runs{}), written by granshear {}",
        m.name,
        array.tasks.len(),
        runs.len(),
        if o.only_missing { ", only the missing ones" } else { "" },
        run::ENGINE_VERSION
    );
    let _ = writeln!(
        s,
        "# Submit: sbatch {}",
        abs(&sd).join(format!("array-{e}.sbatch")).display()
    );
    let _ = writeln!(
        s,
        "# Time limit: 2 x (largest task: {worst} atom-steps) / {speed:.3e} atom-steps/s + 5 min; speed {}.",
        array.speed_source
    );
    let _ = writeln!(s, "#SBATCH --job-name=granshear-{}", m.name);
    let _ = writeln!(s, "#SBATCH --array=0-{}", array.tasks.len() - 1);
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", array.threads);
    if let Some(p) = &array.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    let _ = writeln!(s, "#SBATCH --time={}", slurm_time(time_limit_s));
    let _ = writeln!(s, "#SBATCH --output={}/array-{e}_%a.out", logs.display());
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(
        s,
        "exec '{}' sweep run-task '{}' --array {e} --task \"$SLURM_ARRAY_TASK_ID\" --threads {}",
        abs(exe).display(),
        dabs.display(),
        array.threads
    );
    let jp = array_path(dir, e);
    write_string_atomic(
        &jp,
        &(serde_json::to_string_pretty(&array).expect("serialises") + "\n"),
    )
    .map_err(io_err(&jp))?;
    let script = sd.join(format!("array-{e}.sbatch"));
    write_string_atomic(&script, &s).map_err(io_err(&script))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = fs::set_permissions(&script, fs::Permissions::from_mode(0o755));
    }
    Ok(Emitted { script, array })
}

/// Read an emitted array (`None`: the newest).
pub fn load_array(dir: &Path, array: Option<u32>) -> Result<SlurmArray, SweepError> {
    let e = match array {
        Some(e) => e,
        None => {
            let mut e = 0;
            while array_path(dir, e + 1).exists() {
                e += 1;
            }
            if e == 0 {
                return Err(folder_err(&dir.join("slurm"), "no emitted job array here"));
            }
            e
        }
    };
    let p = array_path(dir, e);
    let t = fs::read_to_string(&p).map_err(io_err(&p))?;
    serde_json::from_str(&t).map_err(|e| folder_err(&p, format!("malformed: {e}")))
}

/// One array task's share, run in order on `threads` engine threads. A requeued task
/// skips what is done and redoes what its killed predecessor left interrupted.
pub fn run_task(
    dir: &Path,
    array: &SlurmArray,
    task: usize,
    threads: usize,
    on_event: OnEvent<'_>,
) -> Result<Vec<(String, TaskRun)>, SweepError> {
    let m = load_manifest(dir)?;
    let share = array.tasks.get(task).ok_or_else(|| {
        folder_err(
            &array_path(dir, array.array),
            format!(
                "task {task}: allowed 0 ..= {}",
                array.tasks.len().saturating_sub(1)
            ),
        )
    })?;
    let exec = Executor {
        dir,
        threads,
        commit: source_commit(),
        slurm_job: std::env::var("SLURM_ARRAY_JOB_ID")
            .or_else(|_| std::env::var("SLURM_JOB_ID"))
            .ok(),
        slurm_task: Some(task.to_string()),
    };
    let pool = build_pool(threads)?;
    let mut out = Vec::new();
    for id in share {
        let spec = m.runs.iter().find(|r| &r.id == id).ok_or_else(|| {
            folder_err(
                &manifest_path(dir),
                format!("run {id} of the array is not in the manifest"),
            )
        })?;
        let o = match run_state(dir, id) {
            RunState::Done => TaskRun::Skipped("already done"),
            RunState::Failed { .. } if !array.retry_failed => {
                TaskRun::Skipped("failed earlier; emit with --retry-failed to run it again")
            }
            RunState::Running { .. } => TaskRun::Skipped("running in another process"),
            _ => TaskRun::Ran(exec.execute(spec, &pool, on_event)?),
        };
        out.push((id.clone(), o));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r#"
name = "t"
n = 64
phi = 0.66
[[scene.stage]]
gamma0 = 1e-3
omega = 0.1
"#;

    fn sweep(extra: &str) -> Result<Manifest, SweepError> {
        let text = format!("name = \"s\"\n{extra}\n[scene]\n{SCENE}");
        parse_sweep(&text, Path::new("x.toml"))
    }

    #[test]
    fn fresh_expansion_gives_each_gamma0_its_own_seed() {
        let m =
            sweep("[axes]\ngamma0 = [1e-3, 1e-2]\nseeds = { from = 1, count = 2 }\nn = [64, 128]")
                .unwrap();
        assert_eq!(m.runs.len(), 8);
        let seeds: Vec<u64> = m
            .runs
            .iter()
            .map(|r| r.scene(Path::new("x")).unwrap().seed)
            .collect();
        assert_eq!(seeds, [2, 3, 4, 5, 2, 3, 4, 5]);
        assert_eq!(m.runs[0].id, "r0000-N64-s1-g0.001");
        assert!(m.runs.iter().all(|r| r.packing == Packing::Fresh));
        assert_eq!(m.runs[7].atom_steps, 128 * 314);
    }

    #[test]
    fn sequence_is_one_run_per_sample_with_the_amplitudes_in_order() {
        let m =
            sweep("sequence = true\n[axes]\ngamma0 = [1.0, 0.1, 1e-3]\nseeds = [4, 9]").unwrap();
        assert_eq!(m.runs.len(), 2);
        let s = m.runs[1].scene(Path::new("x")).unwrap();
        assert_eq!(s.seed, 9);
        let g: Vec<f64> = s.stages.iter().map(|s| s.gamma0).collect();
        assert_eq!(g, [1.0, 0.1, 1e-3]);
        assert_eq!(m.runs[1].packing, Packing::Sequence);
    }

    #[test]
    fn grids_and_errors_name_the_field_and_range() {
        let m = sweep("[axes]\ngamma0 = { from = 1e-4, to = 1e-1, points = 4, spacing = \"log\" }")
            .unwrap();
        let g: Vec<f64> = m
            .runs
            .iter()
            .map(|r| r.scene(Path::new("x")).unwrap().stages[0].gamma0)
            .collect();
        assert_eq!(g.len(), 4);
        assert!((g[1] / 1e-3 - 1.0).abs() < 1e-12 && g[3] == 1e-1, "{g:?}");
        let e = sweep("[axes]\nfoo = [1]").unwrap_err().to_string();
        assert!(e.contains("axes.foo") && e.contains("gamma0"), "{e}");
        let e = sweep("bogus = 1").unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
        let e = sweep("[axes]\nphi = [0.6, 1.2]").unwrap_err();
        let chain = error_chain(&e);
        assert!(
            chain.contains("r0001") && chain.contains("phi") && chain.contains("(0, 1)"),
            "{chain}"
        );
        let e = sweep("[axes]\ngamma0 = { from = 1, to = 2, points = 1 }")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("axes.gamma0.points") && e.contains("2 ..= 10000"),
            "{e}"
        );
        let e = sweep("sequence = true\n[axes]\ngamma0 = [1.0]")
            .unwrap_err()
            .to_string();
        assert!(e.contains("axes.gamma0"), "{e}");
    }

    #[test]
    fn contact_model_prefers_the_registry_name_when_a_summary_has_one() {
        let j = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap();
        assert_eq!(
            contact_model(&j(r#"{"scene": {"delta": 1.5}}"#)).as_deref(),
            Some("hertz/velocity")
        );
        assert_eq!(
            contact_model(&j(
                r#"{"contact_model": "hooke/tsuji", "scene": {"delta": 1}}"#
            ))
            .as_deref(),
            Some("hooke/tsuji")
        );
        assert_eq!(
            contact_model(&j(
                r#"{"scene": {"delta": 1, "contact": {"normal": "hertz", "damping": "mass_velocity"}}}"#
            ))
            .as_deref(),
            Some("hertz/mass_velocity")
        );
    }

    #[test]
    fn slurm_time_rounds_up_to_minutes() {
        assert_eq!(slurm_time(301), "0-00:06:00");
        assert_eq!(slurm_time(90_000), "1-01:00:00");
    }
}
