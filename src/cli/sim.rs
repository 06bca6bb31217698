//! `granshear run`, `prepare`, `info`: the simulation verbs.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use granshear::io::data::write_data;
use granshear::md::space::box_edge;
use granshear::run::scene::{PrepMethod, Scene};
use granshear::run::{self, Progress};
use granshear::shear::protocol::Schedule;

#[derive(Args)]
pub struct RunArgs {
    /// Scene file (TOML). Without one, the built-in quick scene runs.
    pub scene: Option<PathBuf>,
    /// Output folder (default: out/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct SceneArg {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output folder (default: out/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn load(path: Option<&Path>) -> Result<Scene> {
    match path {
        None => Ok(Scene::builtin()),
        Some(p) => Ok(Scene::load(p)?),
    }
}

/// A progress bar on stderr; indicatif hides it when stderr is not a terminal.
struct Bars {
    prep: Option<ProgressBar>,
    shear: Option<ProgressBar>,
}

impl Bars {
    fn new() -> Self {
        Self {
            prep: None,
            shear: None,
        }
    }
    fn update(&mut self, p: Progress) {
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

pub fn run(a: RunArgs) -> Result<()> {
    let scene = load(a.scene.as_deref())?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    let mut bars = Bars::new();
    let res = run::run(&scene, &out, &mut |p| bars.update(p));
    bars.finish();
    let s = res.with_context(|| format!("running scene \"{}\"", scene.name))?;
    let p = &s.preparation;
    println!(
        "prepared ({}): {} steps, {:.2} s, P = {:.6e}, Z = {:.4} ({} rattlers), max |F| = {:.2e}",
        p.method, p.steps, p.wall_s, p.pressure, p.z, p.rattlers, p.max_force
    );
    for st in &s.stages {
        println!(
            "stage {} ({}, gamma0 = {:e}, omega = {:.6e}, {} cycles, {} warm-up): G' = {:.6e}, G'' = {:.6e}, P = {:.6e}, Z = {:.4}",
            st.stage, st.waveform, st.gamma0, st.omega, st.cycles, st.warmup, st.g_storage, st.g_loss, st.p_mean, st.z_mean
        );
    }
    println!(
        "{} shear steps of {} grains in {:.2} s: {:.3e} atom-steps/s ({} threads, {} neighbour builds)",
        s.timing.shear_steps, s.n, s.timing.shear_s, s.timing.atom_steps_per_s, s.timing.threads, s.timing.neighbor_builds
    );
    println!("output in {}", out.display());
    Ok(())
}

pub fn prepare(a: SceneArg) -> Result<()> {
    let scene = load(Some(&a.scene))?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut bars = Bars::new();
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

pub fn info(a: SceneArg) -> Result<()> {
    let scene = load(Some(&a.scene))?;
    let (n, l, phi) = match scene.preparation.method {
        PrepMethod::File => {
            let path = scene.preparation.file.as_ref().expect("validated");
            let d = granshear::io::data::read_data(path)?;
            (d.system.n(), d.system.space.l, d.system.phi())
        }
        _ => {
            let n = scene.n.expect("validated") as usize;
            let ns = scene.species.diameters.len();
            let diam: Vec<f64> = granshear::prep::species_of(n, ns)
                .iter()
                .map(|&k| scene.species.diameters[k as usize])
                .collect();
            let phi = scene.phi.expect("validated");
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
    Ok(())
}
