//! The jamming point by finite-size scaling (Appendix A, Eqs. f_scale, F:eq).
//!
//! The jammed fraction f(φ, N) is the share of samples (seeds) with P > P_th; its error
//! is binomial, √(f(1−f)/M) for M samples. The fit is
//! f = H((φ − φ_J) N^α), H(x) = [1 + tanh(A0 + A1 x)]/2 (Eq. F:eq), by binomial maximum
//! likelihood (LM on deviance residuals, so cells with f = 0 or 1 count correctly; errors
//! from the Fisher information, [`CovScale::Known`]). P_th defaults to 1e-6 k d0^(Δ−2), and
//! [`pth_scan`] refits for a list of thresholds to test the paper's claim that φ_J does not
//! move for 5e-7 < P_th < 1e-5.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use super::lsq::{binomial_deviance_residual, least_squares, CovScale, FitResult, LsqOptions};
use super::stats::binomial_se;
use super::{positive, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::io::table::RunRow;
use crate::plot::{write_figure, Panel, Series};

/// Jammed counts in one (N, φ) cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    pub n: u64,
    pub phi: f64,
    pub jammed: usize,
    pub samples: usize,
}

impl Cell {
    pub fn fraction(&self) -> f64 {
        self.jammed as f64 / self.samples as f64
    }
    pub fn error(&self) -> f64 {
        binomial_se(self.jammed, self.samples)
    }
}

/// Eq. (F:eq).
pub fn h_tanh(a0: f64, a1: f64, x: f64) -> f64 {
    0.5 * (1.0 + (a0 + a1 * x).tanh())
}

/// Count jammed samples per (N, φ) for threshold `p_th`. Rows without a pressure are an
/// error (a jamming table needs P in every row). Samples are grouped by the nominal φ
/// ([`RunRow::phi_group`]): the measured φ of each packing differs in the last digits, and
/// grouping by it would make a cell of every sample.
pub fn cells(rows: &[RunRow], p_th: f64) -> Result<Vec<Cell>, AnalysisError> {
    let mut map: BTreeMap<(u64, u64), (f64, usize, usize)> = BTreeMap::new();
    for r in rows {
        let p = r.pressure.ok_or_else(|| {
            AnalysisError::Data(format!(
                "the run phi = {}, n = {}, seed = {} has an empty `pressure`; the jamming fit needs P in every row",
                r.phi, r.n, r.seed
            ))
        })?;
        let phi = r.phi_group();
        let e = map.entry((r.n, phi.to_bits())).or_insert((phi, 0, 0));
        e.2 += 1;
        if p > p_th {
            e.1 += 1;
        }
    }
    Ok(map
        .into_iter()
        .map(|((n, _), (phi, j, m))| Cell {
            n,
            phi,
            jammed: j,
            samples: m,
        })
        .collect())
}

/// The FSS fit: parameters `phi_j`, `alpha`, `A0`, `A1`.
#[derive(Debug, Clone)]
pub struct JamFit {
    pub fit: FitResult,
    pub p_th: f64,
    pub cells: Vec<Cell>,
    /// Why the fit is degenerate, if it is (φ_J or α undetermined, α at its bound, φ_J
    /// outside the table's φ range): a converged LM run is not a measurement.
    pub failure: Option<String>,
}

impl JamFit {
    pub fn scaled_x(&self, c: &Cell) -> f64 {
        (c.phi - self.fit.value("phi_j")) * (c.n as f64).powf(self.fit.value("alpha"))
    }
    pub fn h(&self, x: f64) -> f64 {
        h_tanh(self.fit.value("A0"), self.fit.value("A1"), x)
    }
}

/// Fit Eq. (f_scale) with (F:eq) to cells. Needs at least two system sizes.
pub fn fit_cells(cells: &[Cell], p_th: f64) -> Result<JamFit, AnalysisError> {
    let mut sizes: Vec<u64> = cells.iter().map(|c| c.n).collect();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.len() < 2 {
        return Err(AnalysisError::Data(format!(
            "finite-size scaling needs at least two system sizes N; the table has {:?}",
            sizes
        )));
    }
    if cells.len() < 6 {
        return Err(AnalysisError::Data(format!(
            "{} (N, phi) cells; need at least 6",
            cells.len()
        )));
    }
    // All jammed (or none): the step of f is outside the table, and the fit has nothing to
    // locate (LM would end at a flat likelihood, "zero Jacobian column").
    let (jam, tot): (usize, usize) = cells
        .iter()
        .fold((0, 0), |(j, t), c| (j + c.jammed, t + c.samples));
    let phi_range = || {
        let (lo, hi) = cells
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                (a.min(c.phi), b.max(c.phi))
            });
        format!("{lo} .. {hi}")
    };
    if jam == tot {
        return Err(AnalysisError::Data(format!(
            "every sample is jammed (P > P_th = {p_th:e} in all {tot} samples, phi = {}): phi_J lies below the table; add lower phi or raise --p-th",
            phi_range()
        )));
    }
    if jam == 0 {
        return Err(AnalysisError::Data(format!(
            "no sample is jammed (P <= P_th = {p_th:e} in all {tot} samples, phi = {}): phi_J lies above the table; add higher phi or lower --p-th",
            phi_range()
        )));
    }
    // A step with no cell in between (every f is 0 or 1): the likelihood keeps growing as
    // the step sharpens, so the width, α and A1 run off (LM ends at a zero Jacobian column).
    if cells.iter().all(|c| c.jammed == 0 || c.jammed == c.samples) {
        let below = cells
            .iter()
            .filter(|c| c.jammed == 0)
            .map(|c| c.phi)
            .fold(f64::NEG_INFINITY, f64::max);
        let above = cells
            .iter()
            .filter(|c| c.jammed == c.samples)
            .map(|c| c.phi)
            .fold(f64::INFINITY, f64::min);
        return Err(AnalysisError::Data(format!(
            "every (N, phi) cell is all jammed or all unjammed (largest unjammed phi {below}, smallest jammed phi {above}): the step is sharper than the phi grid, so its width and alpha are not determined; add phi between them or more samples"
        )));
    }
    // Start: φ where f crosses 1/2 for the largest N; width from the 0.2..0.8 range.
    let nmax = *sizes.last().expect("sizes");
    let mut big: Vec<&Cell> = cells.iter().filter(|c| c.n == nmax).collect();
    big.sort_by(|a, b| a.phi.total_cmp(&b.phi));
    let phis: Vec<f64> = cells.iter().map(|c| c.phi).collect();
    let (pmin, pmax) = (
        phis.iter().copied().fold(f64::INFINITY, f64::min),
        phis.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let mut phi_j0 = 0.5 * (pmin + pmax);
    for w in big.windows(2) {
        if w[0].fraction() < 0.5 && w[1].fraction() >= 0.5 {
            let (f0, f1) = (w[0].fraction(), w[1].fraction());
            phi_j0 = w[0].phi + (0.5 - f0) / (f1 - f0) * (w[1].phi - w[0].phi);
            break;
        }
    }
    let lo = big
        .iter()
        .find(|c| c.fraction() >= 0.2)
        .map_or(pmin, |c| c.phi);
    let hi = big
        .iter()
        .rev()
        .find(|c| c.fraction() <= 0.8)
        .map_or(pmax, |c| c.phi);
    let width = (hi - lo).abs().max((pmax - pmin) / 20.0);
    let f = |p: &[f64], out: &mut [f64]| {
        if !(p[1].is_finite() && p[1] > -3.0 && p[1] < 3.0 && positive(p[3])) {
            return false;
        }
        for (o, c) in out.iter_mut().zip(cells) {
            let x = (c.phi - p[0]) * (c.n as f64).powf(p[1]);
            *o = binomial_deviance_residual(
                c.jammed as f64,
                c.samples as f64,
                h_tanh(p[2], p[3], x),
            );
        }
        true
    };
    let opts = LsqOptions {
        cov_scale: CovScale::Known,
        ..Default::default()
    };
    // Several starting exponents; keep the best converged fit.
    let mut best: Option<FitResult> = None;
    let mut last_err = None;
    for alpha0 in [0.5, 0.3, 0.7, 1.0] {
        let a1 = 1.5 / (width * (nmax as f64).powf(alpha0));
        match least_squares(
            &["phi_j", "alpha", "A0", "A1"],
            &[phi_j0, alpha0, 0.0, a1],
            &[false; 4],
            cells.len(),
            &f,
            &opts,
        ) {
            Ok(r) => {
                if best.as_ref().is_none_or(|b| r.chi2 < b.chi2 - 1e-9) {
                    best = Some(r);
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    let fit = best.ok_or_else(|| {
        last_err.unwrap_or_else(|| AnalysisError::Fit("no start converged".into()))
    })?;
    let mut failure = fit.degeneracy(&["phi_j", "alpha"], &[("alpha", -3.0, 3.0)]);
    let pj = fit.value("phi_j");
    if !(pmin..=pmax).contains(&pj) {
        let w = format!("phi_J = {pj:.6} lies outside the table's phi range {pmin} .. {pmax}");
        failure = Some(failure.map_or(w.clone(), |f| format!("{f}; {w}")));
    }
    Ok(JamFit {
        fit,
        p_th,
        cells: cells.to_vec(),
        failure,
    })
}

/// Per N (ascending), the φ at which the jammed fraction first reaches 1/2 going up the φ
/// grid, linear between the two grid points around it; `None` where it never does or
/// already does at the lowest φ. A model-free companion of Eq. (f_scale)'s fit: it stays
/// readable where that fit is degenerate (α with an error larger than itself), and its
/// trend with N shows the finite-size shift the fit extrapolates.
pub fn half_crossings(cells: &[Cell]) -> Vec<(u64, Option<f64>)> {
    let mut ns: Vec<u64> = cells.iter().map(|c| c.n).collect();
    ns.sort_unstable();
    ns.dedup();
    ns.into_iter()
        .map(|n| {
            let mut row: Vec<&Cell> = cells.iter().filter(|c| c.n == n).collect();
            row.sort_by(|a, b| a.phi.total_cmp(&b.phi));
            let cross = row.windows(2).find_map(|w| {
                let (f0, f1) = (w[0].fraction(), w[1].fraction());
                (f0 < 0.5 && f1 >= 0.5)
                    .then(|| w[0].phi + (0.5 - f0) / (f1 - f0) * (w[1].phi - w[0].phi))
            });
            (n, cross)
        })
        .collect()
}

/// Count and fit for one threshold.
pub fn fit_table(rows: &[RunRow], p_th: f64) -> Result<JamFit, AnalysisError> {
    if !positive(p_th) {
        return Err(AnalysisError::param(
            "p_th",
            p_th,
            "must be finite and > 0 [k d0^(Delta-2)]",
        ));
    }
    fit_cells(&cells(rows, p_th)?, p_th)
}

/// φ_J for each threshold (Appendix A's robustness claim).
pub fn pth_scan(rows: &[RunRow], thresholds: &[f64]) -> Vec<(f64, Result<JamFit, String>)> {
    thresholds
        .iter()
        .map(|&t| (t, fit_table(rows, t).map_err(|e| e.to_string())))
        .collect()
}

/// Whether φ_J(P_th) stays within the combined 1-s.e. band... reported as the largest shift
/// in units of the combined standard error relative to the reference threshold.
/// None if any fit of the scan failed or is degenerate (no shift can be judged then).
pub fn max_shift_sigma(reference: &JamFit, scan: &[(f64, Result<JamFit, String>)]) -> Option<f64> {
    if reference.failure.is_some() {
        return None;
    }
    let (p0, e0) = reference.fit.get("phi_j")?;
    let mut worst: f64 = 0.0;
    for (_, r) in scan {
        let f = r.as_ref().ok().filter(|f| f.failure.is_none())?;
        let (p, e) = f.fit.get("phi_j")?;
        worst = worst.max((p - p0).abs() / (e * e + e0 * e0).sqrt());
    }
    Some(worst)
}

pub fn write_cells(path: &Path, fit: &JamFit) -> Result<(), AnalysisError> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "n,phi,samples,jammed,f,f_err,x_scaled,H_fit")?;
        for c in &fit.cells {
            let x = fit.scaled_x(c);
            writeln!(
                w,
                "{},{},{},{},{:.6},{:.6},{:e},{:.6}",
                c.n,
                c.phi,
                c.samples,
                c.jammed,
                c.fraction(),
                c.error(),
                x,
                fit.h(x)
            )?;
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

pub fn write_scan(
    path: &Path,
    scan: &[(f64, Result<JamFit, String>)],
) -> Result<(), AnalysisError> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(w, "p_th[k d0^(Delta-2)],phi_j,phi_j_err,alpha,alpha_err,A0,A0_err,A1,A1_err,reduced_chi2,error")?;
        for (t, r) in scan {
            match r {
                Ok(f) => {
                    let g = |n: &str| f.fit.get(n).expect("param");
                    let v = ["phi_j", "alpha", "A0", "A1"].map(g);
                    let why = f.failure.as_ref().map_or(String::new(), |e| format!("\"degenerate: {}\"", e.replace('"', "'")));
                    writeln!(w, "{t:e},{:.7},{:.2e},{:.5},{:.2e},{:.5},{:.2e},{:.5},{:.2e},{:.4},{why}", v[0].0, v[0].1, v[1].0, v[1].1, v[2].0, v[2].1, v[3].0, v[3].1, f.fit.reduced_chi2)?;
                }
                Err(e) => writeln!(w, "{t:e},,,,,,,,,,\"{}\"", e.replace('"', "'"))?,
            }
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

/// f vs φ per N, the collapse with the tanh curve, and φ_J vs P_th.
pub fn figure(
    path: &Path,
    fit: &JamFit,
    scan: &[(f64, Result<JamFit, String>)],
) -> Result<(), AnalysisError> {
    let mut sizes: Vec<u64> = fit.cells.iter().map(|c| c.n).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut raw = Panel::new(
        format!("jammed fraction, P_th = {:e} k d0^(Delta-2)", fit.p_th),
        "phi",
        "f",
    )
    .legend_outside();
    let mut col = Panel::new(
        "finite-size scaling, Eq. (f_scale)",
        "(phi - phi_J) N^alpha",
        "f",
    )
    .legend_outside();
    for (i, &n) in sizes.iter().enumerate() {
        let cs: Vec<&Cell> = fit.cells.iter().filter(|c| c.n == n).collect();
        raw.push(
            Series::points(
                format!("N = {n}"),
                cs.iter().map(|c| (c.phi, c.fraction())).collect(),
            )
            .with_errors(cs.iter().map(|c| c.error()).collect())
            .with_color(i),
        );
        col.push(
            Series::points(
                format!("N = {n}"),
                cs.iter().map(|c| (fit.scaled_x(c), c.fraction())).collect(),
            )
            .with_errors(cs.iter().map(|c| c.error()).collect())
            .with_color(i),
        );
    }
    let xs: Vec<f64> = fit.cells.iter().map(|c| fit.scaled_x(c)).collect();
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    col.push(
        Series::line(
            "(1 + tanh(A0 + A1 x))/2",
            (0..=200)
                .map(|i| {
                    let x = x0 + (x1 - x0) * i as f64 / 200.0;
                    (x, fit.h(x))
                })
                .collect(),
        )
        .with_color(7),
    );
    // Shifts relative to the main threshold, in units of 1e-4 (tick labels keep 3 decimals).
    let (p_ref, _) = fit.fit.get("phi_j").expect("phi_j");
    let mut sc = Panel::new(
        format!("phi_J(P_th) - {p_ref:.5}"),
        "P_th [k d0^(Delta-2)]",
        "shift of phi_J [1e-4]",
    )
    .log_x();
    let ok: Vec<(f64, f64, f64)> = scan
        .iter()
        .filter_map(|(t, r)| {
            r.as_ref()
                .ok()
                .and_then(|f| f.fit.get("phi_j"))
                .map(|(p, e)| (*t, p, e))
        })
        .collect();
    sc.push(
        Series::points(
            "phi_J ± s.e.",
            ok.iter().map(|v| (v.0, (v.1 - p_ref) * 1e4)).collect(),
        )
        .with_errors(ok.iter().map(|v| v.2 * 1e4).collect()),
    );
    write_figure(path, &[raw, col, sc], 3, (760, 500))?;
    Ok(())
}
