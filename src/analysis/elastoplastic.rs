//! The generalised elastic–plastic model of Sec. "Exponent c" (Eqs. EP, sigmat, Gt2, G3).
//!
//! **Element.** An element with stress drop s follows the strain γ(θ) = γ0(1 − cos θ),
//! θ = ωt, elastically, S̃ = G0(γ − γ_ref), from the last reversal; when |S̃| reaches s it
//! breaks and carries no stress until the next reversal of the strain rate (θ = π, 2π),
//! where it re-forms with γ_ref = γ(reversal) (Eq. sigmat). With x = s/(G0γ0), the strain
//! excursion per half cycle is 2γ0, so the element yields whenever x < 2, at the critical
//! phase θc = arccos(1 − x) = 2 arcsin √(x/2), which exists for all 0 ≤ x ≤ 2. Its modulus
//! (Eqs. Gt:def, Gt2) is G̃ = G0 F(x) with
//!
//! F(x) = T(θc(x))/π for x < 2, F(x) = 1 for x ≥ 2, T(θ) = θ − 2 sin θ + sin(2θ)/2.
//!
//! The paper writes "F = 1 for x ≥ 1", which drops the yielding elements with 1 ≤ x < 2 and
//! makes F jump at x = 1 from T(π/2)/π = (π/2 − 2)/π ≈ −0.137 to 1; the direct F is
//! continuous (T(π) = π). Both are here: [`FVariant::Direct`] (default) and
//! [`FVariant::Paper`]. [`element_modulus_numeric`] integrates the element's stress over a
//! cycle by time stepping with event location, independently of the closed form.
//!
//! For small x, T ≈ −θc³/3, so F ≈ −(2x)^(3/2)/(3π) < 0: an element that yields early
//! carries stress only while cos θ ≈ 1 and contributes negatively to G.
//!
//! **Ensemble.** G(γ0) = A G0 ∫_{s0}^∞ s^(−3/2) e^(−s/s_c) F(s/(G0γ0)) ds (Eq. G3) with
//! A = 1/∫_{s0}^∞ s^(−3/2) e^(−s/s_c) ds, computed by adaptive Gauss–Kronrod in ln s, and its
//! local slope d ln|G| / d ln γ0 by central differences.

use std::f64::consts::PI;
use std::io::Write;
use std::path::Path;

use super::quad::{gauss_legendre, integrate};
use super::{positive, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::plot::{write_figure, Panel, Series};

/// Which element modulus F(x).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FVariant {
    /// F from the element cycle: yields for x < 2 (continuous at x = 2).
    Direct,
    /// The paper's printed Eq. (Gt2): F = 1 for x ≥ 1.
    Paper,
}

impl FVariant {
    pub fn name(self) -> &'static str {
        match self {
            FVariant::Direct => "direct",
            FVariant::Paper => "paper",
        }
    }
    /// The x above which the element is taken as never yielding (F = 1).
    pub fn x_elastic(self) -> f64 {
        match self {
            FVariant::Direct => 2.0,
            FVariant::Paper => 1.0,
        }
    }
}

/// Critical phase θc(x) = arccos(1 − x), as 2 arcsin √(x/2) to keep precision at small x.
pub fn theta_c(x: f64) -> f64 {
    2.0 * (0.5 * x.clamp(0.0, 2.0)).sqrt().asin()
}

/// T(θ) = θ − 2 sin θ + sin(2θ)/2, by its Taylor series for small θ (the three terms cancel
/// to O(θ³)).
pub fn t_of_theta(th: f64) -> f64 {
    if th < 0.25 {
        // T = Σ_{k≥1} (−1)^k (2^{2k} − 2) θ^{2k+1}/(2k+1)!
        let th2 = th * th;
        let mut term = th; // θ^{2k+1}/(2k+1)! at k = 0
        let mut sum = 0.0;
        let mut pow4 = 1.0;
        for k in 1..12 {
            term *= -th2 / ((2 * k) as f64 * (2 * k + 1) as f64);
            pow4 *= 4.0;
            sum += (pow4 - 2.0) * term;
        }
        sum
    } else {
        th - 2.0 * th.sin() + (2.0 * th).sin() / 2.0
    }
}

/// Element modulus F(x) = G̃/G0, x = s/(G0γ0) (Eq. Gt2).
pub fn f_element(x: f64, v: FVariant) -> f64 {
    if x >= v.x_elastic() {
        1.0
    } else {
        t_of_theta(theta_c(x)) / PI
    }
}

/// F(x) by direct numerical integration of the element over its second cycle (the first
/// starts from the relaxed state γ = 0, S̃ = 0): time stepping of the element rule in θ with
/// `steps_per_cycle` uniform steps, the breaking point located by bisection inside its step,
/// and 8-point Gauss–Legendre on each smooth piece of −(1/π) S̃(θ) cos θ / (G0γ0). Uses
/// neither θc nor T. G0 = γ0 = 1, s = x.
pub fn element_modulus_numeric(x: f64, steps_per_cycle: usize) -> f64 {
    assert!(steps_per_cycle >= 4 && steps_per_cycle.is_multiple_of(2));
    let gamma = |th: f64| 1.0 - th.cos();
    let (gx, gw) = gauss_legendre(8);
    let piece = |a: f64, b: f64, gref: f64| -> f64 {
        let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
        gx.iter()
            .zip(&gw)
            .map(|(u, w)| {
                let th = c + h * u;
                w * (gamma(th) - gref) * th.cos()
            })
            .sum::<f64>()
            * h
    };
    let h = 2.0 * PI / steps_per_cycle as f64;
    let mut intact = true;
    let mut gref = 0.0;
    let mut integral = 0.0;
    for cycle in 0..2 {
        for i in 0..steps_per_cycle {
            let k = cycle * steps_per_cycle + i;
            let (a, b) = (k as f64 * h, (k + 1) as f64 * h);
            // Reversal of γ̇ = sin θ at multiples of π, which are step boundaries.
            if k.is_multiple_of(steps_per_cycle / 2) && k > 0 && !intact {
                intact = true;
                gref = gamma(a);
            }
            let mut contrib = 0.0;
            if intact {
                // "Reaches s" as a strict crossing: at x = 2 the element just touches s at the
                // reversal and stays elastic (F = 1), the continuous limit of x → 2⁻.
                let over = |th: f64| (gamma(th) - gref).abs() > x;
                if over(b) {
                    // Break inside (a, b]: bisection to rounding.
                    let (mut lo, mut hi) = (a, b);
                    if over(lo) {
                        hi = lo;
                    }
                    for _ in 0..200 {
                        let mid = 0.5 * (lo + hi);
                        if mid <= lo || mid >= hi {
                            break;
                        }
                        if over(mid) {
                            hi = mid;
                        } else {
                            lo = mid;
                        }
                    }
                    contrib = piece(a, hi, gref);
                    intact = false;
                } else {
                    contrib = piece(a, b, gref);
                }
            }
            if cycle == 1 {
                integral += contrib;
            }
        }
    }
    -integral / PI
}

/// ∫_0^∞ x^(−3/2) F(x) dx (Eq. G4's integral): quadrature on (0, x_e) in θ = θc(x), where the
/// integrand is smooth, plus the elastic tail 2/√x_e.
pub fn f_moment(v: FVariant) -> f64 {
    let xe = v.x_elastic();
    let th_e = theta_c(xe);
    // x = 1 − cos θ, dx = sin θ dθ
    let g = |th: f64| {
        let x = 2.0 * (0.5 * th).sin().powi(2);
        x.powf(-1.5) * t_of_theta(th) / PI * th.sin()
    };
    integrate(g, 0.0, th_e, &[], 1e-15, 1e-14, 2000).value + 2.0 / xe.sqrt()
}

/// Parameters of the EP ensemble (Eq. G3), reduced units.
#[derive(Debug, Clone, Copy)]
pub struct EpModel {
    /// G0 = k d0^(Δ−2) (= 1 in reduced units).
    pub g0: f64,
    /// Lower cut-off s0 of ρ(s) [k d0^(Δ−2)].
    pub s0: f64,
    /// Characteristic stress drop s_c [k d0^(Δ−2)].
    pub sc: f64,
    /// Normalisation A = 1/∫_{s0}^∞ s^(−3/2) e^(−s/s_c) ds.
    pub a: f64,
    pub variant: FVariant,
}

/// ∫_{s0}^∞ s^(−3/2) e^(−s/s_c) ds (in ln s).
pub fn norm_integral(s0: f64, sc: f64) -> f64 {
    let g = |u: f64| {
        let s = u.exp();
        s.powf(-0.5) * (-s / sc).exp()
    };
    let top = (s0 + 80.0 * sc).ln();
    integrate(g, s0.ln(), top, &[sc.ln()], 0.0, 1e-13, 4000).value
}

impl EpModel {
    /// Normalised model from s0 and s_c.
    pub fn new(g0: f64, s0: f64, sc: f64, variant: FVariant) -> Result<Self, AnalysisError> {
        for (n, v) in [("g0", g0), ("s0", s0), ("s_c", sc)] {
            if !positive(v) {
                return Err(AnalysisError::param(n, v, "must be finite and > 0"));
            }
        }
        Ok(Self {
            g0,
            s0,
            sc,
            a: 1.0 / norm_integral(s0, sc),
            variant,
        })
    }

    /// Model from the paper's measured A and s_c (Fig. hist: A = 2.0e-5, s_c = 1.4e-6): s0 is
    /// the lower cut-off that makes A the normalisation, found by bisection in ln s0.
    pub fn from_amplitude(
        g0: f64,
        a: f64,
        sc: f64,
        variant: FVariant,
    ) -> Result<Self, AnalysisError> {
        if !positive(g0) {
            return Err(AnalysisError::param("g0", g0, "must be finite and > 0"));
        }
        if !positive(a) || !positive(sc) {
            return Err(AnalysisError::param(
                "A, s_c",
                format!("{a}, {sc}"),
                "must be finite and > 0",
            ));
        }
        // 1/A = ∫_{s0}^∞ … decreases with s0, from +∞ to 0.
        let target = 1.0 / a;
        let (mut lo, mut hi) = ((sc * 1e-40).ln(), (sc * 1e3).ln());
        if norm_integral(hi.exp(), sc) > target || norm_integral(lo.exp(), sc) < target {
            return Err(AnalysisError::param(
                "A",
                a,
                "no lower cut-off s0 in (1e-40, 1e3)·s_c makes this A the normalisation",
            ));
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if norm_integral(mid.exp(), sc) > target {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-14 {
                break;
            }
        }
        let s0 = (0.5 * (lo + hi)).exp();
        Ok(Self {
            g0,
            s0,
            sc,
            a,
            variant,
        })
    }

    pub fn with_variant(self, variant: FVariant) -> Self {
        Self { variant, ..self }
    }

    /// G(γ0) of Eq. (G3) [k d0^(Δ−2)].
    pub fn g(&self, gamma0: f64) -> f64 {
        let scale = self.g0 * gamma0;
        let v = self.variant;
        let sc = self.sc;
        let h = |u: f64| {
            let s = u.exp();
            s.powf(-0.5) * (-s / sc).exp() * f_element(s / scale, v)
        };
        let lo = self.s0.ln();
        let hi = (self.s0 + 80.0 * sc).ln();
        let breaks = [scale.ln(), (2.0 * scale).ln(), sc.ln()];
        let q = integrate(h, lo, hi, &breaks, 0.0, 1e-12, 20000);
        self.a * self.g0 * q.value
    }

    /// Local slope d ln|G| / d ln γ0 (central difference, step 1e-3 in ln γ0).
    pub fn slope(&self, gamma0: f64) -> f64 {
        let e: f64 = 1e-3;
        let gp = self.g(gamma0 * e.exp());
        let gm = self.g(gamma0 * (-e).exp());
        (gp - gm) / (2.0 * e) / self.g(gamma0)
    }

    /// The γ0 where G changes sign, searched on a log grid from s0/G0 to 1e6·s_c/G0 and
    /// refined by bisection; None if G keeps its sign.
    pub fn sign_change(&self) -> Option<f64> {
        let lo = self.s0 / self.g0;
        let hi = 1e6 * self.sc / self.g0;
        let n = ((hi / lo).log10() * 40.0).ceil() as usize;
        let gs = |k: usize| lo * (hi / lo).powf(k as f64 / n as f64);
        let mut prev = (gs(0), self.g(gs(0)));
        for k in 1..=n {
            let x = gs(k);
            let g = self.g(x);
            if g.signum() != prev.1.signum() {
                let (mut a, mut b) = (prev.0.ln(), x.ln());
                let sa = prev.1.signum();
                for _ in 0..100 {
                    let m = 0.5 * (a + b);
                    if self.g(m.exp()).signum() == sa {
                        a = m;
                    } else {
                        b = m;
                    }
                    if b - a < 1e-12 {
                        break;
                    }
                }
                return Some((0.5 * (a + b)).exp());
            }
            prev = (x, g);
        }
        None
    }
}

/// One row of the G(γ0) scan.
#[derive(Debug, Clone, Copy)]
pub struct GPoint {
    pub gamma0: f64,
    pub g: f64,
    pub slope: f64,
}

/// G and its slope on a log grid.
pub fn scan(m: &EpModel, gmin: f64, gmax: f64, per_decade: usize) -> Vec<GPoint> {
    let n = ((gmax / gmin).log10() * per_decade as f64).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| {
            let gamma0 = gmin * (gmax / gmin).powf(k as f64 / n as f64);
            GPoint {
                gamma0,
                g: m.g(gamma0),
                slope: m.slope(gamma0),
            }
        })
        .collect()
}

/// The widest contiguous range of the scan where |slope + 1/2| ≤ tol and G > 0, spanning at
/// least two grid points, and not a monotone crossing: a run whose neighbours lie on opposite
/// sides of −1/2 is the slope passing through −1/2 (as it does just above s0, from 0 to
/// steep), however fine the grid, not a power law.
pub fn half_power_window(points: &[GPoint], tol: f64) -> Option<(f64, f64)> {
    let mut best: Option<(usize, usize)> = None;
    let mut start: Option<usize> = None;
    let crossing = |a: usize, b: usize| {
        a > 0
            && b + 1 < points.len()
            && (points[a - 1].slope + 0.5).signum() != (points[b + 1].slope + 0.5).signum()
    };
    let consider = |s: usize, e: usize, best: &mut Option<(usize, usize)>| {
        if !crossing(s, e) && best.is_none_or(|(a, b)| e - s > b - a) {
            *best = Some((s, e));
        }
    };
    for (i, p) in points.iter().enumerate() {
        let ok = p.g > 0.0 && (p.slope + 0.5).abs() <= tol;
        match (ok, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                consider(s, i - 1, &mut best);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        consider(s, points.len() - 1, &mut best);
    }
    best.filter(|(a, b)| b > a)
        .map(|(a, b)| (points[a].gamma0, points[b].gamma0))
}

/// k of the leading small-γ0 correction, k = 2^(3/2)/(3πI) with I = ∫ x^(−3/2) F dx: the
/// early-yielding elements (F ≈ −(2x)^(3/2)/(3π)) cut off at s0.
pub fn k_correction(moment: f64) -> f64 {
    2f64.powf(1.5) / (3.0 * PI * moment)
}

/// Leading-order deviation of the local slope from −1/2 for s0 ≪ G0γ0 ≪ s_c (Eq. G3):
/// δ(γ0) = k s0/(G0γ0) + √(π G0γ0/s_c)/I, I = `moment`. Both terms make the slope steeper,
/// so they add; a window needs their *sum* below the tolerance.
pub fn slope_deviation_leading(m: &EpModel, moment: f64, gamma0: f64) -> f64 {
    let u = m.g0 * gamma0;
    k_correction(moment) * m.s0 / u + (PI * u / m.sc).sqrt() / moment
}

/// Smallest s_c/s0 for which the leading δ(γ0) dips to `tol`: 27 k π/(4 tol³ I²).
///
/// Why 27/4: with A = k s0/u and B = √(πu/s_c)/I, δ = A + B is least where A = B/2
/// (dA/du = −A/u, dB/du = B/(2u)), so δ_min = 3A = 3B/2 ≤ tol requires u = 3k s0/tol and
/// u = (2 tol I/3)² s_c/π at once. Bounding A ≤ tol and B ≤ tol separately (as an earlier
/// version did) gives k π/(tol³ I²), 27/4 too low.
pub fn window_threshold(moment: f64, tol: f64) -> f64 {
    27.0 * k_correction(moment) * PI / (4.0 * tol.powi(3) * moment * moment)
}

/// The γ0 range where the leading δ(γ0) ≤ `tol` (the two roots, by bisection in ln γ0 on
/// either side of the minimum); None below [`window_threshold`].
pub fn predicted_window(m: &EpModel, moment: f64, tol: f64) -> Option<(f64, f64)> {
    let k = k_correction(moment);
    // Minimum of δ: u^(3/2) = 2 k s0 I √(s_c/π).
    let u_min = (2.0 * k * m.s0 * moment * (m.sc / PI).sqrt()).powf(2.0 / 3.0);
    let g_min = u_min / m.g0;
    let d = |g: f64| slope_deviation_leading(m, moment, g) - tol;
    if d(g_min) > 0.0 {
        return None;
    }
    let root = |inside: f64, outside: f64| {
        let (mut a, mut b) = (inside.ln(), outside.ln());
        for _ in 0..200 {
            let c = 0.5 * (a + b);
            if d(c.exp()) <= 0.0 {
                a = c;
            } else {
                b = c;
            }
        }
        (0.5 * (a + b)).exp()
    };
    Some((root(g_min, g_min * 1e-30), root(g_min, g_min * 1e30)))
}

/// The least steep local slope above s0/G0 (a local maximum of d ln G/d ln γ0, refined by
/// golden-section search in ln γ0 between its scan neighbours) and where it is: −1/2 − δ_min,
/// the number a window criterion must compare with the tolerance. The slope's monotone
/// crossing of −1/2 just above s0 (from 0 below s0 to steep) is not a plateau and is skipped.
pub fn flattest_slope(m: &EpModel, points: &[GPoint]) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for i in 1..points.len().saturating_sub(1) {
        let (l, c, r) = (&points[i - 1], &points[i], &points[i + 1]);
        if !(c.g > 0.0 && c.gamma0 * m.g0 > m.s0 && c.slope >= l.slope && c.slope >= r.slope) {
            continue;
        }
        let f = |u: f64| m.slope(u.exp());
        let (mut a, mut b) = (l.gamma0.ln(), r.gamma0.ln());
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (f(x1), f(x2));
        for _ in 0..40 {
            if f1 > f2 {
                b = x2;
                (x2, f2) = (x1, f1);
                x1 = b - g * (b - a);
                f1 = f(x1);
            } else {
                a = x1;
                (x1, f1) = (x2, f2);
                x2 = a + g * (b - a);
                f2 = f(x2);
            }
        }
        let (x, sl) = if f1 > f2 { (x1, f1) } else { (x2, f2) };
        if best.is_none_or(|(_, s)| sl > s) {
            best = Some((x.exp(), sl));
        }
    }
    best
}

/// Everything `granshear model elastoplastic` reports.
pub struct EpReport {
    pub direct: EpModel,
    pub paper: EpModel,
    pub moment_direct: f64,
    pub moment_paper: f64,
    pub scan_direct: Vec<GPoint>,
    pub scan_paper: Vec<GPoint>,
    pub zero_direct: Option<f64>,
    pub zero_paper: Option<f64>,
    pub slope_tol: f64,
    pub window_direct: Option<(f64, f64)>,
    pub window_paper: Option<(f64, f64)>,
}

pub fn report(
    base: EpModel,
    gmin: f64,
    gmax: f64,
    per_decade: usize,
    slope_tol: f64,
) -> Result<EpReport, AnalysisError> {
    if !(positive(gmin) && positive(gmax) && gmax > gmin) {
        return Err(AnalysisError::param(
            "gamma0 range",
            format!("{gmin}..{gmax}"),
            "need 0 < gamma_min < gamma_max",
        ));
    }
    if !(1..=200).contains(&per_decade) {
        return Err(AnalysisError::param(
            "points_per_decade",
            per_decade,
            "must be 1..=200",
        ));
    }
    let direct = base.with_variant(FVariant::Direct);
    let paper = base.with_variant(FVariant::Paper);
    let scan_direct = scan(&direct, gmin, gmax, per_decade);
    let scan_paper = scan(&paper, gmin, gmax, per_decade);
    Ok(EpReport {
        window_direct: half_power_window(&scan_direct, slope_tol),
        window_paper: half_power_window(&scan_paper, slope_tol),
        zero_direct: direct.sign_change(),
        zero_paper: paper.sign_change(),
        moment_direct: f_moment(FVariant::Direct),
        moment_paper: f_moment(FVariant::Paper),
        direct,
        paper,
        scan_direct,
        scan_paper,
        slope_tol,
    })
}

impl EpReport {
    pub fn summary(&self) -> String {
        let m = &self.direct;
        let z = |x: Option<f64>| {
            x.map_or("G keeps its sign".to_string(), |g| {
                format!("gamma0 = {g:.4e} (G0 gamma0/s_c = {:.4})", m.g0 * g / m.sc)
            })
        };
        let centre = (m.s0 * m.sc).sqrt() / m.g0;
        let tol = self.slope_tol;
        // The window of the two leading corrections together (their sum ≤ tol).
        let predicted = |i: f64| {
            let need = window_threshold(i, tol);
            match predicted_window(m, i, tol) {
                Some((lo, hi)) => format!(
                    "{lo:.3e} .. {hi:.3e} (exists as s_c/s0 = {:.3e} > {need:.3e})",
                    m.sc / m.s0
                ),
                None => format!("none: needs s_c/s0 > {need:.3e}, here {:.3e}", m.sc / m.s0),
            }
        };
        let w = |x: Option<(f64, f64)>, model: &EpModel| {
            let c = format!(
                "slope at the centre sqrt(s0 s_c)/G0 = {centre:.3e}: {:.4}",
                model.slope(centre)
            );
            let near = flattest_slope(
                model,
                if model.variant == FVariant::Direct {
                    &self.scan_direct
                } else {
                    &self.scan_paper
                },
            )
            .map_or(String::new(), |(g, sl)| {
                format!("; least steep slope above s0/G0: {sl:.4} at gamma0 = {g:.3e}")
            });
            match x {
                None => format!("none ({c}{near})"),
                Some((a, b)) => format!("{a:.3e} .. {b:.3e} ({:.2} decades; {c})", (b / a).log10()),
            }
        };
        format!(
            "elastic-plastic model (Eqs. EP, sigmat, Gt2, G3)\n\
             \x20 integral_0^inf x^(-3/2) F(x) dx: direct F (yields for x < 2) = {:.12}, paper's F (F = 1 for x >= 1) = {:.12}\n\
             \x20 F(1): direct = {:.10}, paper = 1 (jump at x = 1 from {:.10})\n\
             \x20 rho(s) = A s^(-3/2) exp(-s/s_c): A = {:.6e}, s_c = {:.6e}, s0 = {:.6e} k d0^(Delta-2) (s_c/s0 = {:.4e}), G0 = {}\n\
             \x20 G turns negative: direct F at {}; paper's F at {}\n\
             \x20 window where |d ln G/d ln gamma0 + 1/2| <= {}:\n    direct F: {}\n    paper's F: {}\n\
             \x20 (paper's stated window s0/G0 << gamma0 << s_c/G0 = {:.3e} .. {:.3e})\n\
             \x20 leading corrections (s0 << G0 gamma0 << s_c): slope = -1/2 - k s0/(G0 gamma0) - sqrt(pi G0 gamma0/s_c)/I, I = integral above, k = 2^(3/2)/(3 pi I)\n\
             \x20   (the correction from s_c is O(sqrt(G0 gamma0/s_c)), not the paper's O(G0 gamma0/s_c)); predicted window where their sum <= tol (needs s_c/s0 > 27 k pi/(4 tol^3 I^2)):\n\
             \x20   direct F {}; paper's F {}\n",
            self.moment_direct,
            self.moment_paper,
            f_element(1.0, FVariant::Direct),
            f_element(1.0 - 1e-15, FVariant::Paper),
            m.a,
            m.sc,
            m.s0,
            m.sc / m.s0,
            m.g0,
            z(self.zero_direct),
            z(self.zero_paper),
            self.slope_tol,
            w(self.window_direct, &self.direct),
            w(self.window_paper, &self.paper),
            m.s0 / m.g0,
            m.sc / m.g0,
            predicted(self.moment_direct),
            predicted(self.moment_paper)
        )
    }

    pub fn write_csv(&self, dir: &Path) -> Result<(), AnalysisError> {
        let p = dir.join("f_x.csv");
        write_atomic(&p, |w: &mut dyn Write| {
            writeln!(w, "x,F_direct,F_paper")?;
            for k in 0..=600 {
                let x = 1e-3 * 10f64.powf(k as f64 / 150.0);
                writeln!(
                    w,
                    "{x:e},{:e},{:e}",
                    f_element(x, FVariant::Direct),
                    f_element(x, FVariant::Paper)
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(&p, e))?;
        let p = dir.join("g_gamma0.csv");
        write_atomic(&p, |w: &mut dyn Write| {
            writeln!(
                w,
                "gamma0,G_direct[k d0^(Delta-2)],slope_direct,G_paper[k d0^(Delta-2)],slope_paper"
            )?;
            for (a, b) in self.scan_direct.iter().zip(&self.scan_paper) {
                writeln!(
                    w,
                    "{:e},{:e},{:.6},{:e},{:.6}",
                    a.gamma0, a.g, a.slope, b.g, b.slope
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(&p, e))
    }

    pub fn figure(&self, path: &Path) -> Result<(), AnalysisError> {
        let xs: Vec<f64> = (0..=450)
            .map(|k| 1e-2 * 10f64.powf(k as f64 / 150.0))
            .collect();
        let mut pf = Panel::new("element modulus F(x), x = s/(G0 gamma0)", "x", "F(x)")
            .log_x()
            .legend_outside();
        pf.y_range = Some((-0.2, 1.1));
        // The paper's F first, so that the direct F (identical for x < 1) is drawn on top.
        for (i, v) in [(1, FVariant::Paper), (0, FVariant::Direct)] {
            let pts: Vec<(f64, f64)> = xs.iter().map(|&x| (x, f_element(x, v))).collect();
            let label = if i == 0 {
                "direct cycle (yields for x < 2)"
            } else {
                "paper (F = 1 for x >= 1; same for x < 1)"
            };
            pf.push(Series::line(label, pts).with_color(i));
        }
        pf.push(Series::guide(
            "",
            vec![(1e-2, 0.0), (xs[xs.len() - 1], 0.0)],
        ));
        let mut pg = Panel::new(
            "EP model G(gamma0), Eq. (G3)",
            "gamma0",
            "|G| [k d0^(Delta-2)]",
        )
        .log_x()
        .log_y()
        .legend_outside();
        let mut ps = Panel::new("local slope", "gamma0", "d ln|G| / d ln gamma0")
            .log_x()
            .legend_outside();
        ps.y_range = Some((-2.0, 1.0));
        for (i, (sc, name)) in [(&self.scan_direct, "direct"), (&self.scan_paper, "paper")]
            .into_iter()
            .enumerate()
        {
            pg.push(
                Series::line(
                    format!("G > 0, {name}"),
                    sc.iter()
                        .filter(|p| p.g > 0.0)
                        .map(|p| (p.gamma0, p.g))
                        .collect(),
                )
                .with_color(i),
            );
            let neg: Vec<(f64, f64)> = sc
                .iter()
                .filter(|p| p.g < 0.0)
                .map(|p| (p.gamma0, -p.g))
                .collect();
            if !neg.is_empty() {
                pg.push(
                    Series::points(format!("G < 0 (|G| shown), {name}"), neg).with_color(i + 2),
                );
            }
            ps.push(
                Series::line(
                    name,
                    sc.iter()
                        .map(|p| (p.gamma0, p.slope.clamp(-2.0, 1.0)))
                        .collect(),
                )
                .with_color(i),
            );
        }
        let (g1, g2) = (
            self.scan_direct[0].gamma0,
            self.scan_direct[self.scan_direct.len() - 1].gamma0,
        );
        ps.push(Series::guide("slope -1/2", vec![(g1, -0.5), (g2, -0.5)]));
        ps.push(Series::guide("slope 0", vec![(g1, 0.0), (g2, 0.0)]));
        if let Some(p) = self.scan_direct.iter().find(|p| p.g > 0.0) {
            let g_ref = self.direct.g(self.direct.s0 * 10.0).abs();
            let x0 = self.direct.s0 * 10.0;
            pg.push(Series::guide(
                "gamma0^-1/2",
                vec![(x0, g_ref), (x0 * 1e3, g_ref * (1e3f64).powf(-0.5))],
            ));
            let _ = p;
        }
        write_figure(path, &[pf, pg, ps], 1, (900, 480))?;
        Ok(())
    }
}
