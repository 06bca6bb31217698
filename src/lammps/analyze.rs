//! The same per-cycle analysis as a granshear run, applied to a LAMMPS trace written by the
//! deck: G′, G″, mean P, S and Z_all per whole cycle (`observe::CycleAccumulator`), so that
//! a user who runs the decks with `mpirun` on many nodes gets the numbers granshear would
//! report. Z without rattlers needs the contact network: with dump frames (`id type
//! diameter x y z`), it is computed from positions for each frame and averaged per cycle.

use crate::io::dump::DumpFrame;
use crate::md::forces::rattlers_and_z;
use crate::md::space::LeBox;
use crate::shear::cycles::{stage_result, CycleAccumulator, CycleResult, StageResult};
use crate::shear::protocol::{Schedule, StageSpec, Waveform};

use super::trace::LammpsTrace;

#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    #[error("LAMMPS trace: parameter `{0}` missing from the `# granshear LAMMPS trace:` line")]
    Missing(&'static str),
    #[error("LAMMPS trace: {0}")]
    Bad(String),
}

/// Result of analysing one LAMMPS trace.
#[derive(Debug, Clone)]
pub struct LammpsAnalysis {
    pub schedule: Schedule,
    pub cycles: Vec<CycleResult>,
    pub stage: StageResult,
    pub natoms: usize,
    pub stride: u64,
    /// Relative difference between the ω of the trace and a whole-step cycle (0 when the
    /// run came from `granshear lammps export`).
    pub omega_mismatch: f64,
}

pub fn analyze(
    trace: &LammpsTrace,
    frames: Option<&[DumpFrame]>,
) -> Result<LammpsAnalysis, AnalyzeError> {
    let f = |k: &'static str| trace.param_f64(k).ok_or(AnalyzeError::Missing(k));
    let gamma0 = f("gamma0")?;
    let omega = f("omega")?;
    let dt = f("dt")?;
    let natoms = f("natoms")? as usize;
    let steps = f("steps")? as u64;
    let waveform = match trace.param("protocol") {
        Some("cosine") => Waveform::Cosine,
        Some("sine") => Waveform::Sine,
        Some(o) => {
            return Err(AnalyzeError::Bad(format!(
                "protocol `{o}`: allowed cosine or sine"
            )))
        }
        None => return Err(AnalyzeError::Missing("protocol")),
    };
    let rows = &trace.rows;
    if rows[0].step != 0 {
        return Err(AnalyzeError::Bad(format!(
            "first sample at step {}: the trace must start at step 0",
            rows[0].step
        )));
    }
    let stride = if rows.len() > 1 {
        rows[1].step - rows[0].step
    } else {
        1
    };
    let one = Schedule::new(
        dt,
        &[StageSpec {
            waveform,
            gamma0,
            omega,
            cycles: 1,
            warmup: 0,
        }],
    );
    let nc = one.stages[0].steps_per_cycle;
    let cycles_total = steps / nc;
    if cycles_total == 0 {
        return Err(AnalyzeError::Bad(format!(
            "{steps} steps: less than one cycle of {nc} steps"
        )));
    }
    if stride == 0 || !nc.is_multiple_of(stride) {
        return Err(AnalyzeError::Bad(format!(
            "sampling every {stride} steps does not divide a cycle of {nc} steps"
        )));
    }
    let schedule = Schedule::new(
        dt,
        &[StageSpec {
            waveform,
            gamma0,
            omega,
            cycles: cycles_total,
            warmup: 0,
        }],
    );
    let clock = &schedule.stages[0];
    let omega_mismatch = ((clock.omega - omega) / omega).abs();
    let mut acc = CycleAccumulator::with_stride(0, clock, dt, stride);
    let mut cycles = Vec::new();
    for r in rows.iter().take_while(|r| r.step < cycles_total * nc) {
        if let Some(fr) = frames {
            if let Some(frame) = fr.iter().find(|fr| fr.timestep == r.step) {
                if let Some(z) = frame_z(frame) {
                    acc.sample_z(z);
                }
            }
        }
        let z_all = 2.0 * r.contacts / natoms as f64;
        if let Some(c) = acc.push(r.gamma, r.gamma_dot, r.s, r.p, z_all) {
            cycles.push(c);
        }
    }
    if cycles.len() as u64 != cycles_total {
        return Err(AnalyzeError::Bad(format!(
            "trace holds {} complete cycles, the run has {cycles_total} (truncated file?)",
            cycles.len()
        )));
    }
    let stage = stage_result(0, clock, &cycles);
    Ok(LammpsAnalysis {
        schedule,
        cycles,
        stage,
        natoms,
        stride,
        omega_mismatch,
    })
}

/// Z without rattlers of one dump frame (positions and diameters), by brute force over
/// pairs with the minimum image under the frame's tilt.
pub fn frame_z(frame: &DumpFrame) -> Option<f64> {
    let pos = frame.positions()?;
    let dc = frame.column("diameter")?;
    let diam: Vec<f64> = frame.rows.iter().map(|r| r[dc]).collect();
    let space = LeBox {
        l: frame.hi[0] - frame.lo[0],
        offset: frame.xy,
    };
    let n = pos.len();
    let mut contacts = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let (d, _) = space.min_image(pos[i], pos[j]);
            let dij = 0.5 * (diam[i] + diam[j]);
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < dij * dij {
                contacts.push((i, j));
            }
        }
    }
    Some(rattlers_and_z(n, &contacts).1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lammps::trace::LammpsRow;
    use std::collections::HashMap;

    /// A synthetic trace S = G′(γ − ⟨γ⟩) + (G″/ω) γ̇ sampled every 4 steps: the strided
    /// cycle integral recovers both moduli.
    #[test]
    fn strided_trace_recovers_moduli() {
        let (g1, g2, dt, g0) = (0.04, 0.003, 0.2, 1e-3);
        let omega = std::f64::consts::TAU / (1600.0 * dt); // 1600 steps per cycle: stride 4 divides it
        let sched = Schedule::new(
            dt,
            &[StageSpec {
                waveform: Waveform::Cosine,
                gamma0: g0,
                omega,
                cycles: 2,
                warmup: 0,
            }],
        );
        let st = &sched.stages[0];
        let mut params = HashMap::new();
        for (k, v) in [
            ("gamma0", g0.to_string()),
            ("omega", st.omega.to_string()),
            ("dt", dt.to_string()),
            ("natoms", "100".into()),
            ("steps", sched.total_steps().to_string()),
            ("protocol", "cosine".into()),
        ] {
            params.insert(k.to_string(), v);
        }
        let rows = (0..=sched.total_steps())
            .step_by(4)
            .map(|n| {
                let [g, r, _] = sched.eval(n as f64);
                LammpsRow {
                    step: n,
                    t: n as f64 * dt,
                    gamma: g,
                    gamma_dot: r,
                    xy: 0.0,
                    s: g1 * (g - g0) + g2 / st.omega * r,
                    p: 1.0,
                    ke: 0.0,
                    contacts: 300.0,
                    pxx: 1.0,
                    pyy: 1.0,
                    pzz: 1.0,
                }
            })
            .collect();
        let a = analyze(&LammpsTrace { params, rows }, None).unwrap();
        assert_eq!(a.stride, 4);
        assert_eq!(a.cycles.len(), 2);
        assert!(
            ((a.stage.g_storage - g1) / g1).abs() < 1e-9,
            "{}",
            a.stage.g_storage
        );
        assert!(
            ((a.stage.g_loss - g2) / g2).abs() < 1e-9,
            "{}",
            a.stage.g_loss
        );
        assert!((a.stage.z_all_mean - 6.0).abs() < 1e-12);
    }
}
