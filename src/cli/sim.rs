//! `granshear run`, `prepare`, `info`: the simulation verbs.
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use granshear::io::data::write_data;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use granshear::md::space::box_edge;
use granshear::run::scene::{PrepMethod, Scene, Start, ValidScene};
use granshear::run::{self, Progress, RunError, RunOptions};
use granshear::shear::protocol::Schedule;

#[derive(Args)]
pub struct RunArgs {
    /// Scene file (TOML). Without one, the built-in quick scene runs.
    #[arg(conflicts_with = "resume")]
    pub scene: Option<PathBuf>,
    /// Output folder (default: out/<scene name>).
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the killed or interrupted run in this folder from its checkpoint.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Run even when dt is beyond twice the estimated stable time step.
    #[arg(long)]
    pub force: bool,
}

#[derive(Args)]
pub struct SceneArg {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output folder (default: out/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct InfoArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output folder of an earlier run of this scene, whose summary.json gives a measured
    /// speed (default: out/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Shear speed [atom-steps/s] for the time estimate, instead of a measured or the
    /// stated default one.
    #[arg(long)]
    pub speed: Option<f64>,
}

/// Stated shear speed when nothing was measured: README, Performance, N = 4000, SLLOD,
/// 1 thread on the project's 2-core machine (7.0e6 atom-steps/s, loop only; a run with
/// trace output and observers is slower).
const STATED_SPEED: f64 = 7.0e6;

fn load(path: Option<&Path>) -> Result<ValidScene> {
    match path {
        None => Ok(Scene::builtin()),
        Some(p) => Ok(Scene::load(p)?),
    }
}

/// Progress on stderr: indicatif bars on a terminal; elsewhere (output to a file, a batch
/// job) indicatif draws nothing, so plain lines instead: one when preparation starts, one
/// every 30 s while it runs, one when it ends, one per stage and one every 5 % of the shear.
struct Bars {
    prep: Option<ProgressBar>,
    shear: Option<ProgressBar>,
    lines: Option<Lines>,
}

/// State of the plain-line progress.
struct Lines {
    start: Instant,
    last_line: Instant,
    prep_started: bool,
    last_prep: Option<(u64, f64)>,
    shear_started: bool,
    /// First step of each stage after the first.
    stage_starts: Vec<u64>,
    next_stage: usize,
    next_percent: u64,
}

impl Bars {
    fn new(scene: &Scene) -> Self {
        let lines = (!std::io::stderr().is_terminal()).then(|| {
            let sched = Schedule::new(scene.dt, &scene.stage_specs());
            let mut acc = 0;
            let stage_starts = sched
                .stages
                .iter()
                .map(|s| {
                    let start = acc;
                    acc += s.steps();
                    start
                })
                .collect();
            Lines {
                start: Instant::now(),
                last_line: Instant::now(),
                prep_started: false,
                last_prep: None,
                shear_started: false,
                stage_starts,
                next_stage: 0,
                next_percent: 5,
            }
        });
        Self {
            prep: None,
            shear: None,
            lines,
        }
    }
    fn update(&mut self, p: Progress) {
        if let Some(l) = &mut self.lines {
            l.update(p);
            return;
        }
        match p {
            Progress::Prepare { step, residual } => {
                let bar = self.prep.get_or_insert_with(|| {
                    let b = ProgressBar::new_spinner();
                    b.set_style(
                        ProgressStyle::with_template("{spinner} preparing: {msg} [{elapsed}]")
                            .expect("template"),
                    );
                    b
                });
                bar.set_message(format!("step {step}, residual {residual:.2e}"));
                bar.tick();
            }
            Progress::Warning(w) => {
                let msg = format!("warning: {w}");
                match self.prep.as_ref().or(self.shear.as_ref()) {
                    Some(b) if !b.is_hidden() => b.println(msg),
                    _ => eprintln!("{msg}"),
                }
            }
            Progress::Shear { step, total } => {
                if let Some(b) = self.prep.take() {
                    b.finish_and_clear();
                }
                let bar = self.shear.get_or_insert_with(|| {
                    let b = ProgressBar::new(total);
                    b.set_style(
                        ProgressStyle::with_template(
                            "shearing {bar:40} {pos}/{len} steps [{elapsed} < {eta}]",
                        )
                        .expect("template"),
                    );
                    b
                });
                bar.set_position(step);
            }
        }
    }
    fn finish(&mut self) {
        for b in [self.prep.take(), self.shear.take()].into_iter().flatten() {
            b.finish_and_clear();
        }
    }
}

impl Lines {
    fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
    fn update(&mut self, p: Progress) {
        match p {
            Progress::Prepare { step, residual } => {
                if !self.prep_started {
                    self.prep_started = true;
                    eprintln!("[{:7.1} s] preparing the packing", self.elapsed());
                    self.last_line = Instant::now();
                }
                self.last_prep = Some((step, residual));
                if self.last_line.elapsed().as_secs_f64() >= 30.0 {
                    eprintln!(
                        "[{:7.1} s] preparing: step {step}, residual {residual:.2e}",
                        self.elapsed()
                    );
                    self.last_line = Instant::now();
                }
            }
            Progress::Warning(w) => eprintln!("[{:7.1} s] warning: {w}", self.elapsed()),
            Progress::Shear { step, total } => {
                if !self.shear_started {
                    self.shear_started = true;
                    match self.last_prep {
                        Some((s, r)) => eprintln!(
                            "[{:7.1} s] prepared: {s} steps, residual {r:.2e}; shearing {total} steps",
                            self.elapsed()
                        ),
                        None => eprintln!(
                            "[{:7.1} s] shearing {total} steps",
                            self.elapsed()
                        ),
                    }
                }
                while self.next_stage < self.stage_starts.len()
                    && step >= self.stage_starts[self.next_stage]
                {
                    eprintln!(
                        "[{:7.1} s] stage {} from step {}",
                        self.elapsed(),
                        self.next_stage,
                        self.stage_starts[self.next_stage]
                    );
                    self.next_stage += 1;
                }
                if total > 0 && self.next_percent <= 100 && step * 100 >= self.next_percent * total
                {
                    let pc = step * 100 / total;
                    let t = self.elapsed();
                    eprintln!("[{t:7.1} s] shear {pc:3} % ({step}/{total} steps)");
                    self.next_percent = (pc / 5 + 1) * 5;
                }
            }
        }
    }
}

pub fn run(a: RunArgs) -> Result<()> {
    // SIGINT / SIGTERM set the flag; the step loop writes a checkpoint and stops.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }
    let opts = RunOptions {
        stop: Some(&stop),
        force: a.force,
    };
    let (res, out, what) = match &a.resume {
        Some(dir) => {
            let scene = Scene::load(&dir.join(run::checkpoint::SCENE_FILE))?;
            let mut bars = Bars::new(&scene);
            let r = run::resume(dir, &opts, &mut |p| bars.update(p));
            bars.finish();
            (
                r,
                dir.clone(),
                format!("resuming the run in {}", dir.display()),
            )
        }
        None => {
            let scene = load(a.scene.as_deref())?;
            let out = a
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
            let mut bars = Bars::new(&scene);
            let r = run::run_with(&scene, &out, &opts, &mut |p| bars.update(p));
            bars.finish();
            (r, out, format!("running scene \"{}\"", scene.name))
        }
    };
    if let Err(RunError::AlreadyComplete { dir }) = &res {
        println!("{dir} holds a finished run; nothing to do");
        return Ok(());
    }
    let s = res.with_context(|| what)?;
    let p = &s.preparation;
    println!(
        "prepared ({}): {} steps, {:.2} s, P = {:.6e}, Z = {:.4} ({} rattlers), max |F| = {:.2e}",
        p.method, p.steps, p.wall_s, p.pressure, p.z, p.rattlers, p.max_force
    );
    for st in &s.stages {
        println!(
            "stage {} ({}, gamma0 = {:e}, omega = {:.6e}, {} cycles, {} warm-up): G' = {:.6e}, G'' = {:.6e}, P = {:.6e}, Z = {:.4}",
            st.stage, st.waveform.name(), st.gamma0, st.omega, st.cycles, st.warmup, st.g_storage, st.g_loss, st.p_mean, st.z_mean
        );
    }
    println!(
        "{} shear steps of {} grains in {:.2} s: {:.3e} atom-steps/s ({} threads, {} neighbour builds)",
        s.timing.shear_steps, s.n, s.timing.shear_s, s.timing.atom_steps_per_s, s.timing.threads, s.timing.neighbor_builds
    );
    println!("output in {}", out.display());
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

pub fn prepare(a: SceneArg) -> Result<()> {
    let scene = load(Some(&a.scene))?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut bars = Bars::new(&scene);
    let res = run::prepare(&scene, &mut |p| bars.update(p));
    bars.finish();
    let (eng, rep) = res.with_context(|| format!("preparing scene \"{}\"", scene.name))?;
    let path = out.join("packing.data");
    write_data(
        &path,
        &eng.sys,
        None,
        &format!(
            "granshear {} prepared packing of scene \"{}\" (gamma = 0, at rest)",
            run::ENGINE_VERSION,
            scene.name
        ),
    )
    .with_context(|| format!("writing {}", path.display()))?;
    let js = out.join("prepare.json");
    granshear::io::atomic::write_string_atomic(&js, &(serde_json::to_string_pretty(&rep)? + "\n"))
        .with_context(|| format!("writing {}", js.display()))?;
    println!(
        "prepared ({}): N = {}, phi = {:.6}, L = {:.6}: {} steps, {:.2} s, P = {:.6e}, Z = {:.4} ({} rattlers), max |F| = {:.2e}, max grain KE = {:.2e}",
        rep.method, rep.n, rep.phi, rep.l, rep.steps, rep.wall_s, rep.pressure, rep.z, rep.rattlers, rep.max_force, rep.max_grain_ke
    );
    println!("packing in {}", path.display());
    Ok(())
}

pub fn info(a: InfoArgs) -> Result<()> {
    let scene = load(Some(&a.scene))?;
    let (n, l, phi) = match scene.start() {
        Start::File(path) => {
            let d = granshear::io::data::read_data(path)?;
            (d.system.n(), d.system.space.l, d.system.phi())
        }
        &Start::Random { n, phi, .. } => {
            let ns = scene.species.diameters.len();
            let diam: Vec<f64> = granshear::prep::species_of(n, ns)
                .iter()
                .map(|&k| scene.species.diameters[k as usize])
                .collect();
            (n, box_edge(&diam, phi), phi)
        }
    };
    let sched = Schedule::new(scene.dt, &scene.stage_specs());
    println!(
        "scene \"{}\": N = {n}, phi = {phi:.6}, Delta = {}, contact = {} ({}), dt = {}",
        scene.name,
        scene.delta(),
        scene.contact_spec().model,
        scene.contact_spec().coeffs_in_words(),
        scene.dt
    );
    println!("box: cubic, L = {l:.9} d0, V = {:.6} d0^3", l * l * l);
    for (i, s) in sched.stages.iter().enumerate() {
        println!(
            "stage {i}: {} gamma0 = {:e}, omega = {:e} (used {:.9e}), {} steps/cycle x {} cycles = {} steps",
            s.waveform.name(),
            s.gamma0,
            s.omega_requested,
            s.omega,
            s.steps_per_cycle,
            s.cycles,
            s.steps()
        );
    }
    let total = sched.total_steps();
    println!(
        "expected cost: {} shear steps x {} grains = {:.3e} atom-steps; preparation ({:?}) up to {} steps ({:.3e} atom-steps)",
        total,
        n,
        total as f64 * n as f64,
        scene.preparation.method,
        scene.preparation.max_steps,
        scene.preparation.max_steps as f64 * n as f64
    );
    // Time: a speed given, else measured by an earlier run of the scene, else stated.
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    let earlier = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let measured = earlier.as_ref().and_then(|js| {
        let speed = js["timing"]["atom_steps_per_s"]
            .as_f64()
            .filter(|v| *v > 0.0)?;
        Some((speed, js["timing"]["prepare_s"].as_f64(), js["n"].as_u64()))
    });
    if let Some(v) = a.speed {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("--speed = {v}: must be finite and > 0 (atom-steps/s)");
        }
    }
    let (speed, source) = match (a.speed, measured) {
        (Some(v), _) => (v, "given by --speed".to_string()),
        (None, Some((v, _, _))) => (
            v,
            format!("measured by the earlier run in {}", out.display()),
        ),
        (None, None) => (
            STATED_SPEED,
            "stated: README Performance, N = 4000, 1 thread, loop only (no earlier run found; --speed to set)".to_string(),
        ),
    };
    let shear_s = total as f64 * n as f64 / speed;
    println!(
        "estimated shear time: {} at {speed:.3e} atom-steps/s ({source})",
        human(shear_s)
    );
    let prep = match (scene.preparation.method, measured) {
        (PrepMethod::File, _) => "none (packing read from a file)".to_string(),
        (_, Some((_, Some(p), Some(n0)))) => format!(
            "{} (the earlier run's {p:.1} s at N = {n0}, scaled by N)",
            human(p * n as f64 / n0 as f64)
        ),
        _ => format!(
            "at most {} ({} steps x {n} grains at the speed above; relaxation usually stops earlier: 18.5 s of a 40 s N = 4000 FIRE run in one trial)",
            human(scene.preparation.max_steps as f64 * n as f64 / speed),
            scene.preparation.max_steps
        ),
    };
    println!("estimated preparation time: {prep}");
    Ok(())
}

/// Seconds as s, min or h.
fn human(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.1} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}
