//! One scene, end to end: prepare (or read) the packing, shear it through the stages, and
//! write the run folder. Data flows one way: scene → packing (`prep`) → step loop
//! (`pipeline`) → outputs (`outputs`, one observer per file) → files.
//!
//! Run folder: `scene.toml` (the scene as run), `packing.data` (the configuration shear
//! starts from), `trace.csv`, `snapshots.lammpstrj`, `cycles.csv`, `final.data`,
//! `runs.csv` (one row per stage in the run-table schema of `io::table`),
//! `summary.json` (written last: its presence marks a finished run), `trace.png`, and while
//! the run is going `checkpoint.bin` (`checkpoint`). Every file is written under a
//! temporary name and renamed when complete.

pub mod checkpoint;
pub mod outputs;
pub mod pipeline;
pub mod reproduce;
pub mod scene;
pub mod sweep;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};

use crate::io::atomic::write_string_atomic;
use crate::io::data::{read_data, DataError};
use crate::md::engine::Engine;
use crate::md::forces::ForceField;
use crate::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper, TrapezoidLeapfrog};
use crate::md::neighbor::NeighborError;
use crate::md::order::Reorder;
use crate::md::par::on_team;
use crate::plot::PlotError;
use crate::prep::{random_system, relax, static_report, PrepError, PrepReport};
use crate::shear::cycles::StageResult;
use crate::shear::protocol::Schedule;
use checkpoint::Checkpoint;
use pipeline::{Control, Measurements, Shear};
use scene::{IntegratorKind, Scene, SceneError, Start, ValidScene};

pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Prep(#[from] PrepError),
    #[error(transparent)]
    Neighbor(#[from] NeighborError),
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("interrupted after step {step}; checkpoint written, continue with `granshear run --resume {dir}`")]
    Interrupted { step: u64, dir: String },
    #[error("{0}")]
    Failed(Box<RunFailure>),
    #[error("{dir} holds a finished run (summary.json); nothing to resume")]
    AlreadyComplete { dir: String },
    #[error(
        "dt = {dt} is more than twice the estimated stable time step {dt_stable:.4} (largest contact frequency and damping rate of the packing, `docs/physics.md`); use a smaller dt, or --force to run anyway"
    )]
    Unstable { dt: f64, dt_stable: f64 },
    #[error(transparent)]
    Contact(#[from] crate::md::contact::SpecError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Why the engine stopped a run (`pipeline` docs).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunFailure {
    pub step: u64,
    /// t of the failing step (τ).
    pub t: f64,
    pub reason: String,
    /// Original id (0-based) of the grain involved, where one is.
    pub grain: Option<usize>,
    pub dt: f64,
    /// The stable Δt estimated from the packing before the shear.
    pub dt_stable: Option<f64>,
}

impl RunFailure {
    /// A Δt to try: 80% of the stability estimate, or half the Δt used if the estimate
    /// allowed it (then the estimate missed something).
    pub fn suggested_dt(&self) -> f64 {
        match self.dt_stable {
            Some(s) if s < self.dt => 0.8 * s,
            _ => 0.5 * self.dt,
        }
    }
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run failed at step {} (t = {:.6e} tau): {}",
            self.step, self.t, self.reason
        )?;
        if let Some(g) = self.grain {
            write!(f, "; grain {} (LAMMPS id {})", g, g + 1)?;
        }
        write!(f, "; suggested dt <= {:.3}", self.suggested_dt())
    }
}

/// Switches of a run that are not part of its scene.
#[derive(Debug, Default, Clone)]
pub struct RunOptions<'a> {
    /// Set asynchronously (SIGINT/SIGTERM): checkpoint and stop.
    pub stop: Option<&'a AtomicBool>,
    /// Run even if Δt is beyond twice the estimated stable step.
    pub force: bool,
}

/// Progress reports for a front end (the engine itself never prints).
#[derive(Debug, Clone)]
pub enum Progress {
    /// Relaxation step and its current residual (force for FIRE, grain KE for damped MD).
    Prepare { step: u64, residual: f64 },
    /// Shear step out of the total.
    Shear { step: u64, total: u64 },
    /// Something the user should know that does not stop the run.
    Warning(String),
}

/// Build the engine of a scene: a random packing (not yet relaxed) or the data file.
/// Returns the engine and whether it still needs relaxing.
pub fn initial_engine(scene: &ValidScene) -> Result<(Engine, bool), RunError> {
    let spec = scene.contact();
    match scene.start() {
        Start::File(path) => {
            let data = read_data(path)?;
            let mut sys = data.system;
            if let Some(v) = data.velocities {
                // Lab velocities → peculiar momenta, with the streaming profile of the
                // first stage at t = 0 (zero for the cosine protocol).
                let sched = Schedule::new(scene.dt, &scene.stage_specs());
                let rate0 = sched.rate(0.0);
                for (i, vi) in v.iter().enumerate() {
                    let y = sys.pos[i][1];
                    sys.mom[i] = [
                        sys.mass * (vi[0] - rate0 * y),
                        sys.mass * vi[1],
                        sys.mass * vi[2],
                    ];
                }
            }
            let ff = ForceField::from_spec(spec, sys.species_diameters.len())?;
            Ok((Engine::new(sys, ff, scene.neighbor.skin), false))
        }
        &Start::Random { n, phi, .. } => {
            let sys = random_system(n, phi, &scene.species.diameters, scene.seed);
            let ff = ForceField::from_spec(spec, sys.species_diameters.len())?;
            Ok((Engine::new(sys, ff, scene.neighbor.skin), true))
        }
    }
}

/// Prepare the packing of a scene (relaxed, at rest) and report on it.
pub fn prepare(
    scene: &ValidScene,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<(Engine, PrepReport), RunError> {
    let start = initial_engine(scene)?;
    relax_start(scene, start, progress)
}

/// Relax the engine of `initial_engine` if it needs it.
pub fn relax_start(
    scene: &ValidScene,
    (mut eng, needs): (Engine, bool),
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<(Engine, PrepReport), RunError> {
    let report = if let (true, Start::Random { relax: how, .. }) = (needs, scene.start()) {
        relax(
            &mut eng,
            *how,
            &scene.preparation,
            scene.dt,
            |step, residual| progress(Progress::Prepare { step, residual }),
        )?
    } else {
        let mut r = static_report(&mut eng)?;
        r.method = "file".into();
        r
    };
    Ok((eng, report))
}

#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub prepare_s: f64,
    pub shear_s: f64,
    pub total_s: f64,
    pub shear_steps: u64,
    /// Grains × shear steps per second of shear wall time.
    pub atom_steps_per_s: f64,
    pub neighbor_builds: u64,
    pub threads: usize,
    /// Pool threads that ran part of the integrator's loops (`md::par::workers_seen`).
    pub workers_seen: u32,
    /// The pair loop the shear ran (`md::forces::kernel_in_use`: `avx512`, `avx2` or `scalar`; the
    /// same bits either way, a different speed).
    pub kernel: &'static str,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub engine: &'static str,
    pub engine_version: &'static str,
    pub units: &'static str,
    pub conventions: &'static str,
    /// "complete" or "failed".
    pub status: &'static str,
    pub failure: Option<RunFailure>,
    /// Things that did not stop the run (a picture that could not be drawn, Δt beyond
    /// the stability estimate).
    pub warnings: Vec<String>,
    pub scene: Scene,
    /// The contact model and its coefficients as the engine used them.
    pub contact: crate::md::contact::ContactSpec,
    pub n: usize,
    pub phi: f64,
    pub box_l: f64,
    pub preparation: PrepReport,
    /// Largest stable Δt estimated from the packing (`modulus::stability`).
    pub dt_stable: Option<f64>,
    pub schedule: Schedule,
    pub stages: Vec<StageResult>,
    pub timing: Timing,
}

pub const UNITS: &str = "reduced: m = k = d0 = 1, tau = sqrt(m d0^(1-Delta)/k); stress and moduli in k d0^(Delta-2); energy in k d0^(1+Delta)";
pub const CONVENTIONS: &str = "P_ab = V^-1 [sum_{i<j} r_ij,a f_ij,b + sum_i p_i,a p_i,b/m], V = L^3; S = -P_xy; P = tr(P)/3; dashpot on the full relative normal velocity (streaming part included); G' = omega/(pi gamma0^2) int S (gamma - <gamma>) dt, G'' = 1/(pi gamma0^2) int S gamma_dot dt over whole cycles";

/// Run a scene into `out_dir` (created if needed).
pub fn run(
    scene: &ValidScene,
    out_dir: &Path,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunSummary, RunError> {
    run_with(scene, out_dir, &RunOptions::default(), progress)
}

/// [`run`] with options.
pub fn run_with(
    scene: &ValidScene,
    out_dir: &Path,
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunSummary, RunError> {
    // Read any input file before anything is created, so bad input leaves no trace.
    let start = initial_engine(scene)?;
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let text = toml::to_string(scene.scene()).map_err(|e| RunError::Checkpoint(e.to_string()))?;
    let sp = out_dir.join(checkpoint::SCENE_FILE);
    write_string_atomic(&sp, &text).map_err(io_err(&sp))?;
    // A run folder starts empty of an earlier run's checkpoint.
    let _ = std::fs::remove_file(checkpoint::path(out_dir));
    let hash = checkpoint::fnv1a(text.as_bytes());
    on_team(|| fresh(scene, hash, out_dir, start, opts, progress))
}

/// Continue the run in `dir` from its checkpoint (or from the start if it was killed
/// before its first checkpoint). The outputs are byte for byte those of an
/// uninterrupted run.
pub fn resume(
    dir: &Path,
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunSummary, RunError> {
    if dir.join("summary.json").exists() {
        return Err(RunError::AlreadyComplete {
            dir: dir.display().to_string(),
        });
    }
    let sp = dir.join(checkpoint::SCENE_FILE);
    let text = std::fs::read_to_string(&sp).map_err(|source| {
        RunError::Scene(SceneError::Read {
            path: sp.display().to_string(),
            source,
        })
    })?;
    let scene = Scene::from_toml(&text, &sp)?;
    let hash = checkpoint::fnv1a(text.as_bytes());
    let Some(cp) = Checkpoint::read(dir)? else {
        let start = initial_engine(&scene)?;
        return on_team(|| fresh(&scene, hash, dir, start, opts, progress));
    };
    if cp.scene_hash != hash {
        return Err(RunError::Checkpoint(format!(
            "{} was changed after the checkpoint was written",
            sp.display()
        )));
    }
    let ff = ForceField::from_spec(scene.contact(), cp.sys.species_diameters.len())?;
    let mut eng = Engine::new(cp.sys, ff, scene.neighbor.skin);
    eng.nl = cp.nl;
    eng.force = cp.force;
    eng.offset0 = cp.offset0;
    let mut outputs = outputs::standard(dir, &scene);
    if outputs.len() != cp.outputs.len() {
        return Err(RunError::Checkpoint(
            "outputs differ from the checkpoint's".into(),
        ));
    }
    for (o, (name, state)) in outputs.iter_mut().zip(&cp.outputs) {
        if o.name() != name {
            return Err(RunError::Checkpoint(format!(
                "output {} where the checkpoint has {name}",
                o.name()
            )));
        }
        o.resume(state)?;
    }
    let sched = Schedule::new(scene.dt, &scene.stage_specs());
    let sh = Shear {
        scene: scene.clone(),
        scene_hash: hash,
        eng,
        integ: cp.integ,
        sched,
        order: cp.order,
        prep: cp.prep,
        title: cp.title,
        meas: cp.meas,
        warnings: cp.warnings,
        dt_stable: cp.dt_stable,
    };
    on_team(|| {
        sh.run(
            dir,
            outputs,
            Control {
                stop: opts.stop,
                progress,
            },
        )
    })
}

fn fresh(
    scene: &ValidScene,
    scene_hash: u64,
    out_dir: &Path,
    start: (Engine, bool),
    opts: &RunOptions,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunSummary, RunError> {
    let (mut eng, prep) = relax_start(scene, start, progress)?;
    let title = format!(
        "granshear {ENGINE_VERSION}, scene \"{}\": N = {}, phi = {}, {}, dt = {}",
        scene.name,
        eng.sys.n(),
        eng.sys.phi(),
        contact_title(&scene.contact_spec()),
        scene.dt
    );
    let mut warnings = Vec::new();
    let centred = scene.integrator == IntegratorKind::Trapezoid;
    let dt_stable = crate::modulus::stability::stable_dt_for(&eng, centred)?;
    if let Some(s) = dt_stable {
        if scene.dt > 2.0 * s && !opts.force {
            return Err(RunError::Unstable {
                dt: scene.dt,
                dt_stable: s,
            });
        }
        if scene.dt > s {
            let w = format!(
                "dt = {} exceeds the estimated stable time step {s:.4} of the packing",
                scene.dt
            );
            progress(Progress::Warning(w.clone()));
            warnings.push(w);
        }
    }
    let sched = Schedule::new(scene.dt, &scene.stage_specs());
    // Shear in spatial memory order (`md::order`); outputs go back to the original ids.
    let order = scene.neighbor.sort.then(|| Reorder::spatial(&eng.sys));
    let integ = match scene.integrator {
        IntegratorKind::Sllod => Stepper::Sllod(SllodLeapfrog::new()),
        IntegratorKind::Lammps => Stepper::Lammps(LammpsVerlet::new(scene.lammps_body_force)),
        IntegratorKind::Trapezoid => Stepper::Trapezoid(TrapezoidLeapfrog::new()),
    };
    let mut outputs = outputs::standard(out_dir, scene);
    {
        // The packing as prepared, before renumbering and frame change.
        let frame = outputs::Frame {
            eng: &eng,
            integ: &integ,
            sched: &sched,
            order: None,
            scene,
            title: &title,
        };
        for o in outputs.iter_mut() {
            o.start(&frame)?;
        }
    }
    if let Some(o) = &order {
        let offset0 = eng.offset0;
        eng = Engine::new(o.system_to_internal(&eng.sys), eng.ff, scene.neighbor.skin);
        eng.offset0 = offset0;
    }
    if let Stepper::Lammps(_) = integ {
        LammpsVerlet::to_lab_frame(&mut eng, &sched);
    }
    let builds0 = eng.nl.builds;
    let sh = Shear {
        scene: scene.clone(),
        scene_hash,
        eng,
        integ,
        sched,
        order,
        prep,
        title,
        meas: Measurements::new(builds0),
        warnings,
        dt_stable,
    };
    sh.run(
        out_dir,
        outputs,
        Control {
            stop: opts.stop,
            progress,
        },
    )
}

/// The contact model in output headers: the paper's laws as they always read
/// (`Delta = 1, k = 1, eta = 1`), any other model by name and coefficients.
fn contact_title(spec: &crate::md::contact::ContactSpec) -> String {
    let delta = spec.model.normal.delta();
    if spec
        == &crate::md::contact::ContactSpec::paper(
            spec.model.normal,
            spec.normal_coeffs[0],
            spec.damping_coeff,
        )
        && spec.model.normal.info().coeffs.len() == 1
    {
        format!(
            "Delta = {delta}, k = {}, eta = {}",
            spec.normal_coeffs[0], spec.damping_coeff
        )
    } else {
        format!(
            "Delta = {delta}, contact = {}, {}",
            spec.model,
            spec.coeffs_in_words()
        )
    }
}
