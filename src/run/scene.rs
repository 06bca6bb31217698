//! The scene file: one run = one packing at one φ, prepared once and then sheared through
//! a list of stages. TOML, read with serde; unknown keys are rejected with their name, and
//! [`Scene::validate`] names the field and the allowed range of every bad value.
//!
//! Units are reduced: m = k = d0 = 1, τ = sqrt(m d0^(1−Δ)/k), η in sqrt(m k d0^(Δ−1)).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::md::contact::{ContactModel, ContactSpec, Damping, Normal, PairCoeffs};
use crate::shear::protocol::{StageSpec, Waveform};

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene file {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("scene file {path}: {msg}")]
    Parse { path: String, msg: String },
    #[error("scene field `{field}` = {value}: allowed {allowed}")]
    Invalid {
        field: String,
        value: String,
        allowed: String,
    },
    /// [`SceneError::Invalid`] located in its file (the line of the key, or "default" when
    /// the value was not written).
    #[error("scene file {path}, {at}: field `{field}` = {value}: allowed {allowed}")]
    InvalidIn {
        path: String,
        at: String,
        field: String,
        value: String,
        allowed: String,
    },
}

impl SceneError {
    /// Name the file and the line of the key in a validation error.
    fn located(self, text: &str, origin: &Path) -> Self {
        match self {
            SceneError::Invalid {
                field,
                value,
                allowed,
            } => SceneError::InvalidIn {
                path: origin.display().to_string(),
                at: key_line(text, &field)
                    .map_or_else(|| "default value".to_string(), |l| format!("line {l}")),
                field,
                value,
                allowed,
            },
            e => e,
        }
    }
}

/// Line (1-based) of the key that sets `field` (`phi`, `preparation.file`,
/// `stage[2].omega`) in a scene's TOML text, if it is written there.
fn key_line(text: &str, field: &str) -> Option<usize> {
    let (table, key) = match field.rsplit_once('.') {
        Some((t, k)) => (Some(t), k),
        None => (None, field),
    };
    let key = key.split('[').next().unwrap_or(key).split('/').next()?;
    // The header line that opens the table, then the key before the next header.
    let (header, nth) = match table {
        None => (None, 0),
        Some(t) => match t.split_once('[') {
            Some((name, idx)) => (
                Some(format!("[[{name}]]")),
                idx.trim_end_matches(']').parse().ok()?,
            ),
            None => (Some(format!("[{t}]")), 0),
        },
    };
    let mut inside = header.is_none();
    let mut seen = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if l.starts_with('[') {
            if inside {
                // The table (or the top level) ended without the key.
                return None;
            }
            if Some(l.split('#').next().unwrap_or("").trim()) == header.as_deref() {
                if seen == nth {
                    inside = true;
                }
                seen += 1;
            }
            continue;
        }
        if inside {
            if let Some(rest) = l.strip_prefix(key) {
                if rest.trim_start().starts_with('=') {
                    return Some(i + 1);
                }
            }
        }
    }
    None
}

/// Where the packing of a validated scene comes from: the only two starts there are.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// A LAMMPS data file, used as it is (no relaxation).
    File(PathBuf),
    /// N grains at random at volume fraction φ, then relaxed.
    Random {
        n: usize,
        phi: f64,
        relax: crate::prep::Relaxer,
    },
}

/// A scene that passed [`Scene::validate`], the only way to make one: what `run`,
/// `prepare` and the LAMMPS export take, so no unchecked scene reaches the engine. It reads
/// as the [`Scene`] it holds (`Deref`) and adds what validation established.
#[derive(Debug, Clone)]
pub struct ValidScene {
    scene: Scene,
    contact: ContactSpec,
    start: Start,
}

impl std::ops::Deref for ValidScene {
    type Target = Scene;
    fn deref(&self) -> &Scene {
        &self.scene
    }
}

impl ValidScene {
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    /// The contact model with its coefficients, as validation resolved it.
    pub fn contact(&self) -> &ContactSpec {
        &self.contact
    }
    pub fn start(&self) -> &Start {
        &self.start
    }
}

/// Upper bound of the total shear steps of a scene: far beyond any run that finishes, and
/// small enough that step counters cannot overflow.
pub const MAX_TOTAL_STEPS: f64 = 1e15;

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    allowed: impl Into<String>,
) -> SceneError {
    SceneError::Invalid {
        field: field.into(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// granshear's SLLOD leapfrog (`integrate::SllodLeapfrog`).
    #[default]
    Sllod,
    /// LAMMPS' own step order (`integrate::LammpsVerlet`): velocity Verlet, `fix deform …
    /// remap v`, the SLLOD body force of `fix addforce` (unless `lammps_body_force = false`),
    /// LAMMPS' re-neighbouring test. For step-by-step comparison with LAMMPS.
    Lammps,
    /// The SLLOD leapfrog with a time-centred dashpot (`integrate::TrapezoidLeapfrog`):
    /// one sparse solve per step; the paper's velocity damping −η v_n only.
    Trapezoid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PrepMethod {
    /// FIRE minimisation of the elastic energy (fast).
    #[default]
    Fire,
    /// Damped MD with the contact dashpot, as in the paper (plus optional global drag).
    Damped,
    /// Read the packing from a LAMMPS data file (`file`).
    File,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Species {
    /// Diameters in d0; N is split into equal numbers of each.
    #[serde(default = "d_diameters")]
    pub diameters: Vec<f64>,
}

impl Default for Species {
    fn default() -> Self {
        Self {
            diameters: d_diameters(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preparation {
    #[serde(default)]
    pub method: PrepMethod,
    /// LAMMPS data file for `method = "file"` (relative to the scene file).
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// Relaxation ends when every grain's kinetic energy is below this (k d0^(1+Δ)).
    #[serde(default = "d_ke")]
    pub ke_threshold: f64,
    /// FIRE also requires the largest net force on a grain to be at most this (k d0^Δ).
    #[serde(default = "d_ftol")]
    pub force_tolerance: f64,
    /// Step cap: relaxation that has not converged by then is an error.
    #[serde(default = "d_max_steps")]
    pub max_steps: u64,
    /// Global drag coefficient ζ (1/τ) of damped relaxation: −ζ p on every grain. Zero by
    /// default (the paper's dashpot only); below jamming free grains otherwise only cool
    /// like a granular gas.
    #[serde(default)]
    pub drag: f64,
    /// FIRE only: let the largest step grow where the stiffest contact is softer than k
    /// (`fire::soft_contact_scale`, up to 5×). Off by default (packings keep their bits);
    /// Hertz near jamming relaxes several times faster with it.
    #[serde(default)]
    pub fire_soft_contacts: bool,
}

impl Default for Preparation {
    fn default() -> Self {
        Self {
            method: PrepMethod::Fire,
            file: None,
            ke_threshold: d_ke(),
            force_tolerance: d_ftol(),
            max_steps: d_max_steps(),
            drag: 0.0,
            fire_soft_contacts: false,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageCfg {
    #[serde(default = "d_protocol")]
    pub protocol: Waveform,
    pub gamma0: f64,
    /// Angular frequency ω (1/τ); snapped so a cycle is a whole number of steps.
    pub omega: f64,
    #[serde(default = "d_one_u")]
    pub cycles: u64,
    /// Cycles at the start of the stage left out of its mean moduli.
    #[serde(default)]
    pub warmup: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputCfg {
    /// Write a trace row every this many steps.
    #[serde(default = "d_sample")]
    pub sample_every: u64,
    /// Write a LAMMPS dump snapshot every this many steps (0: only at γ = 0 and at the end
    /// of each stage).
    #[serde(default)]
    pub snapshot_every: u64,
    /// Draw trace.png.
    #[serde(default = "d_true")]
    pub plots: bool,
    /// Write a checkpoint every this many shear steps (0: never by step count).
    #[serde(default)]
    pub checkpoint_every: u64,
    /// Write a checkpoint after this many seconds of wall time since the last one (0:
    /// never by time). Results do not depend on when checkpoints are taken.
    #[serde(default = "d_ck_secs")]
    pub checkpoint_seconds: f64,
}

impl Default for OutputCfg {
    fn default() -> Self {
        Self {
            sample_every: d_sample(),
            snapshot_every: 0,
            plots: true,
            checkpoint_every: 0,
            checkpoint_seconds: d_ck_secs(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeighborCfg {
    /// Verlet skin (d0).
    #[serde(default = "d_skin")]
    pub skin: f64,
    /// Renumber the grains internally in spatial (Morton) order before shearing, for
    /// memory locality (`order`); outputs keep the original ids.
    #[serde(default = "d_true")]
    pub sort: bool,
}

impl Default for NeighborCfg {
    fn default() -> Self {
        Self {
            skin: d_skin(),
            sort: true,
        }
    }
}

/// `[contact]`: a normal and a damping sub-model by their registry names, their
/// coefficients by name (`k`, `eta`, `E`, `nu`, `e`, …; missing ones take the registry
/// default), and optional `[[contact.pair]]` tables `types = [I, J]` with coefficients for
/// that LAMMPS type pair (like `pair_coeff I J`; unnamed ones fall back to the global ones).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ContactCfg {
    pub normal: String,
    #[serde(default = "d_damping")]
    pub damping: String,
    #[serde(default, rename = "pair", skip_serializing_if = "Vec::is_empty")]
    pub pairs: Vec<PairCfg>,
    #[serde(flatten)]
    pub coeffs: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairCfg {
    pub types: [u32; 2],
    #[serde(flatten)]
    pub coeffs: BTreeMap<String, f64>,
}

fn d_damping() -> String {
    Damping::Velocity.name().into()
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default = "d_name")]
    pub name: String,
    /// Number of grains (random preparation; taken from the file otherwise).
    #[serde(default)]
    pub n: Option<u64>,
    /// Volume fraction (random preparation; taken from the file otherwise).
    #[serde(default)]
    pub phi: Option<f64>,
    /// Legacy contact law by its exponent Δ: 1 (hooke) or 1.5 (hertz), with velocity
    /// damping; default 1. Absent when `[contact]` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta: Option<f64>,
    /// Legacy spring constant k (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<f64>,
    /// Legacy dashpot η (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta: Option<f64>,
    /// The contact model by name with its coefficients (docs/models.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactCfg>,
    #[serde(default = "d_dt")]
    pub dt: f64,
    #[serde(default = "d_seed")]
    pub seed: u64,
    #[serde(default)]
    pub integrator: IntegratorKind,
    /// LAMMPS-order mode only: add the SLLOD body force m γ̈ y (the deck's `sllod_force`);
    /// without it the mode integrates Newtonian Lees–Edwards, as LAMMPS alone does.
    #[serde(default = "d_true")]
    pub lammps_body_force: bool,
    #[serde(default)]
    pub species: Species,
    #[serde(default)]
    pub preparation: Preparation,
    #[serde(default, rename = "stage")]
    pub stages: Vec<StageCfg>,
    #[serde(default)]
    pub output: OutputCfg,
    #[serde(default)]
    pub neighbor: NeighborCfg,
    #[serde(default)]
    pub failure: FailureCfg,
}

/// When the engine stops a run as failed (`run::pipeline`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureCfg {
    /// Largest overlap allowed, as a fraction of the smallest grain diameter.
    #[serde(default = "d_max_overlap")]
    pub max_overlap: f64,
    /// Relative slack of the energy balance KE + U <= E0 + work.
    #[serde(default = "d_energy_slack")]
    pub energy_slack: f64,
}

impl Default for FailureCfg {
    fn default() -> Self {
        Self {
            max_overlap: d_max_overlap(),
            energy_slack: d_energy_slack(),
        }
    }
}

fn d_max_overlap() -> f64 {
    0.3
}
fn d_energy_slack() -> f64 {
    0.1
}
fn d_ck_secs() -> f64 {
    300.0
}

fn d_name() -> String {
    "scene".into()
}
fn d_diameters() -> Vec<f64> {
    vec![0.7, 0.8, 0.9, 1.0]
}
fn d_ke() -> f64 {
    1e-14
}
fn d_ftol() -> f64 {
    1e-12
}
fn d_max_steps() -> u64 {
    2_000_000
}
fn d_protocol() -> Waveform {
    Waveform::Cosine
}
fn d_one_u() -> u64 {
    1
}
fn d_sample() -> u64 {
    10
}
fn d_true() -> bool {
    true
}
fn d_skin() -> f64 {
    0.2
}
fn d_dt() -> f64 {
    0.2
}
fn d_seed() -> u64 {
    1
}

/// The built-in scene that `granshear run` uses without a file (same as scenes/quick.toml):
/// small enough to finish in seconds on two cores in release.
pub const BUILTIN_QUICK: &str = include_str!("../../scenes/quick.toml");

impl Scene {
    /// Parse TOML text; `origin` names the source in error messages and is the directory
    /// that relative data-file paths are resolved against.
    pub fn from_toml(text: &str, origin: &Path) -> Result<ValidScene, SceneError> {
        let mut s: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: origin.display().to_string(),
            msg: e.message().to_string()
                + &e.span()
                    .map(|sp| format!(" (at line {})", line_of(text, sp.start)))
                    .unwrap_or_default(),
        })?;
        if let Some(f) = &s.preparation.file {
            if f.is_relative() {
                let base = origin.parent().unwrap_or(Path::new("."));
                s.preparation.file = Some(base.join(f));
            }
        }
        s.validate().map_err(|e| e.located(text, origin))
    }

    pub fn load(path: &Path) -> Result<ValidScene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    pub fn builtin() -> ValidScene {
        Self::from_toml(BUILTIN_QUICK, Path::new("<built-in quick scene>"))
            .expect("built-in scene is valid")
    }

    /// The contact model with its coefficients (the scene is validated).
    pub fn contact_spec(&self) -> ContactSpec {
        self.resolve_contact().expect("validated")
    }

    /// Set the contact model: the paper's laws through the legacy fields (so that the
    /// scene reads as it always did), any other model through `[contact]`.
    pub fn set_contact(&mut self, spec: &ContactSpec) {
        if spec.model.damping == Damping::Velocity
            && spec.pairs.is_empty()
            && spec.model.normal.info().coeffs.len() == 1
            && Normal::from_delta(spec.model.normal.delta()) == Some(spec.model.normal)
        {
            self.delta = Some(spec.model.normal.delta());
            self.k = Some(spec.normal_coeffs[0]);
            self.eta = Some(spec.damping_coeff);
            self.contact = None;
            return;
        }
        let ni = spec.model.normal.info();
        let di = spec.model.damping.info();
        let map = |nc: &[f64], dc: f64| {
            let mut m: BTreeMap<String, f64> = ni
                .coeffs
                .iter()
                .zip(nc)
                .map(|(c, &v)| (c.name.to_string(), v))
                .collect();
            if let Some(c) = &di.coeff {
                m.insert(c.name.to_string(), dc);
            }
            m
        };
        self.delta = None;
        self.k = None;
        self.eta = None;
        self.contact = Some(ContactCfg {
            normal: ni.name.into(),
            damping: di.name.into(),
            pairs: spec
                .pairs
                .iter()
                .map(|p| PairCfg {
                    types: p.types,
                    coeffs: map(&p.normal_coeffs, p.damping_coeff),
                })
                .collect(),
            coeffs: map(&spec.normal_coeffs, spec.damping_coeff),
        });
    }

    /// Exponent Δ of the normal sub-model (sets the unit system).
    pub fn delta(&self) -> f64 {
        self.contact_spec().model.normal.delta()
    }

    /// `[contact]` or the legacy top-level `delta`, `k`, `eta`, checked against the registry.
    fn resolve_contact(&self) -> Result<ContactSpec, SceneError> {
        let Some(c) = &self.contact else {
            let delta = self.delta.unwrap_or(1.0);
            let normal = Normal::from_delta(delta)
                .ok_or_else(|| invalid("delta", delta, Normal::deltas_in_words()))?;
            let spec = ContactSpec::paper(normal, self.k.unwrap_or(1.0), self.eta.unwrap_or(1.0));
            spec.validate("").map_err(spec_err)?;
            return Ok(spec);
        };
        for (f, v) in [("delta", self.delta), ("k", self.k), ("eta", self.eta)] {
            if v.is_some() {
                return Err(invalid(
                    f,
                    "given",
                    "absent when [contact] is given (name the coefficients there)",
                ));
            }
        }
        let normal = Normal::from_name(&c.normal).map_err(|e| {
            invalid(
                "contact.normal",
                format!("{:?}", c.normal),
                e.known.join(", "),
            )
        })?;
        let damping = Damping::from_name(&c.damping).map_err(|e| {
            invalid(
                "contact.damping",
                format!("{:?}", c.damping),
                e.known.join(", "),
            )
        })?;
        let model = ContactModel::new(normal, damping);
        let mut spec = ContactSpec::with_defaults(model);
        let ni = normal.info();
        let di = damping.info();
        let allowed: Vec<&str> = ni
            .coeffs
            .iter()
            .chain(di.coeff.iter())
            .map(|c| c.name)
            .collect();
        let fill = |field: &str,
                    map: &BTreeMap<String, f64>,
                    nc: &mut Vec<f64>,
                    dc: &mut f64|
         -> Result<(), SceneError> {
            for (key, &v) in map {
                if let Some(i) = ni.coeffs.iter().position(|c| c.name == key) {
                    nc[i] = v;
                } else if di.coeff.is_some_and(|c| c.name == key) {
                    *dc = v;
                } else {
                    return Err(invalid(
                        format!("{field}.{key}"),
                        v,
                        format!(
                            "a coefficient of {model}: {}",
                            if allowed.is_empty() {
                                "none".to_string()
                            } else {
                                allowed.join(", ")
                            }
                        ),
                    ));
                }
            }
            Ok(())
        };
        let (mut nc, mut dc) = (spec.normal_coeffs.clone(), spec.damping_coeff);
        fill("contact", &c.coeffs, &mut nc, &mut dc)?;
        spec.normal_coeffs = nc;
        spec.damping_coeff = dc;
        let ns = self.species.diameters.len() as u32;
        for (i, p) in c.pairs.iter().enumerate() {
            let f = format!("contact.pair[{i}]");
            let [a, b] = p.types;
            let file = self.preparation.method == PrepMethod::File;
            if a == 0 || b == 0 || (!file && (a > ns || b > ns)) {
                return Err(invalid(
                    format!("{f}.types"),
                    format!("{:?}", p.types),
                    format!("two LAMMPS types in 1..={ns} (species.diameters)"),
                ));
            }
            let (mut pnc, mut pdc) = (spec.normal_coeffs.clone(), spec.damping_coeff);
            fill(&f, &p.coeffs, &mut pnc, &mut pdc)?;
            spec.pairs.push(PairCoeffs {
                types: [a.min(b), a.max(b)],
                normal_coeffs: pnc,
                damping_coeff: pdc,
            });
        }
        spec.validate("contact").map_err(spec_err)?;
        Ok(spec)
    }

    pub fn stage_specs(&self) -> Vec<StageSpec> {
        self.stages
            .iter()
            .map(|s| StageSpec {
                waveform: s.protocol,
                gamma0: s.gamma0,
                omega: s.omega,
                cycles: s.cycles,
                warmup: s.warmup,
            })
            .collect()
    }

    /// Check every value; the error names the field and the allowed range. A scene without
    /// a `[[stage]]` is refused: it cannot run, and `prepare` of a scene is the first half of
    /// its run, so one rule serves both verbs.
    pub fn validate(&self) -> Result<ValidScene, SceneError> {
        let pos = |field: &str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(field, v, "a finite number > 0"))
            }
        };
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            return Err(invalid(
                "name",
                format!("{:?}", self.name),
                "a non-empty name of letters, digits, '_', '-', '.'",
            ));
        }
        let contact = self.resolve_contact()?;
        if self.integrator == IntegratorKind::Trapezoid
            && (contact.model.damping != crate::md::contact::Damping::Velocity
                || !contact.pairs.is_empty())
        {
            return Err(invalid(
                "integrator",
                "\"trapezoid\"",
                format!(
                    "\"sllod\" or \"lammps\" for {} (the trapezoid integrator solves the paper's velocity damping -eta v_n with one global eta only)",
                    contact.model
                ),
            ));
        }
        pos("dt", self.dt)?;
        let ns = self.species.diameters.len();
        if ns == 0 {
            return Err(invalid(
                "species.diameters",
                "[]",
                "a non-empty list of diameters in (0, 10]",
            ));
        }
        for (i, &d) in self.species.diameters.iter().enumerate() {
            if !(d.is_finite() && d > 0.0 && d <= 10.0) {
                return Err(invalid(
                    format!("species.diameters[{i}]"),
                    d,
                    "a diameter in (0, 10] d0",
                ));
            }
        }
        let p = &self.preparation;
        let start = match p.method {
            PrepMethod::File => {
                let Some(file) = &p.file else {
                    return Err(invalid(
                        "preparation.file",
                        "missing",
                        "a LAMMPS data file path when method = \"file\"",
                    ));
                };
                if self.n.is_some() || self.phi.is_some() {
                    return Err(invalid(
                        "n/phi",
                        "given",
                        "absent when method = \"file\" (N and phi come from the data file)",
                    ));
                }
                Start::File(file.clone())
            }
            PrepMethod::Fire | PrepMethod::Damped => {
                if p.file.is_some() {
                    return Err(invalid(
                        "preparation.file",
                        "given",
                        "only with method = \"file\"",
                    ));
                }
                let n = self
                    .n
                    .ok_or_else(|| invalid("n", "missing", "a number of grains >= 2"))?;
                if !(2..=50_000_000).contains(&n) {
                    return Err(invalid("n", n, "2 ..= 50000000 grains"));
                }
                if n % ns as u64 != 0 {
                    return Err(invalid(
                        "n",
                        n,
                        format!("a multiple of the number of species ({ns}), since the species come in equal numbers"),
                    ));
                }
                let phi = self
                    .phi
                    .ok_or_else(|| invalid("phi", "missing", "a volume fraction in (0, 1)"))?;
                if !(phi > 0.0 && phi < 1.0) {
                    return Err(invalid("phi", phi, "a volume fraction in (0, 1)"));
                }
                let relax = match p.method {
                    PrepMethod::Damped => crate::prep::Relaxer::Damped,
                    _ => crate::prep::Relaxer::Fire,
                };
                Start::Random {
                    n: n as usize,
                    phi,
                    relax,
                }
            }
        };
        pos("preparation.ke_threshold", p.ke_threshold)?;
        pos("preparation.force_tolerance", p.force_tolerance)?;
        if p.max_steps == 0 {
            return Err(invalid("preparation.max_steps", 0, "an integer >= 1"));
        }
        if !(p.drag.is_finite() && p.drag >= 0.0) {
            return Err(invalid(
                "preparation.drag",
                p.drag,
                "a finite number >= 0 (1/tau)",
            ));
        }
        if self.stages.is_empty() {
            return Err(invalid(
                "stage",
                "none",
                "at least one [[stage]] table (protocol, gamma0, omega, cycles)",
            ));
        }
        let mut total_steps = 0.0;
        for (i, s) in self.stages.iter().enumerate() {
            let f = |name: &str| format!("stage[{i}].{name}");
            if !(s.gamma0.is_finite() && s.gamma0 > 0.0 && s.gamma0 <= 10.0) {
                return Err(invalid(
                    f("gamma0"),
                    s.gamma0,
                    "a strain amplitude in (0, 10]",
                ));
            }
            pos(&f("omega"), s.omega)?;
            let steps = std::f64::consts::TAU / (s.omega * self.dt);
            if steps < 8.0 {
                return Err(invalid(
                    f("omega"),
                    s.omega,
                    format!(
                        "at most 2π/(8 dt) = {:.4} (at least 8 steps per cycle)",
                        std::f64::consts::TAU / (8.0 * self.dt)
                    ),
                ));
            }
            if steps > 1e12 {
                return Err(invalid(f("omega"), s.omega, "at least 2π/(1e12 dt)"));
            }
            if s.cycles == 0 {
                return Err(invalid(f("cycles"), 0, "an integer >= 1"));
            }
            total_steps += steps.round().max(2.0) * s.cycles as f64;
            if total_steps > MAX_TOTAL_STEPS {
                return Err(invalid(
                    f("cycles"),
                    s.cycles,
                    format!("a total of at most {MAX_TOTAL_STEPS:e} shear steps over all stages"),
                ));
            }
            if s.warmup >= s.cycles {
                return Err(invalid(
                    f("warmup"),
                    s.warmup,
                    format!("0 ..= cycles - 1 = {}", s.cycles - 1),
                ));
            }
        }
        if !(self.output.checkpoint_seconds.is_finite() && self.output.checkpoint_seconds >= 0.0) {
            return Err(invalid(
                "output.checkpoint_seconds",
                self.output.checkpoint_seconds,
                "a finite number >= 0 (s; 0 = never by time)",
            ));
        }
        let f = &self.failure;
        if !(f.max_overlap.is_finite() && f.max_overlap > 0.0 && f.max_overlap <= 1.0) {
            return Err(invalid(
                "failure.max_overlap",
                f.max_overlap,
                "0 < max_overlap <= 1 (fraction of the smallest diameter)",
            ));
        }
        if !(f.energy_slack.is_finite() && f.energy_slack >= 0.0) {
            return Err(invalid(
                "failure.energy_slack",
                f.energy_slack,
                "a finite number >= 0",
            ));
        }
        if self.output.sample_every == 0 {
            return Err(invalid("output.sample_every", 0, "an integer >= 1 (steps)"));
        }
        if !(self.neighbor.skin.is_finite()
            && self.neighbor.skin > 0.0
            && self.neighbor.skin <= 2.0)
        {
            return Err(invalid(
                "neighbor.skin",
                self.neighbor.skin,
                "a skin in (0, 2] d0",
            ));
        }
        Ok(ValidScene {
            scene: self.clone(),
            contact,
            start,
        })
    }
}

/// A coefficient out of range, as a scene error naming the field.
fn spec_err(e: crate::md::contact::SpecError) -> SceneError {
    match e {
        crate::md::contact::SpecError::Range {
            field,
            value,
            allowed,
        } => SceneError::Invalid {
            field: field.trim_start_matches('.').to_string(),
            value,
            allowed,
        },
        crate::md::contact::SpecError::Unknown(u) => SceneError::Invalid {
            field: "contact".into(),
            value: u.name.clone(),
            allowed: u.to_string(),
        },
    }
}

fn line_of(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_parses_and_integers_are_accepted_as_reals() {
        let s = Scene::builtin();
        assert_eq!(s.contact_spec().model.normal, Normal::Hooke);
        let t = Scene::from_toml(
            "n = 8\nphi = 0.5\nk = 2\ndelta = 1\n[[stage]]\ngamma0 = 1e-3\nomega = 0.01\n",
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(t.contact_spec().normal_coeffs, vec![2.0]);
    }

    #[test]
    fn contact_models_by_name_with_pair_overrides_and_errors() {
        let base = "n = 8\nphi = 0.5\n[[stage]]\ngamma0 = 1e-3\nomega = 0.01\n[contact]\n";
        let s = Scene::from_toml(
            &format!("{base}normal = \"hertz/material\"\ndamping = \"tsuji\"\nE = 10\nnu = 0.3\ne = 0.8\n[[contact.pair]]\ntypes = [4, 1]\nE = 20\n"),
            Path::new("x.toml"),
        )
        .unwrap();
        let c = s.contact_spec();
        assert_eq!(c.model.to_string(), "hertz/material/tsuji");
        assert_eq!(
            (c.normal_coeffs.clone(), c.damping_coeff),
            (vec![10.0, 0.3], 0.8)
        );
        assert_eq!(c.pairs[0].types, [1, 4]);
        assert_eq!(c.pairs[0].normal_coeffs, vec![20.0, 0.3]);
        // The legacy fields and the same model by name give the same spec.
        let legacy = Scene::from_toml(
            "n = 8\nphi = 0.5\ndelta = 1.5\nk = 2\neta = 0.5\n[[stage]]\ngamma0 = 1e-3\nomega = 0.01\n",
            Path::new("x.toml"),
        )
        .unwrap();
        let named = Scene::from_toml(
            &format!("{base}normal = \"hertz\"\nk = 2\neta = 0.5\n"),
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(legacy.contact_spec(), named.contact_spec());
        for (text, expect) in [
            ("normal = \"spring\"\n", "hooke, hertz, hertz/material"),
            (
                "normal = \"hooke\"\ndamping = \"foo\"\n",
                "velocity, none, mass_velocity",
            ),
            ("normal = \"hooke\"\nE = 1\n", "k, eta"),
            (
                "normal = \"hooke\"\ndamping = \"tsuji\"\ne = 1.5\n",
                "(0, 1]",
            ),
            (
                "normal = \"hooke\"\n[[contact.pair]]\ntypes = [1, 5]\n",
                "1..=4",
            ),
        ] {
            let e = Scene::from_toml(&format!("{base}{text}"), Path::new("x.toml")).unwrap_err();
            assert!(e.to_string().contains(expect), "{text}: {e}");
        }
        let e = Scene::from_toml(
            "n = 8\nphi = 0.5\nk = 2\n[[stage]]\ngamma0 = 1e-3\nomega = 0.01\n[contact]\nnormal = \"hooke\"\n",
            Path::new("x.toml"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("absent when [contact]"), "{e}");
    }

    #[test]
    fn key_lines_are_found_in_their_table() {
        let t = "n = 8\n[preparation]\nmethod = \"fire\"\n[[stage]]\nomega = 1\n[[stage]]\ngamma0 = 2\nomega = 3\n";
        assert_eq!(key_line(t, "n"), Some(1));
        assert_eq!(key_line(t, "preparation.method"), Some(3));
        assert_eq!(key_line(t, "stage[0].omega"), Some(5));
        assert_eq!(key_line(t, "stage[1].omega"), Some(8));
        assert_eq!(key_line(t, "stage[1].cycles"), None);
        assert_eq!(key_line(t, "phi"), None);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Scene::from_toml("n = 8\nphi = 0.5\nfoo = 1\n", Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains("foo"), "{e}");
    }
}
