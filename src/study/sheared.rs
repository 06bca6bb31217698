//! The sheared stability criterion: the largest Δt at which a shear run at the plastic
//! amplitude completes — through the run pipeline, so with its failure checks (non-finite
//! values, an overlap beyond `failure.max_overlap` of the smaller diameter, the energy
//! balance) — and gives G′ and P within a tolerance of the reference, the trapezoidal
//! scheme at Δt = [`REFERENCE_DT`] on the same packing. A packing at rest probes the
//! undeformed contact network; a shear at γ0 = 0.1 makes and breaks contacts at large
//! overlap rates, so the Δt it allows can be smaller.
//!
//! At γ0 = 0.1 a run rearranges and is chaotic, so G′ of one run scatters with Δt by a few
//! per cent even where the scheme is stable: the 5 % criterion then measures where the
//! answer stops being the answer, not only where the numbers blow up. The reason of the
//! first failing Δt is recorded (the pipeline's failure message, or the deviation).

use std::path::{Path, PathBuf};

use super::{method_name, StudyError};
use crate::io::data::write_data;
use crate::md::engine::Engine;
use crate::run::scene::{IntegratorKind, Scene};
use crate::run::{run_with, RunError, RunOptions};

/// Δt of the reference run [τ].
pub const REFERENCE_DT: f64 = 0.02;

/// One packing, written once, and its reference (G′, P).
pub struct Sheared {
    dir: PathBuf,
    data: PathBuf,
    delta: f64,
    eta: f64,
    gamma0: f64,
    omega: f64,
    tolerance: f64,
    pub reference: (f64, f64),
}

/// The outcome of one shear run: (G′, P) or why it failed.
type Outcome = Result<(f64, f64), String>;

impl Sheared {
    pub fn new(
        packed: &Engine,
        delta: f64,
        eta: f64,
        gamma0: f64,
        omega: f64,
        tolerance: f64,
        dir: &Path,
    ) -> Result<Self, StudyError> {
        let io = |source| StudyError::Io {
            path: dir.display().to_string(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let data = dir.join("packing.data");
        write_data(&data, &packed.sys, None, "sheared stability packing").map_err(io)?;
        let mut s = Self {
            dir: dir.to_path_buf(),
            data,
            delta,
            eta,
            gamma0,
            omega,
            tolerance,
            reference: (f64::NAN, f64::NAN),
        };
        s.reference = s
            .run(IntegratorKind::Trapezoid, REFERENCE_DT)?
            .map_err(|why| StudyError::Prep(format!("sheared reference run failed: {why}")))?;
        Ok(s)
    }

    fn run(&self, m: IntegratorKind, dt: f64) -> Result<Outcome, StudyError> {
        let text = format!(
            "name = \"sheared_stability\"\ndelta = {}\nk = 1.0\neta = {}\ndt = {dt}\nintegrator = \"{}\"\n\n\
             [preparation]\nmethod = \"file\"\nfile = \"{}\"\n\n\
             [[stage]]\nprotocol = \"cosine\"\ngamma0 = {}\nomega = {}\ncycles = 1\n\n\
             [output]\nsample_every = 1000\nplots = false\n",
            self.delta,
            self.eta,
            method_name(m),
            self.data.display(),
            self.gamma0,
            self.omega
        );
        let path = self.dir.join("scene.toml");
        let scene = Scene::from_toml(&text, &path)
            .map_err(|e| StudyError::Prep(format!("sheared scene: {e}")))?;
        let out = self.dir.join(format!("{}_dt{dt}", method_name(m)));
        let opts = RunOptions {
            stop: None,
            force: true,
        };
        let r = run_with(&scene, &out, &opts, &mut |_| {});
        let _ = std::fs::remove_dir_all(&out);
        Ok(match r {
            Ok(s) => match s.stages.first() {
                Some(st) if st.g_storage.is_finite() && st.p_mean.is_finite() => {
                    Ok((st.g_storage, st.p_mean))
                }
                _ => Err("no finite G′ or P".into()),
            },
            Err(RunError::Failed(f)) => Err(f.reason.clone()),
            Err(e) => return Err(StudyError::Prep(format!("sheared run: {e}"))),
        })
    }

    /// Whether scheme `m` at `dt` passes: completed (and, with `deviation`, G′ and P within
    /// the tolerance); the reason when not.
    fn passes(
        &self,
        m: IntegratorKind,
        dt: f64,
        deviation: bool,
    ) -> Result<Result<(), String>, StudyError> {
        Ok(match self.run(m, dt)? {
            Err(why) => Err(format!("failure flag: {why}")),
            Ok((g, p)) => {
                let (rg, rp) = self.reference;
                let (eg, ep) = (((g - rg) / rg).abs(), ((p - rp) / rp).abs());
                if deviation && (eg > self.tolerance || ep > self.tolerance) {
                    Err(format!(
                        "G' off by {:.1} %, P by {:.1} % (tolerance {:.0} %)",
                        100.0 * eg,
                        100.0 * ep,
                        100.0 * self.tolerance
                    ))
                } else {
                    Ok(())
                }
            }
        })
    }

    /// (largest passing Δt, smallest failing Δt, why that one failed), bracketed to 2 %
    /// from `guess` (the at-rest result): with `deviation`, the full criterion
    /// (completes and G′, P within the tolerance), without it the failure flags alone.
    pub fn largest(
        &self,
        m: IntegratorKind,
        guess: f64,
        deviation: bool,
    ) -> Result<(f64, f64, String), StudyError> {
        let mut why_at = Vec::new();
        let (lo, hi) = super::bisect(guess, |dt| {
            let r = self.passes(m, dt, deviation)?;
            if let Err(w) = &r {
                why_at.push((dt, w.clone()));
            }
            Ok(r.is_ok())
        })?;
        let why = why_at
            .iter()
            .find(|(d, _)| *d == hi)
            .map(|(_, w)| w.clone())
            .unwrap_or_default();
        Ok((lo, hi, why))
    }
}

impl Drop for Sheared {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
