//! The outputs of a run, one observer each. The pipeline (`pipeline.rs`) owns the step
//! loop and the measurements (cycle integrals, stage means, failure checks); an observer
//! only turns what it is shown into a file. Adding an output is adding an observer here
//! and one line in [`standard`].
//!
//! Hooks, in the order the pipeline calls them: `start` once before the first shear step
//! (never after a resume), `step` after every step, `finish` once with the run's record.
//! `checkpoint` flushes and returns what the observer needs to continue; `resume` takes it
//! back in a new process. An observer that is not `essential` (a picture) may fail: the
//! pipeline turns its error into a warning, and it runs after every data file is written.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use super::{RunError, RunSummary};
use crate::io::atomic::{partial_path, write_string_atomic, AtomicFile};
use crate::io::data::write_data;
use crate::io::dump::write_frame;
use crate::io::table::{write_run_table, RunRow};
use crate::io::trace::{write_cycles, TraceWriter};
use crate::md::engine::Engine;
use crate::md::integrate::{StepObs, Stepper};
use crate::md::order::Reorder;
use crate::md::system::System;
use crate::plot::{write_figure, Panel, Series};
use crate::run::scene::Scene;
use crate::shear::cycles::CycleResult;
use crate::shear::observables::Stress;
use crate::shear::protocol::Schedule;

/// The engine as outputs see it: its state and how to put it back in the original order.
pub struct Frame<'a> {
    pub eng: &'a Engine,
    pub integ: &'a Stepper,
    pub sched: &'a Schedule,
    pub order: Option<&'a Reorder>,
    pub scene: &'a Scene,
    pub title: &'a str,
}

impl Frame<'_> {
    /// The system and its lab-frame velocities after `done` steps, in the original ids.
    pub fn original(&self, done: u64) -> (Cow<'_, System>, Vec<[f64; 3]>) {
        let v = self.integ.lab_velocities(self.eng, self.sched, done);
        match self.order {
            Some(o) => (
                Cow::Owned(o.system_to_original(&self.eng.sys)),
                o.to_original(&v),
            ),
            None => (Cow::Borrowed(&self.eng.sys), v),
        }
    }
}

/// One completed step as outputs see it.
pub struct Sample<'a> {
    pub obs: &'a StepObs,
    /// Mean contact number without rattlers, on trace-sample steps only.
    pub z: Option<f64>,
    pub stage: usize,
    /// Cycle within the stage.
    pub cycle: u64,
    /// Steps done (the engine's state is after step `obs.step`).
    pub done: u64,
    /// The step was the last of its stage.
    pub stage_end: bool,
}

/// What `finish` hooks are given.
pub struct Record<'a> {
    pub summary: &'a RunSummary,
    pub cycles: &'a [CycleResult],
}

pub trait Observer: Send {
    fn name(&self) -> &'static str;
    /// The files it writes (relative to the run folder), for clearing a folder a resume
    /// rolls back.
    fn files(&self) -> &'static [&'static str];
    fn start(&mut self, _f: &Frame) -> Result<(), RunError> {
        Ok(())
    }
    fn step(&mut self, _f: &Frame, _s: &Sample) -> Result<(), RunError> {
        Ok(())
    }
    fn finish(&mut self, _f: &Frame, _r: &Record) -> Result<(), RunError> {
        Ok(())
    }
    fn checkpoint(&mut self) -> Result<Vec<u8>, RunError> {
        Ok(Vec::new())
    }
    fn resume(&mut self, _state: &[u8]) -> Result<(), RunError> {
        Ok(())
    }
    /// A data output (true) or a picture whose failure is only a warning (false).
    fn essential(&self) -> bool {
        true
    }
}

/// The outputs of every run, in the order their `finish` hooks run: data files first,
/// `summary.json` (the "run complete" marker) last among them, pictures after.
pub fn standard(out_dir: &Path, scene: &Scene) -> Vec<Box<dyn Observer>> {
    let mut v: Vec<Box<dyn Observer>> = vec![
        Box::new(PackingData(out_dir.join("packing.data"))),
        Box::new(TraceCsv {
            path: out_dir.join("trace.csv"),
            w: None,
        }),
        Box::new(Snapshots {
            path: out_dir.join("snapshots.lammpstrj"),
            every: scene.output.snapshot_every,
            file: None,
        }),
        Box::new(CyclesCsv(out_dir.join("cycles.csv"))),
        Box::new(FinalData(out_dir.join("final.data"))),
        Box::new(RunTable(out_dir.join("runs.csv"))),
        Box::new(SummaryJson(out_dir.join("summary.json"))),
    ];
    if scene.output.plots {
        v.push(Box::new(TracePlot {
            path: out_dir.join("trace.png"),
            pts: Vec::new(),
        }));
    }
    v
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn len_state(len: u64) -> Vec<u8> {
    len.to_le_bytes().to_vec()
}

fn state_len(state: &[u8], path: &Path) -> Result<u64, RunError> {
    let b: [u8; 8] = state
        .try_into()
        .map_err(|_| RunError::Checkpoint(format!("no resume length for {}", path.display())))?;
    Ok(u64::from_le_bytes(b))
}

/// `packing.data`: the configuration the shear starts from (γ = 0, at rest).
struct PackingData(PathBuf);

impl Observer for PackingData {
    fn name(&self) -> &'static str {
        "packing.data"
    }
    fn files(&self) -> &'static [&'static str] {
        &["packing.data"]
    }
    fn start(&mut self, f: &Frame) -> Result<(), RunError> {
        let (sys, _) = f.original(0);
        write_data(
            &self.0,
            &sys,
            None,
            &format!("{}; prepared packing (gamma = 0, at rest)", f.title),
        )
        .map_err(io_err(&self.0))
    }
}

/// `trace.csv`: one row every `output.sample_every` steps (`io::trace`).
struct TraceCsv {
    path: PathBuf,
    w: Option<TraceWriter>,
}

impl Observer for TraceCsv {
    fn name(&self) -> &'static str {
        "trace.csv"
    }
    fn files(&self) -> &'static [&'static str] {
        &["trace.csv"]
    }
    fn start(&mut self, f: &Frame) -> Result<(), RunError> {
        self.w = Some(TraceWriter::create(&self.path, f.title).map_err(io_err(&self.path))?);
        Ok(())
    }
    fn step(&mut self, _f: &Frame, s: &Sample) -> Result<(), RunError> {
        if let (Some(z), Some(w)) = (s.z, self.w.as_mut()) {
            w.row(s.obs, z, s.stage, s.cycle)
                .map_err(io_err(&self.path))?;
        }
        Ok(())
    }
    fn finish(&mut self, _f: &Frame, _r: &Record) -> Result<(), RunError> {
        match self.w.take() {
            Some(w) => w.finish().map_err(io_err(&self.path)),
            None => Ok(()),
        }
    }
    fn checkpoint(&mut self) -> Result<Vec<u8>, RunError> {
        let w = self.w.as_mut().expect("trace open while running");
        Ok(len_state(w.sync_len().map_err(io_err(&self.path))?))
    }
    fn resume(&mut self, state: &[u8]) -> Result<(), RunError> {
        let len = state_len(state, &self.path)?;
        self.w = Some(TraceWriter::reopen(&self.path, len).map_err(io_err(&self.path))?);
        Ok(())
    }
}

/// `snapshots.lammpstrj`: dump frames at γ = 0, every `output.snapshot_every` steps and at
/// the end of each stage.
struct Snapshots {
    path: PathBuf,
    every: u64,
    file: Option<AtomicFile>,
}

impl Observer for Snapshots {
    fn name(&self) -> &'static str {
        "snapshots.lammpstrj"
    }
    fn files(&self) -> &'static [&'static str] {
        &["snapshots.lammpstrj"]
    }
    fn start(&mut self, f: &Frame) -> Result<(), RunError> {
        let mut file = AtomicFile::create(&self.path).map_err(io_err(&self.path))?;
        let (sys, _) = f.original(0);
        write_frame(&mut file, 0, &sys, None, &[]).map_err(io_err(&self.path))?;
        self.file = Some(file);
        Ok(())
    }
    fn step(&mut self, f: &Frame, s: &Sample) -> Result<(), RunError> {
        let due = self.every > 0 && s.done.is_multiple_of(self.every);
        if !(due || s.stage_end) {
            return Ok(());
        }
        let (sys, v) = f.original(s.done);
        let file = self.file.as_mut().expect("snapshots open while running");
        write_frame(file, f.integ.state_step(s.obs.step), &sys, Some(&v), &[])
            .map_err(io_err(&self.path))
    }
    fn finish(&mut self, _f: &Frame, _r: &Record) -> Result<(), RunError> {
        match self.file.take() {
            Some(w) => w.commit().map_err(io_err(&self.path)),
            None => Ok(()),
        }
    }
    fn checkpoint(&mut self) -> Result<Vec<u8>, RunError> {
        let w = self.file.as_mut().expect("snapshots open while running");
        Ok(len_state(w.sync_len().map_err(io_err(&self.path))?))
    }
    fn resume(&mut self, state: &[u8]) -> Result<(), RunError> {
        let len = state_len(state, &self.path)?;
        self.file = Some(AtomicFile::reopen(&self.path, len).map_err(io_err(&self.path))?);
        Ok(())
    }
}

/// `cycles.csv`: G′, G″, P, S, Z per cycle.
struct CyclesCsv(PathBuf);

impl Observer for CyclesCsv {
    fn name(&self) -> &'static str {
        "cycles.csv"
    }
    fn files(&self) -> &'static [&'static str] {
        &["cycles.csv"]
    }
    fn finish(&mut self, f: &Frame, r: &Record) -> Result<(), RunError> {
        write_cycles(&self.0, f.title, r.cycles).map_err(io_err(&self.0))
    }
}

/// `final.data`: the configuration after the last step, with lab velocities.
struct FinalData(PathBuf);

impl Observer for FinalData {
    fn name(&self) -> &'static str {
        "final.data"
    }
    fn files(&self) -> &'static [&'static str] {
        &["final.data"]
    }
    fn finish(&mut self, f: &Frame, r: &Record) -> Result<(), RunError> {
        if r.summary.failure.is_some() {
            return Ok(()); // the state of a failed run is not a configuration
        }
        let done = r.summary.timing.shear_steps;
        let (sys, v) = f.original(done);
        write_data(
            &self.0,
            &sys,
            Some(&v),
            &format!(
                "{}; final configuration after {done} shear steps (lab velocities at the last half step)",
                f.title
            ),
        )
        .map_err(io_err(&self.0))
    }
}

/// `runs.csv`: one row per stage in the run-table schema the fits read.
struct RunTable(PathBuf);

impl Observer for RunTable {
    fn name(&self) -> &'static str {
        "runs.csv"
    }
    fn files(&self) -> &'static [&'static str] {
        &["runs.csv"]
    }
    fn finish(&mut self, f: &Frame, r: &Record) -> Result<(), RunError> {
        if r.summary.failure.is_some() {
            return Ok(()); // a failed run has no result to fit
        }
        let s = r.summary;
        let rows: Vec<RunRow> = s
            .stages
            .iter()
            .map(|st| {
                let mut row = RunRow::new(
                    s.phi,
                    st.gamma0,
                    f.scene.delta(),
                    s.n as u64,
                    f.scene.seed,
                    st.omega,
                    st.waveform.name(),
                );
                let fin = |v: f64| v.is_finite().then_some(v);
                row.g_storage = fin(st.g_storage);
                row.g_loss = fin(st.g_loss);
                row.pressure = fin(st.p_mean);
                row.z = fin(st.z_mean);
                row.g_storage_err = fin(st.g_storage_se);
                row.cycles = Some(st.cycles - st.warmup);
                row.source = Some("granshear".into());
                row.phi_nominal = f.scene.phi;
                row.contact_model = Some(f.eng.ff.model.to_string());
                row.contact_coeffs = Some(f.eng.ff.spec.coeffs_in_words().replace(',', ";"));
                row
            })
            .collect();
        write_run_table(&self.0, &rows).map_err(|e| RunError::Io {
            path: self.0.display().to_string(),
            source: std::io::Error::other(e.to_string()),
        })
    }
}

/// `summary.json`: scene echo, preparation, schedule, stage means, timings. Written last
/// of the data files: its presence means the run completed (or failed cleanly, as its
/// `status` says).
struct SummaryJson(PathBuf);

impl Observer for SummaryJson {
    fn name(&self) -> &'static str {
        "summary.json"
    }
    fn files(&self) -> &'static [&'static str] {
        &["summary.json"]
    }
    fn finish(&mut self, _f: &Frame, r: &Record) -> Result<(), RunError> {
        let text = serde_json::to_string_pretty(r.summary).expect("summary serialises");
        write_string_atomic(&self.0, &(text + "\n")).map_err(io_err(&self.0))
    }
}

/// `trace.png`: S against γ (the loop of the paper's Fig. st_ga), S(t) and P(t).
struct TracePlot {
    path: PathBuf,
    /// (t, γ, S, P, stage) of every trace sample.
    pts: Vec<[f64; 5]>,
}

impl Observer for TracePlot {
    fn name(&self) -> &'static str {
        "trace.png"
    }
    fn files(&self) -> &'static [&'static str] {
        &["trace.png"]
    }
    fn essential(&self) -> bool {
        false
    }
    fn step(&mut self, _f: &Frame, s: &Sample) -> Result<(), RunError> {
        if s.z.is_some() {
            let st = Stress::of(s.obs);
            self.pts.push([
                s.obs.t,
                s.obs.gamma,
                st.shear(),
                st.pressure(),
                s.stage as f64,
            ]);
        }
        Ok(())
    }
    fn finish(&mut self, f: &Frame, _r: &Record) -> Result<(), RunError> {
        if self.pts.is_empty() {
            return Ok(());
        }
        let res = draw_trace(&self.path, &self.pts, f.sched.stages.len());
        if res.is_err() {
            let _ = std::fs::remove_file(partial_path(&self.path));
        }
        res
    }
    fn checkpoint(&mut self) -> Result<Vec<u8>, RunError> {
        bincode::serialize(&self.pts).map_err(|e| RunError::Checkpoint(e.to_string()))
    }
    fn resume(&mut self, state: &[u8]) -> Result<(), RunError> {
        self.pts = bincode::deserialize(state).map_err(|e| RunError::Checkpoint(e.to_string()))?;
        Ok(())
    }
}

fn draw_trace(path: &Path, pts: &[[f64; 5]], nstages: usize) -> Result<(), RunError> {
    let stride = pts.len().div_ceil(20000).max(1);
    let mut loop_p = Panel::new("S against strain", "gamma", "S [k d0^(Delta-2)]");
    let mut st = Panel::new("Shear stress", "t [tau]", "S [k d0^(Delta-2)]");
    let mut pt = Panel::new("Pressure", "t [tau]", "P [k d0^(Delta-2)]");
    for s in 0..nstages {
        let sel: Vec<&[f64; 5]> = pts
            .iter()
            .step_by(stride)
            .filter(|p| p[4] as usize == s)
            .collect();
        let label = if nstages > 1 {
            format!("stage {s}")
        } else {
            String::new()
        };
        loop_p.push(
            Series::line(label.clone(), sel.iter().map(|p| (p[1], p[2])).collect()).with_color(s),
        );
        st.push(
            Series::line(label.clone(), sel.iter().map(|p| (p[0], p[2])).collect()).with_color(s),
        );
        pt.push(Series::line(label, sel.iter().map(|p| (p[0], p[3])).collect()).with_color(s));
    }
    write_figure(path, &[loop_p, st, pt], 3, (520, 420))?;
    Ok(())
}

/// An error with its chain of causes on one line, for the warnings of the summary (the
/// engine never prints for people; the CLI shows them).
pub(crate) fn warning(name: &str, e: &RunError) -> String {
    use std::fmt::Write as _;
    let mut msg = format!("{name}: {e}");
    let mut src = std::error::Error::source(e);
    while let Some(s) = src {
        let _ = write!(msg, ": {s}");
        src = s.source();
    }
    msg
}
