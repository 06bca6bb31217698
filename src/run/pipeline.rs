//! The shear pipeline: the step loop, the measurements it keeps (cycle integrals of G′ and
//! G″, stage means, the energy balance), the checks that stop a failing run, checkpoints,
//! and the calls into the outputs (`outputs.rs`).
//!
//! Per step n: the integrator advances the engine and returns the observables at t_n;
//! they are checked (finite, overlap, energy balance); on trace-sample steps the
//! rattler-free Z is computed once for every consumer; the cycle accumulator takes the
//! step; every output sees it; at a stage's last step its means are recorded; at a
//! checkpoint step (or on SIGINT/SIGTERM) the whole state is saved.
//!
//! **Failure checks** (issue: a diverging run must not exit 0 with G′ = NaN). A run stops
//! with [`RunError::Failed`] when, at any step,
//! - S, P, KE or U is not finite;
//! - the largest overlap exceeds `failure.max_overlap` × the smallest diameter of the
//!   packing (a bound on δ/min(d_i, d_j) that needs no per-pair work);
//! - the energy balance is broken: `KE + U > E0 + ∫ S γ̇ V dt + slack`, with
//!   `slack = failure.energy_slack · (|E0| + ∫ |S γ̇| V dt) + 1e-12 N`. The work integral is
//!   the rectangle rule over steps; dissipation only lowers the left side, so a real run
//!   stays below the bound and a blow-up (growing exponentially) crosses it within steps.
//!   It is a detector of instability, not an energy audit.
//!
//! The observables of the failing step reach no file: the outputs written up to it are
//! valid, and `summary.json` says `status = "failed"` with the step, the reason, the grain
//! and a suggested Δt.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::checkpoint::Checkpoint;
use super::outputs::{warning, Frame, Observer, Record, Sample};
use super::scene::ValidScene;
use super::{Progress, RunError, RunFailure, RunSummary, Timing};
use crate::md::engine::Engine;
use crate::md::forces::{rattlers_and_z, Detail};
use crate::md::integrate::{StepObs, Stepper};
use crate::md::neighbor::code_of;
use crate::md::order::Reorder;
use crate::prep::PrepReport;
use crate::shear::cycles::{stage_result, CycleAccumulator, CycleResult, StageResult};
use crate::shear::observables::Stress;
use crate::shear::protocol::Schedule;

/// What the step loop measures, saved in checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Measurements {
    /// The next step to take.
    pub next_step: u64,
    /// The cycle integrals of the running stage.
    pub acc: Option<CycleAccumulator>,
    pub cycles: Vec<CycleResult>,
    pub stages: Vec<StageResult>,
    /// KE + U at the first step (None before it).
    pub energy0: Option<f64>,
    /// `∫ S γ̇ V dt` and `∫ |S γ̇| V dt` so far.
    pub work: f64,
    pub work_abs: f64,
    /// Shear wall time of earlier processes of this run (resumes).
    pub shear_s: f64,
    /// Neighbour builds before the shear began.
    pub builds0: u64,
}

impl Measurements {
    pub fn new(builds0: u64) -> Self {
        Self {
            next_step: 0,
            acc: None,
            cycles: Vec::new(),
            stages: Vec::new(),
            energy0: None,
            work: 0.0,
            work_abs: 0.0,
            shear_s: 0.0,
            builds0,
        }
    }
}

/// Everything a shear run holds between two steps.
pub struct Shear {
    pub scene: ValidScene,
    pub scene_hash: u64,
    pub eng: Engine,
    pub integ: Stepper,
    pub sched: Schedule,
    pub order: Option<Reorder>,
    pub prep: PrepReport,
    pub title: String,
    pub meas: Measurements,
    pub warnings: Vec<String>,
    /// Largest stable Δt estimated before the shear (for the failure message).
    pub dt_stable: Option<f64>,
}

/// How the loop is driven from outside.
pub struct Control<'a> {
    /// Set by SIGINT/SIGTERM: checkpoint and stop.
    pub stop: Option<&'a AtomicBool>,
    pub progress: &'a mut (dyn FnMut(Progress) + Send),
}

impl Shear {
    fn frame(&self) -> Frame<'_> {
        Frame {
            eng: &self.eng,
            integ: &self.integ,
            sched: &self.sched,
            order: self.order.as_ref(),
            scene: &self.scene,
            title: &self.title,
        }
    }

    fn checkpoint(
        &self,
        out_dir: &Path,
        outputs: &mut [Box<dyn Observer>],
        shear_s: f64,
    ) -> Result<(), RunError> {
        let mut states = Vec::with_capacity(outputs.len());
        for o in outputs.iter_mut() {
            states.push((o.name().to_string(), o.checkpoint()?));
        }
        let mut meas = self.meas.clone();
        meas.shear_s = shear_s;
        Checkpoint {
            scene_hash: self.scene_hash,
            sys: self.eng.sys.clone(),
            nl: self.eng.nl.clone(),
            force: self.eng.force.clone(),
            offset0: self.eng.offset0,
            integ: self.integ.clone(),
            order: self.order.clone(),
            prep: self.prep.clone(),
            title: self.title.clone(),
            meas,
            warnings: self.warnings.clone(),
            dt_stable: self.dt_stable,
            outputs: states,
        }
        .write(out_dir)
    }

    /// Shear from `meas.next_step` to the end, then write every output. `outputs` have
    /// been started (fresh run) or resumed (from a checkpoint) by the caller.
    pub fn run(
        mut self,
        out_dir: &Path,
        mut outputs: Vec<Box<dyn Observer>>,
        ctl: Control<'_>,
    ) -> Result<RunSummary, RunError> {
        let t0 = Instant::now();
        let total = self.sched.total_steps();
        let sample = self.scene.output.sample_every;
        let ck_every = self.scene.output.checkpoint_every;
        let ck_secs = self.scene.output.checkpoint_seconds;
        let mut last_ck = Instant::now();
        let n = self.eng.sys.n();
        let d_min = self
            .eng
            .sys
            .diam
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let mut failure = None;
        for step in self.meas.next_step..total {
            let si = self.sched.stage_of(step).expect("steps lie in a stage");
            let clock = self.sched.stages[si].clone();
            if step == clock.start_step {
                self.meas.acc = Some(CycleAccumulator::new(si, &clock, self.scene.dt));
            }
            // Only sample steps write the xz / yz sums and need the contact list.
            self.eng.detail = if step.is_multiple_of(sample) {
                Detail::Full
            } else {
                Detail::Lean
            };
            let obs = self.integ.step(&mut self.eng, &self.sched, step)?;
            if let Some(f) = self.check(&obs, d_min, n) {
                failure = Some(f);
                break;
            }
            let acc = self.meas.acc.as_mut().expect("stage started");
            let z = (step.is_multiple_of(sample)).then(|| {
                let (_, z) = rattlers_and_z(n, &self.eng.last_contacts());
                acc.sample_z(z);
                z
            });
            if let Some(c) = acc.push_obs(&obs) {
                self.meas.cycles.push(c);
            }
            let done = step + 1;
            let stage_end = done == clock.start_step + clock.steps();
            let s = Sample {
                obs: &obs,
                z,
                stage: si,
                cycle: (step - clock.start_step) / clock.steps_per_cycle,
                done,
                stage_end,
            };
            let frame = self.frame();
            for o in outputs.iter_mut() {
                o.step(&frame, &s)?;
            }
            if stage_end {
                self.meas
                    .stages
                    .push(stage_result(si, &clock, &self.meas.cycles));
                self.meas.acc = None;
            }
            self.meas.next_step = done;
            if done.is_multiple_of(1000) || done == total {
                (ctl.progress)(Progress::Shear { step: done, total });
            }
            let stop = ctl.stop.is_some_and(|s| s.load(Ordering::Relaxed));
            let due = (ck_every > 0 && done.is_multiple_of(ck_every))
                || (ck_secs > 0.0 && last_ck.elapsed().as_secs_f64() >= ck_secs);
            if done < total && (stop || due) {
                self.checkpoint(
                    out_dir,
                    &mut outputs,
                    self.meas.shear_s + t0.elapsed().as_secs_f64(),
                )?;
                last_ck = Instant::now();
                if stop {
                    return Err(RunError::Interrupted {
                        step: done,
                        dir: out_dir.display().to_string(),
                    });
                }
            }
        }
        // Whatever reads the engine after the loop gets full evaluations again.
        self.eng.detail = Detail::Full;
        let shear_s = self.meas.shear_s + t0.elapsed().as_secs_f64();
        let done = self.meas.next_step;
        let summary = RunSummary::new(&self, done, shear_s, failure.clone());
        let record = Record {
            summary: &summary,
            cycles: &self.meas.cycles,
        };
        let frame = self.frame();
        let mut warnings = Vec::new();
        // Data first, pictures second: a picture that fails is a warning, and runs after
        // every data file (summary.json, the completion marker, last among them).
        for o in outputs.iter_mut().filter(|o| o.essential()) {
            o.finish(&frame, &record)?;
            crate::io::atomic::fault_point("finish-output");
        }
        for o in outputs.iter_mut().filter(|o| !o.essential()) {
            if let Err(e) = o.finish(&frame, &record) {
                let w = warning(&format!("{} not drawn", o.name()), &e);
                (ctl.progress)(Progress::Warning(w.clone()));
                warnings.push(w);
            }
        }
        let ck = super::checkpoint::path(out_dir);
        if ck.exists() {
            std::fs::remove_file(&ck).map_err(|source| RunError::Io {
                path: ck.display().to_string(),
                source,
            })?;
        }
        let mut summary = summary;
        if !warnings.is_empty() {
            // Record the picture warnings in the summary too (rewritten, still atomic).
            summary.warnings.extend(warnings);
            let js = out_dir.join("summary.json");
            let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
            crate::io::atomic::write_string_atomic(&js, &(text + "\n")).map_err(|source| {
                RunError::Io {
                    path: js.display().to_string(),
                    source,
                }
            })?;
        }
        match failure {
            Some(f) => Err(RunError::Failed(Box::new(f))),
            None => Ok(summary),
        }
    }

    /// The failure checks of the module docs, on the observables of one step.
    fn check(&mut self, obs: &StepObs, d_min: f64, n: usize) -> Option<RunFailure> {
        let st = Stress::of(obs);
        let (s, p) = (st.shear(), st.pressure());
        let (ke, u) = (obs.kinetic_energy(), obs.pair.energy);
        let fail = |reason: String, grain: Option<usize>| RunFailure {
            step: obs.step,
            t: obs.t,
            reason,
            grain,
            dt: self.scene.dt,
            dt_stable: self.dt_stable,
        };
        if !(s.is_finite() && p.is_finite() && ke.is_finite() && u.is_finite()) {
            let g = self.first_non_finite_grain();
            return Some(fail(
                format!("non-finite observables (S = {s}, P = {p}, KE = {ke}, U = {u})"),
                g,
            ));
        }
        let frac = self.scene.failure.max_overlap;
        if obs.pair.max_overlap > frac * d_min {
            let (g, delta) = self.largest_overlap();
            return Some(fail(
                format!(
                    "overlap {delta:.4e} d0 exceeds failure.max_overlap = {frac} x the smallest diameter {d_min}"
                ),
                g,
            ));
        }
        let e = ke + u;
        let e0 = *self.meas.energy0.get_or_insert(e);
        let slack =
            self.scene.failure.energy_slack * (e0.abs() + self.meas.work_abs) + 1e-12 * n as f64;
        if e > e0 + self.meas.work + slack {
            let g = self.hottest_grain();
            return Some(fail(
                format!(
                    "energy balance broken: KE + U = {e:.6e} exceeds E0 + work = {:.6e} by more than {slack:.3e}",
                    e0 + self.meas.work
                ),
                g,
            ));
        }
        let power = s * obs.gamma_dot * obs.volume * self.scene.dt;
        self.meas.work += power;
        self.meas.work_abs += power.abs();
        None
    }

    fn original_id(&self, i: usize) -> usize {
        match &self.order {
            Some(o) => o.original_id(i),
            None => i,
        }
    }

    fn first_non_finite_grain(&self) -> Option<usize> {
        let sys = &self.eng.sys;
        (0..sys.n())
            .find(|&i| {
                !(sys.pos[i].iter().all(|x| x.is_finite())
                    && sys.mom[i].iter().all(|x| x.is_finite()))
            })
            .map(|i| self.original_id(i))
    }

    /// The grain of the most overlapping pair (the smaller of the two) and the overlap.
    fn largest_overlap(&self) -> (Option<usize>, f64) {
        let sys = &self.eng.sys;
        let nl = &self.eng.nl;
        let shift = nl.shift_table(&sys.space);
        let mut best = (None, 0.0);
        for (i, j, img) in nl.pairs() {
            let sh = shift[code_of(img) as usize];
            let d: f64 = (0..3)
                .map(|c| (sys.pos[i][c] - sys.pos[j][c] - sh[c]).powi(2))
                .sum::<f64>()
                .sqrt();
            let delta = 0.5 * (sys.diam[i] + sys.diam[j]) - d;
            if delta > best.1 {
                let g = if sys.diam[i] <= sys.diam[j] { i } else { j };
                best = (Some(self.original_id(g)), delta);
            }
        }
        best
    }

    fn hottest_grain(&self) -> Option<usize> {
        let mom = &self.eng.sys.mom;
        (0..mom.len())
            .max_by(|&a, &b| {
                let ka: f64 = mom[a].iter().map(|x| x * x).sum();
                let kb: f64 = mom[b].iter().map(|x| x * x).sum();
                ka.total_cmp(&kb)
            })
            .map(|i| self.original_id(i))
    }
}

impl RunSummary {
    fn new(sh: &Shear, done: u64, shear_s: f64, failure: Option<RunFailure>) -> Self {
        let n = sh.eng.sys.n();
        RunSummary {
            engine: "granshear",
            engine_version: super::ENGINE_VERSION,
            units: super::UNITS,
            conventions: super::CONVENTIONS,
            status: if failure.is_some() {
                "failed"
            } else {
                "complete"
            },
            failure,
            warnings: sh.warnings.clone(),
            scene: sh.scene.scene().clone(),
            contact: (*sh.eng.ff.spec).clone(),
            n,
            phi: sh.eng.sys.phi(),
            box_l: sh.eng.sys.space.l,
            preparation: sh.prep.clone(),
            dt_stable: sh.dt_stable,
            schedule: sh.sched.clone(),
            stages: sh.meas.stages.clone(),
            timing: Timing {
                prepare_s: sh.prep.wall_s,
                shear_s,
                total_s: sh.prep.wall_s + shear_s,
                shear_steps: done,
                atom_steps_per_s: if shear_s > 0.0 {
                    done as f64 * n as f64 / shear_s
                } else {
                    0.0
                },
                neighbor_builds: sh.eng.nl.builds - sh.meas.builds0,
                threads: rayon::current_num_threads(),
                workers_seen: crate::md::par::workers_seen(),
                kernel: crate::md::forces::kernel_in_use(&sh.eng.ff, sh.eng.kernel),
            },
        }
    }
}
