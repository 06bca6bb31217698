//! The scene file: one run = one packing at one φ, prepared once and then sheared through
//! a list of stages. TOML, read with serde; unknown keys are rejected with their name, and
//! [`Scene::validate`] names the field and the allowed range of every bad value.
//!
//! Units are reduced: m = k = d0 = 1, τ = sqrt(m d0^(1−Δ)/k), η in sqrt(m k d0^(Δ−1)).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::md::contact::ContactLaw;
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
}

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
    /// Contact-law exponent Δ: 1 (linear spring) or 1.5 (Hertz).
    #[serde(default = "d_one")]
    pub delta: f64,
    #[serde(default = "d_one")]
    pub k: f64,
    #[serde(default = "d_one")]
    pub eta: f64,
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
fn d_one() -> f64 {
    1.0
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
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, SceneError> {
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
        s.validate()?;
        Ok(s)
    }

    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    pub fn builtin() -> Self {
        Self::from_toml(BUILTIN_QUICK, Path::new("<built-in quick scene>"))
            .expect("built-in scene is valid")
    }

    pub fn law(&self) -> ContactLaw {
        ContactLaw::from_delta(self.delta).expect("validated")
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

    /// Check every value; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), SceneError> {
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
        if ContactLaw::from_delta(self.delta).is_none() {
            return Err(invalid(
                "delta",
                self.delta,
                "1 (linear spring) or 1.5 (Hertz)",
            ));
        }
        pos("k", self.k)?;
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            return Err(invalid("eta", self.eta, "a finite number >= 0"));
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
        match p.method {
            PrepMethod::File => {
                if p.file.is_none() {
                    return Err(invalid(
                        "preparation.file",
                        "missing",
                        "a LAMMPS data file path when method = \"file\"",
                    ));
                }
                if self.n.is_some() || self.phi.is_some() {
                    return Err(invalid(
                        "n/phi",
                        "given",
                        "absent when method = \"file\" (N and phi come from the data file)",
                    ));
                }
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
            }
        }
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
        Ok(())
    }
}

fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_parses_and_integers_are_accepted_as_reals() {
        let s = Scene::builtin();
        assert_eq!(s.law(), ContactLaw::Hooke);
        let t =
            Scene::from_toml("n = 8\nphi = 0.5\nk = 2\ndelta = 1\n", Path::new("x.toml")).unwrap();
        assert_eq!(t.k, 2.0);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Scene::from_toml("n = 8\nphi = 0.5\nfoo = 1\n", Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains("foo"), "{e}");
    }
}
