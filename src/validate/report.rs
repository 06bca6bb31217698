//! validation/REPORT.md, results.json and the figures of `granshear validate`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::two_grain::TwoGrainResult;
use super::{Amplitude, Case, CaseResult, Options, Traces, DTS, ROUND_OFF};
use crate::plot::{write_figure, Panel, PlotError, Series};

/// Overlay of S(t) and P(t) from both codes and their differences on a log axis.
pub fn overlay(path: &Path, case: &Case, g: &Traces, l: &Traces) -> Result<(), PlotError> {
    if let Some(d) = path.parent() {
        let _ = std::fs::create_dir_all(d);
    }
    let n = g.s.len().min(l.s.len());
    let stride = n.div_ceil(4000).max(1);
    let pick = |x: &[f64], y: &[f64]| -> Vec<(f64, f64)> {
        (0..n).step_by(stride).map(|k| (x[k], y[k])).collect()
    };
    let absdiff = |a: &[f64], b: &[f64]| -> Vec<(f64, f64)> {
        (0..n)
            .step_by(stride)
            .map(|k| (l.t[k], (a[k] - b[k]).abs()))
            .filter(|p| p.1 > 0.0)
            .collect()
    };
    let panels = vec![
        Panel::new(
            format!("S(t): {}", case.name),
            "t [tau]",
            "S [k d0^(Delta-2)]",
        )
        .with(Series::line("LAMMPS", pick(&l.t, &l.s)))
        .with(Series::points("granshear (LAMMPS order)", pick(&g.t, &g.s)).with_color(1)),
        Panel::new("P(t)", "t [tau]", "P [k d0^(Delta-2)]")
            .with(Series::line("LAMMPS", pick(&l.t, &l.p)))
            .with(Series::points("granshear (LAMMPS order)", pick(&g.t, &g.p)).with_color(1)),
        Panel::new(
            "|S_granshear - S_LAMMPS|",
            "t [tau]",
            "|dS| [k d0^(Delta-2)]",
        )
        .log_y()
        .with(Series::line("", absdiff(&g.s, &l.s)).with_color(2)),
        Panel::new(
            "|P_granshear - P_LAMMPS|",
            "t [tau]",
            "|dP| [k d0^(Delta-2)]",
        )
        .log_y()
        .with(Series::line("", absdiff(&g.p, &l.p)).with_color(2)),
    ];
    write_figure(path, &panels, 2, (560, 380))
}

fn convergence_figure(path: &Path, results: &[CaseResult]) -> Result<bool, PlotError> {
    let mut p1 = Panel::new("SLLOD mode vs LAMMPS: |dG'|/G'", "dt [tau]", "|dG'|/G'")
        .log_x()
        .log_y();
    let mut p2 = Panel::new(
        "SLLOD mode vs LAMMPS: mean |dS| / range of S",
        "dt [tau]",
        "mean |dS|/(max S - min S)",
    )
    .log_x()
    .log_y();
    let mut any = false;
    let mut lo = f64::INFINITY;
    for (k, r) in results.iter().filter(|r| r.case.convergence).enumerate() {
        let s = &r.seeds[0];
        if s.sllod.len() < 2 {
            continue;
        }
        any = true;
        let a: Vec<(f64, f64)> = s
            .sllod
            .iter()
            .map(|(dt, d)| (*dt, d.dg_storage_rel))
            .collect();
        let b: Vec<(f64, f64)> = s
            .sllod
            .iter()
            .map(|(dt, d)| (*dt, d.ds_mean_range))
            .collect();
        lo = lo.min(a.last().map(|p| p.1).unwrap_or(1.0));
        p1.push(Series::new(r.case.name.clone(), a, crate::plot::Style::LinePoints).with_color(k));
        p2.push(Series::new("", b, crate::plot::Style::LinePoints).with_color(k));
    }
    if !any {
        return Ok(false);
    }
    let guide: Vec<(f64, f64)> = DTS
        .iter()
        .map(|&dt| (dt, lo * dt / DTS[DTS.len() - 1]))
        .collect();
    p1.push(Series::guide("slope 1", guide));
    write_figure(path, &[p1, p2], 2, (640, 460))?;
    Ok(true)
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (Howard Hinnant's
/// civil_from_days), so the report can be dated without a date crate.
fn civil(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

pub fn now_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (y, m, d) = civil(secs.div_euclid(86_400));
    let s = secs.rem_euclid(86_400);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        s / 3600,
        (s / 60) % 60
    )
}

fn e(v: f64) -> String {
    format!("{v:.2e}")
}

fn order(a: f64, b: f64) -> String {
    if a > 0.0 && b > 0.0 {
        format!("{:.2}", (a / b).log2())
    } else {
        "–".into()
    }
}

/// Write REPORT.md, results.json and the convergence figure into `opts.out`.
pub fn write(
    opts: &Options,
    two_grain: &[TwoGrainResult],
    results: &[CaseResult],
    wall_s: f64,
    lammps: &str,
    engine: &str,
) -> Result<(), super::ValidateError> {
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |source| super::ValidateError::Io { path: p, source }
    };
    std::fs::create_dir_all(opts.out.join("figures")).map_err(io(&opts.out))?;
    // Rows of `--model` runs are kept (they are generated separately).
    let kept_models = std::fs::read_to_string(opts.out.join("results.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("models").cloned());
    let mut js = serde_json::json!({ "generated": now_utc(), "lammps": lammps, "granshear": engine, "full": opts.full, "wall_s": wall_s, "two_grain": two_grain, "cases": results });
    if let Some(m) = kept_models {
        js["models"] = m;
    }
    crate::io::atomic::write_string_atomic(
        opts.out.join("results.json"),
        &(serde_json::to_string_pretty(&js).expect("json") + "\n"),
    )
    .map_err(io(&opts.out))?;
    // Pictures second: a convergence figure that fails is noted in the report.
    let (conv, conv_err) =
        match convergence_figure(&opts.out.join("figures").join("convergence.png"), results) {
            Ok(c) => (c, None),
            Err(e) => (false, Some(e.to_string())),
        };

    let mut r = String::new();
    let set = if opts.full { "--full" } else { "--quick" };
    let _ = writeln!(r, "# Validation report: granshear against LAMMPS\n");
    let _ = writeln!(
        r,
        "Generated {} by `granshear validate {set}` (this file is rewritten by that command).  \nLAMMPS {lammps} (`scripts/install-lammps`, PyPI `lammps[mpi]==2025.7.22.4.0`, one MPI rank); granshear {engine}; {} threads; total wall time {:.0} s.\n",
        now_utc(),
        rayon::current_num_threads(),
        wall_s
    );
    let _ = writeln!(r, "## What is compared\n");
    let _ = writeln!(r, "For every case one packing is relaxed by granshear (FIRE, max net force ≤ 1e-12) and written as a LAMMPS data file (`%.17g`); both codes start from that file. LAMMPS runs `lammps_inputs/in.oscillatory_shear` (`pair_style granular` hooke or hertz with k_n = k/√R_eff, `damping velocity`, frictionless; `fix deform … xy variable` (cosine) or `wiggle` (sine) with `remap v`, `flip no`; the SLLOD body force m γ̈ y by `fix addforce`; skin {} d0, `neigh_modify delay 0 every 1 check yes`); granshear runs the same data file in its LAMMPS-order mode (`integrator = \"lammps\"`, docs/lammps_step_order.md) and in its own SLLOD leapfrog (`integrator = \"sllod\"`, docs/physics.md). ωτ = {} (snapped to a whole number of steps per cycle, the same ω in both codes), one cycle, every step sampled. S = −P_xy and P = tr P/3 with V = L³ in both codes; G′ and G″ come from the same cycle integrals (`observe.rs`; `granshear analyze` for LAMMPS).\n", super::SKIN, super::OMEGA);

    if !two_grain.is_empty() {
        let _ = writeln!(r, "## Two-grain stage\n\n{}", two_grain_text());
        let rows: Vec<&TwoGrainResult> = two_grain.iter().collect();
        let _ = writeln!(r, "{}", two_grain_table(&rows));
    }
    let _ = writeln!(r, "## LAMMPS-order mode against LAMMPS, small amplitude (targets: max|ΔS|/max|S| ≤ 1e-6, |ΔP|/P ≤ 1e-8, |ΔG′|/G′ ≤ 1e-6)\n");
    let _ = writeln!(r, "| case | max\\|ΔS\\|/max\\|S\\| | max\\|ΔS\\|/range(S) | max \\|ΔP\\|/P | \\|ΔG′\\|/G′ | \\|ΔG″\\|/G″ | first step \\|ΔS\\| > 1e-6 max\\|S\\| | G′ (LAMMPS) | pass |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    let mut all_pass = two_grain.iter().all(|t| t.pass);
    for c in results.iter().filter(|c| c.case.kind == Amplitude::Small) {
        let d = &c.seeds[0].lammps_mode;
        let pass = d.ds_rel <= 1e-6 && d.dp_rel <= 1e-8 && d.dg_storage_rel <= 1e-6;
        all_pass &= pass;
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} | {} | {:.6e} | {} |",
            c.case.name,
            e(d.ds_rel),
            e(d.ds_rel_range),
            e(d.dp_rel),
            e(d.dg_storage_rel),
            e(d.dg_loss_rel),
            d.first_part
                .map(|s| s.to_string())
                .unwrap_or_else(|| "never".into()),
            d.g_storage_lammps,
            if pass { "yes" } else { "**no**" }
        );
    }
    let _ = writeln!(r);
    let _ = writeln!(r, "## LAMMPS-order mode against LAMMPS, large amplitude (target: mean of the paired ΔG′ over ≥ 8 seeds within 3 standard errors of zero)\n");
    let _ = writeln!(r, "| case | seeds | mean ΔG′ | s.e. | max \\|ΔG′\\|/G′ | steps where the traces part (per seed) | mean G′ (LAMMPS) | pass |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
    for c in results.iter().filter(|c| c.case.kind == Amplitude::Large) {
        let (v, p) = c.paired_g_storage();
        all_pass &= p.pass;
        let parts: Vec<String> = c
            .seeds
            .iter()
            .map(|s| {
                s.lammps_mode
                    .first_part
                    .map(|x| x.to_string())
                    .unwrap_or_else(|| "never".into())
            })
            .collect();
        let gl = v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64;
        let _ = writeln!(
            r,
            "| {} | {} | {:.3e} | {:.3e} | {} | {} | {:.6e} | {} |",
            c.case.name,
            p.n,
            p.mean,
            p.se,
            e(p.max_rel),
            parts.join(", "),
            gl,
            match (p.pass, p.mean.abs() <= 3.0 * p.se) {
                (true, true) => "yes",
                (true, false) => "yes (round-off)",
                _ => "**no**",
            }
        );
    }
    let _ = writeln!(r, "\nWhere every seed's |ΔG′|/G′ ≤ {ROUND_OFF:e}, the traces never part and the paired differences are round-off; a t-test on round-off means nothing, so such a case passes outright. \"yes (round-off)\" marks a case that passes only that way (its mean is beyond 3 s.e.).\n");
    let _ = writeln!(
        r,
        "All LAMMPS-order targets met: **{}**.\n",
        if all_pass { "yes" } else { "no" }
    );

    let _ = writeln!(
        r,
        "## granshear's SLLOD leapfrog against LAMMPS: convergence in Δt\n"
    );
    let _ = writeln!(r, "Both codes integrate the same equations (lab-frame SLLOD = Newton + m γ̈ y x̂), so their difference is discretisation error. Expected order: **one**. LAMMPS computes the forces of step n with the image offset γ(t_(n−1))·L that `fix deform` set at the end of the previous step, so its stress lags the strain by one step, S_LAMMPS(t_n) ≈ S(γ(t_n − Δt)); both codes' dashpots see a half-step-old velocity. Each of these is O(Δt), so the difference shrinks as Δt¹; the observed order is log₂ of the ratio of successive differences.\n");
    let _ = writeln!(r, "The order is measured on |ΔG′|/G′ and on the mean absolute differences of S and P over the cycle (time integrals, L1). The largest pointwise difference (given for information) cannot converge: the dashpot force switches on and off at δ = 0, so the stress jumps at every contact event, and the two codes' event times differ by O(Δt); near an event the pointwise difference is the size of the jump, however small Δt. Such a jump lasts O(Δt), so it adds O(Δt) to a time integral of |ΔS| (first order, like the rest) but O(√Δt) to an RMS (measured: RMS orders between 0.5 and 1 where events dominate), which is why the L1 norm is the one that shows the order. The sine protocol adds a second non-convergent pointwise term: LAMMPS' `fix deform` has no rate before its first end of step, so at steps 0 and 1 its ghost images across y carry no streaming velocity and every contact across that boundary has a spurious dashpot force ηγ̇L (docs/lammps_step_order.md, point 4); that is the large max|ΔS| of the sine rows. The LAMMPS-order mode reproduces both (tables above); the SLLOD mode does neither.\n");
    let _ = writeln!(r, "| case | Δt | \\|ΔG′\\|/G′ | order | mean \\|ΔS\\| / range(S) | order | mean \\|ΔP\\| / ⟨P⟩ | order | max\\|ΔS\\|/range(S) | max \\|ΔP\\|/P |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|");
    for c in results.iter().filter(|c| c.case.convergence) {
        let s = &c.seeds[0].sllod;
        for (k, (dt, d)) in s.iter().enumerate() {
            let prev = if k > 0 { Some(&s[k - 1].1) } else { None };
            let o = |f: &dyn Fn(&super::Diff) -> f64| {
                prev.map(|p| order(f(p), f(d))).unwrap_or_else(|| "".into())
            };
            let _ = writeln!(
                r,
                "| {} | {dt} | {} | {} | {} | {} | {} | {} | {} | {} |",
                if k == 0 { c.case.name.as_str() } else { "" },
                e(d.dg_storage_rel),
                o(&|x| x.dg_storage_rel),
                e(d.ds_mean_range),
                o(&|x| x.ds_mean_range),
                e(d.dp_mean_rel),
                o(&|x| x.dp_mean_rel),
                e(d.ds_rel_range),
                e(d.dp_rel)
            );
        }
    }
    if conv {
        let _ = writeln!(r, "\n![convergence](figures/convergence.png)\n");
    }
    if let Some(e) = conv_err {
        let _ = writeln!(r, "\n(convergence figure not drawn: {e})\n");
    }
    let _ = writeln!(r, "For the cases without a convergence study (N = 1000, large amplitude) the SLLOD mode at Δt = 0.2 gives:\n");
    let _ = writeln!(
        r,
        "| case | seed | \\|ΔG′\\|/G′ | mean \\|ΔS\\| / range(S) | max\\|ΔS\\|/range(S) |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|");
    for c in results.iter().filter(|c| !c.case.convergence) {
        for s in &c.seeds {
            let d = &s.sllod[0].1;
            let _ = writeln!(
                r,
                "| {} | {} | {} | {} | {} |",
                c.case.name,
                s.seed,
                e(d.dg_storage_rel),
                e(d.ds_mean_range),
                e(d.ds_rel_range)
            );
        }
    }
    if let Some((c, nb)) = results
        .iter()
        .flat_map(|c| {
            c.seeds
                .iter()
                .filter_map(move |s| s.no_body_force.as_ref().map(|nb| (c, nb)))
        })
        .next()
    {
        let _ = writeln!(r, "\n## The SLLOD body force\n");
        let _ = writeln!(r, "LAMMPS alone (`fix nve`, `remap v`) integrates Newtonian Lees–Edwards; the deck adds m γ̈(t)(y − ylo) x̂ with `fix addforce` to integrate SLLOD. Leaving it out ({}): G′ changes by {} relative and S by up to {} of its range. granshear's LAMMPS-order mode without the body force against LAMMPS without it: max|ΔS|/max|S| = {}, |ΔG′|/G′ = {}.\n", c.case.name, e(nb.lammps_dg_rel), e(nb.lammps_ds_rel), e(nb.mode_vs_lammps.ds_rel), e(nb.mode_vs_lammps.dg_storage_rel));
    }
    let _ = writeln!(r, "## Traces\n");
    for c in results {
        let _ = writeln!(
            r,
            "### {}\n\n![{}](figures/{}.png)\n",
            c.case.name, c.case.name, c.case.name
        );
    }
    let _ = writeln!(r, "## Cost\n");
    let _ = writeln!(r, "| case | seeds | wall time [s] |\n|---|---|---|");
    for c in results {
        let _ = writeln!(
            r,
            "| {} | {} | {:.1} |",
            c.case.name,
            c.seeds.len(),
            c.wall_s
        );
    }
    r += &kept_sections(&opts.out.join("REPORT.md"));
    crate::io::atomic::write_string_atomic(opts.out.join("REPORT.md"), &r)
        .map_err(io(&opts.out))?;
    Ok(())
}

/// Markers of a section that a command other than `validate --quick/--full` generates
/// (kept when the rest of REPORT.md is rewritten).
fn markers(name: &str) -> (String, String) {
    (
        format!("<!-- generated section: {name} -->"),
        format!("<!-- end of generated section: {name} -->"),
    )
}

/// The generated sections of an existing REPORT.md, to carry over.
fn kept_sections(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut out = String::new();
    for name in ["contact models", "references"] {
        let (a, b) = markers(name);
        if let (Some(i), Some(j)) = (text.find(&a), text.find(&b)) {
            if i < j {
                out += &text[i..j + b.len()];
                out += "\n\n";
            }
        }
    }
    out
}

/// Replace (or append) the generated section `name` of `<out>/REPORT.md` with `body`.
pub fn splice_section(out: &Path, name: &str, body: &str) -> Result<(), super::ValidateError> {
    let path = out.join("REPORT.md");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let (a, b) = markers(name);
    let block = format!("{a}\n{}\n{b}", body.trim_end());
    let new = match (text.find(&a), text.find(&b)) {
        (Some(i), Some(j)) if i < j => format!("{}{block}{}", &text[..i], &text[j + b.len()..]),
        _ if text.is_empty() => {
            format!("# Validation report: granshear against LAMMPS\n\n{block}\n")
        }
        _ => format!("{}\n\n{block}\n", text.trim_end()),
    };
    std::fs::create_dir_all(out).map_err(|source| super::ValidateError::Io {
        path: out.display().to_string(),
        source,
    })?;
    crate::io::atomic::write_string_atomic(&path, &new).map_err(|source| super::ValidateError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Replace key `key` of `<out>/results.json` (created if missing) with `value`.
pub fn merge_results(
    out: &Path,
    key: &str,
    value: serde_json::Value,
) -> Result<(), super::ValidateError> {
    let path = out.join("results.json");
    let mut js: serde_json::Value = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| serde_json::json!({}));
    if !js.is_object() {
        js = serde_json::json!({});
    }
    js[key] = value;
    crate::io::atomic::write_string_atomic(
        &path,
        &(serde_json::to_string_pretty(&js).expect("json") + "\n"),
    )
    .map_err(|source| super::ValidateError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Table of two-grain stages (used by the paper report and the contact-models section).
pub fn two_grain_table(rows: &[&TwoGrainResult]) -> String {
    let mut r = String::new();
    let _ = writeln!(r, "| model | static: max \\|Δf\\|/\\|f\\| (10 type pairs) | max \\|ΔW\\|/max\\|W\\| | collision: max\\|ΔS\\|/max\\|S\\| | max\\|ΔP\\|/max\\|P\\| | max\\|ΔKE\\|/KE₀ | e (LAMMPS) | \\|Δe\\| | e closed form | contact steps | pass |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|");
    for t in rows {
        let c = &t.collision;
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} | {:.6} | {} | {} | {} | {} |",
            t.model,
            e(t.static_check.max_rel_force),
            e(t.static_check.max_rel_virial),
            e(c.ds_rel),
            e(c.dp_rel),
            e(c.dke_rel),
            c.e_lammps,
            e(c.de),
            c.e_closed
                .map(|x| format!("{x:.6}"))
                .unwrap_or_else(|| "–".into()),
            c.contact_steps,
            if t.pass { "yes" } else { "**no**" }
        );
    }
    r
}

/// How the two-grain stage works and its targets, in words.
pub fn two_grain_text() -> String {
    use super::two_grain::*;
    format!("Two-grain stage (`src/validate/two_grain.rs`), the first of every model's cross-check. **Static**: for each of the 10 type pairs of the four-species mix (diameters 0.7–1.0), two grains overlapping by δ = 0.01–0.0325 along (2, 3, 6)/7 with a normal and a tangential relative velocity (the ten pairs 4 d0 apart in one box of edge 20), `run 0` in LAMMPS; its force on every grain and its virial (summed over the pairs) against granshear's contact force from the registry's sub-models at the positions LAMMPS used (target {STATIC_TOL:e}). **Collision**: grains of types {} and {} approaching head-on along (2, 3, 6)/7 at |v₁ − v₂| = {COLLISION_V0}, surfaces {COLLISION_GAP} apart, box {BOX}³, Δt = {COLLISION_DT}, {COLLISION_STEPS} steps, the oscillatory-shear deck at γ₀ = {COLLISION_GAMMA0:e} (no shear to speak of) against granshear's LAMMPS-order mode on the same data file: the S, P and KE traces (target {COLLISION_TRACE_TOL:e}) and the restitution coefficient e = √(KE_end/KE₀) (target |Δe| ≤ {COLLISION_E_TOL:e}); targets ≈100× the largest value measured over the registry. The closed-form e (no damping: 1; Hooke with a constant prefactor c: exp(−πζ/√(1 − ζ²)), ζ = c/(2√(k m_eff))) is given beside for information: at Δt = {COLLISION_DT} it differs from the discrete one by the integrator's error (tests/models.rs checks it at converged Δt). \"contact steps\" counts the steps with a nonzero virial: the strongly damped Hertz contacts (velocity and mass_velocity damping, prefactor ≫ √(m_eff k_eff) at small δ) creep apart and are still touching at the last step, so their e is √(KE_end/KE₀) at that step rather than a restitution coefficient; both codes agree on it all the same.\n", COLLISION_TYPES[0], COLLISION_TYPES[1])
}

/// One model's row of the contact-models section (kept in results.json under "models").
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelRow {
    pub model: String,
    pub coeffs: String,
    pub generated: String,
    pub lammps: String,
    pub two_grain: TwoGrainResult,
    pub small_ds_rel: f64,
    pub small_dp_rel: f64,
    pub small_dg_rel: f64,
    pub large_max_rel: f64,
    pub large_mean_over_se: f64,
    pub large_seeds: usize,
    pub large_parted: usize,
    pub large_first_part: Option<u64>,
    pub large_pass: bool,
    pub pass: bool,
    pub wall_s: f64,
}

impl ModelRow {
    pub fn new(
        tg: TwoGrainResult,
        cases: &[CaseResult],
        lammps: &str,
        wall_s: f64,
    ) -> Option<Self> {
        let small = cases.iter().find(|c| c.case.kind == Amplitude::Small)?;
        let large = cases.iter().find(|c| c.case.kind == Amplitude::Large)?;
        let d = &small.seeds[0].lammps_mode;
        let small_pass = d.ds_rel <= 1e-6 && d.dp_rel <= 1e-8 && d.dg_storage_rel <= 1e-6;
        let (_, p) = large.paired_g_storage();
        let parted: Vec<u64> = large
            .seeds
            .iter()
            .filter_map(|s| s.lammps_mode.first_part)
            .collect();
        Some(Self {
            model: tg.model.clone(),
            coeffs: tg.coeffs.clone(),
            generated: now_utc(),
            lammps: lammps.to_string(),
            small_ds_rel: d.ds_rel,
            small_dp_rel: d.dp_rel,
            small_dg_rel: d.dg_storage_rel,
            large_max_rel: p.max_rel,
            large_mean_over_se: if p.se > 0.0 {
                (p.mean / p.se).abs()
            } else {
                0.0
            },
            large_seeds: p.n,
            large_parted: parted.len(),
            large_first_part: parted.iter().copied().min(),
            large_pass: p.pass,
            pass: tg.pass && small_pass && p.pass,
            two_grain: tg,
            wall_s,
        })
    }
}

/// The contact-models section from every stored row (registry order).
pub fn models_section(rows: &[ModelRow]) -> String {
    let mut r = String::new();
    let _ = writeln!(
        r,
        "## Contact models (granshear validate --model NORMAL/DAMPING)\n"
    );
    let _ = writeln!(r, "This section is generated by `granshear validate --model M` (or `--model all`): each run replaces the rows of its models (kept in results.json under \"models\") and rewrites this section only. Registry default coefficients (k = 1, E = 1, ν = 0, η = 1, e = 0.9). Each model: the two-grain stage, then one packing of N = 256 at φ = 0.66 relaxed by granshear (FIRE), cosine protocol, ωτ = 1e-2, Δt = 0.2, LAMMPS with the include file written from the model's registry entry: small amplitude γ₀ = 1e-5 (seed 1) and large amplitude γ₀ = 1e-2 (seeds 1–8), granshear's LAMMPS-order mode against LAMMPS. Targets as for the paper's laws: small amplitude max|ΔS|/max|S| ≤ 1e-6, |ΔP|/P ≤ 1e-8, |ΔG′|/G′ ≤ 1e-6; large amplitude the paired G′ test (mean difference within 3 s.e., or every seed at round-off ≤ 1e-9).\n");
    let _ = writeln!(r, "### Two-grain stage\n\n{}", two_grain_text());
    let tg: Vec<&TwoGrainResult> = rows.iter().map(|m| &m.two_grain).collect();
    let _ = writeln!(r, "{}", two_grain_table(&tg));
    let _ = writeln!(r, "### Small packing, small and large amplitude\n");
    let _ = writeln!(r, "| model | small: max\\|ΔS\\|/max\\|S\\| | \\|ΔP\\|/P | \\|ΔG′\\|/G′ | large: max \\|ΔG′\\|/G′ over 8 seeds | mean ΔG′ / s.e. | seeds parted (first step) | two-grain | pass | generated | wall [s] |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|");
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for m in rows {
        worst = (
            worst.0.max(m.small_ds_rel),
            worst.1.max(m.small_dp_rel),
            worst.2.max(m.small_dg_rel),
        );
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {:.2} | {} of {}{} | {} | {} | {} | {:.1} |",
            m.model,
            e(m.small_ds_rel),
            e(m.small_dp_rel),
            e(m.small_dg_rel),
            e(m.large_max_rel),
            m.large_mean_over_se,
            m.large_parted,
            m.large_seeds,
            m.large_first_part
                .map(|s| format!(" (≥ {s})"))
                .unwrap_or_default(),
            if m.two_grain.pass { "yes" } else { "**no**" },
            if m.pass { "yes" } else { "**no**" },
            m.generated,
            m.wall_s
        );
    }
    let g = |f: &dyn Fn(&ModelRow) -> f64| rows.iter().map(f).fold(0.0f64, f64::max);
    let _ = writeln!(
        r,
        "\nOver these {} models: two-grain static max|Δf|/|f| ≤ {}, collision max|ΔS|/max|S| ≤ {}, max|ΔP|/max|P| ≤ {}, max|ΔKE|/KE₀ ≤ {}, |Δe| ≤ {}; small amplitude max|ΔS|/max|S| ≤ {}, |ΔP|/P ≤ {}, |ΔG′|/G′ ≤ {}. All pass: **{}**.\n",
        rows.len(),
        e(g(&|m| m.two_grain.static_check.max_rel_force.max(m.two_grain.static_check.max_rel_virial))),
        e(g(&|m| m.two_grain.collision.ds_rel)),
        e(g(&|m| m.two_grain.collision.dp_rel)),
        e(g(&|m| m.two_grain.collision.dke_rel)),
        e(g(&|m| m.two_grain.collision.de)),
        e(worst.0),
        e(worst.1),
        e(worst.2),
        if rows.iter().all(|m| m.pass) { "yes" } else { "no" }
    );
    let _ = writeln!(r, "The Hooke models with weak damping at these defaults (`none`, `viscoelastic` whose prefactor carries a = √(R δ) ≪ 1, `tsuji` and `coeff_restitution` with e = 0.9) part at large amplitude after ≥ 1500 steps, as undamped-enough trajectories amplify round-off, and pass the paired G′ test. Two facts about LAMMPS 22 Jul 2025 came out of these runs (docs/models.md): its `tsuji` has no √2 in Marshall's α(e) (with the √2 of LAMMPS' main branch the small-amplitude difference was |ΔG′|/G′ = 1.6e-3 for hertz/tsuji and 2.5e-5 for hooke/tsuji), and it has no `damping none` (the deck writes `damping velocity` with 0).");
    r
}

/// The references section: how they are made and what is stored.
pub fn references_section(files: &[super::reference::RefFile], dir_name: &str) -> String {
    use super::reference::*;
    let mut r = String::new();
    let _ = writeln!(r, "## Stored references (validation/reference/)\n");
    let _ = writeln!(r, "`{dir_name}/` holds LAMMPS' output for {} cases, so that granshear can be checked against LAMMPS on a machine without LAMMPS (`granshear validate --reference`) and a change on either side is caught (tests/validation_reference.rs, tests/validation_reference_lammps.rs). This section is rewritten by `granshear validate --write-reference`, which also writes the files.\n", files.len());
    let _ = writeln!(r, "**Cases.** For every registered model with a LAMMPS equivalent, at its registry default coefficients: the collision of the two-grain stage (`*_two_grain`, every 4th of {} steps stored) and a small packing, N = {REF_N}, φ = 0.66, cosine, ωτ = {REF_OMEGA}, Δt = {DT} (one cycle, 628 steps): small amplitude γ₀ = 1e-5, seed 1 (every 8th step stored) and large amplitude γ₀ = 1e-2, seeds 1–8 (every 32nd step); plus the LAMMPS-order cases of `validate --quick` (N = 256, ωτ = 1e-2, every 32nd step). The packings are smaller and faster than the live cases' (N = 256, ωτ = 1e-2) so the files stay small.\n", super::two_grain::COLLISION_STEPS);
    let _ = writeln!(r, "**Format.** One TOML file per case (`<case>.toml`): the case's parameters, `[provenance]` (LAMMPS version line of `lmp -h`, granshear version and commit — `+dirty` when src/ or lammps_inputs/ differed from it —, UTC date, command) and one `[[seeds]]` table per seed: the data file (`data/<FNV-1a 64 of its bytes>.data`, stored beside, so the packing is exactly reproducible), its hash, the **deck hash** (FNV-1a 64 of the deck `lammps_inputs/in.oscillatory_shear`, the empty hook, the include file written from the registry, the data file and every non-path `-var`), G′ and G″ of LAMMPS' whole trace, the restitution coefficient of a collision, and the rows `step S P KE` (shortest round-trip decimals). Units: lj reduced, m = k = d0 = 1, τ = √(m d0^(1−Δ)/k); S, P in k d0^(Δ−2), KE in k d0^(1+Δ).\n");
    let _ = writeln!(r, "**Comparison** (`granshear validate --reference`, no LAMMPS): the data file's hash and the deck hash are recomputed (a changed packing, deck, include file or `-var` fails and names the case: the reference no longer describes these inputs); granshear's LAMMPS-order mode runs the stored data file; per case the largest max|ΔS|/max|S|, |ΔP|/P and |ΔG′|/G′ over the stored rows and seeds, with the live comparison's targets (small amplitude 1e-6, 1e-8, 1e-6; large amplitude the paired G′ test; collision the two-grain targets). Exit status 1 when a case fails.\n");
    let _ = writeln!(r, "**Regenerate**: `granshear validate --write-reference` (all cases, about a minute; `--only TEXT` for the cases whose name contains TEXT), then commit `validation/reference/` and this section. Do it when the deck, an include file or a registry default changes on purpose, or when a model is added (its cases appear by themselves). `granshear validate --reference-lammps` reruns the pinned LAMMPS on the stored inputs and reports the stored values it does not reproduce bit for bit.\n");
    let mut lam: Vec<&str> = files.iter().map(|f| f.provenance.lammps.as_str()).collect();
    lam.sort();
    lam.dedup();
    let mut com: Vec<&str> = files
        .iter()
        .map(|f| f.provenance.granshear_commit.as_str())
        .collect();
    com.sort();
    com.dedup();
    let mut dates: Vec<&str> = files.iter().map(|f| f.provenance.date.as_str()).collect();
    dates.sort();
    let seeds: usize = files.iter().map(|f| f.seeds.len()).sum();
    let _ = writeln!(r, "**Stored now**: {} cases, {seeds} runs; LAMMPS {}; written by granshear {} between {} and {}.\n", files.len(), lam.join(", "), com.join(", "), dates.first().unwrap_or(&"–"), dates.last().unwrap_or(&"–"));
    r
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil(0), (1970, 1, 1));
        assert_eq!(super::civil(20_434), (2025, 12, 12));
        assert_eq!(super::civil(11_016), (2000, 2, 29));
    }
}
