//! Synthetic data with known answers, for the tests and for trying the verbs without the
//! engine: run tables that follow Eq. (G_scale) or Eq. (F:eq), stress-drop sizes from
//! Eq. (rhos), and sawtooth stress traces with known drops.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution, StandardNormal};

use super::jamming::{h_tanh, Cell};
use super::scaling::{ln_g_model, LogBase};
use super::trace::Trace;
use crate::io::table::RunRow;

/// The paper's Δ = 1 collapse (Eqs. ab_est, G_fit): [φ_J, a, b, B0, B1, B2, B3].
pub const PAPER_COLLAPSE: [f64; 7] = [0.6494, 0.50, 0.98, 0.39, 1.1, -0.08, -0.008];

/// Run table following Eq. (G_scale) with parameters `p` on the paper's grid
/// (φ = 0.650 … 0.670, γ0 = 1e-5 … 1e-1), `samples` seeds per cell and lognormal scatter
/// of relative size `noise`; G′_err = noise·G′.
pub fn scaling_rows(p: &[f64; 7], samples: usize, noise: f64, seed: u64) -> Vec<RunRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    for &phi in &[0.650, 0.652, 0.655, 0.660, 0.670] {
        for &g0 in &[1e-5, 1e-4, 1e-3, 1e-2, 1e-1] {
            for s in 0..samples {
                let ln_g = ln_g_model(p, phi, g0, LogBase::E).expect("phi > phi_J");
                let eps: f64 = StandardNormal.sample(&mut rng);
                let g = (ln_g + noise * eps).exp();
                let mut r = RunRow::new(phi, g0, 1.0, 16000, s as u64, 1e-4, "cosine");
                r.g_storage = Some(g);
                r.g_loss = Some(1e-4 * g);
                r.pressure = Some(0.5 * (phi - p[0]));
                r.z = Some(6.0 + 10.0 * (phi - p[0]).sqrt());
                r.g_storage_err = Some(noise * g);
                r.cycles = Some(10);
                r.source = Some("synthetic".into());
                rows.push(r);
            }
        }
    }
    rows
}

/// Jammed counts per (N, φ) drawn from Eq. (F:eq) with [φ_J, α, A0, A1].
pub fn jamming_cells(
    p: &[f64; 4],
    sizes: &[u64],
    phis: &[f64],
    samples: usize,
    seed: u64,
) -> Vec<Cell> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for &n in sizes {
        for &phi in phis {
            let f = h_tanh(p[2], p[3], (phi - p[0]) * (n as f64).powf(p[1]));
            let k = Binomial::new(samples as u64, f.clamp(0.0, 1.0))
                .expect("valid")
                .sample(&mut rng) as usize;
            out.push(Cell {
                n,
                phi,
                jammed: k,
                samples,
            });
        }
    }
    out
}

/// Per-sample run table for the jamming fit: each sample has its own jamming density φ_s,
/// distributed so that P(φ_s < φ) is Eq. (F:eq); above φ_s the pressure is
/// `p_slope`·(φ − φ_s) (linear spring, P ∝ φ − φ_J), below it a residual 1e-9·U.
pub fn jamming_rows(
    p: &[f64; 4],
    sizes: &[u64],
    phis: &[f64],
    samples: usize,
    p_slope: f64,
    seed: u64,
) -> Vec<RunRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    for &n in sizes {
        for &phi in phis {
            for s in 0..samples {
                // H(x) = (1 + tanh(A0 + A1 x))/2 = U  ⇒  x = (atanh(2U − 1) − A0)/A1.
                let u: f64 = rng.gen_range(1e-12..1.0 - 1e-12);
                let x = ((2.0 * u - 1.0).atanh() - p[2]) / p[3];
                let phi_s = p[0] + x / (n as f64).powf(p[1]);
                let pr = if phi > phi_s {
                    p_slope * (phi - phi_s)
                } else {
                    1e-9 * rng.gen::<f64>()
                };
                let mut r = RunRow::new(phi, 1e-4, 1.0, n, s as u64, 1e-4, "cosine");
                r.pressure = Some(pr);
                r.source = Some("synthetic".into());
                rows.push(r);
            }
        }
    }
    rows
}

/// Stress-drop sizes: `n` events, a fraction `below` of them log-uniform in [s0/10, s0),
/// the rest from ρ ∝ s^(−τ) e^(−s/s_c) on [s0, ∞) (Pareto proposal, exponential acceptance).
pub fn avalanche_sizes(n: usize, tau: f64, s0: f64, sc: f64, below: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        if rng.gen::<f64>() < below {
            out.push(s0 * 10f64.powf(-rng.gen::<f64>()));
            continue;
        }
        loop {
            let u: f64 = rng.gen_range(1e-300..1.0);
            let s = s0 * u.powf(-1.0 / (tau - 1.0));
            if rng.gen::<f64>() < (-(s - s0) / sc).exp() {
                out.push(s);
                break;
            }
        }
    }
    out
}

/// A drop in a sawtooth trace: starts at sample `at`, lasts `steps` samples, total size `size`.
#[derive(Debug, Clone, Copy)]
pub struct Drop {
    pub at: usize,
    pub steps: usize,
    pub size: f64,
}

/// Sawtooth stress trace: `cycles` cycles of `per_cycle` samples of γ(t) = γ0(1 − cos ωt)
/// (`sine = false`) or γ0 sin ωt; elastic branches S += G0 Δγ, and at each drop the stress
/// relaxes against the driving by size/steps per sample. `wiggles` are single-sample steps
/// of −sign(γ̇)·1e-9 (noise against the driving) at the given samples.
pub fn sawtooth(
    cycles: usize,
    per_cycle: usize,
    sine: bool,
    drops: &[Drop],
    wiggles: &[usize],
) -> Trace {
    sawtooth_impl(cycles, per_cycle, sine, drops, wiggles, 1.0, false)
}

/// Sawtooth under steady loading: as [`sawtooth`] with the cosine protocol and modulus
/// `g_mod`, but the elastic loading G Δγ goes on during each drop (as in a real trace, where
/// the strain keeps growing while grains rearrange), so |S_end − S_start| over a drop is
/// `size` − g_mod |Δγ|. Each drop's rate size/steps must exceed the loading per sample for
/// the samples to relax.
pub fn sawtooth_loaded(cycles: usize, per_cycle: usize, drops: &[Drop], g_mod: f64) -> Trace {
    sawtooth_impl(cycles, per_cycle, false, drops, &[], g_mod, true)
}

fn sawtooth_impl(
    cycles: usize,
    per_cycle: usize,
    sine: bool,
    drops: &[Drop],
    wiggles: &[usize],
    g_mod: f64,
    load_during_drops: bool,
) -> Trace {
    let n = cycles * per_cycle + 1;
    let g0 = 1e-2;
    let omega = 2.0 * std::f64::consts::PI / per_cycle as f64;
    let t: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let gamma: Vec<f64> = t
        .iter()
        .map(|&t| {
            if sine {
                g0 * (omega * t).sin()
            } else {
                g0 * (1.0 - (omega * t).cos())
            }
        })
        .collect();
    let gdot: Vec<f64> = t
        .iter()
        .map(|&t| {
            if sine {
                g0 * omega * (omega * t).cos()
            } else {
                g0 * omega * (omega * t).sin()
            }
        })
        .collect();
    let mut s = vec![0.0; n];
    for k in 0..n - 1 {
        let d = (0.5 * (gdot[k] + gdot[k + 1])).signum();
        let load = g_mod * (gamma[k + 1] - gamma[k]);
        let mut ds = load;
        if let Some(dr) = drops.iter().find(|dr| k >= dr.at && k < dr.at + dr.steps) {
            ds = -d * dr.size / dr.steps as f64 + if load_during_drops { load } else { 0.0 };
        } else if wiggles.contains(&k) {
            ds = -d * 1e-9;
        }
        s[k + 1] = s[k] + ds;
    }
    let p = vec![1e-3; n];
    Trace {
        t,
        gamma: Some(gamma),
        gamma_dot: Some(gdot),
        stress: s,
        pressure: Some(p),
    }
}

/// Write a trace as the engine's `trace.csv` would look, with units in a `#` header.
pub fn trace_csv(tr: &Trace) -> String {
    let mut out = String::from(
        "# t [tau], gamma, gamma_dot [1/tau], S [k d0^(Delta-2)], P [k d0^(Delta-2)]\n",
    );
    for k in 0..tr.t.len() {
        out.push_str(&format!(
            "{:e},{:e},{:e},{:e},{:e}\n",
            tr.t[k],
            tr.gamma.as_ref().map_or(0.0, |g| g[k]),
            tr.gamma_dot.as_ref().map_or(0.0, |g| g[k]),
            tr.stress[k],
            tr.pressure.as_ref().map_or(0.0, |p| p[k])
        ));
    }
    out
}
