//! Scaling collapse of the shear modulus (Eqs. G_scale, G_fit, G:eq1).
//!
//! G(φ, γ0) = G0 (φ − φ_J)^a 𝒢(γ0/(φ − φ_J)^b) with 𝒢(x) = B0/(1 + exp(Σ_{n=1..3} B_n (ln x)^n))
//! (Eq. G_fit; G0 = k d0^(Δ−2) = 1 in reduced units, so B0 carries the amplitude). The paper
//! writes "log" and never says which. ln is the default because the paper's other "log"
//! is a natural one: n_c = −1/log(4p(1−p)) (= 1/log(1 + (C−1)²) in any base, since
//! 4p(1−p) = 1/(1 + (C−1)²)) is the cut-off of the form e^(−n/n_c), which needs ln; and
//! with log10 the paper's B_n cannot give c ≈ 1/2 (the local c(x) peaks at 0.29, at x ≈ 11).
//! log10 is an option.
//!
//! The fit minimises Σ (ln G_obs − ln G_model)²/σ², σ = 1 (relative scatter from the data,
//! [`CovScale::ResidualVariance`]) or σ = G′_err/G′ with weights; every run is one point.
//! φ_J fixed (the FSS value) or free.
//!
//! **c.** The fitted 𝒢 has no constant large-x slope (its log-slope is
//! −(B1 + 2B2 ln x + 3B3 ln²x)·e^E/(1 + e^E)), so c is estimated from the data: a power-law
//! fit ln y = k − c ln x of the collapsed points y = G/(G0(φ−φ_J)^a), x = γ0/(φ−φ_J)^b with
//! x > x* (default: the paper's 10 if enough points lie above it, [`default_x_star`]), using
//! a, b, φ_J of the fixed-φ_J collapse. a + b·c follows
//! with the delta-method error (c taken as independent of a, b) and a bootstrap error.
//!
//! **Bootstrap.** Rows are resampled with replacement within each (N, nominal φ, γ0) cell when
//! every cell has at least two samples (seeds), otherwise over the whole table; each replicate
//! refits everything; the bootstrap s.e. is the standard deviation over replicates.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::lsq::{curve_fit, least_squares, FitResult, LsqOptions};
use super::stats::mean_sd;
use super::{positive, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::io::table::RunRow;
use crate::plot::{write_figure, Panel, Series};

/// Logarithm in Eq. (G_fit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogBase {
    E,
    Ten,
}

pub const PARAMS: [&str; 7] = ["phi_j", "a", "b", "B0", "B1", "B2", "B3"];

/// Points of a collapse fit.
#[derive(Debug, Clone, Default)]
pub struct ScalingData {
    pub phi: Vec<f64>,
    pub gamma0: Vec<f64>,
    /// G′ [k d0^(Δ−2)], > 0.
    pub g: Vec<f64>,
    /// Standard error of ln G per point, for weighted fits.
    pub sigma_ln: Option<Vec<f64>>,
    /// State point of each run, (N, nominal φ) ([`RunRow::phi_group`]): the bootstrap
    /// resamples seeds within (N, nominal φ, γ0); the fit itself uses the measured φ.
    pub cell: Vec<(u64, f64)>,
}

impl ScalingData {
    pub fn len(&self) -> usize {
        self.g.len()
    }
    pub fn is_empty(&self) -> bool {
        self.g.is_empty()
    }
    fn subset(&self, idx: &[usize]) -> Self {
        Self {
            phi: idx.iter().map(|&i| self.phi[i]).collect(),
            gamma0: idx.iter().map(|&i| self.gamma0[i]).collect(),
            g: idx.iter().map(|&i| self.g[i]).collect(),
            sigma_ln: self
                .sigma_ln
                .as_ref()
                .map(|s| idx.iter().map(|&i| s[i]).collect()),
            cell: idx.iter().map(|&i| self.cell[i]).collect(),
        }
    }

    /// Points from a run table: rows with γ0 > 0 and G′ > 0. Rows with G′ ≤ 0 (or missing)
    /// cannot enter a log fit and are counted in the returned `skipped`.
    pub fn from_rows(rows: &[RunRow], weighted: bool) -> Result<(Self, usize), AnalysisError> {
        let mut d = Self::default();
        let mut sig = Vec::new();
        let mut skipped = 0;
        for r in rows {
            match r.g_storage {
                Some(g) if g > 0.0 && r.gamma0 > 0.0 => {
                    d.phi.push(r.phi);
                    d.gamma0.push(r.gamma0);
                    d.g.push(g);
                    d.cell.push((r.n, r.phi_group()));
                    if weighted {
                        let e = r.g_storage_err.filter(|e| *e > 0.0).ok_or_else(|| {
                            AnalysisError::Data(format!(
                                "weighted fit: the run phi = {}, gamma0 = {}, seed = {} has no `g_storage_err` > 0",
                                r.phi, r.gamma0, r.seed
                            ))
                        })?;
                        sig.push(e / g);
                    }
                }
                _ => skipped += 1,
            }
        }
        if weighted {
            d.sigma_ln = Some(sig);
        }
        Ok((d, skipped))
    }
}

/// ln(1 + e^E) without overflow.
fn softplus(e: f64) -> f64 {
    if e > 30.0 {
        e + (-e).exp().ln_1p()
    } else {
        e.exp().ln_1p()
    }
}

/// ln 𝒢(x) from ln x (Eq. G_fit).
pub fn ln_scaling_function(p: &[f64], ln_x: f64, base: LogBase) -> f64 {
    let l = match base {
        LogBase::E => ln_x,
        LogBase::Ten => ln_x / std::f64::consts::LN_10,
    };
    let e = p[4] * l + p[5] * l * l + p[6] * l * l * l;
    p[3].ln() - softplus(e)
}

/// ln G of Eq. (G_scale) for parameters [φ_J, a, b, B0, B1, B2, B3]; None if φ ≤ φ_J.
pub fn ln_g_model(p: &[f64], phi: f64, gamma0: f64, base: LogBase) -> Option<f64> {
    let d = phi - p[0];
    if d.is_nan() || d <= 0.0 || !positive(p[3]) {
        return None;
    }
    let ld = d.ln();
    let ln_x = gamma0.ln() - p[2] * ld;
    Some(p[1] * ld + ln_scaling_function(p, ln_x, base))
}

/// Local log-slope d ln 𝒢 / d ln x.
pub fn scaling_slope(p: &[f64], x: f64, base: LogBase) -> f64 {
    let h = 1e-5;
    (ln_scaling_function(p, x.ln() + h, base) - ln_scaling_function(p, x.ln() - h, base))
        / (2.0 * h)
}

/// Fit the collapse; `start` (7 values) overrides the default start.
pub fn fit_scaling(
    d: &ScalingData,
    phi_j: f64,
    free_phi_j: bool,
    base: LogBase,
    start: Option<&[f64]>,
) -> Result<FitResult, AnalysisError> {
    let pmin = d.phi.iter().copied().fold(f64::INFINITY, f64::min);
    if phi_j.is_nan() || phi_j >= pmin {
        return Err(AnalysisError::param(
            "phi_j",
            phi_j,
            &format!("must be below the smallest phi in the table ({pmin})"),
        ));
    }
    let y: Vec<f64> = d.g.iter().map(|g| g.ln()).collect();
    let f = |p: &[f64], out: &mut [f64]| {
        for i in 0..d.len() {
            let Some(m) = ln_g_model(p, d.phi[i], d.gamma0[i], base) else {
                return false;
            };
            let w = d.sigma_ln.as_ref().map_or(1.0, |s| s[i]);
            out[i] = (y[i] - m) / w;
        }
        true
    };
    let fixed = [!free_phi_j, false, false, false, false, false, false];
    let opts = LsqOptions::default();
    if let Some(s) = start {
        let mut s = s.to_vec();
        s[0] = if free_phi_j {
            s[0].min(pmin - 1e-9)
        } else {
            phi_j
        };
        if let Ok(r) = least_squares(&PARAMS, &s, &fixed, d.len(), &f, &opts) {
            return Ok(r);
        }
    }
    let mut best: Option<FitResult> = None;
    let mut last = None;
    for a0 in [0.5, 1.0] {
        let b0 = {
            let mut v: Vec<f64> = (0..d.len())
                .map(|i| y[i] - a0 * (d.phi[i] - phi_j).ln())
                .collect();
            v.sort_by(f64::total_cmp);
            2.0 * v[v.len() / 2].exp()
        };
        let p0 = [phi_j, a0, 1.0, b0, 1.0, 0.0, 0.0];
        match least_squares(
            &PARAMS,
            &p0,
            &[true, false, false, false, false, false, false],
            d.len(),
            &f,
            &opts,
        )
        .and_then(|r| {
            if free_phi_j {
                least_squares(&PARAMS, &r.values, &fixed, d.len(), &f, &opts)
            } else {
                Ok(r)
            }
        }) {
            Ok(r) => {
                if best.as_ref().is_none_or(|b| r.chi2 < b.chi2) {
                    best = Some(r);
                }
            }
            Err(e) => last = Some(e),
        }
    }
    best.ok_or_else(|| last.expect("an error"))
}

/// The c estimator: power-law fit of the collapsed data above x*.
#[derive(Debug, Clone)]
pub struct CEstimate {
    pub x_star: f64,
    pub n_points: usize,
    /// Parameters `ln_k`, `c`.
    pub fit: FitResult,
}

impl CEstimate {
    pub fn c(&self) -> (f64, f64) {
        self.fit.get("c").expect("c")
    }
}

/// Collapsed coordinates (x, y) of each point for collapse parameters p.
pub fn collapsed(d: &ScalingData, p: &[f64]) -> Vec<(f64, f64)> {
    (0..d.len())
        .map(|i| {
            let dd = d.phi[i] - p[0];
            (d.gamma0[i] / dd.powf(p[2]), d.g[i] / dd.powf(p[1]))
        })
        .collect()
}

/// Fewest collapsed points the default x* leaves above it for the power-law fit of c.
pub const MIN_C_POINTS: usize = 6;

/// Default x* from the data: the paper's x* = 10 (where its 𝒢 has local c ≈ 1/2) when at
/// least [`MIN_C_POINTS`] points lie above it; otherwise the x that leaves
/// the upper quarter of the collapsed points (at least [`MIN_C_POINTS`]) above it. Returns
/// x* and a sentence saying which rule chose it.
pub fn default_x_star(d: &ScalingData, p: &[f64]) -> (f64, String) {
    let mut xs: Vec<f64> = collapsed(d, p).into_iter().map(|q| q.0).collect();
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    let above10 = xs.iter().filter(|&&x| x > 10.0).count();
    if above10 >= MIN_C_POINTS {
        return (
            10.0,
            format!("x* = 10 (the paper's; {above10} of {n} points above it)"),
        );
    }
    let keep = MIN_C_POINTS.max(n / 4).min(n);
    // Just below the keep-th largest x, so that exactly `keep` points lie above.
    let x = if keep >= n {
        xs[0] * 0.999
    } else {
        (xs[n - keep] * xs[n - keep - 1]).sqrt()
    };
    (
        x,
        format!(
            "x* = {x:.4} chosen from the data: x* = 10 leaves {above10} of {n} points, so x* leaves the upper quarter ({keep} points, x = {:.3} .. {:.3}) above it; set --x-star to choose",
            xs[n - keep],
            xs[n - 1]
        ),
    )
}

pub fn estimate_c(d: &ScalingData, p: &[f64], x_star: f64) -> Result<CEstimate, AnalysisError> {
    let pts: Vec<(f64, f64)> = collapsed(d, p)
        .into_iter()
        .filter(|q| q.0 > x_star)
        .collect();
    if pts.len() < 3 {
        return Err(AnalysisError::Data(format!(
            "{} collapsed points with x > x* = {x_star}; need at least 3 (lower --x-star: the collapsed x range from {:.3} to {:.3})",
            pts.len(),
            collapsed(d, p).iter().map(|q| q.0).fold(f64::INFINITY, f64::min),
            collapsed(d, p).iter().map(|q| q.0).fold(0.0, f64::max)
        )));
    }
    let xs: Vec<f64> = pts.iter().map(|q| q.0.ln()).collect();
    let ys: Vec<f64> = pts.iter().map(|q| q.1.ln()).collect();
    let fit = curve_fit(
        &["ln_k", "c"],
        &[ys.iter().sum::<f64>() / ys.len() as f64, 0.5],
        &[false, false],
        (&xs, &ys, None),
        |q, lx| Some(q[0] - q[1] * lx),
        &LsqOptions::default(),
    )?;
    Ok(CEstimate {
        x_star,
        n_points: pts.len(),
        fit,
    })
}

/// Options of [`analyse`].
#[derive(Debug, Clone)]
pub struct ScalingOptions {
    /// φ_J for the fixed fit and start of the free fit.
    pub phi_j: f64,
    pub free_phi_j: bool,
    pub base: LogBase,
    pub weighted: bool,
    /// Lower end of the power-law fit of c; None: [`default_x_star`].
    pub x_star: Option<f64>,
    pub bootstrap: usize,
    pub seed: u64,
}

impl Default for ScalingOptions {
    fn default() -> Self {
        Self {
            phi_j: 0.6494,
            free_phi_j: true,
            base: LogBase::E,
            weighted: false,
            x_star: None,
            bootstrap: 200,
            seed: 1,
        }
    }
}

/// Bootstrap standard errors.
#[derive(Debug, Clone, Default)]
pub struct BootstrapSe {
    pub replicates: usize,
    pub failed: usize,
    pub stratified: bool,
    /// Per parameter of the fixed-φ_J fit (PARAMS order).
    pub fixed: Vec<f64>,
    /// Per parameter of the free-φ_J fit.
    pub free: Vec<f64>,
    pub c: f64,
    pub a_plus_bc: f64,
}

pub struct ScalingAnalysis {
    pub data: ScalingData,
    pub skipped: usize,
    /// x* used for c and how it was chosen.
    pub x_star: f64,
    pub x_star_note: String,
    pub opts: ScalingOptions,
    pub fixed: FitResult,
    pub free: Option<Result<FitResult, String>>,
    pub c: Result<CEstimate, String>,
    pub bootstrap: Option<BootstrapSe>,
}

impl ScalingAnalysis {
    /// Fits that failed or are degenerate, each with its reason (an exponent or amplitude
    /// whose error exceeds its value, φ_J at the edge of its domain, no estimate of c).
    pub fn failures(&self) -> Vec<String> {
        let pmin = self.data.phi.iter().copied().fold(f64::INFINITY, f64::min);
        let mut out = Vec::new();
        if let Some(w) = self.fixed.degeneracy(&["a", "b", "B0"], &[]) {
            out.push(format!("collapse with phi_J fixed: {w}"));
        }
        match &self.free {
            Some(Ok(f)) => {
                if let Some(w) = f.degeneracy(&["phi_j", "a", "b", "B0"], &[("phi_j", 0.0, pmin)]) {
                    out.push(format!("collapse with phi_J free: {w}"));
                }
            }
            Some(Err(e)) => out.push(format!("collapse with phi_J free: {e}")),
            None => {}
        }
        match &self.c {
            Ok(c) => {
                if let Some(w) = c.fit.degeneracy(&["c"], &[]) {
                    out.push(format!("power-law c above x* = {}: {w}", c.x_star));
                }
            }
            Err(e) => out.push(format!("c: {e}")),
        }
        out
    }

    /// a + b·c and its delta-method error (c independent of a, b).
    pub fn a_plus_bc(&self) -> Option<(f64, f64)> {
        let c = self.c.as_ref().ok()?;
        let (cv, ce) = c.c();
        let (a, ae) = self.fixed.get("a")?;
        let (b, be) = self.fixed.get("b")?;
        let cab = self.fixed.covariance_of("a", "b");
        let var = ae * ae + cv * cv * be * be + 2.0 * cv * cab + b * b * ce * ce;
        Some((a + b * cv, var.max(0.0).sqrt()))
    }
}

pub fn analyse(rows: &[RunRow], o: &ScalingOptions) -> Result<ScalingAnalysis, AnalysisError> {
    if let Some(x) = o.x_star.filter(|x| !positive(*x)) {
        return Err(AnalysisError::param("x_star", x, "must be finite and > 0"));
    }
    if !(o.phi_j > 0.0 && o.phi_j < 1.0) {
        return Err(AnalysisError::param(
            "phi_j",
            o.phi_j,
            "must satisfy 0 < phi_j < 1",
        ));
    }
    let (data, skipped) = ScalingData::from_rows(rows, o.weighted)?;
    if data.len() < 8 {
        return Err(AnalysisError::Data(format!(
            "{} usable rows (gamma0 > 0 and g_storage > 0); the collapse needs at least 8",
            data.len()
        )));
    }
    let fixed = fit_scaling(&data, o.phi_j, false, o.base, None)?;
    let free = o.free_phi_j.then(|| {
        fit_scaling(&data, o.phi_j, true, o.base, Some(&fixed.values)).map_err(|e| e.to_string())
    });
    let (x_star, x_star_note) = match o.x_star {
        Some(x) => (x, format!("x* = {x} (--x-star)")),
        None => default_x_star(&data, &fixed.values),
    };
    let c = estimate_c(&data, &fixed.values, x_star).map_err(|e| e.to_string());
    let bootstrap = (o.bootstrap > 0).then(|| {
        bootstrap(
            &data,
            o,
            x_star,
            &fixed,
            free.as_ref().and_then(|r| r.as_ref().ok()),
        )
    });
    Ok(ScalingAnalysis {
        data,
        skipped,
        x_star,
        x_star_note,
        opts: o.clone(),
        fixed,
        free,
        c,
        bootstrap,
    })
}

fn bootstrap(
    d: &ScalingData,
    o: &ScalingOptions,
    x_star: f64,
    fixed: &FitResult,
    free: Option<&FitResult>,
) -> BootstrapSe {
    let mut cells: BTreeMap<(u64, u64, u64), Vec<usize>> = BTreeMap::new();
    for i in 0..d.len() {
        let (n, phi) = d.cell[i];
        cells
            .entry((n, phi.to_bits(), d.gamma0[i].to_bits()))
            .or_default()
            .push(i);
    }
    let stratified = cells.values().all(|v| v.len() >= 2);
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let mut fx: Vec<Vec<f64>> = Vec::new();
    let mut fr: Vec<Vec<f64>> = Vec::new();
    let mut cs = Vec::new();
    let mut abc = Vec::new();
    let mut failed = 0;
    for _ in 0..o.bootstrap {
        let idx: Vec<usize> = if stratified {
            cells
                .values()
                .flat_map(|v| {
                    (0..v.len())
                        .map(|_| v[rng.gen_range(0..v.len())])
                        .collect::<Vec<_>>()
                })
                .collect()
        } else {
            (0..d.len()).map(|_| rng.gen_range(0..d.len())).collect()
        };
        let s = d.subset(&idx);
        let Ok(f) = fit_scaling(&s, o.phi_j, false, o.base, Some(&fixed.values)) else {
            failed += 1;
            continue;
        };
        if let Ok(c) = estimate_c(&s, &f.values, x_star) {
            let cv = c.c().0;
            cs.push(cv);
            abc.push(f.value("a") + f.value("b") * cv);
        }
        if let Some(fr0) = free {
            match fit_scaling(&s, fr0.value("phi_j"), true, o.base, Some(&fr0.values)) {
                Ok(g) => fr.push(g.values),
                Err(_) => failed += 1,
            }
        }
        fx.push(f.values);
    }
    let col_sd = |v: &[Vec<f64>]| -> Vec<f64> {
        if v.len() < 2 {
            return vec![f64::NAN; 7];
        }
        (0..7)
            .map(|k| mean_sd(&v.iter().map(|r| r[k]).collect::<Vec<_>>()).1)
            .collect()
    };
    BootstrapSe {
        replicates: o.bootstrap,
        failed,
        stratified,
        fixed: col_sd(&fx),
        free: col_sd(&fr),
        c: if cs.len() > 1 {
            mean_sd(&cs).1
        } else {
            f64::NAN
        },
        a_plus_bc: if abc.len() > 1 {
            mean_sd(&abc).1
        } else {
            f64::NAN
        },
    }
}

impl ScalingAnalysis {
    pub fn summary(&self) -> String {
        let mut s = format!(
            "scaling collapse, Eqs. (G_scale), (G_fit): G = G0 (phi - phi_J)^a B0/(1 + exp(sum_n B_n ({} x)^n)), x = gamma0/(phi - phi_J)^b, G0 = 1 k d0^(Delta-2)\n  points: {} (skipped {} rows with gamma0 = 0 or G' <= 0), residuals ln G{}\n",
            if self.opts.base == LogBase::E { "ln" } else { "log10" },
            self.data.len(),
            self.skipped,
            if self.opts.weighted { " / (G'_err/G')" } else { ", unweighted (errors scaled by the residual variance)" }
        );
        let bs = self.bootstrap.as_ref();
        let table = |f: &FitResult, bse: Option<&Vec<f64>>| -> String {
            let mut t = String::new();
            for (k, name) in PARAMS.iter().enumerate() {
                let (v, e) = (f.values[k], f.std_errors[k]);
                if f.fixed[k] {
                    t.push_str(&format!("    {name:<6} = {v:.6} (fixed)\n"));
                } else {
                    let b = bse.map_or(String::new(), |b| format!(", bootstrap s.e. {:.2e}", b[k]));
                    t.push_str(&format!("    {name:<6} = {v:.6} ± {e:.2e}{b}\n"));
                }
            }
            t.push_str(&format!(
                "    reduced chi2 = {:.4e} (dof {})\n",
                f.reduced_chi2, f.dof
            ));
            t
        };
        s.push_str(&format!("  phi_J fixed at {}:\n", self.opts.phi_j));
        s.push_str(&table(&self.fixed, bs.map(|b| &b.fixed)));
        match &self.free {
            Some(Ok(f)) => {
                s.push_str("  phi_J free:\n");
                s.push_str(&table(f, bs.map(|b| &b.free)));
            }
            Some(Err(e)) => s.push_str(&format!("  phi_J free: {e}\n")),
            None => {}
        }
        s.push_str(&format!("  {}\n", self.x_star_note));
        match &self.c {
            Ok(c) => {
                let (cv, ce) = c.c();
                let p = &self.fixed.values;
                s.push_str(&format!(
                    "  c (power-law fit of the collapsed data with x > x* = {:.4}, {} points): c = {cv:.4} ± {ce:.4}{}\n    for reference, the fitted scaling function's local c(x) = -d ln calG/d ln x: {:.4} at x*, {:.4} at the largest x\n",
                    c.x_star,
                    c.n_points,
                    bs.map_or(String::new(), |b| format!(", bootstrap s.e. {:.4}", b.c)),
                    -scaling_slope(p, c.x_star, self.opts.base),
                    -scaling_slope(p, collapsed(&self.data, p).iter().map(|q| q.0).fold(0.0, f64::max), self.opts.base)
                ));
                if let Some((v, e)) = self.a_plus_bc() {
                    s.push_str(&format!(
                        "  a + b c = {v:.4} ± {e:.4} (delta method){}\n",
                        bs.map_or(String::new(), |b| format!(
                            ", bootstrap s.e. {:.4}",
                            b.a_plus_bc
                        ))
                    ));
                }
            }
            Err(e) => s.push_str(&format!("  c: {e}\n")),
        }
        if let Some(b) = bs {
            s.push_str(&format!(
                "  bootstrap: {} replicates ({}), {} failed fits\n",
                b.replicates,
                if b.stratified {
                    "resampling seeds within each (N, nominal phi, gamma0) cell"
                } else {
                    "resampling rows over the whole table"
                },
                b.failed
            ));
        }
        for f in self.failures() {
            s.push_str(&format!("  FAILED: {f}\n"));
        }
        s
    }

    pub fn write_csv(&self, dir: &Path) -> Result<(), AnalysisError> {
        let p = dir.join("collapse.csv");
        let v = &self.fixed.values;
        write_atomic(&p, |w: &mut dyn Write| {
            writeln!(
                w,
                "phi,gamma0,g_storage[k d0^(Delta-2)],x,y[k d0^(Delta-2)],y_fit[k d0^(Delta-2)]"
            )?;
            for (i, (x, y)) in collapsed(&self.data, v).into_iter().enumerate() {
                let yf = ln_scaling_function(v, x.ln(), self.opts.base).exp();
                writeln!(
                    w,
                    "{},{:e},{:e},{:e},{:e},{:e}",
                    self.data.phi[i], self.data.gamma0[i], self.data.g[i], x, y, yf
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(&p, e))?;
        let p = dir.join("scaling_params.csv");
        let bs = self.bootstrap.as_ref();
        write_atomic(&p, |w: &mut dyn Write| {
            writeln!(w, "fit,param,value,se,bootstrap_se")?;
            let mut rows = vec![("phi_j_fixed", &self.fixed, bs.map(|b| &b.fixed))];
            if let Some(Ok(f)) = &self.free {
                rows.push(("phi_j_free", f, bs.map(|b| &b.free)));
            }
            for (name, f, b) in rows {
                for k in 0..PARAMS.len() {
                    writeln!(
                        w,
                        "{name},{},{:.8e},{:.4e},{}",
                        PARAMS[k],
                        f.values[k],
                        f.std_errors[k],
                        b.map_or(String::new(), |b| format!("{:.4e}", b[k]))
                    )?;
                }
            }
            if let Ok(c) = &self.c {
                let (cv, ce) = c.c();
                writeln!(
                    w,
                    "c_powerlaw_x>{:.4},c,{cv:.8e},{ce:.4e},{}",
                    c.x_star,
                    bs.map_or(String::new(), |b| format!("{:.4e}", b.c))
                )?;
            }
            if let Some((v, e)) = self.a_plus_bc() {
                writeln!(
                    w,
                    "derived,a+b*c,{v:.8e},{e:.4e},{}",
                    bs.map_or(String::new(), |b| format!("{:.4e}", b.a_plus_bc))
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(&p, e))
    }

    pub fn figure(&self, path: &Path) -> Result<(), AnalysisError> {
        self.figure_with_paper(path, None)
    }

    /// [`Self::figure`] with the paper's scaling function, Eq. (G_fit) with its B0..B3,
    /// drawn over the same x range beside ours.
    pub fn figure_with_paper(
        &self,
        path: &Path,
        paper_b: Option<[f64; 4]>,
    ) -> Result<(), AnalysisError> {
        let v = &self.fixed.values;
        let mut gam: Vec<f64> = self.data.gamma0.clone();
        gam.sort_by(f64::total_cmp);
        gam.dedup();
        let mut raw = Panel::new("G vs phi - phi_J", "phi - phi_J", "G [k d0^(Delta-2)]")
            .log_x()
            .log_y()
            .legend_outside();
        // A degenerate fit (a, b or B0 with an error above its value) still draws, since
        // its points are the data; the title says the axes' exponents are not measured.
        let title = if self.fixed.degeneracy(&["a", "b", "B0"], &[]).is_some() {
            "scaling collapse, Eq. (G_scale): fit DEGENERATE, a and b undetermined"
        } else {
            "scaling collapse, Eq. (G_scale)"
        };
        let mut col = Panel::new(
            title,
            "x = gamma0 / (phi - phi_J)^b",
            "G / (G0 (phi - phi_J)^a)",
        )
        .log_x()
        .log_y()
        .legend_outside();
        let cp = collapsed(&self.data, v);
        for (k, g) in gam.iter().enumerate() {
            let idx: Vec<usize> = (0..self.data.len())
                .filter(|&i| self.data.gamma0[i] == *g)
                .collect();
            raw.push(
                Series::points(
                    format!("gamma0 = {g:e}"),
                    idx.iter()
                        .map(|&i| (self.data.phi[i] - v[0], self.data.g[i]))
                        .collect(),
                )
                .with_color(k),
            );
            col.push(
                Series::points(
                    format!("gamma0 = {g:e}"),
                    idx.iter().map(|&i| cp[i]).collect(),
                )
                .with_color(k),
            );
        }
        let x0 = cp.iter().map(|q| q.0).fold(f64::INFINITY, f64::min);
        let x1 = cp.iter().map(|q| q.0).fold(0.0, f64::max);
        let grid: Vec<f64> = (0..=100)
            .map(|i| x0 * (x1 / x0).powf(i as f64 / 100.0))
            .collect();
        col.push(
            Series::line(
                "fitted scaling function (G_fit)",
                grid.iter()
                    .map(|&x| (x, ln_scaling_function(v, x.ln(), self.opts.base).exp()))
                    .collect(),
            )
            .with_color(7),
        );
        if let Some(b) = paper_b {
            let mut pv = v.clone();
            pv[3..7].copy_from_slice(&b);
            col.push(
                Series::line(
                    format!(
                        "paper's G_fit (B0..B3 = {}, {}, {}, {})",
                        b[0], b[1], b[2], b[3]
                    ),
                    grid.iter()
                        .map(|&x| (x, ln_scaling_function(&pv, x.ln(), self.opts.base).exp()))
                        .collect(),
                )
                .with_color(6),
            );
        }
        if let Ok(c) = &self.c {
            let (cv, _) = c.c();
            let k = c.fit.value("ln_k").exp();
            let xs = c.x_star.max(x0);
            col.push(
                Series::line(
                    format!("power law above x* (c = {cv:.3})"),
                    vec![(xs, k * xs.powf(-cv)), (x1, k * x1.powf(-cv))],
                )
                .with_color(5),
            );
            col.push(Series::guide(
                "x^-1/2",
                vec![
                    (xs, k * xs.powf(-cv) * 1.5),
                    (x1, k * xs.powf(-cv) * 1.5 * (x1 / xs).powf(-0.5)),
                ],
            ));
        }
        write_figure(path, &[raw, col], 2, (860, 560))?;
        Ok(())
    }
}
