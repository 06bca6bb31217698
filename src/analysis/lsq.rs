//! Nonlinear least squares with parameter covariance.
//!
//! The minimiser is the `levenberg-marquardt` crate (MINPACK's trust-region LM on nalgebra);
//! this module adds what the paper's fits need around it: named parameters, parameters held
//! fixed (φ_J fixed or free, the exponent of ρ(s) fixed or free), a finite-difference Jacobian
//! that steps back from the edge of the model's domain, and the covariance
//! `cov = s² (JᵀJ)⁻¹` at the minimum, where `J` is the Jacobian of the (already weighted)
//! residuals and `s² = χ²/(m − p)` is the residual variance ([`CovScale::ResidualVariance`],
//! the default, as in the paper's Levenberg–Marquardt fits) or 1 when the residuals are
//! standardised by known errors ([`CovScale::Known`], used for count data).

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};

use super::AnalysisError;

/// How the covariance `(JᵀJ)⁻¹` is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CovScale {
    /// Multiply by the residual variance χ²/(m − p): the errors come from the scatter of the
    /// data about the fit. Right when the per-point errors are unknown or only relative.
    ResidualVariance,
    /// Residuals are already divided by their true standard deviations (or are deviance
    /// residuals of count data): use `(JᵀJ)⁻¹` as it is, and report χ²/dof as a check.
    Known,
}

#[derive(Debug, Clone)]
pub struct LsqOptions {
    pub cov_scale: CovScale,
    /// Relative step of the central-difference Jacobian.
    pub fd_rel_step: f64,
    /// ftol = xtol of the LM iteration.
    pub tol: f64,
    /// Maximum number of residual evaluations, in units of (p + 1).
    pub patience: usize,
}

impl Default for LsqOptions {
    fn default() -> Self {
        Self {
            cov_scale: CovScale::ResidualVariance,
            fd_rel_step: 1e-6,
            tol: 1e-12,
            patience: 400,
        }
    }
}

/// Result of a fit: every parameter as value ± standard error, the covariance and χ².
#[derive(Debug, Clone)]
pub struct FitResult {
    pub names: Vec<String>,
    pub values: Vec<f64>,
    /// Standard errors; 0 for parameters held fixed.
    pub std_errors: Vec<f64>,
    pub fixed: Vec<bool>,
    /// Full p×p covariance (rows/columns of fixed parameters are zero).
    pub covariance: DMatrix<f64>,
    /// Sum of squared residuals at the minimum.
    pub chi2: f64,
    pub n_points: usize,
    /// m − (number of free parameters).
    pub dof: usize,
    /// χ²/dof.
    pub reduced_chi2: f64,
    pub evaluations: usize,
    pub termination: String,
}

impl FitResult {
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
    /// (value, standard error) of a named parameter.
    pub fn get(&self, name: &str) -> Option<(f64, f64)> {
        self.index(name)
            .map(|i| (self.values[i], self.std_errors[i]))
    }
    /// `value` of a named parameter; panics on a wrong name (a programming error).
    pub fn value(&self, name: &str) -> f64 {
        self.get(name)
            .unwrap_or_else(|| panic!("no parameter {name}"))
            .0
    }
    pub fn covariance_of(&self, a: &str, b: &str) -> f64 {
        match (self.index(a), self.index(b)) {
            (Some(i), Some(j)) => self.covariance[(i, j)],
            _ => f64::NAN,
        }
    }
    /// Multinomial correction for an amplitude fitted by Poisson likelihood to a histogram
    /// whose total count `n_total` is fixed by design (a density normalised over all events).
    /// The Poisson fit treats the count above the cut as Poisson, Var(ln A) ∋ 1/n_above;
    /// with a fixed total it is binomial, (1 − f)/n_above with f = n_above/n_total, so
    /// Var(ln A) drops by exactly 1/n_total, while the shape parameters and their
    /// covariances with A are unchanged (the shape is independent of the total).
    pub fn condition_on_total(&mut self, amplitude: usize, n_total: f64) {
        let a = self.values[amplitude];
        let v = (self.covariance[(amplitude, amplitude)] - a * a / n_total).max(0.0);
        self.covariance[(amplitude, amplitude)] = v;
        self.std_errors[amplitude] = v.sqrt();
    }

    /// Why this fit is degenerate, if it is: a free parameter among `magnitudes` whose
    /// standard error is not finite or exceeds its |value| (the data do not fix it), or a
    /// free parameter within 1e-6 (relative to the range) of a bound of its domain in
    /// `bounds` (name, lo, hi), where LM stopped against the edge rather than at a minimum.
    /// Parameters not listed (shape coefficients that may well be ~0) are not judged.
    pub fn degeneracy(&self, magnitudes: &[&str], bounds: &[(&str, f64, f64)]) -> Option<String> {
        let mut why = Vec::new();
        for &n in magnitudes {
            let Some(i) = self.index(n) else { continue };
            let (v, e) = (self.values[i], self.std_errors[i]);
            let determined = e.is_finite() && e <= v.abs();
            if !self.fixed[i] && !determined {
                why.push(format!(
                    "{n} = {v:.6e} ± {e:.2e}: the error exceeds the value"
                ));
            }
        }
        for &(n, lo, hi) in bounds {
            let Some(i) = self.index(n) else { continue };
            let v = self.values[i];
            let eps = 1e-6 * (hi - lo);
            if !self.fixed[i] && (v - lo < eps || hi - v < eps) {
                why.push(format!(
                    "{n} = {v:.6e} ran to the bound of its range [{lo:e}, {hi:e}]"
                ));
            }
        }
        (!why.is_empty()).then(|| why.join("; "))
    }

    /// One line per parameter, `name = value ± se` (or `(fixed)`), then χ²/dof.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        for i in 0..self.names.len() {
            if self.fixed[i] {
                s.push_str(&format!(
                    "  {:<8} = {:.6e} (fixed)\n",
                    self.names[i], self.values[i]
                ));
            } else {
                s.push_str(&format!(
                    "  {:<8} = {:.6e} ± {:.2e}\n",
                    self.names[i], self.values[i], self.std_errors[i]
                ));
            }
        }
        s.push_str(&format!(
            "  chi2 = {:.4e}, dof = {}, reduced chi2 = {:.4}\n",
            self.chi2, self.dof, self.reduced_chi2
        ));
        s
    }
}

/// Residual function: fills `out` (length m) from the full parameter vector and returns
/// `false` where the parameters are outside the model's domain (e.g. φ ≤ φ_J).
pub trait Residuals: Fn(&[f64], &mut [f64]) -> bool {}
impl<T: Fn(&[f64], &mut [f64]) -> bool> Residuals for T {}

/// Penalty returned for an invalid trial point: large but finite, so that LM rejects the
/// step and shrinks its trust region instead of aborting.
const PENALTY: f64 = 1e30;

struct Problem<'a, F: Residuals> {
    f: &'a F,
    full: Vec<f64>,
    free_idx: Vec<usize>,
    m: usize,
    fd_rel_step: f64,
    /// Typical magnitude of each free parameter (|p0| or 1), for the difference step.
    typical: Vec<f64>,
}

impl<F: Residuals> Problem<'_, F> {
    fn eval(&self, full: &[f64]) -> Option<Vec<f64>> {
        let mut out = vec![0.0; self.m];
        if !(self.f)(full, &mut out) || out.iter().any(|r| !r.is_finite()) {
            return None;
        }
        Some(out)
    }

    fn jacobian_at(&self, full: &[f64]) -> Option<DMatrix<f64>> {
        let r0 = self.eval(full)?;
        let mut jac = DMatrix::zeros(self.m, self.free_idx.len());
        let mut p = full.to_vec();
        for (col, &k) in self.free_idx.iter().enumerate() {
            let h = self.fd_rel_step * full[k].abs().max(self.typical[col]);
            p[k] = full[k] + h;
            let plus = self.eval(&p);
            p[k] = full[k] - h;
            let minus = self.eval(&p);
            p[k] = full[k];
            // Central where both sides are in the domain, one-sided at its edge.
            let (a, b, d) = match (&plus, &minus) {
                (Some(a), Some(b)) => (a, b, 2.0 * h),
                (Some(a), None) => (a, &r0, h),
                (None, Some(b)) => (&r0, b, h),
                (None, None) => return None,
            };
            for i in 0..self.m {
                jac[(i, col)] = (a[i] - b[i]) / d;
            }
        }
        Some(jac)
    }
}

impl<F: Residuals> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, F> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        for (j, &k) in self.free_idx.iter().enumerate() {
            self.full[k] = x[j];
        }
    }
    fn params(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.free_idx.len(),
            self.free_idx.iter().map(|&k| self.full[k]),
        )
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self
            .eval(&self.full)
            .unwrap_or_else(|| vec![PENALTY; self.m]);
        Some(DVector::from_vec(r))
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.jacobian_at(&self.full)
    }
}

/// Minimise Σ rᵢ(p)² over the parameters not marked `fixed`, starting from `p0`.
///
/// `m` is the number of residuals. Errors if the start point is outside the model's domain,
/// if there are no more residuals than free parameters, if LM does not converge, or if JᵀJ is
/// singular at the minimum (a parameter the data do not determine).
pub fn least_squares<F: Residuals>(
    names: &[&str],
    p0: &[f64],
    fixed: &[bool],
    m: usize,
    f: &F,
    opts: &LsqOptions,
) -> Result<FitResult, AnalysisError> {
    let p = p0.len();
    assert_eq!(names.len(), p, "one name per parameter");
    assert_eq!(fixed.len(), p, "one fixed flag per parameter");
    let free_idx: Vec<usize> = (0..p).filter(|&k| !fixed[k]).collect();
    let nf = free_idx.len();
    if m <= nf {
        return Err(AnalysisError::Data(format!(
            "{m} data points cannot determine {nf} free parameters ({}); need more than {nf}",
            free_idx
                .iter()
                .map(|&k| names[k])
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let problem = Problem {
        f,
        full: p0.to_vec(),
        typical: free_idx
            .iter()
            .map(|&k| if p0[k] != 0.0 { p0[k].abs() } else { 1.0 })
            .collect(),
        free_idx: free_idx.clone(),
        m,
        fd_rel_step: opts.fd_rel_step,
    };
    if problem.eval(p0).is_none() {
        return Err(AnalysisError::Fit(format!(
            "start point {} is outside the model's domain",
            fmt_params(names, p0)
        )));
    }
    let lm = LevenbergMarquardt::new()
        .with_ftol(opts.tol)
        .with_xtol(opts.tol)
        .with_gtol(0.0)
        .with_patience(opts.patience);
    let (problem, report) = lm.minimize(problem);
    let full = problem.full.clone();
    let termination = format!("{:?}", report.termination);
    let acceptable = report.termination.was_successful()
        || matches!(
            report.termination,
            levenberg_marquardt::TerminationReason::NoImprovementPossible(_)
        );
    let r = problem.eval(&full).ok_or_else(|| {
        AnalysisError::Fit(format!(
            "minimiser ended outside the model's domain ({termination})"
        ))
    })?;
    if !acceptable {
        return Err(AnalysisError::Fit(format!(
            "Levenberg-Marquardt did not converge: {termination} at {}",
            fmt_params(names, &full)
        )));
    }
    let chi2: f64 = r.iter().map(|x| x * x).sum();
    let dof = m - nf;
    let reduced = chi2 / dof as f64;
    let jac = problem
        .jacobian_at(&full)
        .ok_or_else(|| AnalysisError::Fit("Jacobian undefined at the minimum".into()))?;
    let jtj = jac.transpose() * &jac;
    // Invert through a scaled matrix (unit diagonal) so that parameters of very different
    // magnitude (φ_J ~ 0.65 next to A ~ 1e-5) do not lose precision.
    let d: Vec<f64> = (0..nf).map(|i| jtj[(i, i)].sqrt()).collect();
    if d.iter().any(|&x| !super::positive(x)) {
        let which: Vec<&str> = (0..nf)
            .filter(|&i| !super::positive(d[i]))
            .map(|i| names[free_idx[i]])
            .collect();
        return Err(AnalysisError::Fit(format!(
            "the data do not constrain {} (the residuals do not change with it) at {}",
            which.join(", "),
            fmt_params(names, &full)
        )));
    }
    let scaled = DMatrix::from_fn(nf, nf, |i, j| jtj[(i, j)] / (d[i] * d[j]));
    let inv = scaled
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .ok_or_else(|| {
            AnalysisError::Fit(format!(
                "JᵀJ is singular at the minimum: the parameters are degenerate at {}",
                fmt_params(names, &full)
            ))
        })?;
    let s2 = match opts.cov_scale {
        CovScale::ResidualVariance => reduced,
        CovScale::Known => 1.0,
    };
    let mut cov = DMatrix::zeros(p, p);
    for (a, &ka) in free_idx.iter().enumerate() {
        for (b, &kb) in free_idx.iter().enumerate() {
            cov[(ka, kb)] = s2 * inv[(a, b)] / (d[a] * d[b]);
        }
    }
    let std_errors = (0..p).map(|k| cov[(k, k)].max(0.0).sqrt()).collect();
    Ok(FitResult {
        names: names.iter().map(|s| s.to_string()).collect(),
        values: full,
        std_errors,
        fixed: fixed.to_vec(),
        covariance: cov,
        chi2,
        n_points: m,
        dof,
        reduced_chi2: reduced,
        evaluations: report.number_of_evaluations,
        termination,
    })
}

/// Weighted curve fit y ≈ model(p, x) on data (x, y, σ): residuals (yᵢ − model)/σᵢ,
/// σᵢ = 1 without weights.
pub fn curve_fit<M: Fn(&[f64], f64) -> Option<f64>>(
    names: &[&str],
    p0: &[f64],
    fixed: &[bool],
    (xs, ys, sigma): (&[f64], &[f64], Option<&[f64]>),
    model: M,
    opts: &LsqOptions,
) -> Result<FitResult, AnalysisError> {
    assert_eq!(xs.len(), ys.len());
    if let Some(s) = sigma {
        assert_eq!(s.len(), xs.len());
        if let Some(i) = s.iter().position(|&v| !super::positive(v)) {
            return Err(AnalysisError::Data(format!(
                "weight {i} has standard error {} (must be finite and > 0)",
                s[i]
            )));
        }
    }
    let f = |p: &[f64], out: &mut [f64]| {
        for i in 0..xs.len() {
            let Some(y) = model(p, xs[i]) else {
                return false;
            };
            let w = sigma.map_or(1.0, |s| s[i]);
            out[i] = (ys[i] - y) / w;
        }
        true
    };
    least_squares(names, p0, fixed, xs.len(), &f, opts)
}

fn fmt_params(names: &[&str], p: &[f64]) -> String {
    names
        .iter()
        .zip(p)
        .map(|(n, v)| format!("{n}={v:.6e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Binomial deviance residual for k successes out of `trials` with model probability `mu`:
/// sign(k − n μ) √(2[k ln(k/nμ) + (n−k) ln((n−k)/(n(1−μ)))]). Minimising Σ r² is binomial
/// maximum likelihood, and JᵀJ of these residuals is the Fisher information, so
/// [`CovScale::Known`] gives the likelihood errors.
pub fn binomial_deviance_residual(k: f64, trials: f64, mu: f64) -> f64 {
    let mu = mu.clamp(1e-300, 1.0 - 1e-16);
    let nm = trials * mu;
    let t1 = if k > 0.0 { k * (k / nm).ln() } else { 0.0 };
    let t2 = if trials - k > 0.0 {
        (trials - k) * ((trials - k) / (trials - nm)).ln()
    } else {
        0.0
    };
    let d = (2.0 * (t1 + t2)).max(0.0);
    (k - nm).signum() * d.sqrt()
}

/// Poisson deviance residual for an observed count `k` with expectation `mu`:
/// sign(k − μ) √(2[μ − k + k ln(k/μ)]). Minimising Σ r² is Poisson maximum likelihood.
pub fn poisson_deviance_residual(k: f64, mu: f64) -> f64 {
    let mu = mu.max(1e-300);
    let t = if k > 0.0 { k * (k / mu).ln() } else { 0.0 };
    let d = (2.0 * (mu - k + t)).max(0.0);
    (k - mu).signum() * d.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_line_and_fixed_parameter() {
        let xs: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let ys: Vec<f64> = xs
            .iter()
            .map(|x| 2.0 + 0.5 * x + if (*x as i32) % 2 == 0 { 0.01 } else { -0.01 })
            .collect();
        let r = curve_fit(
            &["a", "b"],
            &[0.0, 1.0],
            &[false, false],
            (&xs, &ys, None),
            |p, x| Some(p[0] + p[1] * x),
            &LsqOptions::default(),
        )
        .unwrap();
        // The alternating ±0.01 offsets have the exact least-squares line a = 1401/700,
        // b = 1662/3325 (normal equations in rational arithmetic). Levenberg–Marquardt stops
        // at its step tolerance, not at the exact minimum: measured 1.8e-10, 7.5e-11
        // relative; tolerance 2e-8 (was 0.02 abs on a, 1e-3 on b, which any line through
        // the data's mean passes).
        let (ea, eb) = (
            (r.value("a") / (1401.0 / 700.0) - 1.0).abs(),
            (r.value("b") / (1662.0 / 3325.0) - 1.0).abs(),
        );
        println!("line fit vs exact least squares: a {ea:.2e}, b {eb:.2e}");
        assert!(ea < 2e-8 && eb < 2e-8, "{}", r.summary());
        let r2 = curve_fit(
            &["a", "b"],
            &[2.0, 1.0],
            &[true, false],
            (&xs, &ys, None),
            |p, x| Some(p[0] + p[1] * x),
            &LsqOptions::default(),
        )
        .unwrap();
        assert_eq!(r2.value("a"), 2.0);
        assert_eq!(r2.std_errors[0], 0.0);
        assert_eq!(r2.dof, 19);
    }

    #[test]
    fn deviance_residuals_vanish_at_the_data() {
        // At k = μ the deviance is 0 up to the round-off of n μ and the logarithms, δ ≈ n ε,
        // and the residual is its square root: √(2 · 10 · ε) ≈ 6.7e-8 bounds the binomial
        // case (10 · 0.3 is not exactly 3; measured 0, the clamp at 0 absorbs a negative
        // round-off). Poisson at integer μ is exact (measured 0).
        let (rp, rb) = (
            poisson_deviance_residual(7.0, 7.0),
            binomial_deviance_residual(3.0, 10.0, 0.3),
        );
        println!("deviance residuals at the data: Poisson {rp:e}, binomial {rb:e}");
        assert_eq!(rp, 0.0);
        assert!(rb.abs() < (20.0 * f64::EPSILON).sqrt(), "{rb:e}");
        assert!(poisson_deviance_residual(0.0, 2.0) < 0.0);
        assert!(binomial_deviance_residual(10.0, 10.0, 0.5) > 0.0);
    }
}
