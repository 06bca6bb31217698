//! docs/accuracy/REPORT.md and its figures, from the JSON results of the two studies
//! (`accuracy.json`, `stability.json` in the same folder): each study rewrites its JSON
//! and then the whole report, so running one study keeps the other's section.

use std::fmt::Write as _;
use std::path::Path;

use super::{method_name, AccuracyResult, StabilityResult, StudyError, LAMMPS, METHODS};
use crate::plot::{write_figure, Panel, Series, Style, GREY};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Write `v` as JSON at `dir/name` (atomically).
pub fn save<T: serde::Serialize>(dir: &Path, name: &str, v: &T) -> Result<(), StudyError> {
    std::fs::create_dir_all(dir.join("figures")).map_err(io(dir))?;
    let path = dir.join(name);
    let tmp = crate::io::atomic::partial_path(&path);
    let s = serde_json::to_string_pretty(v).expect("serialisable");
    std::fs::write(&tmp, s).map_err(io(&path))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

fn load<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, StudyError> {
    if !path.exists() {
        return Ok(None);
    }
    let s = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&s)
        .map(Some)
        .map_err(|e| StudyError::Parse {
            path: path.display().to_string(),
            msg: e.to_string(),
        })
}

/// Commit, versions, CPU and threads for the report header.
pub fn provenance() -> String {
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let dirty = std::process::Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .map(|o| !o.stdout.is_empty())
        .unwrap_or(false);
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    // The machine is shared: wall times mean little without the load they were taken at.
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into());
    format!(
        "granshear {} (commit {commit}{}), rustc-built release profile; CPU {cpu}; {} rayon threads; load average at the end {load} on {} cores",
        crate::run::ENGINE_VERSION,
        if dirty { ", uncommitted changes" } else { "" },
        rayon::current_num_threads(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    )
}

fn or_unrecorded(s: &str) -> &str {
    if s.is_empty() {
        "not recorded (results from before the provenance field)"
    } else {
        s
    }
}

/// Regenerate REPORT.md and the figures in `dir` from whatever results it holds.
pub fn write_report(dir: &Path, command: &str) -> Result<(), StudyError> {
    // A folder may hold only the JSON (copied from a study run elsewhere).
    std::fs::create_dir_all(dir.join("figures")).map_err(io(dir))?;
    let acc: Option<AccuracyResult> = load(&dir.join("accuracy.json"))?;
    let stab: Option<StabilityResult> = load(&dir.join("stability.json"))?;
    let cost: Option<super::cost::CostResult> = load(&dir.join("cost.json"))?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Speed against accuracy, and stability, per integrator\n"
    );
    let _ = writeln!(
        md,
        "Units: reduced, m = k = d0 = 1, τ = sqrt(m d0^(1−Δ)/k); moduli and pressure in k d0^(Δ−2), Δt in τ, wall time in s.\n"
    );
    let _ = writeln!(
        md,
        "Report written {} by `{command}` ({}).\n",
        crate::validate::report::now_utc(),
        provenance()
    );
    let _ = writeln!(
        md,
        "Regenerate: `granshear study accuracy` and `granshear study stability` (each rewrites its JSON here and \
         this report; `granshear study report` redraws from the JSON). Without options they run the issue's full \
         study: accuracy at N = 1000, ωτ = 1e-3, Δt ∈ {{0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.5}}, \
         Δ ∈ {{1, 3/2}}, φ ∈ {{0.66, 0.70}}, all four methods, and at the plastic amplitude 8 packings per (Δ, φ) at \
         Δt = 0.2, two runs at a time (58 min on the 2-core AMD EPYC VM, 97 on the Xeon; an interrupted study resumes from \
         `accuracy.partial.jsonl` in its folder); stability at N = 256 over the whole (Δ, φ, η) grid with 1e5 \
         steps at rest, two bisections at a time. `--small` is the test suite's version; each section below names the command that \
         produced it.\n\n\
         `granshear study cost` adds G′ against N and ω beside the Hessian G_lr, the skin against time and FIRE \
         against damped preparation.\n"
    );
    // Studies kept beside this one (each a folder with its own README.md and REPORT.md),
    // listed by their README's title.
    let mut kept: Vec<(String, String)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let readme = std::fs::read_to_string(e.path().join("README.md")).ok()?;
            let title = readme
                .lines()
                .next()?
                .trim_start_matches('#')
                .trim()
                .to_string();
            Some((name, title))
        })
        .collect();
    kept.sort();
    if !kept.is_empty() {
        let _ = writeln!(
            md,
            "Studies kept beside this one, each with its own report:"
        );
        for (name, title) in &kept {
            let _ = writeln!(md, "- [{title}]({name}/README.md)");
        }
        md.push('\n');
    }
    if let Some(a) = &acc {
        accuracy_section(dir, a, &mut md)?;
    }
    if let Some(s) = &stab {
        stability_section(dir, s, &mut md)?;
    }
    if let Some(c) = &cost {
        cost_section(dir, c, &mut md)?;
    }
    let path = dir.join("REPORT.md");
    let tmp = crate::io::atomic::partial_path(&path);
    std::fs::write(&tmp, md).map_err(io(&path))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

/// The methods of an accuracy result that have runs (a study may pick a few): granshear's
/// integrators, then LAMMPS.
fn method_names(a: &AccuracyResult) -> Vec<&'static str> {
    METHODS
        .iter()
        .map(|m| method_name(*m))
        .chain([LAMMPS])
        .filter(|n| {
            a.points.iter().any(|p| p.method == *n) || a.plastic.iter().any(|p| p.method == *n)
        })
        .collect()
}

/// The paper's time step (Δt = 0.2 τ), as the studies store it.
fn at_paper_dt(dt: f64) -> bool {
    (dt - 0.2).abs() < 1e-12
}

/// The paper's choice of scheme and step: `sllod` at Δt = 0.2, the ring on the charts and
/// the yardstick of the default-integrator verdict.
fn is_paper_choice(method: &str, dt: f64) -> bool {
    method == "sllod" && at_paper_dt(dt)
}

/// The results (`file`, e.g. `accuracy.json`) of the studies kept in subfolders of `dir`,
/// by folder name; a subfolder without that file, or with one this build cannot read, is
/// not a kept study of that kind.
fn kept_results<T: serde::de::DeserializeOwned>(dir: &Path, file: &str) -> Vec<(String, T)> {
    let mut v: Vec<(String, T)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let text = std::fs::read_to_string(e.path().join(file)).ok()?;
            let r = serde_json::from_str(&text).ok()?;
            Some((e.file_name().to_string_lossy().to_string(), r))
        })
        .collect();
    v.sort_by(|x, y| x.0.cmp(&y.0));
    v
}

/// The CPU a study ran on, short (`Xeon`, `AMD EPYC`), from its provenance line
/// (`…; CPU Intel(R) Xeon(R) Processor; …`); `unrecorded` when the line names none.
fn cpu_of(provenance: &str) -> String {
    let Some(cpu) = provenance
        .split(';')
        .find_map(|part| part.trim().strip_prefix("CPU "))
    else {
        return "unrecorded".into();
    };
    if cpu.contains("Xeon") {
        "Xeon".into()
    } else {
        cpu.replace("(R)", "")
            .replace("Processor", "")
            .trim()
            .to_string()
    }
}

/// Whether a kept study's plastic runs are comparable with this one's: the same grains,
/// amplitude and frequency (a kept study at another ω answers another question).
fn same_plastic_setup(a: &AccuracyResult, k: &AccuracyResult) -> bool {
    k.cfg.n == a.cfg.n && k.cfg.omega == a.cfg.omega && k.cfg.plastic_gamma0 == a.cfg.plastic_gamma0
}

/// Whether a kept study's plastic reference in (Δ, φ) is this study's own: the same Δt and
/// packings, and the same bits of every mean (the runs are deterministic).
fn same_plastic_reference(a: &AccuracyResult, k: &AccuracyResult, delta: f64, phi: f64) -> bool {
    let find = |r: &AccuracyResult| {
        r.plastic_reference
            .iter()
            .find(|p| p.delta == delta && p.phi == phi)
            .map(|p| {
                (
                    p.dt.to_bits(),
                    p.seeds,
                    [p.g_storage.mean, p.g_loss.mean, p.pressure.mean].map(f64::to_bits),
                )
            })
    };
    let own = find(a);
    a.cfg.seed == k.cfg.seed && own.is_some() && own == find(k)
}

/// One row of the plastic table (the reference's errors are zero and it says so).
fn plastic_row(p: &super::PlasticPoint) -> String {
    format!(
        "| {} | {} | {}{} | {} | {} | {:.5e} ± {:.1e} | {:.2e} ({:.1e}) | {:.5e} ± {:.1e} | {:.2e} ({:.1e}) | {:.5e} ± {:.1e} | {:.2e} ({:.1e}) | {:.3} |",
        p.delta,
        p.phi,
        p.method,
        if p.err == [0.0; 3] && p.floor == [0.0; 3] { " (reference)" } else { "" },
        p.dt,
        p.seeds,
        p.g_storage.mean,
        p.g_storage.se,
        p.err[0],
        p.floor[0],
        p.g_loss.mean,
        p.g_loss.se,
        p.err[1],
        p.floor[1],
        p.pressure.mean,
        p.pressure.se,
        p.err[2],
        p.floor[2],
        p.wall_per_cycle
    )
}

/// `sllod` against LAMMPS at Δt = 0.2 in one (Δ, φ) cell of the plastic amplitude: the
/// seed counts, and G′, G″, P as means ± s.e. with their difference in combined s.e.
fn sllod_vs_lammps(a: &AccuracyResult, delta: f64, phi: f64) -> Option<(String, String)> {
    let find = |m: &str| {
        a.plastic
            .iter()
            .find(|p| p.method == m && p.delta == delta && p.phi == phi && at_paper_dt(p.dt))
    };
    let (g, l) = (find("sllod")?, find(LAMMPS)?);
    let line: Vec<String> = [
        ("G′", g.g_storage, l.g_storage),
        ("G″", g.g_loss, l.g_loss),
        ("P", g.pressure, l.pressure),
    ]
    .iter()
    .map(|(n, x, y)| {
        let d = (x.mean - y.mean).abs();
        let se = (x.se.powi(2) + y.se.powi(2)).sqrt();
        format!(
            "{n}: {:.5e} ± {:.1e} against {:.5e} ± {:.1e}, |Δ| = {:.2} combined s.e. ({})",
            x.mean,
            x.se,
            y.mean,
            y.se,
            d / se,
            if d <= se {
                "within"
            } else if d <= 2.0 * se {
                "within 2"
            } else {
                "outside 2"
            }
        )
    })
    .collect();
    Some((
        format!("{} and {} seeds", g.seeds, l.seeds),
        line.join("; "),
    ))
}

/// Steps per cycle of a study run at (ω, Δt), as both codes snap it.
fn lammps_cycle_steps(omega: f64, dt: f64) -> u64 {
    use crate::shear::protocol::{Schedule, StageSpec, Waveform};
    Schedule::new(
        dt,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0: 1e-4,
            omega,
            cycles: 1,
            warmup: 0,
        }],
    )
    .stages[0]
        .steps_per_cycle
}

fn accuracy_section(dir: &Path, a: &AccuracyResult, md: &mut String) -> Result<(), StudyError> {
    let c = &a.cfg;
    let _ = writeln!(md, "## Error against cost\n");
    let _ = writeln!(md, "Run on: {}.\n", or_unrecorded(&a.provenance));
    let _ = writeln!(
        md,
        "N = {}, φ ∈ {:?}, Δ ∈ {:?}, η = 1, cosine shear at γ0 = {:e}, ωτ = {:e}: one warm-up and one measured cycle per run, \
         Δt ∈ {:?}. Reference: {} on the same packing. {} Study wall time {:.0} s.\n",
        c.n,
        c.phis,
        c.laws,
        c.gamma0,
        c.omega,
        c.dts,
        if a.reference.is_empty() {
            format!("the trapezoidal scheme at Δt = {}", a.reference_dt)
        } else {
            a.reference.clone()
        },
        if c.jobs > 1 {
            format!(
                "Runs went {} at a time, each on one core (N = {} runs inline on one thread; LAMMPS on one rank), \
                 each timed by its own step loop.",
                c.jobs, c.n
            )
        } else {
            "One run at a time.".to_string()
        },
        a.wall_s
    );
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let _ = writeln!(
        md,
        "Command: `granshear study accuracy --n {} --omega {} --phi {} --delta {} --dt {}{}{}{} --jobs {}`.\n",
        c.n,
        c.omega,
        list(&c.phis),
        list(&c.laws),
        list(&c.dts),
        if c.lammps { "" } else { " --no-lammps" },
        if c.plastic_seeds > 0 {
            format!(
                " --plastic-seeds {} --plastic-dt {}{}{}{}",
                c.plastic_seeds,
                list(&c.plastic_dts),
                if c.plastic_phis.is_empty() {
                    String::new()
                } else {
                    format!(" --plastic-phi {}", list(&c.plastic_phis))
                },
                if c.plastic_laws.is_empty() {
                    String::new()
                } else {
                    format!(" --plastic-delta {}", list(&c.plastic_laws))
                },
                c.plastic_ref_dt
                    .map_or(String::new(), |d| format!(" --plastic-ref-dt {d}"))
            )
        } else {
            " --plastic-seeds 0".into()
        },
        if c.methods.is_empty() {
            String::new()
        } else {
            format!(" --methods {}", c.methods.join(","))
        },
        c.jobs
    );
    if c.lammps {
        let every_step: Vec<String> = c
            .dts
            .iter()
            .filter(|&&dt| {
                let n = lammps_cycle_steps(c.omega, dt);
                n / super::lammps::stride(n) > 400
            })
            .map(|dt| dt.to_string())
            .collect();
        let _ = writeln!(
            md,
            "LAMMPS' time is its own loop time, which includes writing its trace. The trace is written every `s` steps, \
             `s` the largest divisor of the cycle's n steps not above n/200, so that the cycle integrals are exact; where n \
             has no divisor near n/200 the trace is written (nearly) every step{}. That costs LAMMPS ≈ 15 % more per step \
             (6000 steps at N = 1000, Δt = 0.2: 2.10–2.13 s with the trace every step against 1.83–1.86 s every 150 steps; \
             {}).\n",
            if every_step.is_empty() {
                ": at none of this study's Δt".to_string()
            } else {
                format!(": here at Δt ∈ {{{}}}", every_step.join(", "))
            },
            if a.lammps_hook {
                "the study's hook leaves out the trace's contact count, which cost another 5–13 %"
            } else {
                "this study predates the hook that leaves out the trace's contact count: its LAMMPS times include \
                 `compute contact/atom` on every written step, another 5–13 %"
            }
        );
    }
    let _ = writeln!(
        md,
        "![error against cost](figures/accuracy.png)\n\nOne row per (Δ, φ); runs with an error above 50 % (unstable) are in the table only.\n"
    );
    let _ = writeln!(
        md,
        "| Δ | φ | method | Δt | G′ | err G′ | G″ | err G″ | P | err P | s/cycle |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for p in &a.points {
        let _ =
            writeln!(
            md,
            "| {} | {} | {} | {} | {:.6e} | {:.2e} | {:.6e} | {:.2e} | {:.6e} | {:.2e} | {:.3} |",
            p.delta, p.phi, p.method, p.dt, p.g_storage, p.err_g_storage, p.g_loss, p.err_g_loss,
            p.pressure, p.err_pressure, p.wall_per_cycle
        );
    }
    // Which runs are on the error–cost Pareto front (no other run both faster and more
    // accurate), per case and quantity: the chart's verdict in words.
    let _ = writeln!(
        md,
        "\n### Pareto front\n\nRuns that no other run beats in both wall time and error (fastest first; runs with an error above 50 % left out):\n"
    );
    for &delta in &c.laws {
        for &phi in &c.phis {
            for (q, name) in [(0, "G′"), (1, "G″"), (2, "P")] {
                let pts: Vec<(&super::AccuracyPoint, f64)> = a
                    .points
                    .iter()
                    .filter(|p| p.delta == delta && p.phi == phi && p.finite)
                    .map(|p| (p, [p.err_g_storage, p.err_g_loss, p.err_pressure][q]))
                    .filter(|(_, e)| *e < 0.5)
                    .collect();
                let mut front: Vec<_> = pts
                    .iter()
                    .filter(|(p, e)| {
                        !pts.iter().any(|(o, f)| {
                            o.wall_per_cycle <= p.wall_per_cycle
                                && f <= e
                                && (o.wall_per_cycle < p.wall_per_cycle || f < e)
                        })
                    })
                    .collect();
                front.sort_by(|x, y| x.0.wall_per_cycle.total_cmp(&y.0.wall_per_cycle));
                let list: Vec<String> = front
                    .iter()
                    .map(|(p, e)| {
                        format!(
                            "{} Δt {} ({:.2e}, {:.3} s)",
                            p.method, p.dt, e, p.wall_per_cycle
                        )
                    })
                    .collect();
                let _ = writeln!(md, "- Δ = {delta}, φ = {phi}, {name}: {}", list.join("; "));
            }
        }
    }
    default_verdict(md, c, a);
    let exact = (-std::f64::consts::PI).exp();
    let _ = writeln!(
        md,
        "\n### Two-grain restitution\n\nHooke, η = 1, v0 = 0.1 d0/τ, 40 onset phases spread over one step; exact e^(−π) = {exact:.6}.\n"
    );
    let _ = writeln!(
        md,
        "| method | Δt | mean e | min e | max e |\n|---|---|---|---|---|"
    );
    for r in &a.restitution {
        let _ = writeln!(
            md,
            "| {} | {} | {:.6} | {:.6} | {:.6} |",
            r.method, r.dt, r.mean, r.min, r.max
        );
    }
    md.push('\n');

    // Figure: error against cost, one row per (Δ, φ), one column per quantity, colour =
    // method. Runs with an error above 50 % (blown up) are in the table only.
    let names = method_names(a);
    let mut panels = Vec::new();
    for &delta in &c.laws {
        for &phi in &c.phis {
            for (q, name) in [(0, "G'"), (1, "G''"), (2, "P")] {
                let mut pan = Panel::new(
                    format!("{name}: Delta = {delta}, phi = {phi}"),
                    "wall time per cycle [s]",
                    format!("|{name} - {name}_ref| / {name}_ref"),
                )
                .log_x()
                .log_y();
                let err =
                    |p: &super::AccuracyPoint| [p.err_g_storage, p.err_g_loss, p.err_pressure][q];
                let here: Vec<&super::AccuracyPoint> = a
                    .points
                    .iter()
                    .filter(|p| {
                        p.delta == delta && p.phi == phi && p.finite && err(p) < 0.5 && err(p) > 0.0
                    })
                    .collect();
                for (k, m) in names.iter().enumerate() {
                    let pts: Vec<(f64, f64)> = here
                        .iter()
                        .filter(|p| p.method == *m)
                        .map(|p| (p.wall_per_cycle, err(p)))
                        .collect();
                    let label = if *m == LAMMPS {
                        "LAMMPS itself (loop time)"
                    } else {
                        m
                    };
                    pan.push(Series::new(label, pts, Style::LinePoints).with_color(k));
                }
                let paper: Vec<(f64, f64)> = here
                    .iter()
                    .filter(|p| is_paper_choice(&p.method, p.dt))
                    .map(|p| (p.wall_per_cycle, err(p)))
                    .collect();
                if !paper.is_empty() {
                    pan.push(Series::new("paper: sllod, dt = 0.2", paper, Style::Ring));
                }
                let (lo, hi) = here
                    .iter()
                    .map(|p| err(p))
                    .fold((f64::INFINITY, 0.0f64), |(l, h), e| (l.min(e), h.max(e)));
                if hi > 0.0 {
                    // Two decades of headroom: the legend (upper right) sits there.
                    pan.y_range = Some((
                        10f64.powf(lo.log10().floor()) * 0.999_999,
                        10f64.powf(hi.log10().ceil() + 2.0) * 1.000_001,
                    ));
                }
                panels.push(pan);
            }
        }
    }
    write_figure(
        &dir.join("figures").join("accuracy.png"),
        &panels,
        3,
        (560, 420),
    )?;
    let mut panels = Vec::new();
    panels.push(restitution_panel(
        "two-grain restitution e(dt)".into(),
        &a.restitution,
        ("exp(-pi)", exact),
    ));
    if !a.hertz_restitution.is_empty() {
        panels.push(restitution_panel(
            format!(
                "Hertz two-grain restitution, v0 = {}",
                super::two_grain::HERTZ_V0
            ),
            &a.hertz_restitution,
            ("converged (dt = 1e-3)", a.hertz_reference),
        ));
    }
    write_figure(
        &dir.join("figures").join("restitution.png"),
        &panels,
        panels.len(),
        (720, 520),
    )?;
    if !a.hertz_restitution.is_empty() {
        hertz_section(dir, a, md)?;
    }
    if !a.plastic.is_empty() {
        plastic_section(dir, a, md)?;
    }
    Ok(())
}

/// e(Δt) per scheme: the phase-averaged mean as a line, the band over onset phases as bars
/// (phases that stuck are left out of both), and the exact or converged value as a guide.
fn restitution_panel(
    title: String,
    all: &[super::Restitution],
    (label, exact): (&str, f64),
) -> Panel {
    let mut pe = Panel::new(title, "dt [tau]", "e").log_x();
    let of = |m: &str| -> Vec<&super::Restitution> {
        all.iter()
            .filter(|r| r.method == m && r.mean.is_finite())
            .collect()
    };
    // Largest relative difference of mean, min and max between two methods at the same
    // Δt values (`None` where they ran different Δt).
    let diff = |a: &[&super::Restitution], b: &[&super::Restitution]| -> Option<f64> {
        if a.len() != b.len() || a.is_empty() {
            return None;
        }
        a.iter().zip(b).try_fold(0.0f64, |d, (x, y)| {
            let rel = |u: f64, v: f64| (u - v).abs() / v.abs().max(f64::MIN_POSITIVE);
            (x.dt == y.dt).then(|| {
                d.max(rel(x.mean, y.mean))
                    .max(rel(x.min, y.min))
                    .max(rel(x.max, y.max))
            })
        })
    };
    // A method whose results equal a later-drawn one's (`sllod` and the `lammps`
    // integrator share the lagged dashpot) would vanish under it: it is drawn last,
    // dashed, and its label says so.
    let mut on_top = Vec::new();
    for (k, m) in METHODS.iter().enumerate() {
        let rs = of(method_name(*m));
        let same = METHODS[k + 1..].iter().find_map(|o| {
            let d = diff(&rs, &of(method_name(*o)))?;
            (d < 1e-9).then(|| (method_name(*o), d))
        });
        let mean: Vec<(f64, f64)> = rs.iter().map(|r| (r.dt, r.mean)).collect();
        if let Some((o, d)) = same {
            on_top.push(
                Series::guide(
                    format!("{} mean and band = {o}'s (to {d:.0e})", method_name(*m)),
                    mean,
                )
                .with_color(k),
            );
            continue;
        }
        pe.push(
            Series::new(format!("{} mean", method_name(*m)), mean, Style::LinePoints).with_color(k),
        );
        pe.push(
            Series::new(
                format!("{} band", method_name(*m)),
                rs.iter().map(|r| (r.dt, 0.5 * (r.min + r.max))).collect(),
                Style::Points,
            )
            .with_errors(rs.iter().map(|r| 0.5 * (r.max - r.min)).collect())
            .with_color(k),
        );
    }
    let (lo, hi) = all.iter().fold((f64::INFINITY, 0.0f64), |(l, h), r| {
        (l.min(r.dt), h.max(r.dt))
    });
    pe.push(Series::guide(label, vec![(lo, exact), (hi, exact)]));
    for sr in on_top {
        pe.push(sr);
    }
    // Headroom above the data for the legend (drawn at the upper right).
    let top = all
        .iter()
        .map(|r| r.max)
        .filter(|x| x.is_finite())
        .fold(exact, f64::max);
    pe.y_range = Some((0.0, 1.6 * top));
    pe
}

fn hertz_section(dir: &Path, a: &AccuracyResult, md: &mut String) -> Result<(), StudyError> {
    let v0 = super::two_grain::HERTZ_V0;
    let _ = writeln!(
        md,
        "### Hertz restitution and the stuck pair\n\n\
         Hertz (force δ^(3/2) + η δ̇, η = 1) separates only above an impact speed of about 4.4 d0/τ. At v0 = {v0} \
         (grains of diameter 10, so that the overlap of about 3 d0 keeps the centres apart; the paper's force does not \
         depend on the diameter), 20 onset phases per Δt; converged e = {:.6} (trapezoid, Δt = 1e-3, checked against an \
         RK4 solution of the pair's ODE in the unit tests). \"stuck\": phases whose pair was still touching 40 τ after \
         contact (the lagged dashpot removed so much energy that the grains never separated).\n",
        a.hertz_reference
    );
    let _ = writeln!(
        md,
        "| method | Δt | mean e | min e | max e | stuck | (mean − converged)/converged |\n|---|---|---|---|---|---|---|"
    );
    for r in &a.hertz_restitution {
        let _ = writeln!(
            md,
            "| {} | {} | {:.6} | {:.6} | {:.6} | {} | {:+.2e} |",
            r.method,
            r.dt,
            r.mean,
            r.min,
            r.max,
            r.stuck,
            (r.mean - a.hertz_reference) / a.hertz_reference
        );
    }
    let _ = writeln!(
        md,
        "\n![restitution](figures/restitution.png)\n\n\
         Below the threshold (v0 = 1, diameter 1) the pair sticks and the overlap creeps out overdamped: \
         η δ̇ = −k δ^(3/2), so d(δ^(−1/2))/dt = k/(2η) and δ → (2η/(k t))². The slope of δ^(−1/2) over \
         t = 200 … 400 τ against k/(2η) (the remainder above 1 is the pair's inertia, which decays as 1/t; \
         what a scheme changes is the difference from the small-Δt value):\n"
    );
    let _ = writeln!(md, "| method | Δt | slope / (k/2η) |\n|---|---|---|");
    for c in &a.creep {
        let _ = writeln!(md, "| {} | {} | {:.6} |", c.method, c.dt, c.slope_ratio);
    }
    let _ = writeln!(md, "\n![creep](figures/creep.png)\n");
    let mut pan = Panel::new(
        "stuck Hertz pair, v0 = 1: overlap against time",
        "t [tau]",
        "overlap delta [d0]",
    )
    .log_x()
    .log_y();
    for (k, c) in a.creep.iter().enumerate() {
        pan.push(
            Series::new(
                format!("{} dt = {}", c.method, c.dt),
                c.samples.clone(),
                Style::Line,
            )
            .with_color(k),
        );
    }
    let (t0, t1) = a
        .creep
        .iter()
        .flat_map(|c| c.samples.iter())
        .fold((f64::INFINITY, 0.0f64), |(l, h), p| {
            (l.min(p.0), h.max(p.0))
        });
    if t1 > 0.0 {
        let g: Vec<(f64, f64)> = (0..=40)
            .map(|i| {
                let t = (t0.max(5.0)) * (t1 / t0.max(5.0)).powf(i as f64 / 40.0);
                (t, (2.0 / t).powi(2))
            })
            .collect();
        pan.push(Series::guide("(2 eta / k t)^2", g));
    }
    write_figure(
        &dir.join("figures").join("creep.png"),
        &[pan],
        1,
        (720, 520),
    )?;
    Ok(())
}

fn plastic_section(dir: &Path, a: &AccuracyResult, md: &mut String) -> Result<(), StudyError> {
    let c = &a.cfg;
    let _ = writeln!(
        md,
        "## The plastic amplitude\n\n\
         γ0 = {}, ωτ = {:e}, N = {}: rearrangements are chaotic, so each (method, Δt) runs on the same {} FIRE packings \
         (seeds {} …) as the reference (trapezoid at Δt = {}), and the error is that of the mean over packings; its \
         floor is the combined standard error of the two means: an error below its floor is no measured difference. \
         LAMMPS runs the same packings (the project's deck, pinned LAMMPS).\n",
        c.plastic_gamma0,
        c.omega,
        c.n,
        c.plastic_seeds,
        c.seed,
        a.plastic_reference.first().map_or(f64::NAN, |p| p.dt)
    );
    let _ = writeln!(
        md,
        "| Δ | φ | method | Δt | seeds | G′ | err G′ (floor) | G″ | err G″ (floor) | P | err P (floor) | s/cycle |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for p in a.plastic_reference.iter().chain(a.plastic.iter()) {
        let _ = writeln!(md, "{}", plastic_row(p));
    }
    // Time steps that studies kept beside this one ran at the same amplitude, frequency and
    // size, so that every plastic Δt measured is in one table; those whose reference is
    // this study's own (the same packings and reference run, hence the same bits) also go
    // on the chart.
    let kept = kept_results::<AccuracyResult>(dir, "accuracy.json");
    let same_run = |p: &super::PlasticPoint, q: &super::PlasticPoint| {
        (&p.method, p.delta, p.phi, p.dt) == (&q.method, q.delta, q.phi, q.dt)
    };
    let mut extra = String::new();
    // Charted points with the study each came from (0: this one, k: the k-th of `sources`),
    // so that only points of one study (one machine, one load) are joined by a line.
    let mut charted: Vec<(super::PlasticPoint, usize)> =
        a.plastic.iter().map(|p| (p.clone(), 0)).collect();
    let mut sources: Vec<(String, String)> = vec![(String::new(), cpu_of(&a.provenance))];
    // A kept point is listed when this study lacks its (method, Δt) or has it over fewer
    // packings; a kept reference when it is over more packings than this one's (the
    // 8-packing means are good only to their 2–5 % standard error, docs/accuracy/plastic_24).
    let seeds_here = |p: &super::PlasticPoint, v: &[super::PlasticPoint]| {
        v.iter()
            .filter(|q| same_run(p, q))
            .map(|q| q.seeds)
            .max()
            .unwrap_or(0)
    };
    for (name, k) in kept.iter().filter(|(_, k)| same_plastic_setup(a, k)) {
        for p in k
            .plastic_reference
            .iter()
            .filter(|p| p.seeds > seeds_here(p, &a.plastic_reference))
            .chain(
                k.plastic
                    .iter()
                    .filter(|p| p.seeds > seeds_here(p, &a.plastic)),
            )
        {
            let same = same_plastic_reference(a, k, p.delta, p.phi);
            let _ = writeln!(
                extra,
                "{} [{name}/]({name}/README.md) | {} |",
                plastic_row(p),
                if same { "this study's" } else { "its own" }
            );
            if same && !charted.iter().any(|(q, _)| same_run(p, q)) {
                let src = match sources.iter().position(|(n, _)| n == name) {
                    Some(i) => i,
                    None => {
                        sources.push((name.clone(), cpu_of(&k.provenance)));
                        sources.len() - 1
                    }
                };
                charted.push((p.clone(), src));
            }
        }
    }
    charted.sort_by(|x, y| x.0.dt.total_cmp(&y.0.dt));
    if !extra.is_empty() {
        let _ = writeln!(
            md,
            "\n### Time steps measured in the studies kept beside this one\n\n\
             The same γ0, ω and N: every (method, Δt) this study lacks, or has over fewer packings, \
             and every reference over more packings than this one's. Each is against its own \
             study's reference (the trapezoid at its Δt on that study's packings); where that \
             reference is this study's, bit for bit (the same packings and reference run), the \
             points are also on the chart below.\n"
        );
        let _ = writeln!(
            md,
            "| Δ | φ | method | Δt | seeds | G′ | err G′ (floor) | G″ | err G″ (floor) | P | err P (floor) | s/cycle | study | reference |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        md.push_str(&extra);
    }
    // granshear's sllod against LAMMPS at Δt = 0.2, statistically; a cell that a study kept
    // beside this one ran with more packings gets that study's comparison too.
    let _ = writeln!(md, "\n### granshear `sllod` against LAMMPS at Δt = 0.2\n");
    for &delta in &c.laws {
        for &phi in &c.phis {
            if let Some((seeds, line)) = sllod_vs_lammps(a, delta, phi) {
                let _ = writeln!(md, "- Δ = {delta}, φ = {phi} ({seeds}): {line}");
                for (name, k) in kept.iter().filter(|(_, k)| same_plastic_setup(a, k)) {
                    if let Some((more, line)) = sllod_vs_lammps(k, delta, phi) {
                        let n = |r: &AccuracyResult| {
                            r.plastic
                                .iter()
                                .find(|p| p.delta == delta && p.phi == phi)
                                .map_or(0, |p| p.seeds)
                        };
                        if n(k) > n(a) {
                            let _ = writeln!(
                                md,
                                "  - with more packings in [{name}/]({name}/README.md) ({more}): {line}"
                            );
                        }
                    }
                }
            }
        }
    }
    let _ = writeln!(md, "\n![plastic amplitude](figures/plastic.png)\n");
    let _ = writeln!(
        md,
        "Each point is a (method, Δt), labelled with its Δt; a filled circle is an error above its \
         floor (the combined standard error of the two means, in the tables above), an open one an \
         error below it (no measured difference). The ring marks the paper's choice (`sllod`, \
         Δt = 0.2). Lines join only the points of one study: wall times from different machines \
         and loads do not share one time axis, and a Δt marked * comes from a kept study timed on \
         another CPU than this study's {} ({}).\n",
        sources[0].1,
        {
            let other: Vec<String> = sources[1..]
                .iter()
                .filter(|(_, cpu)| *cpu != sources[0].1)
                .map(|(name, cpu)| format!("[{name}/]({name}/README.md) on the {cpu}"))
                .collect();
            if other.is_empty() {
                "none here".to_string()
            } else {
                other.join(", ")
            }
        }
    );
    let names = method_names(a);
    let mut panels = Vec::new();
    // One row per (Δ, φ) that has plastic runs (`--plastic-phi/--plastic-delta` may pick a few).
    let cells: Vec<(f64, f64)> = a
        .plastic_reference
        .iter()
        .map(|r| (r.delta, r.phi))
        .collect();
    for &(delta, phi) in &cells {
        for (q, name) in [(0, "G'"), (1, "G''"), (2, "P")] {
            let mut pan = Panel::new(
                format!(
                    "gamma0 = {}: {name}, Delta = {delta}, phi = {phi}",
                    c.plastic_gamma0
                ),
                "wall time per cycle [s]",
                format!("|<{name}> - <{name}>_ref| / <{name}>_ref"),
            )
            .log_x()
            .log_y()
            .legend_outside();
            let here: Vec<&(super::PlasticPoint, usize)> = charted
                .iter()
                .filter(|(p, _)| {
                    p.delta == delta && p.phi == phi && p.err[q] > 0.0 && p.err[q] < 0.5
                })
                .collect();
            for (k, m) in names.iter().enumerate() {
                let mut labelled = false;
                for src in 0..sources.len() {
                    let ps: Vec<&super::PlasticPoint> = here
                        .iter()
                        .filter(|(p, s)| p.method == *m && *s == src)
                        .map(|(p, _)| p)
                        .collect();
                    if ps.is_empty() {
                        continue;
                    }
                    let elsewhere = sources[src].1 != sources[0].1;
                    if !labelled {
                        // The legend entry, whether the method's points are filled or open.
                        pan.push(Series::points(*m, vec![]).with_color(k));
                        labelled = true;
                    }
                    if ps.len() > 1 {
                        pan.push(
                            Series::line(
                                "",
                                ps.iter().map(|p| (p.wall_per_cycle, p.err[q])).collect(),
                            )
                            .with_color(k),
                        );
                    }
                    for (resolved, style) in [(true, Style::Points), (false, Style::Hollow)] {
                        let sel: Vec<&&super::PlasticPoint> = ps
                            .iter()
                            .filter(|p| (p.err[q] >= p.floor[q]) == resolved)
                            .collect();
                        if sel.is_empty() {
                            continue;
                        }
                        pan.push(
                            Series::new(
                                "",
                                sel.iter().map(|p| (p.wall_per_cycle, p.err[q])).collect(),
                                style,
                            )
                            .with_point_labels(
                                sel.iter()
                                    .map(|p| {
                                        format!("{}{}", p.dt, if elsewhere { "*" } else { "" })
                                    })
                                    .collect(),
                            )
                            .with_color(k),
                        );
                    }
                }
            }
            let paper: Vec<(f64, f64)> = here
                .iter()
                .filter(|(p, s)| *s == 0 && is_paper_choice(&p.method, p.dt))
                .map(|(p, _)| (p.wall_per_cycle, p.err[q]))
                .collect();
            // Legend entries only for what the panel shows.
            if !paper.is_empty() {
                pan.push(Series::new("paper: sllod, dt = 0.2", paper, Style::Ring));
            }
            if here.iter().any(|(p, _)| p.err[q] < p.floor[q]) {
                pan.push(
                    Series::new("open: below its floor", vec![], Style::Hollow).with_color(GREY),
                );
            }
            let vals: Vec<f64> = here
                .iter()
                .flat_map(|(p, _)| [p.err[q], p.err[q] + p.floor[q]])
                .filter(|x| *x > 0.0 && x.is_finite())
                .collect();
            if !vals.is_empty() {
                let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = vals.iter().cloned().fold(0.0, f64::max);
                // Whole decades; the top one leaves room for the Δt labels above the points.
                pan.y_range = Some((
                    10f64.powf(lo.log10().floor()) * 0.999_999,
                    10f64.powf((hi * 1.5).log10().ceil()) * 1.000_001,
                ));
            }
            panels.push(pan);
        }
    }
    write_figure(
        &dir.join("figures").join("plastic.png"),
        &panels,
        3,
        (660, 420),
    )?;
    Ok(())
}

fn stability_section(dir: &Path, s: &StabilityResult, md: &mut String) -> Result<(), StudyError> {
    let c = &s.cfg;
    let _ = writeln!(md, "## Stability\n");
    let _ = writeln!(md, "Run on: {}.\n", or_unrecorded(&s.provenance));
    let _ = writeln!(
        md,
        "N = {}, Δ ∈ {:?}, φ ∈ {:?}, η ∈ {:?}. Criterion: a FIRE packing at rest, kicked with momenta of size 1e-4, \
         keeps its kinetic energy after {} steps finite and at most 10× its start; bisection to 2 %. \
         Bound: `γΔt < 2` and `ω²Δt² + 2γΔt < 4` (lagged dashpot: sllod, lammps), `ω²Δt² < 4` (trapezoid), \
         from ω²_max and γ_max by power iteration (`modulus::stability`). Study wall time {:.0} s{}.\n",
        c.n,
        c.laws,
        c.phis,
        c.etas,
        c.steps,
        s.wall_s,
        if c.jobs > 1 {
            format!(", {} bisections at a time (one core each; the results do not depend on it)", c.jobs)
        } else {
            String::new()
        }
    );
    if c.shear_omega > 0.0 {
        let _ = writeln!(
            md,
            "Sheared criterion: one cosine cycle at γ0 = {}, ωτ = {:e} from the same packing at rest, run through the \
             run pipeline (`granshear run --force`: its failure checks for non-finite values, overlaps and the energy \
             balance); it passes if the run completes and G′ and P are within {:.0} % of the trapezoidal scheme at \
             Δt = {}. Two bisections: the failure flags alone (\"completes to\", drawn as points in the figure), and \
             the issue's full criterion (completes and within the tolerance). The run is chaotic at this amplitude, so \
             the deviation of one run is not monotone in Δt and the second bisection can stop at a Δt where a single \
             run happened to deviate: the reason at the failing Δt is in the table.\n",
            c.shear_gamma0,
            c.shear_omega,
            100.0 * c.shear_tolerance,
            super::sheared::REFERENCE_DT
        );
    }
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let _ = writeln!(
        md,
        "Command: `granshear study stability --n {} --steps {} --phi {} --delta {} --eta {}`.\n",
        c.n,
        c.steps,
        list(&c.phis),
        list(&c.laws),
        list(&c.etas)
    );
    let _ = writeln!(md, "![stable dt](figures/stability.png)\n");
    let _ = writeln!(md, "| Δ | φ | η | method | ω²_max | γ_max | bound Δt | stable Δt | unstable Δt | stable/bound | sheared: completes to | fails at | why | sheared: within tolerance to | fails at | why |");
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for p in &s.points {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.4} | {:.4} | {:.4} | {:.3} | {:.4} | {:.4} | {} | {:.4} | {:.4} | {} |",
            p.delta,
            p.phi,
            p.eta,
            p.method,
            p.w2_max,
            p.gamma_max,
            p.dt_bound,
            p.dt_stable,
            p.dt_unstable,
            p.dt_stable / p.dt_bound,
            p.dt_completes,
            p.dt_completes_fail,
            p.completes_fail_reason.replace('|', "/"),
            p.dt_sheared,
            p.dt_sheared_fail,
            p.sheared_fail_reason.replace('|', "/")
        );
    }
    md.push('\n');
    kept_stability_table(dir, s, md)?;
    if c.etas.len() == 1 {
        return stability_by_phi(dir, s);
    }
    // One panel per (Δ, method), rows by Δ: the φ lines of one law share a panel, each with
    // its bound dashed in its colour, so that a measured limit is read against its own bound.
    let mut panels = Vec::new();
    let lo = s
        .points
        .iter()
        .flat_map(|p| [p.dt_stable, p.dt_bound, p.dt_completes])
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold(1.0, f64::min);
    let hi = s
        .points
        .iter()
        .flat_map(|p| [p.dt_unstable, p.dt_bound, p.dt_completes])
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    for &delta in &c.laws {
        for m in METHODS {
            let mut pan = Panel::new(
                format!("{}, Delta = {delta}: largest stable dt", method_name(m)),
                "eta [sqrt(m k) d0^((Delta-1)/2)]",
                "dt [tau]",
            )
            .log_x()
            .log_y()
            .legend_outside();
            for (col, &phi) in c.phis.iter().enumerate() {
                let mut ps: Vec<_> = s
                    .points
                    .iter()
                    .filter(|p| p.method == method_name(m) && p.delta == delta && p.phi == phi)
                    .collect();
                ps.sort_by(|a, b| a.eta.total_cmp(&b.eta));
                pan.push(
                    Series::new(
                        format!("phi = {phi}, at rest"),
                        ps.iter().map(|p| (p.eta, p.dt_stable)).collect(),
                        Style::LinePoints,
                    )
                    .with_color(col),
                );
                pan.push(
                    Series::guide("", ps.iter().map(|p| (p.eta, p.dt_bound)).collect())
                        .with_color(col),
                );
                let sh: Vec<(f64, f64)> = ps
                    .iter()
                    .filter(|p| p.dt_completes.is_finite())
                    .map(|p| (p.eta, p.dt_completes))
                    .collect();
                pan.push(Series::new("", sh, Style::Hollow).with_color(col));
            }
            pan.push(Series::guide("bound (its colour)", vec![]).with_color(GREY));
            pan.push(Series::new("sheared run completes", vec![], Style::Hollow).with_color(GREY));
            if hi > 0.0 {
                pan.y_range = Some((
                    10f64.powf(lo.log10().floor()) * 0.999_999,
                    10f64.powf(hi.log10().ceil()) * 1.000_001,
                ));
            }
            panels.push(pan);
        }
    }
    write_figure(
        &dir.join("figures").join("stability.png"),
        &panels,
        3,
        (640, 420),
    )?;
    Ok(())
}

/// Kept stability studies at another N, row by row beside this study's (Δ, φ, η, method):
/// the stiffest mode and the stable Δt are properties of the packing's stiffest local
/// cluster, and a larger packing samples more clusters, so a user running at the larger N
/// needs to know how far the limits move. Rows with no counterpart here are not listed.
fn kept_stability_table(
    dir: &Path,
    s: &StabilityResult,
    md: &mut String,
) -> Result<(), StudyError> {
    let rows: Vec<(String, usize, &super::StabilityPoint, super::StabilityPoint)> =
        kept_results::<StabilityResult>(dir, "stability.json")
            .into_iter()
            .filter(|(_, k)| k.cfg.n != s.cfg.n)
            .flat_map(|(name, k)| {
                let n = k.cfg.n;
                k.points
                    .into_iter()
                    .filter_map(|q| {
                        let own = s.points.iter().find(|p| {
                            p.method == q.method
                                && p.delta == q.delta
                                && p.phi == q.phi
                                && p.eta == q.eta
                        })?;
                        Some((name.clone(), n, own, q))
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
    if rows.is_empty() {
        return Ok(());
    }
    let _ = writeln!(
        md,
        "### Other sizes, from the studies kept beside this one\n"
    );
    let _ = writeln!(
        md,
        "Each row pairs a (Δ, φ, η, method) of a kept study at another N with this study's (N = {}); \
         each \"ratio\" is the kept study's value over this one's. The bound is drawn from each \
         study's own packing (ω²_max, γ_max), so the two rows compare both the bound and \
         how closely the measured limit follows it.\n",
        s.cfg.n
    );
    let _ = writeln!(
        md,
        "| study | N | Δ | φ | η | method | ω²_max | ratio | bound Δt | stable Δt | ratio | stable/bound | sheared: completes to | ratio | within tolerance to | ratio |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (name, n, own, q) in &rows {
        let _ = writeln!(
            md,
            "| [{name}/]({name}/README.md) | {n} | {} | {} | {} | {} | {:.3} | {:.3} | {:.4} | {:.4} | {:.3} | {:.3} | {:.4} | {:.3} | {:.4} | {:.3} |",
            q.delta,
            q.phi,
            q.eta,
            q.method,
            q.w2_max,
            q.w2_max / own.w2_max,
            q.dt_bound,
            q.dt_stable,
            q.dt_stable / own.dt_stable,
            q.dt_stable / q.dt_bound,
            q.dt_completes,
            q.dt_completes / own.dt_completes,
            q.dt_sheared,
            q.dt_sheared / own.dt_sheared,
        );
    }
    md.push('\n');
    // Each kept row against its counterpart here: on the diagonal, the limit does not
    // depend on N.
    let mut panels = Vec::new();
    for m in METHODS {
        let name = method_name(m);
        let mine: Vec<_> = rows.iter().filter(|r| r.3.method == name).collect();
        if mine.is_empty() {
            continue;
        }
        let mut pan = Panel::new(
            format!("{name}: largest dt, N = {} against another N", s.cfg.n),
            format!("dt at N = {} [tau]", s.cfg.n),
            "dt at the kept study's N [tau]",
        )
        .log_x()
        .log_y()
        .legend_outside();
        let mut ns: Vec<usize> = mine.iter().map(|r| r.1).collect();
        ns.sort();
        ns.dedup();
        let ns = ns
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for (k, what) in ["at rest", "sheared run completes"].into_iter().enumerate() {
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .map(|(_, _, own, q)| {
                    if k == 0 {
                        (own.dt_stable, q.dt_stable)
                    } else {
                        (own.dt_completes, q.dt_completes)
                    }
                })
                .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
                .collect();
            for &(x, y) in &pts {
                lo = lo.min(x.min(y));
                hi = hi.max(x.max(y));
            }
            pan.push(Series::new(format!("{what} (N = {ns})"), pts, Style::Points).with_color(k));
        }
        if hi > 0.0 {
            // Whole decades: the log axes label their ticks only when a decade is inside.
            let (a, b) = (
                10f64.powf((lo / 1.2).log10().floor()) * 0.999_999,
                10f64.powf((hi * 1.2).log10().ceil()) * 1.000_001,
            );
            pan.push(Series::guide("same dt at both N", vec![(a, a), (b, b)]));
            pan.x_range = Some((a, b));
            pan.y_range = Some((a, b));
        }
        panels.push(pan);
    }
    if !panels.is_empty() {
        write_figure(
            &dir.join("figures").join("stability_sizes.png"),
            &panels,
            3,
            (620, 420),
        )?;
        let _ = writeln!(
            md,
            "![stable dt at two sizes](figures/stability_sizes.png)\n"
        );
    }
    Ok(())
}

/// A stability study at one η has no η axis to draw: its limits are drawn against φ, one
/// line per Δ, with the bound beside each.
fn stability_by_phi(dir: &Path, s: &StabilityResult) -> Result<(), StudyError> {
    let mut panels = Vec::new();
    for m in METHODS {
        let name = method_name(m);
        let mut pan = Panel::new(
            format!("{name}: largest stable dt at eta = {}", s.cfg.etas[0]),
            "phi",
            "dt [tau]",
        )
        .log_y()
        .legend_outside();
        for (col, &delta) in s.cfg.laws.iter().enumerate() {
            let mut ps: Vec<&super::StabilityPoint> = s
                .points
                .iter()
                .filter(|p| p.method == name && p.delta == delta)
                .collect();
            ps.sort_by(|a, b| a.phi.total_cmp(&b.phi));
            let line = |f: fn(&super::StabilityPoint) -> f64| -> Vec<(f64, f64)> {
                ps.iter()
                    .map(|p| (p.phi, f(p)))
                    .filter(|x| x.1.is_finite() && x.1 > 0.0)
                    .collect()
            };
            pan.push(
                Series::new(
                    format!("at rest, Delta = {delta}"),
                    line(|p| p.dt_stable),
                    Style::LinePoints,
                )
                .with_color(col),
            );
            pan.push(
                Series::new(
                    format!("sheared run completes, Delta = {delta}"),
                    line(|p| p.dt_completes),
                    Style::Points,
                )
                .with_color(col),
            );
            pan.push(Series::guide(
                format!("bound, Delta = {delta}"),
                line(|p| p.dt_bound),
            ));
        }
        panels.push(pan);
    }
    write_figure(
        &dir.join("figures").join("stability.png"),
        &panels,
        3,
        (620, 420),
    )?;
    Ok(())
}

fn cost_section(
    dir: &Path,
    r: &super::cost::CostResult,
    md: &mut String,
) -> Result<(), StudyError> {
    let c = &r.cfg;
    let _ = writeln!(md, "## Other axes of cost\n");
    let _ = writeln!(md, "Run on: {}.\n", or_unrecorded(&r.provenance));
    let _ = writeln!(
        md,
        "Δ = {}, φ = {}, `sllod` at Δt = {}, γ0 = {:e} (one warm-up and one measured cosine cycle), {} FIRE packings \
         per point; G_lr is the Hessian linear-response modulus of the same packing (`granshear modulus`), the \
         ω → 0, γ0 → 0 limit of G′. Errors are standard errors over the packings; \"(G′ − G_lr)/G_lr\" is the mean \
         of the paired per-packing difference. Study wall time {:.0} s.\n",
        c.delta, c.phi, c.dt, c.gamma0, c.seeds, r.wall_s
    );
    let _ = writeln!(
        md,
        "Command: `granshear study cost --n {} --phi {} --delta {} --omega {}`.\n",
        c.n, c.phi, c.delta, c.omega
    );
    let row = |md: &mut String, p: &super::cost::SizePoint| {
        let within = p.rel_diff.mean.abs() <= 2.0 * p.rel_diff.se;
        let _ = writeln!(
            md,
            "| {} | {:e} | {:.5e} ± {:.1e} | {:.5e} ± {:.1e} | {:+.2e} ± {:.1e} | {} | {:.3} | {:.3} |",
            p.n,
            p.omega,
            p.g_storage.mean,
            p.g_storage.se,
            p.g_lr.mean,
            p.g_lr.se,
            p.rel_diff.mean,
            p.rel_diff.se,
            if within { "yes" } else { "no" },
            p.md_s,
            p.hessian_s
        );
    };
    let head = "| N | ωτ | G′ (MD) | G_lr (Hessian) | (G′ − G_lr)/G_lr | G_lr within 2 s.e. | MD s | Hessian s |\n|---|---|---|---|---|---|---|---|";
    let _ = writeln!(md, "### G′ against N (ωτ = {:e})\n\n{head}", c.omega);
    for p in &r.sizes {
        row(md, p);
    }
    let _ = writeln!(md, "\n### G′ against ω (N = {})\n\n{head}", c.n);
    for p in &r.omegas {
        row(md, p);
    }
    let _ = writeln!(
        md,
        "\n![G' against N and omega](figures/cost_size_omega.png)\n\n### Neighbour skin at γ0 = 0.1 (N = {}, ωτ = {:e})\n\n\
         The list holds every pair within the cut-off plus the skin, so G′ and P change only through the order of \
         summation (the run is chaotic at this amplitude, so round-off differences grow over a cycle).\n\n\
         | skin [d0] | s/cycle | builds/cycle | G′ | P |\n|---|---|---|---|---|",
        c.n, c.omega
    );
    for s in &r.skins {
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.1} | {:.6e} | {:.6e} |",
            s.skin, s.wall_per_cycle, s.builds_per_cycle, s.g_storage, s.pressure
        );
    }
    let _ = writeln!(
        md,
        "\n### FIRE against damped MD (N = {}, {} seeds, damped with drag 0.01 as the scenes)\n\n\
         | preparation | s | steps | P | Z (no rattlers) | G′ (γ0 = {:e}) |\n|---|---|---|---|---|---|",
        c.n, c.seeds, c.gamma0
    );
    for p in &r.prep {
        let _ = writeln!(
            md,
            "| {} | {:.2} ± {:.2} | {:.0} ± {:.0} | {:.5e} ± {:.1e} | {:.4} ± {:.3} | {:.5e} ± {:.1e} |",
            p.method,
            p.wall_s.mean,
            p.wall_s.se,
            p.steps.mean,
            p.steps.se,
            p.pressure.mean,
            p.pressure.se,
            p.z.mean,
            p.z.se,
            p.g_storage.mean,
            p.g_storage.se
        );
    }
    md.push('\n');
    let mut a = Panel::new(
        format!("G' against N, omega tau = {:e}", c.omega),
        "N",
        "G' [k d0^(Delta-2)]",
    )
    .log_x();
    a.push(
        Series::new(
            "MD G'",
            r.sizes
                .iter()
                .map(|p| (p.n as f64, p.g_storage.mean))
                .collect(),
            Style::LinePoints,
        )
        .with_color(0),
    );
    a.push(
        Series::new(
            "",
            r.sizes
                .iter()
                .map(|p| (p.n as f64, p.g_storage.mean))
                .collect(),
            Style::Points,
        )
        .with_errors(r.sizes.iter().map(|p| p.g_storage.se).collect())
        .with_color(0),
    );
    a.push(
        Series::new(
            "Hessian G_lr",
            r.sizes.iter().map(|p| (p.n as f64, p.g_lr.mean)).collect(),
            Style::LinePoints,
        )
        .with_color(1),
    );
    a.push(
        Series::new(
            "",
            r.sizes.iter().map(|p| (p.n as f64, p.g_lr.mean)).collect(),
            Style::Points,
        )
        .with_errors(r.sizes.iter().map(|p| p.g_lr.se).collect())
        .with_color(1),
    );
    let top = r
        .sizes
        .iter()
        .map(|p| p.g_storage.mean + p.g_storage.se)
        .fold(0.0, f64::max);
    let bot = r
        .sizes
        .iter()
        .map(|p| p.g_storage.mean - p.g_storage.se)
        .fold(f64::INFINITY, f64::min);
    if top > 0.0 {
        a.y_range = Some((0.0f64.max(bot - 0.3 * (top - bot)), top + 0.8 * (top - bot)));
    }
    let mut b = Panel::new(
        format!("(G' - G_lr)/G_lr against omega, N = {}", c.n),
        "omega [1/tau]",
        "(G' - G_lr) / G_lr",
    )
    .log_x();
    b.push(
        Series::new(
            "paired mean +- s.e.",
            r.omegas
                .iter()
                .map(|p| (p.omega, p.rel_diff.mean))
                .collect(),
            Style::LinePoints,
        )
        .with_color(0),
    );
    b.push(
        Series::new(
            "",
            r.omegas
                .iter()
                .map(|p| (p.omega, p.rel_diff.mean))
                .collect(),
            Style::Points,
        )
        .with_errors(r.omegas.iter().map(|p| p.rel_diff.se).collect())
        .with_color(0),
    );
    if let (Some(lo), Some(hi)) = (
        r.omegas.iter().map(|p| p.omega).reduce(f64::min),
        r.omegas.iter().map(|p| p.omega).reduce(f64::max),
    ) {
        b.push(Series::guide("G' = G_lr", vec![(lo, 0.0), (hi, 0.0)]));
    }
    let ext = r
        .omegas
        .iter()
        .map(|p| p.rel_diff.mean.abs() + p.rel_diff.se)
        .fold(0.0, f64::max);
    if ext > 0.0 {
        b.y_range = Some((-1.2 * ext, 2.0 * ext));
    }
    write_figure(
        &dir.join("figures").join("cost_size_omega.png"),
        &[a, b],
        2,
        (640, 460),
    )?;
    Ok(())
}

/// The rule for the default integrator, applied to the chart: the time-centred
/// dashpot (`trapezoid`) becomes the default only if it wins, i.e. if at the accuracy of
/// the paper's choice (`sllod`, Δt = 0.2) it is the cheaper way to that accuracy in most
/// (Δ, φ, quantity) entries. Per entry the cheapest run of each method whose error is no
/// larger than the paper's choice's is listed with its time relative to that run.
fn default_verdict(md: &mut String, c: &super::AccuracyCfg, a: &super::AccuracyResult) {
    let methods = method_names(a);
    let err =
        |p: &super::AccuracyPoint, q: usize| [p.err_g_storage, p.err_g_loss, p.err_pressure][q];
    let mut rows = Vec::new();
    let (mut entries, mut trap_wins) = (0usize, 0usize);
    for &delta in &c.laws {
        for &phi in &c.phis {
            let here = || {
                a.points
                    .iter()
                    .filter(move |p| p.delta == delta && p.phi == phi && p.finite)
            };
            let Some(base) = here().find(|p| is_paper_choice(&p.method, p.dt)) else {
                continue;
            };
            for (q, name) in [(0, "G′"), (1, "G″"), (2, "P")] {
                let e0 = err(base, q);
                let mut cells = Vec::new();
                for &m in &methods {
                    let best = here()
                        .filter(|p| p.method == m && err(p, q) <= e0)
                        .min_by(|x, y| x.wall_per_cycle.total_cmp(&y.wall_per_cycle));
                    let ratio = best.map(|p| (p.dt, p.wall_per_cycle / base.wall_per_cycle));
                    if m == "trapezoid" && ratio.is_some_and(|(_, r)| r < 1.0) {
                        trap_wins += 1;
                    }
                    cells.push(
                        ratio.map_or("none".to_string(), |(dt, r)| format!("Δt {dt} ({r:.2}×)")),
                    );
                }
                entries += 1;
                rows.push(format!(
                    "| {delta} | {phi} | {name} | {e0:.2e} | {} |",
                    cells.join(" | ")
                ));
            }
        }
    }
    if entries == 0 {
        return;
    }
    let _ = writeln!(
        md,
        "\n### Which integrator is the default\n\nThe time-centred dashpot becomes the default only if it wins on this chart. Per case and \
         quantity: the error of the paper's choice (`sllod`, Δt = 0.2) and, per method, the cheapest run (least wall time per cycle) \
         whose error is no larger, with its wall time per cycle relative to `sllod` at Δt = 0.2 (none: no run of that method is as \
         accurate).\n"
    );
    let _ = writeln!(
        md,
        "| Δ | φ | quantity | error of sllod Δt 0.2 | {} |\n|---|---|---|---|{}",
        methods.join(" | "),
        "---|".repeat(methods.len())
    );
    for r in rows {
        let _ = writeln!(md, "{r}");
    }
    let _ = writeln!(
        md,
        "\n**Verdict: {}** The trapezoid reaches the paper's accuracy more cheaply than `sllod` at Δt = 0.2 in {trap_wins} of {entries} \
         (case, quantity) entries (it would win with more than half). The plastic amplitude (below) compares each method with its \
         statistical floor and does not enter this verdict.\n",
        if trap_wins * 2 > entries {
            "the trapezoid wins on this chart, so by the issue's rule it should become the default (the engine's default is set in \
             `run::scene`, not by this report)."
        } else {
            "`sllod` stays the default."
        }
    );
}

#[cfg(test)]
mod tests {
    use super::cpu_of;

    #[test]
    fn the_cpu_is_read_from_a_provenance_line() {
        let line = |cpu: &str| {
            format!("granshear 0.1.0 (commit 5908af085593), rustc-built release profile; CPU {cpu}; 2 rayon threads")
        };
        assert_eq!(cpu_of(&line("Intel(R) Xeon(R) Processor")), "Xeon");
        assert_eq!(cpu_of(&line("AMD EPYC")), "AMD EPYC");
        assert_eq!(
            cpu_of(&line("AMD EPYC 7763 64-Core Processor")),
            "AMD EPYC 7763 64-Core"
        );
        assert_eq!(cpu_of("granshear 0.1.0; 2 rayon threads"), "unrecorded");
    }
}
