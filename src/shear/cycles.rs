//! Observables per step and per cycle.
//!
//! Per step (every step, from `integrate::StepObs`): S = −P_xy and P = tr P/3 with the
//! pressure tensor `P_ab = V⁻¹[Σ_{i<j} r_ij,a f_ij,b + Σ_i p_i,a p_i,b/m]`, V = L³ (paper
//! Eqs. S:calc and P:calc with the 3D volume; LAMMPS' `pxy` and `press`).
//!
//! Per cycle, in a form that holds for every protocol:
//!
//! `G′ = ω/(π γ₀²) ∫ S (γ − ⟨γ⟩) dt`,  `G″ = 1/(π γ₀²) ∫ S γ̇ dt`,
//!
//! over one whole cycle, where ⟨γ⟩ is the cycle mean of γ (γ₀ for cosine, 0 for sine).
//! For the cosine protocol `γ − ⟨γ⟩ = −γ₀ cos ωt`, so G′ is exactly the paper's Eq. G:def.
//! The integrals run over the `n_c` force-evaluation times t_k = t₀ + kΔt, k = 0…n_c−1,
//! of each whole cycle after the stage start t₀ (a stage starts at γ = 0, the paper's
//! t₀(γ₀)), with weight Δt: for a periodic integrand that is the trapezoidal rule and exact
//! for harmonics below n_c/2. A stage's mean moduli leave out its first `warmup` cycles
//! (default 0: the paper evaluates the first cycle after t₀).

use serde::{Deserialize, Serialize};

use super::observables::Stress;
use crate::md::integrate::StepObs;
use crate::shear::protocol::{StageClock, Waveform};

/// One completed cycle.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CycleResult {
    pub stage: usize,
    pub cycle: u64,
    pub waveform: Waveform,
    pub gamma0: f64,
    pub omega: f64,
    pub t_start: f64,
    pub g_storage: f64,
    pub g_loss: f64,
    pub p_mean: f64,
    pub s_mean: f64,
    /// Mean over steps of 2 N_contacts/N (all grains).
    pub z_all_mean: f64,
    /// Mean over the cycle's trace samples of Z without rattlers (NaN if none sampled).
    pub z_mean: f64,
    pub warmup: bool,
}

/// Accumulates the cycle integrals of one stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CycleAccumulator {
    stage: usize,
    clock: StageClock,
    dt: f64,
    /// Steps between pushed samples (1 for the engine; the sampling interval of a trace
    /// read back from LAMMPS); the cycle is complete after steps_per_cycle/stride pushes.
    stride: u64,
    cycle: u64,
    k: u64,
    t_start: f64,
    s_g: f64,
    s_r: f64,
    s_p: f64,
    s_s: f64,
    s_z: f64,
    z_samples: f64,
    z_n: u64,
}

impl CycleAccumulator {
    pub fn new(stage: usize, clock: &StageClock, dt: f64) -> Self {
        Self::with_stride(stage, clock, dt, 1)
    }

    /// Accumulate samples taken every `stride` steps (`stride` must divide the steps of a
    /// cycle: the caller checks).
    pub fn with_stride(stage: usize, clock: &StageClock, dt: f64, stride: u64) -> Self {
        Self {
            stage,
            clock: clock.clone(),
            dt: dt * stride as f64,
            stride,
            cycle: 0,
            k: 0,
            t_start: clock.start_step as f64 * dt,
            s_g: 0.0,
            s_r: 0.0,
            s_p: 0.0,
            s_s: 0.0,
            s_z: 0.0,
            z_samples: 0.0,
            z_n: 0,
        }
    }

    /// Add one step's (γ, γ̇, S, P, Z_all); returns the cycle result when a cycle completes.
    pub fn push(
        &mut self,
        gamma: f64,
        gamma_dot: f64,
        s: f64,
        p: f64,
        z_all: f64,
    ) -> Option<CycleResult> {
        let mean = self.clock.mean_strain();
        self.s_g += s * (gamma - mean);
        self.s_r += s * gamma_dot;
        self.s_p += p;
        self.s_s += s;
        self.s_z += z_all;
        self.k += 1;
        if self.k < self.clock.steps_per_cycle / self.stride {
            return None;
        }
        let g0 = self.clock.gamma0;
        let w = self.clock.omega;
        let nc = (self.clock.steps_per_cycle / self.stride) as f64;
        let res = CycleResult {
            stage: self.stage,
            cycle: self.cycle,
            waveform: self.clock.waveform,
            gamma0: g0,
            omega: w,
            t_start: self.t_start,
            g_storage: w / (std::f64::consts::PI * g0 * g0) * self.s_g * self.dt,
            g_loss: 1.0 / (std::f64::consts::PI * g0 * g0) * self.s_r * self.dt,
            p_mean: self.s_p / nc,
            s_mean: self.s_s / nc,
            z_all_mean: self.s_z / nc,
            z_mean: if self.z_n > 0 {
                self.z_samples / self.z_n as f64
            } else {
                f64::NAN
            },
            warmup: self.cycle < self.clock.warmup,
        };
        self.cycle += 1;
        self.k = 0;
        self.t_start += nc * self.dt;
        self.s_g = 0.0;
        self.s_r = 0.0;
        self.s_p = 0.0;
        self.s_s = 0.0;
        self.s_z = 0.0;
        self.z_samples = 0.0;
        self.z_n = 0;
        Some(res)
    }

    /// Convenience: push a step's observables.
    pub fn push_obs(&mut self, o: &StepObs) -> Option<CycleResult> {
        self.push(
            o.gamma,
            o.gamma_dot,
            Stress::of(o).shear(),
            Stress::of(o).pressure(),
            o.z_all(),
        )
    }

    /// Record a rattler-free Z sample taken within the current cycle.
    pub fn sample_z(&mut self, z: f64) {
        self.z_samples += z;
        self.z_n += 1;
    }
}

/// Mean moduli of one stage over its non-warm-up cycles.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageResult {
    pub stage: usize,
    pub waveform: Waveform,
    pub gamma0: f64,
    pub omega_requested: f64,
    pub omega: f64,
    pub steps_per_cycle: u64,
    pub cycles: u64,
    pub warmup: u64,
    pub g_storage: f64,
    pub g_loss: f64,
    /// Standard error of G′ over the averaged cycles (NaN for one cycle).
    pub g_storage_se: f64,
    pub p_mean: f64,
    pub z_mean: f64,
    pub z_all_mean: f64,
}

pub fn stage_result(stage: usize, clock: &StageClock, cycles: &[CycleResult]) -> StageResult {
    let used: Vec<&CycleResult> = cycles
        .iter()
        .filter(|c| c.stage == stage && !c.warmup)
        .collect();
    let n = used.len() as f64;
    let mean = |f: &dyn Fn(&CycleResult) -> f64| used.iter().map(|c| f(c)).sum::<f64>() / n;
    let g = mean(&|c| c.g_storage);
    let se = if used.len() > 1 {
        (used.iter().map(|c| (c.g_storage - g).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt()
    } else {
        f64::NAN
    };
    StageResult {
        stage,
        waveform: clock.waveform,
        gamma0: clock.gamma0,
        omega_requested: clock.omega_requested,
        omega: clock.omega,
        steps_per_cycle: clock.steps_per_cycle,
        cycles: clock.cycles,
        warmup: clock.warmup,
        g_storage: g,
        g_loss: mean(&|c| c.g_loss),
        g_storage_se: se,
        p_mean: mean(&|c| c.p_mean),
        z_mean: mean(&|c| c.z_mean),
        z_all_mean: mean(&|c| c.z_all_mean),
    }
}
