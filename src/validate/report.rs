//! validation/REPORT.md, results.json and the figures of `granshear validate`.

use std::fmt::Write as _;
use std::path::Path;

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
    let js = serde_json::json!({ "generated": now_utc(), "lammps": lammps, "granshear": engine, "full": opts.full, "wall_s": wall_s, "cases": results });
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

    let _ = writeln!(r, "## LAMMPS-order mode against LAMMPS, small amplitude (targets: max|ΔS|/max|S| ≤ 1e-6, |ΔP|/P ≤ 1e-8, |ΔG′|/G′ ≤ 1e-6)\n");
    let _ = writeln!(r, "| case | max\\|ΔS\\|/max\\|S\\| | max\\|ΔS\\|/range(S) | max \\|ΔP\\|/P | \\|ΔG′\\|/G′ | \\|ΔG″\\|/G″ | first step \\|ΔS\\| > 1e-6 max\\|S\\| | G′ (LAMMPS) | pass |");
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    let mut all_pass = true;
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
    crate::io::atomic::write_string_atomic(opts.out.join("REPORT.md"), &r)
        .map_err(io(&opts.out))?;
    Ok(())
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
