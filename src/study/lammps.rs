//! LAMMPS itself as the fourth method of the accuracy chart: the project's deck
//! (`pair granular`, `fix deform … remap v`, the SLLOD body force by `fix addforce`), the
//! pinned LAMMPS, the same packing and the same two cycles as granshear's runs. Its error
//! is measured against granshear's Δt → 0 reference (all four methods share that limit:
//! validation/REPORT.md), its cost is LAMMPS' own "Loop time" per cycle (set-up excluded,
//! as granshear's time excludes its set-up).
//!
//! The trace is written every `stride` steps (about 200 samples per cycle, a divisor of the
//! cycle) so that LAMMPS' time is not its output's; G′, G″ and P of a whole periodic cycle
//! by the trapezoidal rule are then exact for every harmonic below 100 per cycle.

use std::path::{Path, PathBuf};

use super::StudyError;
use crate::io::data::write_data;
use crate::lammps::analyze::analyze;
use crate::lammps::deck::{coeffs_include, run_lmp, write_deck, DeckParams};
use crate::lammps::trace::read_lammps_trace;
use crate::md::contact::{ContactSpec, Normal};
use crate::md::engine::Engine;
use crate::shear::protocol::{Schedule, StageSpec, Waveform};

fn lerr(e: impl std::fmt::Display) -> StudyError {
    StudyError::Lammps(e.to_string())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// A packing written for LAMMPS: its data file and pair coefficients.
pub struct LammpsPacking {
    pub dir: PathBuf,
    pub data: PathBuf,
    pub coeffs: PathBuf,
    pub law: Normal,
}

impl LammpsPacking {
    /// Write `packed` (k = 1, η = `eta`, velocity damping) into `dir`.
    pub fn write(packed: &Engine, law: Normal, eta: f64, dir: &Path) -> Result<Self, StudyError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let data = dir.join("packing.data");
        write_data(&data, &packed.sys, None, "study packing").map_err(io(&data))?;
        let coeffs = dir.join("coeffs.in");
        let text = coeffs_include(
            &ContactSpec::paper(law, 1.0, eta),
            &packed.sys.species_diameters,
        )
        .map_err(lerr)?;
        crate::io::atomic::write_string_atomic(&coeffs, &text).map_err(io(&coeffs))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            data,
            coeffs,
            law,
        })
    }
}

/// The study's hook (included just before `run`): the trace's contact count is not used
/// here, and `compute contact/atom` every sampled step would be timed as LAMMPS' cost
/// (measured: 6000 steps at N = 1000 with the trace every step, 2.21–2.41 s with the count
/// against 2.10–2.13 s without; every 150 steps 1.83–1.86 s either way).
const STUDY_HOOK: &str =
    "# granshear study accuracy: no contact count in the trace (see src/study/lammps.rs)\n\
variable ncontacts equal 0\n";

/// The largest divisor of `n` not above `n / 200` (at least 1).
pub fn stride(n: u64) -> u64 {
    (1..=(n / 200).max(1))
        .rev()
        .find(|d| n.is_multiple_of(*d))
        .unwrap_or(1)
}

/// LAMMPS' "Loop time of T on …" of a log (the last run's).
pub fn loop_time(log: &Path) -> Result<f64, StudyError> {
    let text = std::fs::read_to_string(log).map_err(io(log))?;
    text.lines()
        .rev()
        .find_map(|l| l.strip_prefix("Loop time of "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .ok_or_else(|| StudyError::Parse {
            path: log.display().to_string(),
            msg: "no `Loop time of` line".into(),
        })
}

/// (G′, G″, P of the second cycle, LAMMPS loop seconds per cycle) of one warm-up + one
/// measured cosine cycle at `dt`; NaN when LAMMPS' trace holds non-finite values or LAMMPS
/// stops (lost atoms: a blow-up).
pub fn measure_cycle(
    p: &LammpsPacking,
    lmp: &Path,
    dt: f64,
    gamma0: f64,
    omega: f64,
) -> Result<(f64, f64, f64, f64), StudyError> {
    // One folder per (Δt, amplitude): runs of the same packing may go side by side.
    let dir = p.dir.join(format!("dt{dt}_gamma{gamma0}"));
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let (deck, _) = write_deck(&dir).map_err(lerr)?;
    let hook = dir.join("hook_study.in");
    crate::io::atomic::write_string_atomic(&hook, STUDY_HOOK).map_err(io(&hook))?;
    let sched = Schedule::new(
        dt,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0,
            omega,
            cycles: 2,
            warmup: 0,
        }],
    );
    let st = &sched.stages[0];
    let out = dir.join("trace.txt");
    let log = dir.join("log.lammps");
    let params = DeckParams {
        data: p.data.clone(),
        model: ContactSpec::paper(p.law, 1.0, 1.0).model,
        coeffs: p.coeffs.clone(),
        gamma0,
        omega: st.omega,
        steps: sched.total_steps(),
        protocol: Waveform::Cosine,
        dt,
        every: stride(st.steps_per_cycle),
        out: out.clone(),
        skin: 0.2,
        sllod_force: true,
        ramp: true,
        flip: false,
        hook,
        dump_every: 0,
        dump: dir.join("snap.dump"),
        final_data: None,
    };
    let nan = (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    if run_lmp(lmp, &dir, &params, &deck, &log).is_err() {
        // LAMMPS stops on lost atoms or non-finite positions: the unstable runs.
        return Ok(nan);
    }
    let wall = loop_time(&log)? / 2.0;
    let tr = match read_lammps_trace(&out) {
        Ok(t) if t.rows.iter().all(|r| r.s.is_finite() && r.p.is_finite()) => t,
        _ => return Ok((f64::NAN, f64::NAN, f64::NAN, wall)),
    };
    let an = analyze(&tr, None).map_err(lerr)?;
    let c = &an.cycles[1];
    Ok((c.g_storage, c.g_loss, c.p_mean, wall))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stride_divides_the_cycle() {
        assert_eq!(stride(31416), 154);
        assert_eq!(31416 % 154, 0);
        assert_eq!(stride(150), 1);
        assert_eq!(stride(401), 1);
    }
}
