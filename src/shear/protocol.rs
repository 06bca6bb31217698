//! Strain protocols: the imposed shear strain γ(t), its rate and its second derivative.
//!
//! - cosine: γ(t) = γ₀ (1 − cos ωt) (Eq. gammat), γ̇ = γ₀ ω sin ωt (Eq. dgammat); starts
//!   at rest, the paper's protocol.
//! - sine: γ(t) = γ₀ sin ωt, what LAMMPS `fix deform … wiggle` imposes; it starts at the
//!   largest rate, so the streaming profile is present from t = 0.
//!
//! A schedule is a sequence of stages, each with its own waveform, γ₀, ω and number of
//! cycles (the paper's appendix lowers γ₀ through 1, 0.1, 1e-3, 1e-4 on one packing).
//! Every stage ends at γ = 0 after whole cycles, so the stages join continuously in γ.
//!
//! **Whole cycles on whole steps.** A cycle is `n_c = round(2π/(ω Δt))` steps and the
//! angular frequency actually used is `ω = 2π/(n_c Δt)` (reported as `omega_used`; the
//! relative change is at most 1/(2 n_c)). The phase is computed from the integer step
//! count, `θ = 2π k / n_c`, so it does not drift over long runs, and sums over the
//! `n_c` force-evaluation times of a cycle are exact quadratures of periodic integrands.

use crate::md::integrate::StrainPath;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Waveform {
    Cosine,
    Sine,
}

impl Waveform {
    pub fn name(self) -> &'static str {
        match self {
            Self::Cosine => "cosine",
            Self::Sine => "sine",
        }
    }
}

/// One stage of the schedule, resolved onto the step grid.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageClock {
    pub waveform: Waveform,
    pub gamma0: f64,
    pub omega_requested: f64,
    /// ω actually used: 2π/(steps_per_cycle·Δt).
    pub omega: f64,
    pub steps_per_cycle: u64,
    pub cycles: u64,
    /// Cycles at the start of the stage that are left out of the stage's mean moduli.
    pub warmup: u64,
    /// Global index of the first step of this stage.
    pub start_step: u64,
}

impl StageClock {
    pub fn steps(&self) -> u64 {
        self.steps_per_cycle * self.cycles
    }

    /// The cycle average of γ, about which G′ is taken: γ₀ (cosine) or 0 (sine).
    pub fn mean_strain(&self) -> f64 {
        match self.waveform {
            Waveform::Cosine => self.gamma0,
            Waveform::Sine => 0.0,
        }
    }

    fn phase(&self, local_step: f64) -> f64 {
        std::f64::consts::TAU * local_step / self.steps_per_cycle as f64
    }

    /// (γ, γ̇, γ̈) at a (possibly fractional) step index counted from the stage start.
    pub fn eval(&self, local_step: f64) -> [f64; 3] {
        let th = self.phase(local_step);
        let (s, c) = th.sin_cos();
        let g = self.gamma0;
        let w = self.omega;
        match self.waveform {
            Waveform::Cosine => [g * (1.0 - c), g * w * s, g * w * w * c],
            Waveform::Sine => [g * s, g * w * c, -g * w * w * s],
        }
    }
}

/// The whole strain history of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Schedule {
    pub dt: f64,
    pub stages: Vec<StageClock>,
}

/// A stage as requested by a scene, before it is put on the step grid.
#[derive(Debug, Clone, Copy)]
pub struct StageSpec {
    pub waveform: Waveform,
    pub gamma0: f64,
    pub omega: f64,
    pub cycles: u64,
    pub warmup: u64,
}

impl Schedule {
    pub fn new(dt: f64, specs: &[StageSpec]) -> Self {
        let mut start = 0u64;
        let stages = specs
            .iter()
            .map(|s| {
                let nc = (std::f64::consts::TAU / (s.omega * dt)).round().max(2.0) as u64;
                let st = StageClock {
                    waveform: s.waveform,
                    gamma0: s.gamma0,
                    omega_requested: s.omega,
                    omega: std::f64::consts::TAU / (nc as f64 * dt),
                    steps_per_cycle: nc,
                    cycles: s.cycles,
                    warmup: s.warmup,
                    start_step: start,
                };
                start += st.steps();
                st
            })
            .collect();
        Self { dt, stages }
    }

    pub fn total_steps(&self) -> u64 {
        self.stages
            .last()
            .map(|s| s.start_step + s.steps())
            .unwrap_or(0)
    }

    /// Index of the stage that owns step `n` (the last stage for steps past the end).
    pub fn stage_of(&self, n: u64) -> Option<usize> {
        if self.stages.is_empty() {
            return None;
        }
        let idx = self.stages.partition_point(|s| s.start_step <= n);
        Some(idx.saturating_sub(1))
    }

    /// (γ, γ̇, γ̈) at a fractional global step index. Before step 0 the system was at rest
    /// at γ = 0; after the last stage it stays at γ = 0.
    pub fn eval(&self, step: f64) -> [f64; 3] {
        if step < 0.0 || self.stages.is_empty() {
            return [0.0; 3];
        }
        let n = step.floor() as u64;
        let i = self.stage_of(n).expect("nonempty");
        let s = &self.stages[i];
        let local = step - s.start_step as f64;
        if local > s.steps() as f64 {
            return [0.0; 3];
        }
        s.eval(local)
    }

    pub fn strain(&self, step: f64) -> f64 {
        self.eval(step)[0]
    }

    /// γ̇ at step `n`, with the rate of the first stage at t = 0 itself, so that a sine
    /// protocol starts with its streaming profile in place.
    pub fn rate(&self, step: f64) -> f64 {
        self.eval(step)[1]
    }
}

impl StrainPath for Schedule {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn eval(&self, step: f64) -> [f64; 3] {
        Schedule::eval(self, step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_join_and_omega_is_snapped() {
        let s = Schedule::new(
            0.2,
            &[
                StageSpec {
                    waveform: Waveform::Cosine,
                    gamma0: 1.0,
                    omega: 1e-2,
                    cycles: 2,
                    warmup: 0,
                },
                StageSpec {
                    waveform: Waveform::Sine,
                    gamma0: 0.1,
                    omega: 2e-2,
                    cycles: 1,
                    warmup: 0,
                },
            ],
        );
        let a = &s.stages[0];
        assert_eq!(a.steps_per_cycle, 3142);
        assert!(((a.omega - 1e-2) / 1e-2).abs() < 1.0 / 3142.0);
        assert_eq!(s.stages[1].start_step, 2 * 3142);
        assert_eq!(s.strain(0.0), 0.0);
        assert!((s.strain(1571.0) - 2.0).abs() < 1e-12);
        assert_eq!(s.strain(6284.0), 0.0);
        assert!((s.rate(6284.0) - 0.1 * s.stages[1].omega).abs() < 1e-15);
        assert_eq!(s.eval(-0.5), [0.0; 3]);
        assert_eq!(s.total_steps(), 2 * 3142 + 1571);
    }
}
