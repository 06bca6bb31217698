//! docs/accuracy/REPORT.md and its figures, from the JSON results of the two studies
//! (`accuracy.json`, `stability.json` in the same folder): each study rewrites its JSON
//! and then the whole report, so running one study keeps the other's section.

use std::fmt::Write as _;
use std::path::Path;

use super::{method_name, AccuracyResult, StabilityResult, StudyError, METHODS};
use crate::plot::{write_figure, Panel, Series, Style};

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
    format!(
        "granshear {} (commit {commit}{}), rustc-built release profile; CPU {cpu}; {} rayon threads",
        crate::run::ENGINE_VERSION,
        if dirty { ", uncommitted changes" } else { "" },
        rayon::current_num_threads()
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
    let acc: Option<AccuracyResult> = load(&dir.join("accuracy.json"))?;
    let stab: Option<StabilityResult> = load(&dir.join("stability.json"))?;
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
         study: accuracy at N = 1000, ωτ = 1e-3, Δt ∈ {{0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.3}}, Δ ∈ {{1, 3/2}}, \
         φ ∈ {{0.66, 0.70}}; stability at N = 1000 over the whole (Δ, φ, η) grid with 1e5 steps at rest. `--small` is the \
         test suite's version; each section below names the command that produced it.\n\n\
         Not in this report yet (issue 12): LAMMPS itself as a fourth method, the plastic amplitude γ0 = 0.1 over \
         seeds, Hertz restitution at v0 = 10, G′ against N and ω, skin against time, FIRE against damped \
         preparation, and the sheared stability criterion.\n"
    );
    if let Some(a) = &acc {
        accuracy_section(dir, a, &mut md)?;
    }
    if let Some(s) = &stab {
        stability_section(dir, s, &mut md)?;
    }
    let path = dir.join("REPORT.md");
    let tmp = crate::io::atomic::partial_path(&path);
    std::fs::write(&tmp, md).map_err(io(&path))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

fn accuracy_section(dir: &Path, a: &AccuracyResult, md: &mut String) -> Result<(), StudyError> {
    let c = &a.cfg;
    let _ = writeln!(md, "## Error against cost\n");
    let _ = writeln!(md, "Run on: {}.\n", or_unrecorded(&a.provenance));
    let _ = writeln!(
        md,
        "N = {}, φ ∈ {:?}, Δ ∈ {:?}, η = 1, cosine shear at γ0 = {:e}, ωτ = {:e}: one warm-up and one measured cycle per run, \
         Δt ∈ {:?}. Reference: the trapezoidal scheme at Δt = {} on the same packing. Study wall time {:.0} s.\n",
        c.n, c.phis, c.laws, c.gamma0, c.omega, c.dts, a.reference_dt, a.wall_s
    );
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let _ = writeln!(
        md,
        "Command: `granshear study accuracy --n {} --omega {} --phi {} --delta {} --dt {}`.\n",
        c.n,
        c.omega,
        list(&c.phis),
        list(&c.laws),
        list(&c.dts)
    );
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
                for (k, m) in METHODS.iter().enumerate() {
                    let pts: Vec<(f64, f64)> = here
                        .iter()
                        .filter(|p| p.method == method_name(*m))
                        .map(|p| (p.wall_per_cycle, err(p)))
                        .collect();
                    pan.push(Series::new(method_name(*m), pts, Style::LinePoints).with_color(k));
                }
                let paper: Vec<(f64, f64)> = here
                    .iter()
                    .filter(|p| p.method == "sllod" && (p.dt - 0.2).abs() < 1e-12)
                    .map(|p| (p.wall_per_cycle, err(p)))
                    .collect();
                pan.push(Series::points("paper: sllod, dt = 0.2", paper).with_color(3));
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
    let mut pe = Panel::new("two-grain restitution e(dt)", "dt [tau]", "e").log_x();
    for (k, m) in METHODS.iter().enumerate() {
        let rs: Vec<_> = a
            .restitution
            .iter()
            .filter(|r| r.method == method_name(*m))
            .collect();
        pe.push(
            Series::new(
                format!("{} mean", method_name(*m)),
                rs.iter().map(|r| (r.dt, r.mean)).collect(),
                Style::LinePoints,
            )
            .with_color(k),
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
    let dts: Vec<f64> = a.restitution.iter().map(|r| r.dt).collect();
    let (lo, hi) = dts
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &d| (l.min(d), h.max(d)));
    pe.push(Series::guide("exp(-pi)", vec![(lo, exact), (hi, exact)]));
    // Headroom above the data for the legend (drawn at the upper right).
    let top = a.restitution.iter().map(|r| r.max).fold(exact, f64::max);
    pe.y_range = Some((0.0, 1.6 * top));
    panels.push(pe);
    write_figure(
        &dir.join("figures").join("restitution.png"),
        &panels,
        1,
        (720, 520),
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
         from ω²_max and γ_max by power iteration (`modulus::stability`). Study wall time {:.0} s. \
         Not run: the sheared criterion (γ0 = 0.1, G′ and P within 5 %).\n",
        c.n, c.laws, c.phis, c.etas, c.steps, s.wall_s
    );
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
    let _ = writeln!(md, "| Δ | φ | η | method | ω²_max | γ_max | bound Δt | stable Δt | unstable Δt | stable/bound |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for p in &s.points {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.4} | {:.4} | {:.4} | {:.3} |",
            p.delta,
            p.phi,
            p.eta,
            p.method,
            p.w2_max,
            p.gamma_max,
            p.dt_bound,
            p.dt_stable,
            p.dt_unstable,
            p.dt_stable / p.dt_bound
        );
    }
    md.push('\n');
    let mut panels = Vec::new();
    for (k, m) in METHODS.iter().enumerate() {
        let mut pan = Panel::new(
            format!("{}: largest stable dt (stable below)", method_name(*m)),
            "eta [sqrt(m k) d0^((Delta-1)/2)]",
            "dt [tau]",
        )
        .log_x()
        .log_y();
        let mut col = 0;
        for &delta in &c.laws {
            for &phi in &c.phis {
                let ps: Vec<_> = s
                    .points
                    .iter()
                    .filter(|p| p.method == method_name(*m) && p.delta == delta && p.phi == phi)
                    .collect();
                pan.push(
                    Series::new(
                        format!("measured D={delta} phi={phi}"),
                        ps.iter().map(|p| (p.eta, p.dt_stable)).collect(),
                        Style::LinePoints,
                    )
                    .with_color(col),
                );
                pan.push(Series::guide(
                    if col == 0 { "bound" } else { "" },
                    ps.iter().map(|p| (p.eta, p.dt_bound)).collect(),
                ));
                col += 1;
            }
        }
        let _ = k;
        // Headroom above the data for the legend.
        let lo = s
            .points
            .iter()
            .map(|p| p.dt_stable.min(p.dt_bound))
            .fold(1.0, f64::min);
        let hi = s
            .points
            .iter()
            .map(|p| p.dt_unstable.max(p.dt_bound))
            .fold(0.0, f64::max);
        pan.y_range = Some((
            10f64.powf(lo.log10().floor()) * 0.999_999,
            10f64.powf(hi.log10().ceil() + 2.0) * 1.000_001,
        ));
        panels.push(pan);
    }
    write_figure(
        &dir.join("figures").join("stability.png"),
        &panels,
        3,
        (560, 460),
    )?;
    Ok(())
}
