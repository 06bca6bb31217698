//! `granshear reproduce`: the paper's presets on the sweep runner, analysed and reported.
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};

use granshear::run::reproduce::{self, Preset, Provenance, RunPlan};
use granshear::run::sweep::{self, Event, Outcome, SlurmOptions};

#[derive(Clone, Copy, ValueEnum)]
pub enum Emit {
    Slurm,
}

#[derive(Args)]
pub struct ReproduceArgs {
    /// tiny (<= 2 min, the test suite's), quick (<= 30 min on 2 cores), paper (the paper's set-up).
    #[arg(long)]
    preset: String,
    /// Output folder: the sweeps under it, REPORT.md and the PNGs in it (default: out/reproduce-<preset>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the paper preset locally in spite of its cost.
    #[arg(long)]
    yes: bool,
    /// Do not run: write one Slurm job array per sweep (then `granshear reproduce --report-only`).
    #[arg(long, value_enum)]
    emit: Option<Emit>,
    /// Seeds per cell in both sweeps instead of the preset's (a documented reduction, >= 2).
    #[arg(long)]
    seeds: Option<u64>,
    /// Seeds per cell of the collapse grid only (a documented reduction, >= 1).
    #[arg(long)]
    grid_seeds: Option<u64>,
    /// Only these N in the finite-size scaling (comma-separated; a documented reduction).
    #[arg(long, value_delimiter = ',')]
    fss_n: Option<Vec<u64>>,
    /// Seeds per cell of the Delta = 3/2 collapse grid only (a documented reduction, >= 1).
    #[arg(long)]
    hertz_grid_seeds: Option<u64>,
    /// Only these contact laws (comma-separated hooke, hertz; a documented reduction).
    #[arg(long, value_delimiter = ',')]
    laws: Option<Vec<String>>,
    /// Jammed threshold on P after the sequence [k d0^(Delta-2)] (App. A: 1e-6; a documented deviation).
    #[arg(long)]
    p_th: Option<f64>,
    /// Also run the N x omega trial of the exponent a (quick: N = 1000, 2000, 4000 x omega tau = 1e-3, 1e-4 at the smallest gamma0; tiny: a miniature).
    #[arg(long)]
    trial: bool,
    /// Run only these sweeps of the preset (comma-separated labels, e.g. trial_hooke), then report on every sweep under --out.
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<String>>,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    workers: Option<usize>,
    /// Bootstrap replicates of the collapse fit (0: none).
    #[arg(long, default_value_t = 100)]
    bootstrap: usize,
    /// Only analyse the sweeps already collected under --out (after a Slurm array).
    #[arg(long)]
    report_only: bool,
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Speed of this machine now [atom-steps/s]: one short N = 1000 shear on one thread.
fn measured_speed() -> Result<f64> {
    let dir = std::env::temp_dir().join(format!("granshear-speed-{}", std::process::id()));
    let text = "name = \"speed\"\nn = 1000\nphi = 0.66\ndelta = 1\nk = 1.0\neta = 1.0\ndt = 0.2\nseed = 1\n\n[preparation]\nmethod = \"fire\"\nke_threshold = 1e-14\nforce_tolerance = 1e-8\n\n[[stage]]\nprotocol = \"cosine\"\ngamma0 = 1e-3\nomega = 1e-1\ncycles = 10\n\n[output]\nsample_every = 100\n";
    let scene = granshear::run::scene::Scene::from_toml(text, &dir.join("speed.toml"))?;
    let s = granshear::run::run(&scene, &dir, &mut |_| {});
    let _ = std::fs::remove_dir_all(&dir);
    Ok(s?.timing.atom_steps_per_s)
}

pub fn run(a: ReproduceArgs) -> Result<()> {
    let t0 = Instant::now();
    let mut preset = Preset::by_name(&a.preset)?;
    if let Some(s) = a.seeds {
        preset = preset.with_seeds(s)?;
    }
    if let Some(t) = a.p_th {
        preset = preset.with_p_th(t)?;
    }
    if let Some(k) = a.grid_seeds {
        preset = preset.with_grid_seeds(k)?;
    }
    if let Some(k) = a.hertz_grid_seeds {
        preset = preset.with_hertz_grid_seeds(k)?;
    }
    if let Some(ns) = &a.fss_n {
        preset = preset.with_fss_n(ns)?;
    }
    if let Some(l) = &a.laws {
        preset = preset.with_laws(l)?;
    }
    if a.trial {
        preset = preset.with_trial()?;
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("reproduce-{}", preset.name)));
    let workers = a.workers.unwrap_or_else(cores);
    if workers == 0 {
        bail!("--workers 0: allowed an integer >= 1");
    }
    let atom = preset.atom_steps()?;
    let runs: usize = preset.manifests()?.iter().map(|(_, m)| m.runs.len()).sum();
    let load_now = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|t| t.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into());
    let mut speed_now = f64::NAN;
    if !a.report_only {
        let speed = measured_speed()?;
        speed_now = speed;
        let hours = atom as f64 / (speed * workers as f64) / 3600.0;
        println!(
            "preset {}: {runs} runs, {:.3e} shear atom-steps; at the measured {:.2e} atom-steps/s per core x {workers} workers: {:.2} h (preparation not included)",
            preset.name, atom as f64, speed, hours
        );
        if let Some(Emit::Slurm) = a.emit {
            let exe = std::env::current_exe()?;
            for (label, m) in preset.manifests()? {
                let dir = out.join(&label);
                sweep::init_folder(&dir, &m)?;
                let e = sweep::emit_slurm(
                    &dir,
                    &m,
                    &exe,
                    &SlurmOptions {
                        partition: None,
                        only_missing: false,
                        retry_failed: false,
                        runs_per_task: 1,
                        threads: 1,
                        speed: Some(speed),
                    },
                )?;
                println!("{label}: sbatch {}", e.script.display());
            }
            println!(
                "after the arrays: granshear sweep collect <each folder>, then granshear reproduce --preset {} --out {} --report-only",
                preset.name,
                out.display()
            );
            return Ok(());
        }
        if preset.name == "paper" && !a.yes {
            bail!("the paper preset costs {:.3e} atom-steps ({hours:.1} h here): pass --yes to run it locally, or --emit slurm", atom as f64);
        }
    }
    let tty = std::io::stderr().is_terminal();
    let done = AtomicUsize::new(0);
    let steps = AtomicU64::new(0);
    let last_pct = AtomicU64::new(0);
    let on_event = |e: Event<'_>| match e {
        Event::Advance { atom_steps } => {
            let s = steps.fetch_add(atom_steps, Ordering::SeqCst) + atom_steps;
            let pct = 100 * s / atom.max(1);
            if pct >= last_pct.load(Ordering::SeqCst) + 5 {
                last_pct.store(pct, Ordering::SeqCst);
                eprintln!(
                    "{pct} % of the shear atom-steps, {:.0} s",
                    t0.elapsed().as_secs_f64()
                );
            }
        }
        Event::Finished { id, outcome } => {
            let k = done.fetch_add(1, Ordering::SeqCst) + 1;
            if let Outcome::Failed { reason } = outcome {
                eprintln!("[{k}/{runs}] {id}: FAILED: {reason}");
            } else if tty {
                eprintln!("[{k}/{runs}] {id}: done");
            }
        }
        Event::Started { .. } => {}
    };
    let on_sweep = |label: &str, n: usize| eprintln!("sweep {label}: {n} runs");
    let laws = if a.report_only {
        reproduce::analyse(&preset, &out, a.bootstrap)?
    } else {
        reproduce::run(
            &preset,
            &RunPlan {
                out: &out,
                workers,
                threads: 1,
                bootstrap: a.bootstrap,
                on_event: &on_event,
                on_sweep: &on_sweep,
                only: a.only.as_deref(),
            },
        )?
    };
    let mut cmd = format!("granshear reproduce --preset {}", preset.name);
    if let Some(s) = a.seeds {
        cmd += &format!(" --seeds {s}");
    }
    if let Some(t) = a.p_th {
        cmd += &format!(" --p-th {t:e}");
    }
    if a.report_only {
        cmd += " --report-only";
    }
    if let Some(k) = a.grid_seeds {
        cmd += &format!(" --grid-seeds {k}");
    }
    if let Some(k) = a.hertz_grid_seeds {
        cmd += &format!(" --hertz-grid-seeds {k}");
    }
    if let Some(ns) = &a.fss_n {
        let v: Vec<String> = ns.iter().map(u64::to_string).collect();
        cmd += &format!(" --fss-n {}", v.join(","));
    }
    if let Some(l) = &a.laws {
        cmd += &format!(" --laws {}", l.join(","));
    }
    if a.trial {
        cmd += " --trial";
    }
    if let Some(o) = &a.only {
        cmd += &format!(" --only {}", o.join(","));
    }
    // Every invocation's wall time, its command, its measured speed and the load average at
    // its start, one line each: a preset resumed over several invocations states what all of
    // them cost, and a report regenerated with --report-only still does.
    let wall_file = out.join("wall_s.txt");
    if !a.report_only {
        let w = t0.elapsed().as_secs_f64();
        let mut t = std::fs::read_to_string(&wall_file).unwrap_or_default();
        if !t.is_empty() && !t.contains('\t') {
            // An older single-number file: keep its value as one invocation.
            t = format!("{}\tearlier invocation\tnan\tnan\n", t.trim());
        }
        t += &format!("{w}\t{cmd}\t{speed_now}\t{load_now}\n");
        std::fs::write(&wall_file, t)?;
    }
    let lines: Vec<Vec<String>> = std::fs::read_to_string(&wall_file)
        .unwrap_or_default()
        .lines()
        .map(|l| l.split('\t').map(str::to_string).collect())
        .collect();
    let wall: f64 = lines
        .iter()
        .filter_map(|l| l.first().and_then(|v| v.parse::<f64>().ok()))
        .sum();
    let wall = if lines.is_empty() { f64::NAN } else { wall };
    let wall_preset: f64 = lines
        .iter()
        .filter(|l| {
            // Only an invocation that ran the trial alone is left out; one that ran the
            // preset with it counts whole (its share cannot be told apart).
            l.get(1).is_none_or(|c| {
                c.split_whitespace().skip_while(|w| *w != "--only").nth(1) != Some("trial_hooke")
            })
        })
        .filter_map(|l| l.first().and_then(|v| v.parse::<f64>().ok()))
        .sum();
    let detail: Vec<String> = lines
        .iter()
        .map(|l| {
            format!(
                "{} s (`{}`, {} atom-steps/s per core measured at its start, load average {})",
                l.first()
                    .map_or("?", |v| v.as_str())
                    .parse::<f64>()
                    .map_or("?".into(), |v| format!("{v:.0}")),
                l.get(1).map_or("?", |v| v.as_str()),
                l.get(2)
                    .and_then(|v| v.parse::<f64>().ok())
                    .map_or("?".into(), |v| format!("{v:.2e}")),
                l.get(3).map_or("?", |v| v.as_str()),
            )
        })
        .collect();
    let mut prov = Provenance::gather(workers, 1, wall, cmd);
    prov.wall_detail = detail;
    prov.wall_preset_s = if lines.is_empty() {
        f64::NAN
    } else {
        wall_preset
    };
    let p = reproduce::write_report(&preset, &laws, &prov, &out)?;
    println!(
        "report: {} ({:.1} s)",
        p.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
