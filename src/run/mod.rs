//! The step loop of one scene: prepare (or read) the packing, shear it through the stages,
//! observe, and write the run folder. Data flows one way: scene → engine → step loop →
//! observers → files.
//!
//! Run folder: `packing.data` (the configuration shear starts from), `trace.csv`,
//! `cycles.csv`, `summary.json`, `runs.csv` (one row per stage in the run-table schema of
//! `analysis::table`), `final.data`, `snapshots.lammpstrj`, `trace.png`. Every
//! file is written under a temporary name and renamed when complete.

pub mod scene;

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::analysis::table::{write_run_table, RunRow};
use crate::io::atomic::{write_string_atomic, AtomicFile};
use crate::io::data::{read_data, write_data, DataError};
use crate::io::dump::write_frame;
use crate::io::trace::{write_cycles, TraceWriter};
use crate::md::engine::Engine;
use crate::md::forces::{rattlers_and_z, ForceField};
use crate::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use crate::md::neighbor::NeighborError;
use crate::md::order::Reorder;
use crate::md::par::on_pool;
use crate::md::system::System;
use crate::plot::{write_figure, Panel, PlotError, Series};
use crate::prep::{random_system, relax, static_report, PrepError, PrepReport};
use crate::run::scene::{IntegratorKind, PrepMethod, Scene, SceneError};
use crate::shear::cycles::{stage_result, CycleAccumulator, CycleResult, StageResult};
use crate::shear::observables::Stress;
use crate::shear::protocol::Schedule;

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
    #[error(transparent)]
    Contact(#[from] crate::md::contact::SpecError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Progress reports for a front end (the engine itself never prints).
#[derive(Debug, Clone, Copy)]
pub enum Progress {
    /// Relaxation step and its current residual (force for FIRE, grain KE for damped MD).
    Prepare { step: u64, residual: f64 },
    /// Shear step out of the total.
    Shear { step: u64, total: u64 },
}

/// Build the engine of a scene: a random packing (not yet relaxed) or the data file.
/// Returns the engine and whether it still needs relaxing.
pub fn initial_engine(scene: &Scene) -> Result<(Engine, bool), RunError> {
    let spec = scene.contact_spec();
    match scene.preparation.method {
        PrepMethod::File => {
            let path = scene.preparation.file.as_ref().expect("validated");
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
            let ff = ForceField::from_spec(&spec, sys.species_diameters.len())?;
            Ok((Engine::new(sys, ff, scene.neighbor.skin), false))
        }
        PrepMethod::Fire | PrepMethod::Damped => {
            let sys = random_system(
                scene.n.expect("validated") as usize,
                scene.phi.expect("validated"),
                &scene.species.diameters,
                scene.seed,
            );
            let ff = ForceField::from_spec(&spec, sys.species_diameters.len())?;
            Ok((Engine::new(sys, ff, scene.neighbor.skin), true))
        }
    }
}

/// Prepare the packing of a scene (relaxed, at rest) and report on it.
pub fn prepare(
    scene: &Scene,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<(Engine, PrepReport), RunError> {
    let start = initial_engine(scene)?;
    relax_start(scene, start, progress)
}

/// Relax the engine of `initial_engine` if it needs it.
pub fn relax_start(
    scene: &Scene,
    (mut eng, needs): (Engine, bool),
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<(Engine, PrepReport), RunError> {
    let report = if needs {
        relax(&mut eng, &scene.preparation, scene.dt, |step, residual| {
            progress(Progress::Prepare { step, residual })
        })?
    } else {
        let mut r = static_report(&mut eng)?;
        r.method = "file";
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
}

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub engine: &'static str,
    pub engine_version: &'static str,
    pub units: &'static str,
    pub conventions: &'static str,
    pub scene: Scene,
    /// The contact model and its coefficients as the engine used them.
    pub contact: crate::md::contact::ContactSpec,
    pub n: usize,
    pub phi: f64,
    pub box_l: f64,
    pub preparation: PrepReport,
    pub schedule: Schedule,
    pub stages: Vec<StageResult>,
    pub timing: Timing,
    pub out_dir: PathBuf,
}

pub const UNITS: &str = "reduced: m = k = d0 = 1, tau = sqrt(m d0^(1-Delta)/k); stress and moduli in k d0^(Delta-2); energy in k d0^(1+Delta)";
pub const CONVENTIONS: &str = "P_ab = V^-1 [sum_{i<j} r_ij,a f_ij,b + sum_i p_i,a p_i,b/m], V = L^3; S = -P_xy; P = tr(P)/3; dashpot on the full relative normal velocity (streaming part included); G' = omega/(pi gamma0^2) int S (gamma - <gamma>) dt, G'' = 1/(pi gamma0^2) int S gamma_dot dt over whole cycles";

/// Run a scene into `out_dir` (created if needed).
pub fn run(
    scene: &Scene,
    out_dir: &Path,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<RunSummary, RunError> {
    let t_all = Instant::now();
    // Read any input file before anything is created, so bad input leaves no trace.
    let start = initial_engine(scene)?;
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    on_pool(|| shear_run(scene, out_dir, start, progress, t_all))
}

fn shear_run(
    scene: &Scene,
    out_dir: &Path,
    start: (Engine, bool),
    progress: &mut (dyn FnMut(Progress) + Send),
    t_all: Instant,
) -> Result<RunSummary, RunError> {
    let (mut eng, prep) = relax_start(scene, start, progress)?;
    let prep_wall_s = prep.wall_s;
    let title = format!(
        "granshear {ENGINE_VERSION}, scene \"{}\": N = {}, phi = {}, {}, dt = {}",
        scene.name,
        eng.sys.n(),
        eng.sys.phi(),
        contact_title(&scene.contact_spec()),
        scene.dt
    );
    let packing = out_dir.join("packing.data");
    write_data(
        &packing,
        &eng.sys,
        None,
        &format!("{title}; prepared packing (gamma = 0, at rest)"),
    )
    .map_err(io_err(&packing))?;

    let sched = Schedule::new(scene.dt, &scene.stage_specs());
    let total = sched.total_steps();
    let trace_path = out_dir.join("trace.csv");
    let mut trace = TraceWriter::create(&trace_path, &title).map_err(io_err(&trace_path))?;
    let snap_path = out_dir.join("snapshots.lammpstrj");
    let mut snaps = AtomicFile::create(&snap_path).map_err(io_err(&snap_path))?;
    write_frame(&mut snaps, 0, &eng.sys, None, &[]).map_err(io_err(&snap_path))?;
    // Shear in spatial memory order (`order`); outputs go back to the original ids.
    let order = scene.neighbor.sort.then(|| Reorder::spatial(&eng.sys));
    if let Some(o) = &order {
        let offset0 = eng.offset0;
        eng = Engine::new(o.system_to_internal(&eng.sys), eng.ff, scene.neighbor.skin);
        eng.offset0 = offset0;
    }

    let mut integ = match scene.integrator {
        IntegratorKind::Sllod => Stepper::Sllod(SllodLeapfrog::new()),
        IntegratorKind::Lammps => {
            LammpsVerlet::to_lab_frame(&mut eng, &sched);
            Stepper::Lammps(LammpsVerlet::new(scene.lammps_body_force))
        }
    };
    let mut cycles: Vec<CycleResult> = Vec::new();
    let mut stages: Vec<StageResult> = Vec::new();
    let mut plot_pts: Vec<[f64; 5]> = Vec::new();
    let sample = scene.output.sample_every;
    let t_shear = Instant::now();
    let builds0 = eng.nl.builds;
    for (si, clock) in sched.stages.iter().enumerate() {
        let mut acc = CycleAccumulator::new(si, clock, scene.dt);
        for n in clock.start_step..clock.start_step + clock.steps() {
            let obs = integ.step(&mut eng, &sched, n)?;
            if n % sample == 0 {
                let (_, z) = rattlers_and_z(eng.sys.n(), &eng.last_contacts());
                acc.sample_z(z);
                let cyc = (n - clock.start_step) / clock.steps_per_cycle;
                trace.row(&obs, z, si, cyc).map_err(io_err(&trace_path))?;
                plot_pts.push([
                    obs.t,
                    obs.gamma,
                    Stress::of(&obs).shear(),
                    Stress::of(&obs).pressure(),
                    si as f64,
                ]);
            }
            if let Some(c) = acc.push_obs(&obs) {
                cycles.push(c);
            }
            let done = n + 1;
            let snap_due =
                scene.output.snapshot_every > 0 && done % scene.output.snapshot_every == 0;
            if snap_due || done == clock.start_step + clock.steps() {
                let v = integ.lab_velocities(&eng, &sched, done);
                let (sys, v) = in_original_order(order.as_ref(), &eng, v);
                write_frame(&mut snaps, integ.state_step(n), &sys, Some(&v), &[])
                    .map_err(io_err(&snap_path))?;
            }
            if done % 1000 == 0 || done == total {
                progress(Progress::Shear { step: done, total });
            }
        }
        stages.push(stage_result(si, clock, &cycles));
    }
    let shear_s = t_shear.elapsed().as_secs_f64();
    trace.finish().map_err(io_err(&trace_path))?;
    snaps.commit().map_err(io_err(&snap_path))?;
    let cyc_path = out_dir.join("cycles.csv");
    write_cycles(&cyc_path, &title, &cycles).map_err(io_err(&cyc_path))?;
    let fin = out_dir.join("final.data");
    let v = integ.lab_velocities(&eng, &sched, total);
    let (sys, v) = in_original_order(order.as_ref(), &eng, v);
    write_data(
        &fin,
        &sys,
        Some(&v),
        &format!("{title}; final configuration after {total} shear steps (lab velocities at the last half step)"),
    )
    .map_err(io_err(&fin))?;
    if scene.output.plots && !plot_pts.is_empty() {
        draw_trace(&out_dir.join("trace.png"), &plot_pts, sched.stages.len())?;
    }
    let summary = RunSummary {
        engine: "granshear",
        engine_version: ENGINE_VERSION,
        units: UNITS,
        conventions: CONVENTIONS,
        scene: scene.clone(),
        contact: (*eng.ff.spec).clone(),
        n: eng.sys.n(),
        phi: eng.sys.phi(),
        box_l: eng.sys.space.l,
        preparation: prep,
        schedule: sched,
        stages,
        timing: Timing {
            prepare_s: prep_wall_s,
            shear_s,
            total_s: t_all.elapsed().as_secs_f64(),
            shear_steps: total,
            atom_steps_per_s: if shear_s > 0.0 {
                total as f64 * eng.sys.n() as f64 / shear_s
            } else {
                0.0
            },
            neighbor_builds: eng.nl.builds - builds0,
            threads: rayon::current_num_threads(),
        },
        out_dir: out_dir.to_path_buf(),
    };
    // One row per stage in the run-table schema of the analysis (`granshear fit ...`).
    let rows: Vec<RunRow> = summary
        .stages
        .iter()
        .map(|st| {
            let mut r = RunRow::new(
                summary.phi,
                st.gamma0,
                scene.delta(),
                summary.n as u64,
                scene.seed,
                st.omega,
                st.waveform,
            );
            let fin = |v: f64| v.is_finite().then_some(v);
            r.g_storage = fin(st.g_storage);
            r.g_loss = fin(st.g_loss);
            r.pressure = fin(st.p_mean);
            r.z = fin(st.z_mean);
            r.g_storage_err = fin(st.g_storage_se);
            r.cycles = Some(st.cycles - st.warmup);
            r.source = Some("granshear".into());
            r.contact_model = Some(eng.ff.model.to_string());
            r.contact_coeffs = Some(eng.ff.spec.coeffs_in_words().replace(',', ";"));
            r
        })
        .collect();
    let table = out_dir.join("runs.csv");
    write_run_table(&table, &rows).map_err(|e| RunError::Io {
        path: table.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    })?;
    let js = out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
    write_string_atomic(&js, &(text + "\n")).map_err(io_err(&js))?;
    Ok(summary)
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

/// The system and lab velocities `v` in the original id order, for output.
fn in_original_order<'a>(
    order: Option<&Reorder>,
    eng: &'a Engine,
    v: Vec<[f64; 3]>,
) -> (Cow<'a, System>, Vec<[f64; 3]>) {
    match order {
        Some(o) => (
            Cow::Owned(o.system_to_original(&eng.sys)),
            o.to_original(&v),
        ),
        None => (Cow::Borrowed(&eng.sys), v),
    }
}

/// trace.png: S against γ (the loop of the paper's Fig. st_ga), S(t) and P(t).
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
