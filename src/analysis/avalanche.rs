//! Stress-drop avalanches in a stress trace (Appendix B, Eq. rhos).
//!
//! **Event.** Between consecutive samples k and k+1 let ΔS = S_{k+1} − S_k and let the
//! driving sign d be the sign of γ̇ at the step (the mean of γ̇_k and γ̇_{k+1}; where the
//! trace has no γ̇, or γ̇ averages to 0, the sign of γ_{k+1} − γ_k). A step *relaxes* if
//! d·ΔS < 0: the stress moves against the driving, which is a drop while the strain grows
//! and a rise while it shrinks, so both halves of the cycle and any protocol (cosine or
//! sine) are treated alike. An event is a maximal run of consecutive relaxing steps with the
//! same d; its raw size is s_raw = |S_end − S_start| (= Σ|ΔS|, all steps have the same sign).
//! Events with s ≤ `noise_floor` are discarded (noise in the elastic branches).
//!
//! **Loading during an event.** The strain keeps growing while the stress relaxes, so
//! S_end − S_start = G_load Δγ − (drop): s_raw is biased low by G_load |Δγ| (≈ 8e-7 per
//! 100-step sample at γ0 = 1e-2, ωτ = 1e-4, against the paper's s_c = 1.4e-6), small drops
//! shrink below the floor, and sampling every step does not help (a rearrangement lasts tens
//! to hundreds of τ, over which the loading adds up to about s_c). The corrected size is
//! s = s_raw + G_load |Δγ|, with G_load the least-squares slope dS/dγ of the adjacent loading
//! branch: the samples before the event back to the previous event or the last reversal (at
//! most `load_window` samples), else the branch after it, else the median G_load of the
//! trace; G_load < 0 (a noisy branch) is taken as 0, so the correction never shrinks a drop.
//! The paper does not define its detector, so both distributions are reported.
//!
//! **Distribution.** ρ(s) on log-spaced bins, normalised over all events kept (so that, as
//! in the paper, ∫ρ = 1 over the recorded range), with counting errors √count/(N·width).
//! The fit of Eq. (rhos), ρ = A s^(−τ) e^(−s/s_c) for s ≥ s0, is binned Poisson maximum
//! likelihood (LM on deviance residuals, errors from the Fisher information), with the
//! model integrated over each bin; τ = 3/2 fixed (the paper) or free. Because ρ is
//! normalised over a fixed number N of events, the error of A is corrected from Poisson to
//! binomial counting ([`FitResult::condition_on_total`]).

use std::io::Write;
use std::path::Path;

use super::lsq::{least_squares, poisson_deviance_residual, CovScale, FitResult, LsqOptions};
use super::quad::gauss_legendre;
use super::stats::log_edges;
use super::trace::Trace;
use super::{positive, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::plot::{write_figure, Panel, Series};

/// One stress-drop event.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Sample index where the run starts (the last sample before the drop).
    pub start: usize,
    /// Sample index where it ends.
    pub end: usize,
    pub t_start: f64,
    pub t_end: f64,
    /// Driving sign during the event (+1 strain increasing, −1 decreasing).
    pub drive: i8,
    /// Stress before the event [k d0^(Δ−2)].
    pub s_before: f64,
    /// Raw size s = |ΔS| over the run [k d0^(Δ−2)].
    pub size: f64,
    /// Strain change γ_end − γ_start over the event.
    pub strain_change: f64,
    /// Loading modulus G_load of the adjacent branch [k d0^(Δ−2)] (≥ 0).
    pub load_modulus: f64,
    /// Size corrected for the loading during the event, size + G_load |Δγ| [k d0^(Δ−2)].
    pub size_corrected: f64,
}

fn drive_sign(tr: &Trace, k: usize) -> i8 {
    if let Some(gd) = &tr.gamma_dot {
        let m = 0.5 * (gd[k] + gd[k + 1]);
        if m != 0.0 {
            return m.signum() as i8;
        }
    }
    if let Some(g) = &tr.gamma {
        let d = g[k + 1] - g[k];
        if d != 0.0 {
            return d.signum() as i8;
        }
    }
    0
}

/// Strain at each sample: γ if the trace has it, else ∫γ̇ dt by the trapezoid rule from 0.
pub fn strain(tr: &Trace) -> Vec<f64> {
    if let Some(g) = &tr.gamma {
        return g.clone();
    }
    let gd = tr
        .gamma_dot
        .as_ref()
        .expect("a trace has gamma or gamma_dot");
    let mut out = vec![0.0; gd.len()];
    for k in 1..gd.len() {
        out[k] = out[k - 1] + 0.5 * (gd[k] + gd[k - 1]) * (tr.t[k] - tr.t[k - 1]);
    }
    out
}

/// Every maximal relaxing run (start, end, drive sign), before any floor.
fn relaxing_runs(tr: &Trace) -> Vec<(usize, usize, i8)> {
    let n = tr.stress.len();
    let s = &tr.stress;
    let mut runs = Vec::new();
    let mut run: Option<(usize, i8)> = None;
    for k in 0..n.saturating_sub(1) {
        let d = drive_sign(tr, k);
        let relaxing = d != 0 && (d as f64) * (s[k + 1] - s[k]) < 0.0;
        match run {
            Some((_, rd)) if relaxing && rd == d => {}
            Some((st, rd)) => {
                runs.push((st, k, rd));
                run = relaxing.then_some((k, d));
            }
            None => run = relaxing.then_some((k, d)),
        }
    }
    if let Some((st, rd)) = run {
        runs.push((st, n - 1, rd));
    }
    runs
}

/// Least-squares slope dS/dγ over samples lo..=hi; None with < `min` samples or no spread.
fn branch_slope(g: &[f64], s: &[f64], lo: usize, hi: usize, min: usize) -> Option<f64> {
    if hi < lo || hi - lo + 1 < min {
        return None;
    }
    let m = (hi - lo + 1) as f64;
    let (gm, sm) = (
        g[lo..=hi].iter().sum::<f64>() / m,
        s[lo..=hi].iter().sum::<f64>() / m,
    );
    let (mut sgg, mut sgs) = (0.0, 0.0);
    for k in lo..=hi {
        sgg += (g[k] - gm) * (g[k] - gm);
        sgs += (g[k] - gm) * (s[k] - sm);
    }
    (sgg > 0.0).then(|| sgs / sgg)
}

/// Fewest samples of a loading branch for its slope.
const MIN_BRANCH_SAMPLES: usize = 3;

/// Default of [`AvalancheOptions::load_window`]: samples of the loading branch used for
/// G_load, enough to average noise, few enough that G does not change along them.
pub const DEFAULT_LOAD_WINDOW: usize = 50;

/// Detect events (see the module docs). `noise_floor` ≥ 0 [k d0^(Δ−2)] applies to the raw
/// size; G_load from up to [`DEFAULT_LOAD_WINDOW`] samples of the adjacent branch.
pub fn detect_events(tr: &Trace, noise_floor: f64) -> Vec<Event> {
    detect_events_with(tr, noise_floor, DEFAULT_LOAD_WINDOW)
        .into_iter()
        .filter(|e| e.size > noise_floor)
        .collect()
}

/// Every relaxing run whose raw *or* corrected size exceeds `noise_floor`, with both sizes.
/// Runs with raw size above the floor delimit the loading branches.
pub fn detect_events_with(tr: &Trace, noise_floor: f64, load_window: usize) -> Vec<Event> {
    let s = &tr.stress;
    let g = strain(tr);
    let runs = relaxing_runs(tr);
    let n = s.len();
    // Branch boundaries: runs above the floor (sub-floor wiggles stay inside a branch).
    let delims: Vec<(usize, usize)> = runs
        .iter()
        .filter(|r| (s[r.1] - s[r.0]).abs() > noise_floor)
        .map(|r| (r.0, r.1))
        .collect();
    let window = load_window.max(MIN_BRANCH_SAMPLES);
    let mut raw_events: Vec<Event> = Vec::with_capacity(runs.len());
    for &(st, en, d) in &runs {
        // Branch before: back from st while the driving keeps its sign, not into the
        // previous delimiting run, at most `window` samples.
        let prev_end = delims
            .iter()
            .rev()
            .find(|r| r.1 <= st && r.0 < st)
            .map_or(0, |r| r.1);
        let mut lo = st;
        while lo > prev_end && st - lo + 1 < window && drive_sign(tr, lo - 1) == d {
            lo -= 1;
        }
        let next_start = delims
            .iter()
            .find(|r| r.0 >= en && r.1 > en)
            .map_or(n - 1, |r| r.0);
        let mut hi = en;
        while hi < next_start && hi - en + 1 < window && hi + 1 < n && drive_sign(tr, hi) == d {
            hi += 1;
        }
        let gl = branch_slope(&g, s, lo, st, MIN_BRANCH_SAMPLES)
            .or_else(|| branch_slope(&g, s, en, hi, MIN_BRANCH_SAMPLES));
        let size = (s[en] - s[st]).abs();
        raw_events.push(Event {
            start: st,
            end: en,
            t_start: tr.t[st],
            t_end: tr.t[en],
            drive: d,
            s_before: s[st],
            size,
            strain_change: g[en] - g[st],
            load_modulus: gl.unwrap_or(f64::NAN),
            size_corrected: f64::NAN,
        });
    }
    // Events without a branch of their own take the trace's median G_load.
    let mut known: Vec<f64> = raw_events
        .iter()
        .map(|e| e.load_modulus)
        .filter(|v| v.is_finite())
        .collect();
    known.sort_by(f64::total_cmp);
    let median = known.get(known.len() / 2).copied().unwrap_or(0.0);
    for e in &mut raw_events {
        if !e.load_modulus.is_finite() {
            e.load_modulus = median;
        }
        e.load_modulus = e.load_modulus.max(0.0);
        e.size_corrected = e.size + e.load_modulus * e.strain_change.abs();
    }
    raw_events.retain(|e| e.size > noise_floor || e.size_corrected > noise_floor);
    raw_events
}

/// Log-binned density ρ(s).
#[derive(Debug, Clone)]
pub struct Histogram {
    pub edges: Vec<f64>,
    pub counts: Vec<u64>,
    /// Number of events the density is normalised by.
    pub total: u64,
}

impl Histogram {
    /// Bin `sizes` on `edges`; `total` is the normalisation (all events, including those
    /// outside the bins).
    pub fn new(sizes: &[f64], edges: Vec<f64>, total: u64) -> Self {
        let mut counts = vec![0u64; edges.len() - 1];
        for &x in sizes {
            if let Some(k) = super::stats::bin_index(&edges, x) {
                counts[k] += 1;
            }
        }
        Self {
            edges,
            counts,
            total,
        }
    }
    pub fn width(&self, k: usize) -> f64 {
        self.edges[k + 1] - self.edges[k]
    }
    pub fn center(&self, k: usize) -> f64 {
        (self.edges[k] * self.edges[k + 1]).sqrt()
    }
    pub fn density(&self, k: usize) -> f64 {
        self.counts[k] as f64 / (self.total as f64 * self.width(k))
    }
    pub fn density_err(&self, k: usize) -> f64 {
        (self.counts[k] as f64).sqrt() / (self.total as f64 * self.width(k))
    }
}

/// Fit of Eq. (rhos) to a histogram.
#[derive(Debug, Clone)]
pub struct RhoFit {
    /// Parameters `A` [(k d0^(Δ−2))^(τ−1)], `tau`, `s_c` [k d0^(Δ−2)].
    pub fit: FitResult,
    pub s0: f64,
    pub bins_used: usize,
    /// Why the fit is degenerate, if it is (set by [`analyse`]).
    pub failure: Option<String>,
}

impl RhoFit {
    pub fn rho(&self, s: f64) -> f64 {
        rho_model(&self.fit.values, s)
    }
}

fn rho_model(p: &[f64], s: f64) -> f64 {
    p[0] * s.powf(-p[1]) * (-s / p[2]).exp()
}

/// ∫ over [lo, hi] of s^(−τ) e^(−s/s_c) ds by 16-point Gauss–Legendre in ln s (bins are at
/// most a fraction of a decade wide, where the integrand is smooth in ln s).
pub fn bin_integral(tau: f64, sc: f64, lo: f64, hi: f64, gl: &(Vec<f64>, Vec<f64>)) -> f64 {
    let (a, b) = (lo.ln(), hi.ln());
    let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
    gl.0.iter()
        .zip(&gl.1)
        .map(|(x, w)| {
            let u = c + h * x;
            let s = u.exp();
            w * s.powf(1.0 - tau) * (-s / sc).exp()
        })
        .sum::<f64>()
        * h
}

/// Poisson maximum-likelihood fit of a binned truncated power law, counts_k ≈ total · A ·
/// mass(τ, x_c, k), where `mass` is the integral (or sum) of x^(−τ) e^(−x/x_c) over bin k.
/// Shared by ρ(s) of stress drops (continuous sizes) and the mean-field avalanche sizes
/// (integers). Parameters: A, τ (held at 3/2 unless `tau_free`), x_c (named `cutoff`).
/// The fitted distribution is normalised over a fixed number of events, so the error of A
/// is binomial, not Poisson (`FitResult::condition_on_total`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit_binned_power_law(
    counts: &[u64],
    bins: &[usize],
    total: f64,
    n_above: u64,
    xc0: f64,
    tau_free: bool,
    cutoff: &str,
    mass: impl Fn(f64, f64, usize) -> f64,
) -> Result<FitResult, AnalysisError> {
    let norm0: f64 = bins.iter().map(|&k| mass(1.5, xc0, k)).sum();
    let a0 = n_above as f64 / total / norm0;
    let f = |p: &[f64], out: &mut [f64]| {
        if !(positive(p[0]) && positive(p[2]) && p[1].is_finite() && p[1] > 0.0 && p[1] < 4.0) {
            return false;
        }
        for (o, &k) in out.iter_mut().zip(bins) {
            let mu = total * p[0] * mass(p[1], p[2], k);
            *o = poisson_deviance_residual(counts[k] as f64, mu);
        }
        true
    };
    let opts = LsqOptions {
        cov_scale: CovScale::Known,
        ..Default::default()
    };
    let mut fit = least_squares(
        &["A", "tau", cutoff],
        &[a0, 1.5, xc0],
        &[false, !tau_free, false],
        bins.len(),
        &f,
        &opts,
    )?;
    fit.condition_on_total(0, total);
    Ok(fit)
}

/// Fit ρ(s) = A s^(−τ) e^(−s/s_c) to the bins with lower edge ≥ s0 (Poisson ML).
/// `tau_free = false` holds τ = 3/2 (Eq. rhos).
pub fn fit_rho(h: &Histogram, s0: f64, tau_free: bool) -> Result<RhoFit, AnalysisError> {
    let bins: Vec<usize> = (0..h.counts.len())
        .filter(|&k| h.edges[k] >= s0 * (1.0 - 1e-12))
        .collect();
    let n_above: u64 = bins.iter().map(|&k| h.counts[k]).sum();
    if n_above < 10 || bins.len() < 4 {
        return Err(AnalysisError::Data(format!(
            "{n_above} events in {} bins above s0 = {s0:e}; need at least 10 events and 4 bins",
            bins.len()
        )));
    }
    // Start: s_c from the mean size above s0 (E[s] ≈ √(π s0 s_c)/2 for s0 ≪ s_c), A from the count.
    let mut sum = 0.0;
    for &k in &bins {
        sum += h.counts[k] as f64 * h.center(k);
    }
    let mean = sum / n_above as f64;
    let top = h.edges[bins[bins.len() - 1] + 1];
    let sc0 = (4.0 * mean * mean / (std::f64::consts::PI * s0)).clamp(2.0 * s0, top);
    let gl = gauss_legendre(16);
    let total = h.total as f64;
    let fit = fit_binned_power_law(
        &h.counts,
        &bins,
        total,
        n_above,
        sc0,
        tau_free,
        "s_c",
        |tau, sc, k| bin_integral(tau, sc, h.edges[k], h.edges[k + 1], &gl),
    )?;
    Ok(RhoFit {
        fit,
        s0,
        bins_used: bins.len(),
        failure: None,
    })
}

/// ρ(s) of one size definition and its fits.
#[derive(Debug, Clone)]
pub struct SizeDistribution {
    /// Sizes of the events kept (size > noise floor) [k d0^(Δ−2)].
    pub sizes: Vec<f64>,
    pub hist: Histogram,
    pub s0: f64,
    pub fixed_tau: Result<RhoFit, String>,
    pub free_tau: Result<RhoFit, String>,
}

impl SizeDistribution {
    fn new(sizes: Vec<f64>, o: &AvalancheOptions) -> Result<Self, AnalysisError> {
        if sizes.is_empty() {
            return Err(AnalysisError::Data(format!(
                "no stress-drop events above the noise floor {:e}",
                o.noise_floor
            )));
        }
        let smin = sizes.iter().copied().fold(f64::INFINITY, f64::min);
        let smax = sizes.iter().copied().fold(0.0, f64::max);
        let s0 = o.s0.unwrap_or(if o.noise_floor > 0.0 {
            o.noise_floor.max(smin)
        } else {
            smin
        });
        let lo = s0.min(smin);
        // Histogram from s0 upward (a bin edge at s0 exactly), extended one decade past the
        // largest event so that empty bins near the cut-off inform the fit; events below s0
        // are binned from their own lower edge.
        let mut edges = log_edges(s0, (smax * 10.0).max(s0 * 10.0), o.bins_per_decade);
        if lo < s0 {
            let below = log_edges(lo, s0, o.bins_per_decade);
            let step = 10f64.powf(1.0 / o.bins_per_decade as f64);
            let nb = below.len() - 1;
            let mut pre: Vec<f64> = (1..=nb).rev().map(|k| s0 / step.powi(k as i32)).collect();
            pre.append(&mut edges);
            edges = pre;
        }
        let hist = Histogram::new(&sizes, edges, sizes.len() as u64);
        let judge = |r: Result<RhoFit, AnalysisError>| -> Result<RhoFit, String> {
            let mut f = r.map_err(|e| e.to_string())?;
            let mut why = f.fit.degeneracy(&["A", "s_c"], &[("tau", 0.0, 4.0)]);
            let sc = f.fit.value("s_c");
            if sc > 10.0 * smax {
                let w = format!(
                    "s_c = {sc:.3e} runs past the data (10 x the largest event, {smax:.3e}): no cut-off is seen"
                );
                why = Some(why.map_or(w.clone(), |x| format!("{x}; {w}")));
            }
            f.failure = why;
            Ok(f)
        };
        Ok(Self {
            fixed_tau: judge(fit_rho(&hist, s0, false)),
            free_tau: judge(fit_rho(&hist, s0, true)),
            sizes,
            hist,
            s0,
        })
    }

    fn failures(&self, what: &str) -> Vec<String> {
        let mut out = Vec::new();
        for (name, f) in [("tau = 3/2", &self.fixed_tau), ("tau free", &self.free_tau)] {
            match f {
                Ok(f) => {
                    if let Some(w) = &f.failure {
                        out.push(format!("rho(s) {what}, {name}: {w}"));
                    }
                }
                Err(e) => out.push(format!("rho(s) {what}, {name}: {e}")),
            }
        }
        out
    }

    pub fn write_histogram(&self, path: &Path) -> Result<(), AnalysisError> {
        let h = &self.hist;
        write_atomic(path, |w: &mut dyn Write| {
            writeln!(w, "s_lo[k d0^(Delta-2)],s_hi[k d0^(Delta-2)],s_mid[k d0^(Delta-2)],count,rho[1/(k d0^(Delta-2))],rho_err[1/(k d0^(Delta-2))],rho_fit_tau_1.5[1/(k d0^(Delta-2))],rho_fit_tau_free[1/(k d0^(Delta-2))]")?;
            for k in 0..h.counts.len() {
                let c = h.center(k);
                let fx = |f: &Result<RhoFit, String>| match f {
                    Ok(f) if h.edges[k] >= self.s0 * (1.0 - 1e-12) => format!("{:e}", f.rho(c)),
                    _ => String::new(),
                };
                writeln!(
                    w,
                    "{:e},{:e},{:e},{},{:e},{:e},{},{}",
                    h.edges[k],
                    h.edges[k + 1],
                    c,
                    h.counts[k],
                    h.density(k),
                    h.density_err(k),
                    fx(&self.fixed_tau),
                    fx(&self.free_tau)
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(path, e))
    }

    fn summary(&self, what: &str) -> String {
        let mut s = format!(
            "  {what}: {} events, sizes {:.3e} .. {:.3e}, lower cut s0 = {:e} k d0^(Delta-2)\n",
            self.sizes.len(),
            self.sizes.iter().copied().fold(f64::INFINITY, f64::min),
            self.sizes.iter().copied().fold(0.0, f64::max),
            self.s0
        );
        for (name, f) in [
            ("tau = 3/2 fixed", &self.fixed_tau),
            ("tau free", &self.free_tau),
        ] {
            match f {
                Ok(f) => {
                    s.push_str(&format!(
                        "  fit rho = A s^-tau exp(-s/s_c), s >= s0, {name} ({} bins, Poisson ML):\n{}",
                        f.bins_used,
                        f.fit.summary()
                    ));
                    if let Some(w) = &f.failure {
                        s.push_str(&format!("  FAILED: {w}\n"));
                    }
                }
                Err(e) => s.push_str(&format!("  fit {name}: FAILED: {e}\n")),
            }
        }
        s
    }
}

/// Everything `granshear avalanches` produces.
#[derive(Debug, Clone)]
pub struct AvalancheAnalysis {
    /// Events whose raw or corrected size exceeds the floor.
    pub events: Vec<Event>,
    /// ρ(s) of the sizes corrected for the loading during each event (the default).
    pub corrected: SizeDistribution,
    /// ρ(s) of the raw sizes |S_end − S_start|.
    pub raw: SizeDistribution,
    pub noise_floor: f64,
    /// Median elastic loading per sample, G_load |Δγ| between consecutive samples, over the
    /// events' branches [k d0^(Δ−2)]: what a drop must beat to be seen at all.
    pub loading_per_sample: f64,
    pub load_window: usize,
}

/// Options of [`analyse`].
#[derive(Debug, Clone)]
pub struct AvalancheOptions {
    pub noise_floor: f64,
    /// Lower cut of the fit; None: max(noise floor, smallest event).
    pub s0: Option<f64>,
    pub bins_per_decade: usize,
    /// Ignore samples with t < t_min (transient).
    pub t_min: f64,
    /// Samples of the adjacent loading branch that give G_load.
    pub load_window: usize,
}

impl Default for AvalancheOptions {
    fn default() -> Self {
        Self {
            noise_floor: 0.0,
            s0: None,
            bins_per_decade: 5,
            t_min: f64::NEG_INFINITY,
            load_window: DEFAULT_LOAD_WINDOW,
        }
    }
}

pub fn analyse(tr: &Trace, o: &AvalancheOptions) -> Result<AvalancheAnalysis, AnalysisError> {
    if !(o.noise_floor >= 0.0 && o.noise_floor.is_finite()) {
        return Err(AnalysisError::param(
            "noise_floor",
            o.noise_floor,
            "must be finite and >= 0",
        ));
    }
    if o.bins_per_decade == 0 || o.bins_per_decade > 100 {
        return Err(AnalysisError::param(
            "bins_per_decade",
            o.bins_per_decade,
            "must be 1..=100",
        ));
    }
    if !(2..=1_000_000).contains(&o.load_window) {
        return Err(AnalysisError::param(
            "load_window",
            o.load_window,
            "must be 2..=1000000 samples",
        ));
    }
    if let Some(s0) = o.s0 {
        if !positive(s0) {
            return Err(AnalysisError::param("s0", s0, "must be finite and > 0"));
        }
    }
    let events: Vec<Event> = detect_events_with(tr, o.noise_floor, o.load_window)
        .into_iter()
        .filter(|e| e.t_start >= o.t_min)
        .collect();
    if events.is_empty() {
        return Err(AnalysisError::Data(format!(
            "no stress-drop events above the noise floor {:e} in {} samples",
            o.noise_floor,
            tr.t.len()
        )));
    }
    let pick = |f: fn(&Event) -> f64| -> Vec<f64> {
        events
            .iter()
            .map(f)
            .filter(|&v| v > o.noise_floor)
            .collect()
    };
    let corrected = SizeDistribution::new(pick(|e| e.size_corrected), o)?;
    let raw = SizeDistribution::new(pick(|e| e.size), o)?;
    let g = strain(tr);
    let mut per: Vec<f64> = events
        .iter()
        .filter(|e| e.start > 0)
        .map(|e| e.load_modulus * (g[e.start] - g[e.start - 1]).abs())
        .collect();
    per.sort_by(f64::total_cmp);
    Ok(AvalancheAnalysis {
        loading_per_sample: per.get(per.len() / 2).copied().unwrap_or(f64::NAN),
        events,
        corrected,
        raw,
        noise_floor: o.noise_floor,
        load_window: o.load_window,
    })
}

impl AvalancheAnalysis {
    /// Fits that failed or are degenerate, with the reason.
    pub fn failures(&self) -> Vec<String> {
        let mut v = self.corrected.failures("corrected");
        v.extend(self.raw.failures("raw"));
        v
    }

    pub fn write_events(&self, path: &Path) -> Result<(), AnalysisError> {
        write_atomic(path, |w: &mut dyn Write| {
            writeln!(w, "start_index,end_index,t_start[tau],t_end[tau],drive_sign,s_before[k d0^(Delta-2)],size_raw[k d0^(Delta-2)],strain_change,g_load[k d0^(Delta-2)],size_corrected[k d0^(Delta-2)]")?;
            for e in &self.events {
                writeln!(
                    w,
                    "{},{},{:e},{:e},{},{:e},{:e},{:e},{:e},{:e}",
                    e.start,
                    e.end,
                    e.t_start,
                    e.t_end,
                    e.drive,
                    e.s_before,
                    e.size,
                    e.strain_change,
                    e.load_modulus,
                    e.size_corrected
                )?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(path, e))
    }

    /// `rho.csv` (corrected sizes) and `rho_raw.csv` (raw sizes).
    pub fn write_histograms(&self, dir: &Path) -> Result<(), AnalysisError> {
        self.corrected.write_histogram(&dir.join("rho.csv"))?;
        self.raw.write_histogram(&dir.join("rho_raw.csv"))
    }

    pub fn summary(&self) -> String {
        let corr: f64 = self
            .events
            .iter()
            .map(|e| e.size_corrected - e.size)
            .sum::<f64>()
            / self.events.len() as f64;
        let mut s = format!(
            "stress-drop avalanches (Appendix B, Eq. rhos)\n  events: {} (noise floor {:e} k d0^(Delta-2))\n  loading during an event: G_load from the adjacent branch (up to {} samples); median loading per sample {:.3e}, mean correction G_load |dgamma| per event {:.3e} k d0^(Delta-2){}\n",
            self.events.len(),
            self.noise_floor,
            self.load_window,
            self.loading_per_sample,
            corr,
            if self.loading_per_sample > 0.1 * self.corrected.s0 {
                " (more than 0.1 s0: a drop must beat the loading per sample to be seen; sample more often, output.sample_every = 1 is every step, or raise s0)"
            } else {
                ""
            }
        );
        s.push_str(
            &self
                .corrected
                .summary("sizes corrected for the loading, s = |dS| + G_load |dgamma|"),
        );
        s.push_str(
            &self
                .raw
                .summary("raw sizes, s = |S_end - S_start| (no correction)"),
        );
        s
    }

    pub fn figure(&self, path: &Path) -> Result<(), AnalysisError> {
        self.figure_with_reference(path, None)
    }

    /// [`Self::figure`] with a reference curve A s^(−τ) exp(−s/s_c) drawn over the same
    /// range (label, A, τ, s_c): the paper's Eq. (rhos) beside our fits.
    pub fn figure_with_reference(
        &self,
        path: &Path,
        reference: Option<(&str, f64, f64, f64)>,
    ) -> Result<(), AnalysisError> {
        let mut panel = Panel::new(
            "stress-drop size density",
            "s [k d0^(Delta-2)]",
            "rho(s) [1/(k d0^(Delta-2))]",
        )
        .log_x()
        .log_y()
        .legend_outside();
        let mut all_pts = Vec::new();
        for (name, d, c) in [
            ("corrected sizes", &self.corrected, 0),
            ("raw sizes", &self.raw, 1),
        ] {
            let h = &d.hist;
            let ks: Vec<usize> = (0..h.counts.len()).filter(|&k| h.counts[k] > 0).collect();
            let pts: Vec<(f64, f64)> = ks.iter().map(|&k| (h.center(k), h.density(k))).collect();
            let errs: Vec<f64> = ks.iter().map(|&k| h.density_err(k)).collect();
            panel.push(
                Series::points(name, pts.clone())
                    .with_errors(errs)
                    .with_color(c),
            );
            all_pts.extend(pts);
        }
        let d = &self.corrected;
        let s_lo = d.s0;
        let s_hi = all_pts.iter().map(|p| p.0).fold(s_lo * 5.0, f64::max) * 2.0;
        let ymin = all_pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) * 0.1;
        let grid: Vec<f64> = (0..=60)
            .map(|i| s_lo * (s_hi / s_lo).powf(i as f64 / 60.0))
            .collect();
        for (name, f, c) in [
            ("fit (corrected), tau = 3/2", &d.fixed_tau, 2),
            ("fit (corrected), tau free", &d.free_tau, 3),
        ] {
            if let Ok(f) = f {
                panel.push(
                    Series::line(
                        name,
                        grid.iter()
                            .map(|&s| (s, f.rho(s)))
                            .filter(|p| p.1 > ymin)
                            .collect(),
                    )
                    .with_color(c),
                );
            }
        }
        if let Some((name, a, tau, sc)) = reference {
            panel.push(
                Series::line(
                    name,
                    grid.iter()
                        .map(|&s| (s, a * s.powf(-tau) * (-s / sc).exp()))
                        .filter(|p| p.1 > ymin)
                        .collect(),
                )
                .with_color(4),
            );
        }
        let h = &d.hist;
        if let Some(k) =
            (0..h.counts.len()).find(|&k| h.counts[k] > 0 && h.edges[k] >= d.s0 * (1.0 - 1e-12))
        {
            let (s1, r1) = (h.center(k), h.density(k));
            panel.push(Series::guide(
                "s^-3/2",
                vec![(s1, r1), (s_hi, r1 * (s_hi / s1).powf(-1.5))],
            ));
        }
        write_figure(path, &[panel], 1, (900, 600))?;
        Ok(())
    }
}
