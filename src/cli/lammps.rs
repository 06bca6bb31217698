//! `granshear lammps export` and `granshear analyze`: handing a scene to LAMMPS and reading
//! LAMMPS' output back with granshear's own analysis.
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use granshear::io::atomic::write_string_atomic;
use granshear::io::data::write_data;
use granshear::io::dump::read_dump;
use granshear::io::trace::write_cycles;
use granshear::lammps::analyze::analyze;
use granshear::lammps::deck::{command_line, write_deck};
use granshear::lammps::{coeffs_include, read_lammps_trace, DeckParams};
use granshear::plot::{write_figure, Panel, Series};
use granshear::run::scene::Scene;
use granshear::run::{self, ENGINE_VERSION};
use granshear::shear::protocol::Schedule;

#[derive(Subcommand)]
pub enum LammpsCmd {
    /// Write the packing, the species/contact include file and the deck for one scene,
    /// and print the exact lmp command line.
    Export(ExportArgs),
}

#[derive(Args)]
pub struct ExportArgs {
    /// Scene file (TOML) with exactly one stage.
    pub scene: PathBuf,
    /// Output folder (default: out/<scene name>/lammps).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct AnalyzeArgs {
    /// Trace file written by lammps_inputs/in.oscillatory_shear (`-var out`).
    pub trace: PathBuf,
    /// Optional dump file of the same run (id type diameter x y z): Z without rattlers.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Output folder (default: next to the trace, <trace>.analysis).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn lammps(c: LammpsCmd) -> Result<()> {
    match c {
        LammpsCmd::Export(a) => export(a),
    }
}

fn export(a: ExportArgs) -> Result<()> {
    let scene = Scene::load(&a.scene)?;
    if scene.stages.len() != 1 {
        bail!(
            "scene `{}` has {} stages: the LAMMPS deck runs one stage (protocol, gamma0, omega, cycles); export each stage as its own scene",
            scene.name,
            scene.stages.len()
        );
    }
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&scene.name).join("lammps"));
    let (eng, rep) = run::prepare(&scene, &mut |_| {})
        .with_context(|| format!("preparing scene \"{}\"", scene.name))?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let data = out.join("packing.data");
    write_data(
        &data,
        &eng.sys,
        None,
        &format!(
            "granshear {ENGINE_VERSION} packing of scene \"{}\" for LAMMPS",
            scene.name
        ),
    )?;
    let coeffs = out.join("coeffs.in");
    write_string_atomic(
        &coeffs,
        &coeffs_include(&eng.ff.spec, &eng.sys.species_diameters)?,
    )?;
    let (deck, hook) = write_deck(&out)?;
    let sched = Schedule::new(scene.dt, &scene.stage_specs());
    let st = &sched.stages[0];
    let every = if st.steps_per_cycle.is_multiple_of(scene.output.sample_every) {
        scene.output.sample_every
    } else {
        1
    };
    let rel = |p: &std::path::Path| PathBuf::from(p.file_name().expect("file name"));
    let params = DeckParams {
        data: rel(&data),
        model: eng.ff.model,
        coeffs: rel(&coeffs),
        gamma0: st.gamma0,
        omega: st.omega,
        steps: sched.total_steps(),
        protocol: st.waveform,
        dt: scene.dt,
        every,
        out: PathBuf::from("trace.txt"),
        skin: scene.neighbor.skin,
        sllod_force: scene.lammps_body_force,
        ramp: true,
        flip: false,
        hook: rel(&hook),
        dump_every: 0,
        dump: PathBuf::from("snap.dump"),
        final_data: Some(PathBuf::from("final.data")),
    };
    let args = params.args(&rel(&deck), std::path::Path::new("log.lammps"));
    let cmd = command_line("lmp", &args);
    let script = format!(
        "#!/usr/bin/env bash\n# LAMMPS run of granshear scene \"{}\" (written by granshear {ENGINE_VERSION} lammps export).\n# Many ranks: mpirun -np N lmp ... (the trace is the same to round-off).\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\n{} \"$@\"\n",
        scene.name,
        cmd.replacen("lmp", "${LMP:-lmp}", 1)
    );
    let sh = out.join("run_lammps.sh");
    write_string_atomic(&sh, &script)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&sh, std::fs::Permissions::from_mode(0o755))?;
    }
    println!(
        "packing: N = {}, phi = {:.6}, P = {:.6e}, Z = {:.4}; omega used {} ({} steps/cycle, {} steps)",
        rep.n,
        rep.phi,
        rep.pressure,
        rep.z,
        granshear::io::data::fmt17(st.omega),
        st.steps_per_cycle,
        sched.total_steps()
    );
    println!("wrote {}", out.display());
    println!("run LAMMPS in that folder with:\n  {cmd}");
    println!(
        "(or {}), then: granshear analyze {}",
        sh.display(),
        out.join("trace.txt").display()
    );
    Ok(())
}

pub fn analyze_cmd(a: AnalyzeArgs) -> Result<()> {
    let trace = read_lammps_trace(&a.trace)?;
    let frames = match &a.dump {
        Some(p) => Some(read_dump(p)?),
        None => None,
    };
    let res = analyze(&trace, frames.as_deref())
        .with_context(|| format!("analysing LAMMPS trace {}", a.trace.display()))?;
    let out = a.out.unwrap_or_else(|| {
        let mut p = a.trace.clone().into_os_string();
        p.push(".analysis");
        PathBuf::from(p)
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let title = format!(
        "granshear {ENGINE_VERSION} analysis of LAMMPS trace {} (N = {}, sampled every {} steps)",
        a.trace.display(),
        res.natoms,
        res.stride
    );
    write_cycles(&out.join("cycles.csv"), &title, &res.cycles)?;
    let js = serde_json::json!({
        "engine": "granshear", "engine_version": ENGINE_VERSION, "source": a.trace.display().to_string(),
        "lammps_parameters": trace.params, "units": run::UNITS, "conventions": run::CONVENTIONS,
        "natoms": res.natoms, "stride": res.stride, "omega_mismatch": res.omega_mismatch,
        "schedule": res.schedule, "stage": res.stage,
    });
    write_string_atomic(
        out.join("analysis.json"),
        &(serde_json::to_string_pretty(&js)? + "\n"),
    )?;
    let pts: Vec<(f64, f64, f64, f64)> = trace
        .rows
        .iter()
        .map(|r| (r.t, r.gamma, r.s, r.p))
        .collect();
    let stride = pts.len().div_ceil(20000).max(1);
    let sel: Vec<&(f64, f64, f64, f64)> = pts.iter().step_by(stride).collect();
    super::figure_or_warn(write_figure(
        &out.join("trace.png"),
        &[
            Panel::new("S against strain (LAMMPS)", "gamma", "S [k d0^(Delta-2)]")
                .with(Series::line("", sel.iter().map(|p| (p.1, p.2)).collect())),
            Panel::new("Shear stress (LAMMPS)", "t [tau]", "S [k d0^(Delta-2)]")
                .with(Series::line("", sel.iter().map(|p| (p.0, p.2)).collect())),
            Panel::new("Pressure (LAMMPS)", "t [tau]", "P [k d0^(Delta-2)]")
                .with(Series::line("", sel.iter().map(|p| (p.0, p.3)).collect())),
        ],
        3,
        (520, 420),
    ));
    if res.omega_mismatch > 1e-12 {
        eprintln!(
            "warning: omega = {} does not make a cycle a whole number of steps (relative mismatch {:.2e}); granshear lammps export avoids this",
            trace.param("omega").unwrap_or("?"),
            res.omega_mismatch
        );
    }
    let s = &res.stage;
    println!(
        "{} cycles ({}, gamma0 = {:e}, omega = {:.9e}): G' = {:.9e}, G'' = {:.9e}, P = {:.9e}, Z_all = {:.4}{}",
        res.cycles.len(),
        s.waveform.name(),
        s.gamma0,
        s.omega,
        s.g_storage,
        s.g_loss,
        s.p_mean,
        s.z_all_mean,
        if s.z_mean.is_finite() { format!(", Z = {:.4}", s.z_mean) } else { String::new() }
    );
    println!("output in {}", out.display());
    Ok(())
}
