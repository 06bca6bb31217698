//! Stress-drop avalanches in a stress trace (Appendix B, Eq. rhos).
//!
//! **Event.** Between consecutive samples k and k+1 let ΔS = S_{k+1} − S_k and let the
//! driving sign d be the sign of γ̇ at the step (the mean of γ̇_k and γ̇_{k+1}; where the
//! trace has no γ̇, or γ̇ averages to 0, the sign of γ_{k+1} − γ_k). A step *relaxes* if
//! d·ΔS < 0: the stress moves against the driving, which is a drop while the strain grows
//! and a rise while it shrinks, so both halves of the cycle and any protocol (cosine or
//! sine) are treated alike. An event is a maximal run of consecutive relaxing steps with the
//! same d; its size is s = |S_end − S_start| (= Σ|ΔS|, all steps have the same sign).
//! Events with s ≤ `noise_floor` are discarded (noise in the elastic branches).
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
    /// Size s = |ΔS| over the run [k d0^(Δ−2)].
    pub size: f64,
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

/// Detect events (see the module docs). `noise_floor` ≥ 0 [k d0^(Δ−2)].
pub fn detect_events(tr: &Trace, noise_floor: f64) -> Vec<Event> {
    let n = tr.stress.len();
    let s = &tr.stress;
    let mut events = Vec::new();
    let mut run: Option<(usize, i8)> = None;
    let close = |start: usize, end: usize, d: i8, events: &mut Vec<Event>| {
        let size = (s[end] - s[start]).abs();
        if size > noise_floor {
            events.push(Event {
                start,
                end,
                t_start: tr.t[start],
                t_end: tr.t[end],
                drive: d,
                s_before: s[start],
                size,
            });
        }
    };
    for k in 0..n.saturating_sub(1) {
        let d = drive_sign(tr, k);
        let ds = s[k + 1] - s[k];
        let relaxing = d != 0 && (d as f64) * ds < 0.0;
        match run {
            Some((_, rd)) if relaxing && rd == d => {}
            Some((st, rd)) => {
                close(st, k, rd, &mut events);
                run = relaxing.then_some((k, d));
            }
            None => run = relaxing.then_some((k, d)),
        }
    }
    if let Some((st, rd)) = run {
        close(st, n - 1, rd, &mut events);
    }
    events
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
    })
}

/// Everything `granshear avalanches` produces.
#[derive(Debug, Clone)]
pub struct AvalancheAnalysis {
    pub events: Vec<Event>,
    pub hist: Histogram,
    pub s0: f64,
    pub noise_floor: f64,
    pub fixed_tau: Result<RhoFit, String>,
    pub free_tau: Result<RhoFit, String>,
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
}

impl Default for AvalancheOptions {
    fn default() -> Self {
        Self {
            noise_floor: 0.0,
            s0: None,
            bins_per_decade: 5,
            t_min: f64::NEG_INFINITY,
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
    if let Some(s0) = o.s0 {
        if !positive(s0) {
            return Err(AnalysisError::param("s0", s0, "must be finite and > 0"));
        }
    }
    let events: Vec<Event> = detect_events(tr, o.noise_floor)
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
    let sizes: Vec<f64> = events.iter().map(|e| e.size).collect();
    let smin = sizes.iter().copied().fold(f64::INFINITY, f64::min);
    let smax = sizes.iter().copied().fold(0.0, f64::max);
    let s0 = o.s0.unwrap_or(if o.noise_floor > 0.0 {
        o.noise_floor.max(smin)
    } else {
        smin
    });
    let lo = s0.min(smin);
    // Histogram from s0 upward (a bin edge at s0 exactly), extended one decade past the
    // largest event so that empty bins near the cut-off inform the fit; events below s0 are
    // binned from their own lower edge.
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
    let fixed_tau = fit_rho(&hist, s0, false).map_err(|e| e.to_string());
    let free_tau = fit_rho(&hist, s0, true).map_err(|e| e.to_string());
    Ok(AvalancheAnalysis {
        events,
        hist,
        s0,
        noise_floor: o.noise_floor,
        fixed_tau,
        free_tau,
    })
}

impl AvalancheAnalysis {
    pub fn write_events(&self, path: &Path) -> Result<(), AnalysisError> {
        write_atomic(path, |w: &mut dyn Write| {
            writeln!(w, "start_index,end_index,t_start[tau],t_end[tau],drive_sign,s_before[k d0^(Delta-2)],size[k d0^(Delta-2)]")?;
            for e in &self.events {
                writeln!(w, "{},{},{:e},{:e},{},{:e},{:e}", e.start, e.end, e.t_start, e.t_end, e.drive, e.s_before, e.size)?;
            }
            Ok(())
        })
        .map_err(|e| AnalysisError::io(path, e))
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

    pub fn summary(&self) -> String {
        let mut s = format!(
            "stress-drop avalanches (Appendix B, Eq. rhos)\n  events: {} (noise floor {:e} k d0^(Delta-2)), sizes {:.3e} .. {:.3e}\n  lower cut s0 = {:e} k d0^(Delta-2)\n",
            self.events.len(),
            self.noise_floor,
            self.events.iter().map(|e| e.size).fold(f64::INFINITY, f64::min),
            self.events.iter().map(|e| e.size).fold(0.0, f64::max),
            self.s0
        );
        for (name, f) in [
            ("tau = 3/2 fixed", &self.fixed_tau),
            ("tau free", &self.free_tau),
        ] {
            match f {
                Ok(f) => s.push_str(&format!(
                    "  fit rho = A s^-tau exp(-s/s_c), s >= s0, {name} ({} bins, Poisson ML):\n{}",
                    f.bins_used,
                    f.fit.summary()
                )),
                Err(e) => s.push_str(&format!("  fit {name}: {e}\n")),
            }
        }
        s
    }

    pub fn figure(&self, path: &Path) -> Result<(), AnalysisError> {
        let h = &self.hist;
        let ks: Vec<usize> = (0..h.counts.len()).filter(|&k| h.counts[k] > 0).collect();
        let pts: Vec<(f64, f64)> = ks.iter().map(|&k| (h.center(k), h.density(k))).collect();
        let errs: Vec<f64> = ks.iter().map(|&k| h.density_err(k)).collect();
        let mut panel = Panel::new(
            "stress-drop size density",
            "s [k d0^(Delta-2)]",
            "rho(s) [1/(k d0^(Delta-2))]",
        )
        .log_x()
        .log_y()
        .with(Series::points("events", pts.clone()).with_errors(errs));
        let s_lo = self.s0;
        let s_hi = pts.last().map_or(s_lo * 10.0, |p| p.0 * 2.0);
        let grid: Vec<f64> = (0..=60)
            .map(|i| s_lo * (s_hi / s_lo).powf(i as f64 / 60.0))
            .collect();
        for (name, f) in [
            ("fit, tau = 3/2", &self.fixed_tau),
            ("fit, tau free", &self.free_tau),
        ] {
            if let Ok(f) = f {
                let ymin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) * 0.1;
                panel.push(Series::line(
                    name,
                    grid.iter()
                        .map(|&s| (s, f.rho(s)))
                        .filter(|p| p.1 > ymin)
                        .collect(),
                ));
            }
        }
        if let Some(&(s1, r1)) = pts.iter().find(|p| p.0 >= self.s0) {
            panel.push(Series::guide(
                "s^-3/2",
                vec![(s1, r1), (s_hi, r1 * (s_hi / s1).powf(-1.5))],
            ));
        }
        write_figure(path, &[panel], 1, (800, 600))?;
        Ok(())
    }
}
