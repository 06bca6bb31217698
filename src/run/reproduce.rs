//! `granshear reproduce`: the paper end to end (issue 11) on the sweep runner and the
//! analysis library.
//!
//! A preset is two sweeps per contact law: the appendix's amplitude sequence over φ × N ×
//! seeds (App. A), whose last-stage pressures give φ_J by finite-size scaling of the jammed
//! fraction (Eqs. (f_scale), (F:eq)), and a fresh-packing grid φ × γ0 × seeds, whose G′ is
//! collapsed with that φ_J (Eqs. (G_scale), (G_fit), (G:eq1)). φ_J is never borrowed from the
//! paper: the preparation protocol moves it (issue 11's trial: FIRE packings jam near
//! 0.640–0.646, and the paper's 0.6494 biased a to 0.36), so every preset measures its own.
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use crate::analysis::jamming::{self, JamFit};
use crate::analysis::scaling::{self, ScalingAnalysis, ScalingOptions};
use crate::analysis::AnalysisError;
use crate::io::atomic::write_string_atomic;
use crate::io::table::{read_run_table, RunRow};
use crate::plot::{write_figure, Panel, Series};
use crate::run::sweep::{self, Manifest, OnEvent, SweepError};

/// Shear speed of one idle core [atom-steps/s] behind the quick preset's budget (an earlier
/// measurement, N = 1000, quoted in the report beside the measured times).
pub const IDLE_SPEED: f64 = 7e6;

/// The appendix's threshold on P after the amplitude sequence [k d0^(Δ−2)] (App. A).
pub const P_TH: f64 = 1e-6;

/// The appendix's amplitude sequence (App. A): γ0 = 1, 0.1, 1e-3, 1e-4, one cycle each.
pub const SEQUENCE: [f64; 4] = [1.0, 0.1, 1e-3, 1e-4];

#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    #[error("unknown preset {0:?}: allowed tiny, quick, paper")]
    Preset(String),
    #[error("--seeds {0}: allowed an integer >= 2 (the bootstrap and the jammed fraction need two samples per cell)")]
    Seeds(u64),
    #[error("--p-th {0}: allowed a finite number > 0 [k d0^(Delta-2)]")]
    PTh(f64),
    #[error("--fss-n {0}: allowed at least two grain numbers >= 4")]
    FssN(String),
    #[error("--only {0}: allowed the preset's sweeps: {1}")]
    Only(String, String),
    #[error("--trial with preset {0}: allowed with tiny and quick (the paper preset runs the paper's N and omega)")]
    Trial(String),
    #[error("--grid-seeds {0}: allowed an integer >= 1")]
    GridSeeds(u64),
    #[error("--laws {0}: allowed hooke, hertz (comma-separated)")]
    Law(String),
    #[error(transparent)]
    Sweep(#[from] SweepError),
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    #[error(transparent)]
    Table(#[from] crate::io::table::TableError),
    #[error("final relaxation of {path}: {msg}")]
    Relax { path: String, msg: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

fn io_err(p: &Path) -> impl Fn(std::io::Error) -> ReproduceError + '_ {
    move |source| ReproduceError::Io {
        path: p.display().to_string(),
        source,
    }
}

/// The finite-size-scaling sweep: the amplitude sequence on one packing per seed.
#[derive(Debug, Clone)]
pub struct FssPlan {
    pub n: Vec<u64>,
    pub phi: Vec<f64>,
    pub seeds: u64,
    pub omega: f64,
    /// FIRE tolerances of the start packing (largest net force [k d0^Δ], largest grain
    /// kinetic energy [k d0^(1+Δ)]) where they differ from the preset's packings
    /// ([`FSS_START`]); `None` keeps them.
    pub start: Option<(f64, f64)>,
}

/// FIRE tolerances of the FSS start packings of the FIRE presets: |F| ≤ 1e-4, grain KE ≤
/// 1e-8. The appendix's sequence opens with a γ0 = 1 cycle that rearranges the packing
/// completely (at ωτ = 1e-2 grains move at γ̇L ≈ 0.1 d0/τ, KE ≈ 1e-2), so the start only
/// has to be rid of the random placement's overlaps (up to ≈ 0.5 d0); relaxing it further
/// is wasted. Measured on a start at N = 2000, φ = 0.642: 1731 (Hertz) and 6195 (Hooke) FIRE
/// steps, against 91929 and 32375 to the packings' |F| ≤ 1e-12, KE ≤ 1e-14, where the KE
/// criterion was the one that bound.
pub const FSS_START: (f64, f64) = (1e-4, 1e-8);

/// Preparation table of damped MD: the paper's dashpot at every contact with the weak
/// global drag ζ = 0.01/τ that stops free grains (preparation only), until every grain's
/// KE ≤ `ke` k d0^(1+Δ). The damped presets' packings use 1e-14 (the paper's); the
/// damped-MD FSS starts of the FIRE presets use the KE bound of [`FSS_START`].
fn damped_prep(ke: f64) -> String {
    format!("method = \"damped\"\nke_threshold = {ke:e}\ndrag = 0.01\nmax_steps = 2000000\n")
}

/// FIRE tolerances of the packings (largest net force, largest grain KE): the grid's, the
/// side sweeps', the trial's.
const PACKING_TOL: (f64, f64) = (1e-12, 1e-14);

/// The report's line on [`FSS_START`].
pub const FSS_START_DIFFERENCE: &str = "FSS start packings FIRE-relaxed to |F| <= 1e-4 k d0^Delta, grain KE <= 1e-8 k d0^(1+Delta) only (the collapse grid's: 1e-12, 1e-14): the sequence's gamma0 = 1 cycle rearranges them completely";

/// The collapse grid: one fresh packing per (φ, γ0, seed), `cycles` cycles each.
#[derive(Debug, Clone)]
pub struct GridPlan {
    pub n: u64,
    pub phi: Vec<f64>,
    pub gamma0: Vec<f64>,
    pub seeds: u64,
    pub omega: f64,
    pub cycles: u64,
}

/// The side sweeps of Δ = 1 behind the figures that are not the collapse (Figs. conf,
/// st_ga, hist) and the checks beyond the paper (G′ against ω, N and cycle). Their runs
/// use the grid's N, ω and preparation unless the scan varies them.
#[derive(Debug, Clone)]
pub struct ExtraPlan {
    /// φ of the ω, N and cycle scans; one of the grid's φ, whose cells are the baseline.
    pub phi: f64,
    pub gamma0: Vec<f64>,
    /// ω of the ω scan besides the grid's [1/τ].
    pub omegas: Vec<f64>,
    /// N of the size scan besides the grid's.
    pub sizes: Vec<u64>,
    pub seeds: u64,
    /// Cycles of the first-against-later-cycle runs (>= 2).
    pub cycles: u64,
    /// (φ, γ0) of Fig. conf (the paper: φ = 0.660; its strains 1.2e-4 … 7.5e-4 need γ0 ≥ 3.75e-4).
    pub conf: (f64, f64),
    /// Strains of Fig. conf's three snapshots.
    pub conf_strains: [f64; 3],
    /// Steps between dump frames of the conf run.
    pub snapshot_every: u64,
    /// (φ, γ0) of Fig. hist (the paper: φ = 0.670, γ0 = 1e-2), sampled every step.
    pub hist: (f64, f64),
    pub hist_cycles: u64,
    /// Avalanches per C of the mean-field model (Appendix B).
    pub mf_avalanches: usize,
    /// Seeds of the grid's smallest-γ0 cells whose packings get the Hessian G_lr.
    pub hessian_seeds: u64,
}

/// The N × ω trial of the small-amplitude exponent a (issue 11: when a misses 1/2 by more
/// than 0.05): G′ at the grid's smallest γ0 over the grid's φ, for each N and ω, every run
/// from a fresh packing; a from `ln G′ = ln A + a ln(φ − φ_J)` with the FSS φ_J.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPlan {
    pub n: Vec<u64>,
    pub omegas: Vec<f64>,
    pub seeds: u64,
}

/// A preset: what is run, for which laws, prepared how.
#[derive(Debug, Clone)]
pub struct Preset {
    pub name: &'static str,
    pub deltas: Vec<f64>,
    /// `fire` or `damped` (the paper's damped MD).
    pub preparation: &'static str,
    /// Also run the FSS from damped-MD starts (sweeps `fssd_<law>`) when `preparation`
    /// is `fire`: φ_J of both preparations side by side, as issue 11 asks.
    pub fss_damped: bool,
    pub dt: f64,
    /// Threshold on P after the sequence [k d0^(Δ−2)]; App. A's P_TH unless overridden.
    pub p_th: f64,
    pub fss: FssPlan,
    pub grid: GridPlan,
    pub extra: ExtraPlan,
    /// Seeds per grid cell for Δ = 3/2 when it differs from the grid's (a documented reduction).
    pub grid_seeds_hertz: Option<u64>,
    /// The N × ω trial, run only when asked for (`with_trial`).
    pub trial: Option<TrialPlan>,
    /// How this preset differs from the paper, one line each (the report's top).
    pub differences: Vec<String>,
}

fn log_grid(from: f64, to: f64, points: usize) -> Vec<f64> {
    let (a, b) = (from.log10(), to.log10());
    (0..points)
        .map(|i| {
            let e = a + (b - a) * i as f64 / (points - 1) as f64;
            // Round to three significant digits so the run folders carry readable values.
            let v = 10f64.powf(e);
            // Via the decimal text, so that 1e-4 stays 1e-4 (not 9.999999999999999e-5).
            format!("{v:.2e}").parse().expect("a number")
        })
        .collect()
}

impl Preset {
    pub fn by_name(name: &str) -> Result<Self, ReproduceError> {
        match name {
            "tiny" => Ok(Self::tiny()),
            "quick" => Ok(Self::quick()),
            "paper" => Ok(Self::paper()),
            other => Err(ReproduceError::Preset(other.to_string())),
        }
    }

    /// ≤ 2 minutes: the test suite's end-to-end check. Linear spring only, N = 64/128,
    /// ωτ = 1e-2; its numbers are a smoke test, not a measurement of the paper's.
    pub fn tiny() -> Self {
        Self {
            name: "tiny",
            deltas: vec![1.0],
            preparation: "fire",
            fss_damped: true,
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![64, 256],
                phi: vec![0.63, 0.635, 0.6375, 0.64, 0.6425, 0.645, 0.65, 0.655],
                seeds: 6,
                omega: 1e-2,
                start: Some(FSS_START),
            },
            grid: GridPlan {
                n: 256,
                phi: vec![0.66, 0.68, 0.70],
                gamma0: vec![1e-3, 1e-2, 3e-2, 1e-1],
                seeds: 2,
                omega: 1e-3,
                cycles: 1,
            },
            grid_seeds_hertz: None,
            trial: None,
            extra: ExtraPlan {
                phi: 0.68,
                gamma0: vec![1e-2],
                omegas: vec![1e-2],
                sizes: vec![128],
                seeds: 2,
                cycles: 2,
                conf: (0.68, 1e-3),
                conf_strains: [1.2e-4, 4.8e-4, 7.5e-4],
                snapshot_every: 1000,
                hist: (0.68, 1e-2),
                hist_cycles: 1,
                mf_avalanches: 3000,
                hessian_seeds: 1,
            },
            differences: vec![
                "Delta = 1 only (the paper: Delta = 1 and 3/2)".into(),
                "N = 64, 256 for the finite-size scaling, 6 seeds per (N, phi) (paper: 1000, 4000, 16000); N = 256 for the collapse grid (paper: 16000)".into(),
                "omega tau = 1e-2 for the appendix's sequence, 1e-3 for the grid (paper: 1e-4)".into(),
                "FIRE packings (paper: damped MD)".into(),
                FSS_START_DIFFERENCE.into(),
                RELAX_DIFFERENCE.into(),
                "phi grid 0.66 ... 0.70, gamma0 1e-3 ... 1e-1, 2 seeds per cell (paper: phi 0.650 ... 0.670, gamma0 1e-5 ... 1)".into(),
            ],
        }
    }

    /// ≤ 30 minutes on 2 cores (≈ 2e10 atom-steps budgeted for both laws, the grid and
    /// the FSS seeds at 7e6 atom-steps/s per core).
    pub fn quick() -> Self {
        Self {
            name: "quick",
            deltas: vec![1.0, 1.5],
            preparation: "fire",
            fss_damped: true,
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![256, 1000, 2000],
                // Dense about the phi_J of 0.6448 (FIRE starts) to 0.648 (damped-MD starts,
                // Hertz) that this grid's first version measured (its top, 0.648, left the
                // damped Hertz fit without a jammed side); the reduced quick run before it had
                // changed from all unjammed (0.6425) to all jammed (0.645) at N = 1000, 2000.
                phi: vec![0.638, 0.641, 0.643, 0.644, 0.645, 0.646, 0.648, 0.652],
                seeds: 6,
                omega: 1e-2,
                start: Some(FSS_START),
            },
            grid: GridPlan {
                n: 1000,
                phi: vec![0.647, 0.652, 0.66, 0.67, 0.69],
                gamma0: log_grid(1e-4, 1e-1, 7),
                seeds: 3,
                omega: 1e-3,
                cycles: 1,
            },
            grid_seeds_hertz: None,
            trial: None,
            extra: ExtraPlan {
                phi: 0.66,
                gamma0: vec![1e-3, 1e-2, 1e-1],
                omegas: vec![3e-3, 1e-2],
                sizes: vec![256, 2000],
                seeds: 2,
                cycles: 2,
                conf: (0.66, 1e-3),
                conf_strains: [1.2e-4, 4.8e-4, 7.5e-4],
                snapshot_every: 100,
                hist: (0.67, 1e-2),
                hist_cycles: 1,
                mf_avalanches: 100_000,
                hessian_seeds: 3,
            },
            differences: vec![
                "N = 256, 1000, 2000 for the finite-size scaling, 6 seeds per (N, phi) cell (paper: 1000, 4000, 16000); N = 1000 for the collapse grid (paper: 16000)".into(),
                "omega tau = 1e-2 for the appendix's amplitude sequence, 1e-3 for the collapse grid (paper: 1e-4 for both; the paper says G depends little on omega for gamma0 <= 1e-2)".into(),
                "FIRE packings (paper: damped MD)".into(),
                FSS_START_DIFFERENCE.into(),
                RELAX_DIFFERENCE.into(),
                "phi grid 0.647 ... 0.69 (chosen above the phi_J near 0.641 that FIRE packings gave in the tiny preset), gamma0 1e-4 ... 1e-1 (7 log points), 3 seeds per cell (paper: phi 0.650 ... 0.670, gamma0 1e-5 ... 1)".into(),
            ],
        }
    }

    /// The paper's set-up (Sec. II, App. A).
    pub fn paper() -> Self {
        Self {
            name: "paper",
            deltas: vec![1.0, 1.5],
            preparation: "damped",
            fss_damped: false,
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![1000, 4000, 16000],
                phi: vec![0.645, 0.6475, 0.649, 0.65, 0.6525, 0.655],
                seeds: 8,
                omega: 1e-4,
                start: None,
            },
            grid: GridPlan {
                n: 16000,
                phi: vec![0.650, 0.652, 0.655, 0.660, 0.670],
                gamma0: log_grid(1e-5, 1.0, 11),
                seeds: 4,
                omega: 1e-4,
                cycles: 1,
            },
            grid_seeds_hertz: None,
            trial: None,
            extra: ExtraPlan {
                phi: 0.66,
                gamma0: vec![1e-3, 1e-2, 1e-1],
                omegas: vec![1e-3, 1e-2],
                sizes: vec![1000, 4000],
                seeds: 4,
                cycles: 2,
                conf: (0.66, 1e-3),
                conf_strains: [1.2e-4, 4.8e-4, 7.5e-4],
                snapshot_every: 1000,
                hist: (0.67, 1e-2),
                hist_cycles: 2,
                mf_avalanches: 300_000,
                hessian_seeds: 4,
            },
            differences: vec![
                RELAX_DIFFERENCE.into(),
                "otherwise none intended: N = 16000, FSS at N = 1000, 4000, 16000, omega tau = 1e-4, damped MD; the number of seeds (8 per FSS cell, 4 per grid cell) is this preset's choice".into(),
            ],
        }
    }

    /// Override the seeds of both sweeps (a documented reduction of a preset).
    pub fn with_seeds(mut self, seeds: u64) -> Result<Self, ReproduceError> {
        if seeds < 2 {
            return Err(ReproduceError::Seeds(seeds));
        }
        if seeds != self.fss.seeds || seeds != self.grid.seeds {
            self.differences.push(format!(
                "--seeds {seeds}: {seeds} seeds per cell in both sweeps (the preset's own: {} FSS, {} grid)",
                self.fss.seeds, self.grid.seeds
            ));
        }
        self.fss.seeds = seeds;
        self.grid.seeds = seeds;
        Ok(self)
    }

    /// Add the N × ω trial of a ([`TrialPlan`]): quick's is N = 1000, 2000, 4000 ×
    /// ωτ = 1e-3, 1e-4 (the issue's), tiny's a miniature for the test suite; the paper
    /// preset has none (its own N and ω are the paper's).
    pub fn with_trial(mut self) -> Result<Self, ReproduceError> {
        let plan = match self.name {
            "tiny" => TrialPlan {
                n: vec![128, 256],
                omegas: vec![1e-2],
                seeds: 2,
            },
            "quick" => TrialPlan {
                n: vec![1000, 2000, 4000],
                omegas: vec![1e-3, 1e-4],
                seeds: 3,
            },
            other => return Err(ReproduceError::Trial(other.to_string())),
        };
        self.differences.push(format!(
            "--trial: the N x omega trial of a added (N = {:?} x omega tau = {:?}, {} seeds per phi, gamma0 = {:e}, fresh packings)",
            plan.n, plan.omegas, plan.seeds, self.grid.gamma0[0]
        ));
        self.trial = Some(plan);
        Ok(self)
    }

    /// The trial's sweep text, if the preset has a trial.
    pub fn trial_sweep(&self) -> Option<String> {
        let t = self.trial.as_ref()?;
        let g = &self.grid;
        let mut s = format!("name = \"{}_trial_hooke\"\n\n", self.name);
        s += &self.scene_table(1.0, t.n[0], g.phi[0]);
        let _ = writeln!(
            s,
            "[[scene.stage]]\nprotocol = \"cosine\"\ngamma0 = {:e}\nomega = {:e}\ncycles = 1\n",
            g.gamma0[0], t.omegas[0]
        );
        let ns: Vec<String> = t.n.iter().map(u64::to_string).collect();
        let _ = write!(
            s,
            "[axes]\nn = [{}]\nomega = {}\nphi = {}\nseeds = {{ from = 1, count = {} }}\n",
            ns.join(", "),
            Self::list(&t.omegas),
            Self::list(&g.phi),
            t.seeds
        );
        Some(s)
    }

    /// Only `k` seeds per cell of the collapse grid (a documented reduction, k >= 1).
    pub fn with_grid_seeds(mut self, k: u64) -> Result<Self, ReproduceError> {
        if k < 1 {
            return Err(ReproduceError::GridSeeds(k));
        }
        if k != self.grid.seeds {
            self.differences.push(format!(
                "--grid-seeds {k}: {k} seed(s) per (phi, gamma0) cell of the collapse grid and of the side scans (the preset's own: {})",
                self.grid.seeds
            ));
        }
        self.grid.seeds = k;
        // The side scans compare with grid cells: no more seeds than they have.
        self.extra.seeds = self.extra.seeds.min(k);
        self.extra.hessian_seeds = self.extra.hessian_seeds.min(k);
        Ok(self)
    }

    /// Only these N in the finite-size scaling (a documented reduction; at least two).
    pub fn with_fss_n(mut self, ns: &[u64]) -> Result<Self, ReproduceError> {
        if ns.len() < 2 || ns.iter().any(|&n| n < 4) {
            return Err(ReproduceError::FssN(format!("{ns:?}")));
        }
        if ns != self.fss.n.as_slice() {
            self.differences.push(format!(
                "--fss-n {}: the finite-size scaling over N = {ns:?} only (the preset's own: {:?})",
                ns.iter().map(u64::to_string).collect::<Vec<_>>().join(","),
                self.fss.n
            ));
        }
        self.fss.n = ns.to_vec();
        Ok(self)
    }

    /// Only `k` seeds per grid cell for Δ = 3/2 (a documented reduction, k >= 1).
    pub fn with_hertz_grid_seeds(mut self, k: u64) -> Result<Self, ReproduceError> {
        if k < 1 {
            return Err(ReproduceError::GridSeeds(k));
        }
        if k != self.grid.seeds {
            self.differences.push(format!(
                "--hertz-grid-seeds {k}: {k} seed(s) per (phi, gamma0) cell of the Delta = 3/2 collapse grid (Delta = 1: {})",
                self.grid.seeds
            ));
            self.grid_seeds_hertz = Some(k);
        }
        Ok(self)
    }

    /// Only the laws named (`hooke`, `hertz`): a documented reduction.
    pub fn with_laws(mut self, names: &[String]) -> Result<Self, ReproduceError> {
        let mut d = Vec::new();
        for n in names {
            match n.as_str() {
                "hooke" => d.push(1.0),
                "hertz" => d.push(1.5),
                other => return Err(ReproduceError::Law(other.to_string())),
            }
        }
        if d != self.deltas {
            self.differences.push(format!(
                "--laws {}: only these contact laws were run (the preset's own: Delta = {:?})",
                names.join(","),
                self.deltas
            ));
        }
        self.deltas = d;
        Ok(self)
    }

    /// Another jammed threshold (a documented deviation from App. A's 1e-6).
    pub fn with_p_th(mut self, p_th: f64) -> Result<Self, ReproduceError> {
        if !(p_th.is_finite() && p_th > 0.0) {
            return Err(ReproduceError::PTh(p_th));
        }
        if p_th != self.p_th {
            self.differences.push(format!(
                "--p-th {p_th:e}: jammed if P > {p_th:e} k d0^(Delta-2) after the sequence (App. A: {:e})",
                self.p_th
            ));
        }
        self.p_th = p_th;
        Ok(self)
    }

    fn scene_table(&self, delta: f64, n: u64, phi: f64) -> String {
        self.scene_table_with(delta, n, phi, "sample_every = 100\n")
    }

    fn scene_table_with(&self, delta: f64, n: u64, phi: f64, output: &str) -> String {
        self.scene_table_prep(delta, n, phi, output, None)
    }

    fn scene_table_prep(
        &self,
        delta: f64,
        n: u64,
        phi: f64,
        output: &str,
        start: Option<(f64, f64)>,
    ) -> String {
        let prep = if self.preparation == "damped" {
            damped_prep(PACKING_TOL.1)
        } else {
            let (f, k) = start.unwrap_or(PACKING_TOL);
            // Soft-contact FIRE steps (Hertz near jamming); Hooke's bits are unchanged.
            format!("method = \"fire\"\nke_threshold = {k:e}\nforce_tolerance = {f:e}\nfire_soft_contacts = true\n")
        };
        self.scene_table_raw(delta, n, phi, output, &prep)
    }

    fn scene_table_raw(&self, delta: f64, n: u64, phi: f64, output: &str, prep: &str) -> String {
        format!(
            "[scene]\nname = \"{}\"\nn = {n}\nphi = {phi}\ndelta = {delta}\nk = 1.0\neta = 1.0\ndt = {}\nseed = 1\n\n[scene.preparation]\n{prep}\n[scene.output]\n{output}\n",
            self.name, self.dt
        )
    }

    fn list(v: &[f64]) -> String {
        let s: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        format!("[{}]", s.join(", "))
    }

    /// Whether the preset has the `fssd_<law>` sweeps (a FIRE preset that asks for them).
    pub fn runs_fss_damped(&self) -> bool {
        self.fss_damped && self.preparation == "fire"
    }

    /// The FSS sweep file of law Δ (the appendix's sequence, `sequence = true`).
    pub fn fss_sweep(&self, delta: f64) -> String {
        self.fss_sweep_from(delta, false)
    }

    /// The FSS sweep of law Δ from damped-MD starts ([`damped_prep`] to the KE bound of
    /// [`FSS_START`]), label `fssd_<law>`.
    pub fn fss_damped_sweep(&self, delta: f64) -> String {
        self.fss_sweep_from(delta, true)
    }

    fn fss_sweep_from(&self, delta: f64, damped: bool) -> String {
        let f = &self.fss;
        let mut t = format!(
            "name = \"{}_{}_{}\"\nsequence = true\n\n",
            self.name,
            if damped { "fssd" } else { "fss" },
            law(delta)
        );
        let output = "sample_every = 100\n";
        t += &if damped {
            self.scene_table_raw(delta, f.n[0], f.phi[0], output, &damped_prep(FSS_START.1))
        } else {
            self.scene_table_prep(delta, f.n[0], f.phi[0], output, f.start)
        };
        for g in SEQUENCE {
            let _ = writeln!(
                t,
                "[[scene.stage]]\nprotocol = \"cosine\"\ngamma0 = {g:e}\nomega = {:e}\n",
                f.omega
            );
        }
        let ns: Vec<String> = f.n.iter().map(u64::to_string).collect();
        let _ = write!(
            t,
            "[axes]\nphi = {}\nn = [{}]\nseeds = {{ from = 1, count = {} }}\n",
            Self::list(&f.phi),
            ns.join(", "),
            f.seeds
        );
        t
    }

    /// The collapse-grid sweep file of law Δ (fresh packings).
    pub fn grid_sweep(&self, delta: f64) -> String {
        let g = &self.grid;
        let mut t = format!("name = \"{}_grid_{}\"\n\n", self.name, law(delta));
        t += &self.scene_table(delta, g.n, g.phi[0]);
        let _ = writeln!(
            t,
            "[[scene.stage]]\nprotocol = \"cosine\"\ngamma0 = {:e}\nomega = {:e}\ncycles = {}\n",
            g.gamma0[0], g.omega, g.cycles
        );
        let _ = write!(
            t,
            "[axes]\nphi = {}\ngamma0 = {}\nseeds = {{ from = 1, count = {} }}\n",
            Self::list(&g.phi),
            Self::list(&g.gamma0),
            match self.grid_seeds_hertz {
                Some(k) if delta != 1.0 => k,
                _ => g.seeds,
            }
        );
        t
    }

    /// The side sweeps of Δ = 1 (folder label, sweep text): conf, hist, cycles, omega, size.
    pub fn extra_sweeps(&self) -> Vec<(String, String)> {
        let (e, g) = (&self.extra, &self.grid);
        let d = 1.0;
        let stage = |g0: f64, om: f64, cyc: u64| {
            format!("[[scene.stage]]\nprotocol = \"cosine\"\ngamma0 = {g0:e}\nomega = {om:e}\ncycles = {cyc}\n\n")
        };
        let seeds = |k: u64| format!("seeds = {{ from = 1, count = {k} }}\n");
        let mut out = Vec::new();
        let mut t = format!("name = \"{}_conf_hooke\"\n\n", self.name);
        t += &self.scene_table_with(
            d,
            g.n,
            e.conf.0,
            &format!(
                "sample_every = 100\nsnapshot_every = {}\n",
                e.snapshot_every
            ),
        );
        t += &stage(e.conf.1, g.omega, 1);
        t += &format!("[axes]\n{}", seeds(1));
        out.push(("conf_hooke".to_string(), t));
        let mut t = format!("name = \"{}_hist_hooke\"\n\n", self.name);
        t += &self.scene_table_with(d, g.n, e.hist.0, "sample_every = 1\nplots = false\n");
        t += &stage(e.hist.1, g.omega, e.hist_cycles);
        t += &format!("[axes]\n{}", seeds(1));
        out.push(("hist_hooke".to_string(), t));
        let mut t = format!("name = \"{}_cycles_hooke\"\n\n", self.name);
        t += &self.scene_table(d, g.n, e.phi);
        t += &stage(e.gamma0[0], g.omega, e.cycles);
        t += &format!(
            "[axes]\ngamma0 = {}\n{}",
            Self::list(&e.gamma0),
            seeds(e.seeds)
        );
        out.push(("cycles_hooke".to_string(), t));
        let mut t = format!("name = \"{}_omega_hooke\"\n\n", self.name);
        t += &self.scene_table(d, g.n, e.phi);
        t += &stage(e.gamma0[0], e.omegas[0], 1);
        t += &format!(
            "[axes]\ngamma0 = {}\nomega = {}\n{}",
            Self::list(&e.gamma0),
            Self::list(&e.omegas),
            seeds(e.seeds)
        );
        out.push(("omega_hooke".to_string(), t));
        let mut t = format!("name = \"{}_size_hooke\"\n\n", self.name);
        t += &self.scene_table(d, e.sizes[0], e.phi);
        t += &stage(e.gamma0[0], g.omega, 1);
        let ns: Vec<String> = e.sizes.iter().map(u64::to_string).collect();
        t += &format!(
            "[axes]\ngamma0 = {}\nn = [{}]\n{}",
            Self::list(&e.gamma0),
            ns.join(", "),
            seeds(e.seeds)
        );
        out.push(("size_hooke".to_string(), t));
        out
    }

    /// Every sweep of the preset: (folder name, manifest), FSS before grid, law by law.
    pub fn manifests(&self) -> Result<Vec<(String, Manifest)>, ReproduceError> {
        let mut out = Vec::new();
        for &d in &self.deltas {
            for (kind, text) in [("fss", self.fss_sweep(d)), ("grid", self.grid_sweep(d))] {
                let label = format!("{kind}_{}", law(d));
                let origin = PathBuf::from(format!("<preset {}>/{label}.toml", self.name));
                out.push((label, sweep::parse_sweep(&text, &origin)?));
            }
            // Δ = 1's side sweeps right after its grid: a preset stopped during the other
            // law still has every figure of Δ = 1.
            if d == 1.0 {
                let trial = self.trial_sweep().map(|t| ("trial_hooke".to_string(), t));
                for (label, text) in self.extra_sweeps().into_iter().chain(trial) {
                    let origin = PathBuf::from(format!("<preset {}>/{label}.toml", self.name));
                    out.push((label, sweep::parse_sweep(&text, &origin)?));
                }
            }
        }
        // Last: a stopped preset still has every result of the preset's own preparation.
        if self.runs_fss_damped() {
            for &d in &self.deltas {
                let label = format!("fssd_{}", law(d));
                let origin = PathBuf::from(format!("<preset {}>/{label}.toml", self.name));
                out.push((
                    label,
                    sweep::parse_sweep(&self.fss_damped_sweep(d), &origin)?,
                ));
            }
        }
        Ok(out)
    }

    /// Grains × shear steps over every run (preparation not included).
    pub fn atom_steps(&self) -> Result<u64, ReproduceError> {
        Ok(self
            .manifests()?
            .iter()
            .flat_map(|(_, m)| m.runs.iter())
            .map(|r| r.atom_steps)
            .sum())
    }
}

pub fn law(delta: f64) -> &'static str {
    if delta == 1.0 {
        "hooke"
    } else {
        "hertz"
    }
}

/// The paper's quoted numbers: (quantity, law, value, error). Errors as the paper prints
/// them; c = 1/2 is read off Fig. G_scale without an error bar (0 here).
pub fn paper_values() -> Vec<(&'static str, f64, f64, f64)> {
    vec![
        ("phi_J", 1.0, 0.6494, 0.0001),
        ("alpha", 1.0, 0.66, 0.07),
        ("phi_J (damped-MD starts)", 1.0, 0.6494, 0.0001),
        ("alpha (damped-MD starts)", 1.0, 0.66, 0.07),
        ("a", 1.0, 0.50, 0.02),
        ("b", 1.0, 0.98, 0.02),
        ("B0", 1.0, 0.39, 0.03),
        ("B1", 1.0, 1.1, 0.06),
        ("B2", 1.0, -0.08, 0.04),
        ("B3", 1.0, -0.008, 0.008),
        ("c", 1.0, 0.5, 0.0),
        ("a + bc", 1.0, 0.99, 0.02),
        ("phi_J", 1.5, 0.6486, 0.0001),
        ("alpha", 1.5, 0.42, 0.12),
        ("phi_J (damped-MD starts)", 1.5, 0.6486, 0.0001),
        ("alpha (damped-MD starts)", 1.5, 0.42, 0.12),
        ("a", 1.5, 0.99, 0.02),
        ("b", 1.5, 0.98, 0.01),
        ("B0", 1.5, 0.76, 0.16),
        ("B1", 1.5, 1.1, 0.18),
        ("B2", 1.5, -0.089, 0.073),
        ("B3", 1.5, -0.020, 0.016),
        ("c", 1.5, 0.5, 0.0),
        ("A (rho(s))", 1.0, 2.0e-5, 0.0),
        ("s_c (rho(s))", 1.0, 1.4e-6, 0.0),
    ]
}

/// What one law's analysis gave.
pub struct LawResult {
    pub delta: f64,
    pub fss_rows: Vec<RunRow>,
    pub grid_rows: Vec<RunRow>,
    pub jam: Result<JamFit, String>,
    pub scaling: Option<Result<ScalingAnalysis, String>>,
    /// Sweeps of this law without a collected table (not run, or not finished).
    pub missing: Vec<String>,
    /// The jamming fit on App. A's literal P (the mean over the sheared last stage), beside
    /// the fit on the relaxed P that decides "jammed" here.
    pub jam_sheared: Result<JamFit, String>,
    /// FSS runs whose final relaxation ran out of steps (their P is the last one reached).
    pub relax_unconverged: usize,
    /// The same fit on the FSS from damped-MD starts (`fssd_<law>`), where the preset runs
    /// it, with its count of unconverged final relaxations.
    pub jam_damped: Option<Result<(JamFit, usize), String>>,
    /// The side sweeps (Δ = 1 only).
    pub extras: Option<Extras>,
}

impl LawResult {
    /// φ_J measured from this law's own packings, if φ_J itself is a measurement (an
    /// undetermined α with a well-located step still locates φ_J; the report marks α).
    pub fn phi_j(&self) -> Option<(f64, f64)> {
        match &self.jam {
            Ok(j) if !j.failure.as_ref().is_some_and(|f| names_phi_j(f)) => j.fit.get("phi_j"),
            _ => None,
        }
    }

    /// The FSS fit from damped-MD starts, where it ran and did not fail outright.
    fn damped_fit(&self) -> Option<&JamFit> {
        self.jam_damped.as_ref()?.as_ref().ok().map(|(j, _)| j)
    }

    /// Our value ± error of a quantity named as in [`paper_values`].
    pub fn ours(&self, q: &str) -> Option<(f64, f64)> {
        match q {
            "phi_J" => self.phi_j(),
            "alpha" => self.jam.as_ref().ok()?.fit.get("alpha"),
            "phi_J (damped-MD starts)" => self.damped_fit()?.fit.get("phi_j"),
            "alpha (damped-MD starts)" => self.damped_fit()?.fit.get("alpha"),
            "A (rho(s))" | "s_c (rho(s))" => {
                let h = self.extras.as_ref()?.hist.as_ref().ok()?;
                let f = h.corrected.fixed_tau.as_ref().ok()?;
                if f.failure.is_some() {
                    return None;
                }
                f.fit.get(if q.starts_with('A') { "A" } else { "s_c" })
            }
            _ => {
                let s = self.scaling.as_ref()?.as_ref().ok()?;
                match q {
                    "c" => s.c.as_ref().ok().map(|c| c.c()),
                    "a + bc" => s.a_plus_bc(),
                    _ => s.fixed.get(q),
                }
            }
        }
    }

    /// Why our value of `q` is no measurement (its fit failed or is degenerate), if so.
    pub fn failed(&self, q: &str) -> Option<String> {
        match q {
            "phi_J" => match &self.jam {
                Ok(j) => j.failure.clone().filter(|f| names_phi_j(f)),
                Err(e) => Some(e.clone()),
            },
            "phi_J (damped-MD starts)" | "alpha (damped-MD starts)" => {
                match self.jam_damped.as_ref()? {
                    Ok((j, _)) => j.failure.clone().filter(|f| {
                        if q.starts_with("phi") {
                            names_phi_j(f)
                        } else {
                            f.contains("alpha")
                        }
                    }),
                    Err(e) => Some(e.clone()),
                }
            }
            "alpha" => match &self.jam {
                Ok(j) => j.failure.clone().filter(|f| f.contains("alpha")),
                Err(e) => Some(e.clone()),
            },
            _ => match self.scaling.as_ref()? {
                Ok(s) => {
                    let f = s.failures();
                    let mine: Vec<String> = f
                        .into_iter()
                        .filter(|w| {
                            let on_c = w.starts_with("power-law c") || w.starts_with("c:");
                            let on_fixed = w.starts_with("collapse with phi_J fixed");
                            match q {
                                "c" => on_c,
                                "a + bc" => on_c || on_fixed,
                                _ => on_fixed,
                            }
                        })
                        .collect();
                    (!mine.is_empty()).then(|| mine.join("; "))
                }
                Err(e) => Some(e.clone()),
            },
        }
    }

    /// Mean and standard error of G′ per (φ, γ0) of the grid (nominal φ).
    pub fn g_cells(&self) -> Vec<(f64, f64, f64, f64, f64)> {
        let mut keys: Vec<(f64, f64)> = self
            .grid_rows
            .iter()
            .map(|r| (r.phi_group(), r.gamma0))
            .collect();
        keys.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        keys.dedup();
        keys.into_iter()
            .filter_map(|(phi, g0)| {
                let rows: Vec<&RunRow> = self
                    .grid_rows
                    .iter()
                    .filter(|r| r.phi_group() == phi && r.gamma0 == g0)
                    .collect();
                let gs: Vec<f64> = rows.iter().filter_map(|r| r.g_storage).collect();
                let ls: Vec<f64> = rows.iter().filter_map(|r| r.g_loss).collect();
                if gs.is_empty() {
                    return None;
                }
                let (m, se) = mean_se(&gs);
                let (l, _) = mean_se(&ls);
                Some((phi, g0, m, se, l))
            })
            .collect()
    }
}

/// Whether a jamming-fit failure concerns φ_J (its error, or its place outside the table).
fn names_phi_j(failure: &str) -> bool {
    failure.to_ascii_lowercase().contains("phi_j")
}

fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

/// Residual force below which a shaken packing counts as relaxed [k d0^Δ]: four decades
/// below the contact forces ≈ P d0² ≈ 1e-6 of a packing at the threshold (an unjammed one
/// reaches zero force exactly once its last overlap opens).
pub const RELAX_FORCE_TOL: f64 = 1e-10;

/// FIRE steps allowed for one final relaxation; a packing still above P_th when they run
/// out is jammed whatever the remaining force (recorded as not converged).
pub const RELAX_MAX_STEPS: u64 = 200_000;

/// The report's line on the final relaxation (every preset uses it).
pub const RELAX_DIFFERENCE: &str = "jammed if P > P_th after a FIRE relaxation (|F| <= 1e-10 k d0^Delta, fixed box) of the configuration that ends the appendix's sequence (App. A: P averaged over the sheared gamma0 = 1e-4 cycle at omega tau = 1e-4); at omega tau = 1e-2 unjammed packings still carry a collisional P of 0.5-1e-6 there, at P_th itself; the fit on the sheared P is shown beside";

/// P of a sequence run's final configuration after a FIRE relaxation at fixed box (the
/// cosine cycle ends at γ = 0): the quasistatic limit of App. A's "P under sufficiently
/// small and slow shear" (the appendix averages P over the γ0 = 1e-4 cycle at ωτ = 1e-4).
/// After the sequence at ωτ = 1e-2, an unjammed packing is still a cooling granular gas
/// whose collisions keep P at 0.5–1e-6 k d0^(Δ−2) for the whole last cycle (measured in
/// the reduced quick run), right at P_th = 1e-6; the relaxation removes that dynamic part,
/// so that P is 0 below jamming (no overlap left) and the static pressure above.
/// Returns (P [k d0^(Δ−2)], FIRE steps, converged).
pub fn relaxed_pressure(data: &Path, delta: f64) -> Result<(f64, u64, bool), ReproduceError> {
    let mut eng = static_engine(data, delta)?;
    let bad = |m: String| ReproduceError::Relax {
        path: data.display().to_string(),
        msg: m,
    };
    let out = crate::prep::fire::fire(
        &mut eng,
        &crate::prep::fire::FireParams::for_dt(0.2).with_soft_contacts(),
        RELAX_FORCE_TOL,
        f64::INFINITY,
        RELAX_MAX_STEPS,
        |_, _| {},
    )
    .map_err(|e| bad(e.to_string()))?;
    let rep = crate::prep::static_report(&mut eng).map_err(|e| bad(e.to_string()))?;
    Ok((rep.pressure, out.steps, out.converged))
}

/// The appendix's last stage (γ0 = 1e-4) of every sequence run: P there decides "jammed".
fn last_stage(rows: Vec<RunRow>) -> Vec<RunRow> {
    let last = SEQUENCE[SEQUENCE.len() - 1];
    rows.into_iter()
        .filter(|r| (r.gamma0 - last).abs() <= 1e-9 * last)
        .collect()
}

/// The last-stage rows of an FSS sweep with P replaced by the relaxed P of each run's final
/// configuration ([`relaxed_pressure`]), cached in `relaxed.csv` of the sweep folder (run id,
/// sheared P, relaxed P, FIRE steps, converged). Returns the rows and how many relaxations
/// ran out of steps.
pub fn relaxed_rows(dir: &Path, delta: f64) -> Result<(Vec<RunRow>, usize), ReproduceError> {
    let cache = dir.join("relaxed.csv");
    let mut known: std::collections::HashMap<String, (f64, u64, bool)> = Default::default();
    if let Ok(t) = fs::read_to_string(&cache) {
        for l in t
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("run_id"))
        {
            let f: Vec<&str> = l.split(',').collect();
            if let (Some(id), Some(p), Some(st), Some(c)) =
                (f.first(), f.get(2), f.get(3), f.get(4))
            {
                if let (Ok(p), Ok(st)) = (p.parse(), st.parse()) {
                    known.insert(id.to_string(), (p, st, *c == "true"));
                }
            }
        }
    }
    let m = sweep::load_manifest(dir)?;
    let mut rows = Vec::new();
    let mut text = format!(
        "# P of each sequence run's final configuration after FIRE at fixed box, |F| <= {RELAX_FORCE_TOL:e} k d0^Delta or {RELAX_MAX_STEPS} steps; units: P in k d0^(Delta-2)\nrun_id,p_sheared,p_relaxed,fire_steps,converged\n"
    );
    let mut todo = Vec::new();
    for r in &m.runs {
        let rd = sweep::run_dir(dir, &r.id);
        let p = rd.join("runs.csv");
        if !p.exists() {
            continue;
        }
        if let Some(row) = last_stage(read_run_table(&p)?).pop() {
            todo.push((r.id.as_str(), rd, row));
        }
    }
    // The relaxations are independent: one per pool thread at a time. Each FIRE sums in
    // fixed chunks, so its result does not depend on where or beside what it runs.
    use rayon::prelude::*;
    let relaxed: Vec<Result<(f64, u64, bool), ReproduceError>> = todo
        .par_iter()
        .map(|(id, rd, _)| match known.get(*id) {
            Some(&v) => Ok(v),
            None => relaxed_pressure(&rd.join("final.data"), delta),
        })
        .collect();
    let mut unconverged = 0;
    for ((id, _, mut row), res) in todo.into_iter().zip(relaxed) {
        let (pr, st, conv) = res?;
        if !conv {
            unconverged += 1;
        }
        let _ = writeln!(
            text,
            "{id},{:e},{pr:e},{st},{conv}",
            row.pressure.unwrap_or(f64::NAN)
        );
        row.pressure = Some(pr);
        rows.push(row);
    }
    write_string_atomic(&cache, &text).map_err(io_err(&cache))?;
    Ok((rows, unconverged))
}

/// Options of [`run`].
pub struct RunPlan<'a> {
    pub out: &'a Path,
    pub workers: usize,
    pub threads: usize,
    pub bootstrap: usize,
    pub on_event: OnEvent<'a>,
    /// Called with each sweep's label before it starts (progress lines).
    pub on_sweep: &'a dyn Fn(&str, usize),
    /// Run only the sweeps with these labels (e.g. `trial_hooke`, to add the trial to a
    /// finished preset); the report still analyses every sweep found under `out`.
    pub only: Option<&'a [String]>,
}

/// Run (or resume) every sweep of the preset into `out/<label>` and analyse them.
pub fn run(preset: &Preset, plan: &RunPlan) -> Result<Vec<LawResult>, ReproduceError> {
    let sweeps = preset.manifests()?;
    if let Some(only) = plan.only {
        if let Some(bad) = only.iter().find(|o| !sweeps.iter().any(|(l, _)| l == *o)) {
            let known: Vec<&str> = sweeps.iter().map(|(l, _)| l.as_str()).collect();
            return Err(ReproduceError::Only(bad.clone(), known.join(", ")));
        }
    }
    for (label, m) in &sweeps {
        if plan.only.is_some_and(|o| !o.contains(label)) {
            continue;
        }
        let dir = plan.out.join(label);
        sweep::init_folder(&dir, m)?;
        (plan.on_sweep)(label, m.runs.len());
        sweep::run_pool(&dir, m, plan.workers, plan.threads, false, plan.on_event)?;
        sweep::collect(&dir)?;
    }
    analyse(preset, plan.out, plan.bootstrap)
}

/// Analyse the collected sweeps of a preset in `out` (no run is started).
pub fn analyse(
    preset: &Preset,
    out: &Path,
    bootstrap: usize,
) -> Result<Vec<LawResult>, ReproduceError> {
    let mut res = Vec::new();
    for &d in &preset.deltas {
        let mut missing = Vec::new();
        let mut table = |kind: &str| -> Result<Vec<RunRow>, ReproduceError> {
            let sd = out.join(format!("{kind}_{}", law(d)));
            let p = sd.join("table.csv");
            if !p.exists() {
                // Not collected: the sweep is unfinished (or every run failed); say which.
                let why = match sweep::status(&sd) {
                    Ok(st) => format!("{:?}", st),
                    Err(e) => e.to_string(),
                };
                missing.push(format!("{kind}_{}: no collected table ({why})", law(d)));
                return Ok(Vec::new());
            }
            Ok(read_run_table(&p)?)
        };
        let sheared_rows = last_stage(table("fss")?);
        let grid_rows = table("grid")?;
        let sd = out.join(format!("fss_{}", law(d)));
        let (fss_rows, relax_unconverged) = if sheared_rows.is_empty() {
            (Vec::new(), 0)
        } else {
            relaxed_rows(&sd, d)?
        };
        let jam = jamming::fit_table(&fss_rows, preset.p_th).map_err(|e| e.to_string());
        let jam_sheared = jamming::fit_table(&sheared_rows, preset.p_th).map_err(|e| e.to_string());
        let jam_damped = preset.runs_fss_damped().then(|| {
            let dd = out.join(format!("fssd_{}", law(d)));
            if !dd.join("table.csv").exists() {
                return Err(format!("fssd_{}: no collected table", law(d)));
            }
            let (rows, unconverged) = relaxed_rows(&dd, d).map_err(|e| e.to_string())?;
            let fit = jamming::fit_table(&rows, preset.p_th).map_err(|e| e.to_string())?;
            Ok((fit, unconverged))
        });
        let extras = (d == 1.0).then(|| analyse_extras(preset, out, &grid_rows));
        let mut lr = LawResult {
            delta: d,
            fss_rows,
            grid_rows,
            jam,
            scaling: None,
            missing,
            jam_sheared,
            relax_unconverged,
            jam_damped,
            extras,
        };
        if let (Some(plan), Some(pj)) = (&preset.trial, lr.phi_j()) {
            let cells = analyse_trial(plan, &out.join("trial_hooke"), pj);
            if let Some(x) = lr.extras.as_mut() {
                match cells {
                    Ok(c) => x.trial = c,
                    Err(e) => x.missing.push(format!("trial_hooke: {e}")),
                }
            }
        }
        if let Some((pj, _)) = lr.phi_j() {
            let opts = ScalingOptions {
                phi_j: pj,
                free_phi_j: true,
                bootstrap,
                ..Default::default()
            };
            lr.scaling = Some(scaling::analyse(&lr.grid_rows, &opts).map_err(|e| e.to_string()));
        }
        res.push(lr);
    }
    Ok(res)
}

/// One (N, ω) cell of the N × ω trial ([`TrialPlan`]).
#[derive(Debug, Clone)]
pub struct TrialCell {
    pub n: u64,
    /// The nominal ω [1/τ].
    pub omega: f64,
    /// (φ, mean G′, s.e., samples) per nominal φ.
    pub points: Vec<(f64, f64, f64, usize)>,
    /// a ± s.e. at φ_J, and a at φ_J − σ and φ_J + σ (None with fewer than three φ above
    /// φ_J with G′ > 0).
    pub a: Option<(f64, f64)>,
    pub a_shifted: Option<(f64, f64)>,
    /// Wall time of the cell's runs (preparation + shear, s, from their summary.json) and
    /// their shear atom-steps.
    pub wall_s: f64,
    pub atom_steps: f64,
}

/// The report's section on the N × ω trial of a.
fn trial_section(r: &mut String, cells: &[TrialCell], phi_j: Option<(f64, f64)>) {
    let (pj, pje) = phi_j.unwrap_or((f64::NAN, f64::NAN));
    let _ = writeln!(
        r,
        "### The N × ω trial of a (Δ = 1)\n\nG′ of the first cycle at the grid's smallest γ0 over the grid's φ, every run from its own FIRE packing; a from a least-squares line through the cell means, ln G′ = ln A + a ln(φ − φ_J), with this report's FSS φ_J = {pj:.4} ± {pje:.4} (Eq. G_scale at x → 0; the issue's target: within 0.05 of 1/2). \"a at φ_J ∓ σ\" refits with φ_J moved by its own error, which moves a by more than its fit error near jamming. Wall time: preparation + shear of the cell's runs, summed (they ran two at a time).\n\n| N | ωτ | runs | a ± s.e. | a at φ_J − σ, φ_J + σ | within 0.05 of 1/2 | wall s | shear atom-steps |\n|---|---|---|---|---|---|---|---|"
    );
    for c in cells {
        let runs: usize = c.points.iter().map(|p| p.3).sum();
        let (a, hit) = match c.a {
            Some((a, e)) => (
                format!("{a:.3} ± {e:.3}"),
                if (a - 0.5).abs() <= 0.05 { "yes" } else { "no" },
            ),
            None => ("— (fewer than 3 φ above φ_J)".into(), "—"),
        };
        let sh = c
            .a_shifted
            .map_or("—".into(), |(lo, hi)| format!("{lo:.3}, {hi:.3}"));
        let _ = writeln!(
            r,
            "| {} | {:e} | {runs} | {a} | {sh} | {hit} | {:.0} | {:.3e} |",
            c.n, c.omega, c.wall_s, c.atom_steps
        );
    }
    let _ = writeln!(
        r,
        "\nG′ per cell (mean ± s.e. over seeds, k d0^(Δ−2)):\n\n| N | ωτ | φ | G′ | samples |\n|---|---|---|---|---|"
    );
    for c in cells {
        for p in &c.points {
            let _ = writeln!(
                r,
                "| {} | {:e} | {} | {} ± {} | {} |",
                c.n,
                c.omega,
                p.0,
                sig(p.1),
                sig(p.2),
                p.3
            );
        }
    }
    let hits: Vec<&TrialCell> = cells
        .iter()
        .filter(|c| c.a.is_some_and(|(a, _)| (a - 0.5).abs() <= 0.05))
        .collect();
    let _ = match hits
        .iter()
        .min_by(|a, b| a.wall_s.total_cmp(&b.wall_s))
    {
        Some(c) => writeln!(
            r,
            "\nThe cheapest cell whose a lands within 0.05 of 1/2: N = {}, ωτ = {:e} ({:.0} s of runs).\n",
            c.n, c.omega, c.wall_s
        ),
        None => {
            let trend: Vec<String> = cells
                .iter()
                .map(|c| {
                    format!(
                        "N = {} at ωτ = {:e}: {}",
                        c.n,
                        c.omega,
                        c.a.map_or("—".into(), |(a, e)| format!("{a:.3} ± {e:.3}"))
                    )
                })
                .collect();
            writeln!(
                r,
                "\nNo cell's a lands within 0.05 of 1/2. The trend: {}.\n",
                trend.join("; ")
            )
        }
    };
}

/// The nominal ω of a run among `nominal`: the run's own ω is snapped to a whole number
/// of steps per cycle, so the nearest on a log scale.
fn nominal_omega(nominal: impl Iterator<Item = f64>, omega: f64) -> Option<f64> {
    nominal.min_by(|a, b| (a / omega).ln().abs().total_cmp(&(b / omega).ln().abs()))
}

/// Slope ± s.e. of the least-squares line through `(x, y)` (None below three points).
fn slope(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let k = pts.len() as f64;
    if pts.len() < 3 {
        return None;
    }
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / k,
        pts.iter().map(|p| p.1).sum::<f64>() / k,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    let ssr: f64 = pts
        .iter()
        .map(|p| (p.1 - my - b * (p.0 - mx)).powi(2))
        .sum();
    Some((b, (ssr / (k - 2.0) / sxx).sqrt()))
}

/// The trial's cells from its sweep folder: G′ per (N, ω, φ) over seeds, and a from the
/// cell means, `ln G′ = ln A + a ln(φ − φ_J)` (Eq. G_scale at x → 0, where calG → B0).
fn analyse_trial(
    plan: &TrialPlan,
    dir: &Path,
    (phi_j, phi_j_err): (f64, f64),
) -> Result<Vec<TrialCell>, ReproduceError> {
    let runs = sweep_runs(dir)?;
    let mut out = Vec::new();
    for &n in &plan.n {
        for &om in &plan.omegas {
            let mut pts = Vec::new();
            let (mut wall, mut atom) = (0.0, 0.0);
            for (rd, rows) in &runs {
                let Some(r) = rows.first() else { continue };
                let nominal = nominal_omega(plan.omegas.iter().copied(), r.omega);
                if r.n != n || nominal != Some(om) {
                    continue;
                }
                if let Some(g) = r.g_storage {
                    pts.push((r.phi_group(), g));
                }
                let summary = fs::read_to_string(rd.join("summary.json"))
                    .ok()
                    .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
                if let Some(t) = summary.as_ref().map(|v| &v["timing"]) {
                    wall += t["total_s"].as_f64().unwrap_or(0.0);
                    atom += t["shear_steps"].as_f64().unwrap_or(0.0) * n as f64;
                }
            }
            let points = cell_means(&pts);
            let fit = |pj: f64| {
                let xy: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| p.0 > pj && p.1 > 0.0)
                    .map(|p| ((p.0 - pj).ln(), p.1.ln()))
                    .collect();
                slope(&xy)
            };
            let a = fit(phi_j);
            let a_shifted = fit(phi_j - phi_j_err)
                .zip(fit(phi_j + phi_j_err))
                .map(|(lo, hi)| (lo.0, hi.0));
            out.push(TrialCell {
                n,
                omega: om,
                points,
                a,
                a_shifted,
                wall_s: wall,
                atom_steps: atom,
            });
        }
    }
    Ok(out)
}

/// Mean ± s.e. of G′ per key over rows.
fn cell_means<K: PartialOrd + Copy>(rows: &[(K, f64)]) -> Vec<(K, f64, f64, usize)> {
    let mut keys: Vec<K> = rows.iter().map(|r| r.0).collect();
    keys.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    keys.dedup_by(|a, b| a == b);
    keys.into_iter()
        .map(|k| {
            let v: Vec<f64> = rows.iter().filter(|r| r.0 == k).map(|r| r.1).collect();
            let (m, se) = mean_se(&v);
            (k, m, se, v.len())
        })
        .collect()
}

/// Whether two nominal grid values are the same point (they pass through decimal text).
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Per-cycle (cycle index, G′) of one run, from its `cycles.csv`.
pub fn read_cycles(path: &Path) -> Result<Vec<(u64, f64)>, ReproduceError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |msg: String| ReproduceError::Relax {
        path: path.display().to_string(),
        msg,
    };
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let head: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad("no header".into()))?
        .split(',')
        .collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| h.starts_with(name))
            .ok_or_else(|| bad(format!("no column {name}")))
    };
    let (ic, ig) = (col("cycle")?, col("G_storage")?);
    let mut out = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let c = f.get(ic).and_then(|v| v.parse().ok());
        let g = f.get(ig).and_then(|v| v.parse().ok());
        match (c, g) {
            (Some(c), Some(g)) => out.push((c, g)),
            _ => return Err(bad(format!("unreadable row {l:?}"))),
        }
    }
    Ok(out)
}

/// A static engine (no dashpot, k = 1) on the configuration of a LAMMPS data file.
fn static_engine(data: &Path, delta: f64) -> Result<crate::md::engine::Engine, ReproduceError> {
    use crate::md::contact::{ContactModel, ContactSpec, Damping, Normal};
    let bad = |m: String| ReproduceError::Relax {
        path: data.display().to_string(),
        msg: m,
    };
    let law = Normal::from_delta(delta)
        .ok_or_else(|| bad(format!("no contact law with Delta = {delta}")))?;
    let d = crate::io::data::read_data(data).map_err(|e| bad(e.to_string()))?;
    let mut spec = ContactSpec::with_defaults(ContactModel::new(law, Damping::None));
    spec.normal_coeffs[0] = 1.0;
    let nsp = d.system.species_diameters.len();
    let ff =
        crate::md::forces::ForceField::from_spec(&spec, nsp).map_err(|e| bad(e.to_string()))?;
    Ok(crate::md::engine::Engine::new(d.system, ff, 0.2))
}

/// Every run of a collected sweep folder: (run dir, its rows of `runs.csv`).
fn sweep_runs(dir: &Path) -> Result<Vec<(PathBuf, Vec<RunRow>)>, ReproduceError> {
    let m = sweep::load_manifest(dir)?;
    let mut out = Vec::new();
    for r in &m.runs {
        let rd = sweep::run_dir(dir, &r.id);
        let p = rd.join("runs.csv");
        if p.exists() {
            out.push((rd, read_run_table(&p)?));
        }
    }
    Ok(out)
}

/// (x, y) points of a figure.
pub type Points = Vec<(f64, f64)>;

/// Fig. st_ga: (φ, γ0, G′, the (γ, S) loop).
pub type Loop = (f64, f64, f64, Points);

/// Points with error bars (x, y, s.e.) under a legend label.
type Labelled = Vec<(String, Vec<(f64, f64, f64)>)>;

/// Fig. conf: the γ = 0 contacts broken along the loading branch, and the grains that lost
/// one at the three strains of the paper's snapshots.
pub struct ConfResult {
    pub rows: Vec<crate::analysis::contacts::Breakdown>,
    /// (requested strain, strain of the nearest frame on the first loading branch, index into rows).
    pub picks: Vec<(f64, f64, usize)>,
    /// Positions (x, y) of every grain and of those that lost a contact, per pick.
    pub frames: Vec<(Points, Points)>,
    pub box_l: f64,
}

/// Smallest lower cut of the ρ(s) fit [k d0^(Δ−2)]: the paper's Eq. (rhos) holds for s > 1e-8.
pub const HIST_S0_MIN: f64 = 1e-8;

/// What the side sweeps of Δ = 1 gave.
pub struct Extras {
    pub conf: Result<ConfResult, String>,
    /// (φ, γ0, G′) of the run and its (γ, S) loop (Fig. st_ga).
    pub st_ga: Result<Loop, String>,
    pub hist: Result<crate::analysis::avalanche::AvalancheAnalysis, String>,
    /// The model with (source of A and s_c, report).
    pub ep: Result<(String, crate::analysis::elastoplastic::EpReport), String>,
    pub mf: Result<Vec<crate::analysis::meanfield::MfResult>, String>,
    /// (γ0, cycle, mean G′, s.e., samples).
    pub cycles: Vec<(f64, u64, f64, f64, usize)>,
    /// (ω, γ0, mean G′, s.e., samples), the grid's ω included.
    pub omega: Vec<(f64, f64, f64, f64, usize)>,
    /// (N, γ0, mean G′, s.e., samples), the grid's N included.
    pub size: Vec<(u64, f64, f64, f64, usize)>,
    /// (φ, seed, G′ at the smallest γ0, G_lr of its packing, γ0).
    pub hessian: Vec<(f64, u64, f64, f64, f64)>,
    /// The N × ω trial of a (empty unless it ran; `Preset::with_trial`).
    pub trial: Vec<TrialCell>,
    pub missing: Vec<String>,
    /// N of the Fig. hist run.
    pub hist_n: u64,
}

fn conf_result(dir: &Path, strains: &[f64; 3]) -> Result<ConfResult, String> {
    use crate::analysis::contacts;
    let runs = sweep_runs(dir).map_err(|e| e.to_string())?;
    let (rd, _) = runs.first().ok_or("no finished run")?;
    let frames = contacts::read_dump(&rd.join("snapshots.lammpstrj")).map_err(|e| e.to_string())?;
    if frames.len() < 3 {
        return Err(format!("{} dump frames: too few", frames.len()));
    }
    let rows = contacts::analyse_frames(&frames[0], &frames[1..]).map_err(|e| e.to_string())?;
    let branches = contacts::strain_branches(&rows);
    let (a, b, _) = *branches
        .iter()
        .find(|br| br.2 > 0)
        .ok_or("no loading branch")?;
    let mut picks = Vec::new();
    let mut pos = Vec::new();
    for &g in strains {
        let k = (a..=b)
            .min_by(|&i, &j| {
                (rows[i].gamma - g)
                    .abs()
                    .total_cmp(&(rows[j].gamma - g).abs())
            })
            .expect("a branch");
        picks.push((g, rows[k].gamma, k));
        let fr = &frames[k + 1];
        let all: Vec<(f64, f64)> = fr.pos.iter().map(|p| (p[0], p[1])).collect();
        let lost: Vec<(f64, f64)> = fr
            .ids
            .iter()
            .zip(&fr.pos)
            .filter(|(id, _)| rows[k].lost.contains_key(id))
            .map(|(_, p)| (p[0], p[1]))
            .collect();
        pos.push((all, lost));
    }
    Ok(ConfResult {
        rows,
        picks,
        frames: pos,
        box_l: frames[0].sim_box.widths()[0],
    })
}

/// Analyse the side sweeps of Δ = 1 under `out` (those collected), with the grid's rows as
/// the baseline of the scans.
pub fn analyse_extras(preset: &Preset, out: &Path, grid_rows: &[RunRow]) -> Extras {
    use crate::analysis::{avalanche, elastoplastic, meanfield, trace};
    let e = &preset.extra;
    let mut missing = Vec::new();
    let folder = |label: &str, missing: &mut Vec<String>| -> Option<PathBuf> {
        let d = out.join(label);
        if d.join("table.csv").exists() {
            Some(d)
        } else {
            missing.push(format!("{label}: no collected table"));
            None
        }
    };
    let conf = match folder("conf_hooke", &mut missing) {
        Some(d) => conf_result(&d, &e.conf_strains),
        None => Err("sweep conf_hooke not run".into()),
    };
    // Fig. st_ga from the grid: the run at the φ and γ0 nearest 0.652 and 0.1.
    let st_ga = (|| -> Result<Loop, String> {
        let gd = out.join("grid_hooke");
        let runs = sweep_runs(&gd).map_err(|e| e.to_string())?;
        let phi = *preset
            .grid
            .phi
            .iter()
            .min_by(|a, b| (*a - 0.652).abs().total_cmp(&(*b - 0.652).abs()))
            .ok_or("empty grid")?;
        let g0 = *preset
            .grid
            .gamma0
            .iter()
            .min_by(|a, b| (a.log10() + 1.0).abs().total_cmp(&(b.log10() + 1.0).abs()))
            .ok_or("empty grid")?;
        let (rd, rows) = runs
            .iter()
            .find(|(_, rows)| {
                rows.first()
                    .is_some_and(|r| same(r.phi_group(), phi) && same(r.gamma0, g0))
            })
            .ok_or(format!("no grid run at phi = {phi}, gamma0 = {g0}"))?;
        let tr =
            trace::read_trace(&rd.join("trace.csv"), None, false).map_err(|e| e.to_string())?;
        let gam = tr.gamma.clone().ok_or("trace without gamma")?;
        let pts = gam.iter().copied().zip(tr.stress.iter().copied()).collect();
        Ok((phi, g0, rows[0].g_storage.unwrap_or(f64::NAN), pts))
    })();
    let hist = match folder("hist_hooke", &mut missing) {
        Some(d) => (|| {
            let runs = sweep_runs(&d).map_err(|e| e.to_string())?;
            let (rd, _) = runs.first().ok_or("no finished run")?;
            let tr =
                trace::read_trace(&rd.join("trace.csv"), None, false).map_err(|e| e.to_string())?;
            // The fit starts where a drop beats the loading per sample tenfold (and not
            // below the paper's 1e-8, where it says Eq. (rhos) holds).
            let first = avalanche::analyse(&tr, &avalanche::AvalancheOptions::default())
                .map_err(|e| e.to_string())?;
            let s0 = (10.0 * first.loading_per_sample).max(HIST_S0_MIN);
            avalanche::analyse(
                &tr,
                &avalanche::AvalancheOptions {
                    s0: Some(s0),
                    ..Default::default()
                },
            )
            .map_err(|e| e.to_string())
        })(),
        None => Err("sweep hist_hooke not run".into()),
    };
    // The model of Sec. c with our A and s_c where the fit is a measurement, else the paper's;
    // G0 = our smallest-γ0 G′ at Fig. hist's φ.
    let ours = hist
        .as_ref()
        .ok()
        .and_then(|h| match &h.corrected.fixed_tau {
            Ok(f) if f.failure.is_none() => Some((f.fit.value("A"), f.fit.value("s_c"))),
            _ => None,
        });
    let g0_min = preset
        .grid
        .gamma0
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let g0 = cell_means(
        &grid_rows
            .iter()
            .filter(|r| same(r.phi_group(), e.hist.0) && same(r.gamma0, g0_min))
            .filter_map(|r| r.g_storage.map(|g| ((), g)))
            .collect::<Vec<_>>(),
    )
    .first()
    .map_or(1.0, |c| c.1)
    .max(1e-12);
    let ep = (|| {
        let (src, a, sc) = match ours {
            Some((a, sc)) => ("this run's rho(s) fit", a, sc),
            None => (
                "the paper's (our rho(s) fit is no measurement)",
                2.0e-5,
                1.4e-6,
            ),
        };
        let m = elastoplastic::EpModel::from_amplitude(g0, a, sc, elastoplastic::FVariant::Direct)
            .map_err(|e| e.to_string())?;
        let r =
            elastoplastic::report(m, m.s0 / g0 / 10.0, 1.0, 10, 0.02).map_err(|e| e.to_string())?;
        Ok((
            format!("A = {a:.3e}, s_c = {sc:.3e} from {src}; G0 = {g0:.4e} (G' at gamma0 = {g0_min:e}, phi = {})", e.hist.0),
            r,
        ))
    })();
    let mf = (|| {
        let mut v = Vec::new();
        for c in [0.9, 0.95, 0.99] {
            let o = meanfield::MfOptions {
                avalanches: e.mf_avalanches,
                ..Default::default()
            };
            v.push(meanfield::run(c, &o).map_err(|e| e.to_string())?);
        }
        Ok(v)
    })();
    let mut cycles = Vec::new();
    let mut first_cycle: Vec<(f64, f64)> = Vec::new();
    if let Some(d) = folder("cycles_hooke", &mut missing) {
        match sweep_runs(&d) {
            Ok(runs) => {
                let mut pts = Vec::new();
                for (rd, rows) in &runs {
                    let Some(r) = rows.first() else { continue };
                    if let Ok(c) = read_cycles(&rd.join("cycles.csv")) {
                        for (k, g) in c {
                            pts.push(((r.gamma0, k), g));
                        }
                    }
                }
                // The first cycle of each is one more sample of the grid's quantity at the
                // scans' φ (fresh packing, the grid's N and ω): the baseline of the ω and N scans.
                first_cycle = pts
                    .iter()
                    .filter(|((_, k), _)| *k == 0)
                    .map(|((g0, _), g)| (*g0, *g))
                    .collect();
                cycles = cell_means(&pts)
                    .into_iter()
                    .map(|((g0, k), m, se, n)| (g0, k, m, se, n))
                    .collect();
            }
            Err(err) => missing.push(format!("cycles_hooke: {err}")),
        }
    }
    let at_phi: Vec<&RunRow> = grid_rows
        .iter()
        .filter(|r| same(r.phi_group(), e.phi) && e.gamma0.iter().any(|&g| same(g, r.gamma0)))
        .collect();
    let table_rows = |label: &str, missing: &mut Vec<String>| -> Vec<RunRow> {
        folder(label, missing)
            .and_then(|d| read_run_table(&d.join("table.csv")).ok())
            .unwrap_or_default()
    };
    let om_rows = table_rows("omega_hooke", &mut missing);
    let mut pts: Vec<((f64, f64), f64)> = Vec::new();
    for r in om_rows.iter().chain(at_phi.iter().copied()) {
        if let Some(g) = r.g_storage {
            let om = nominal_omega(
                e.omegas
                    .iter()
                    .chain(std::iter::once(&preset.grid.omega))
                    .copied(),
                r.omega,
            )
            .unwrap_or(r.omega);
            pts.push(((om, r.gamma0), g));
        }
    }
    for &(g0, g) in &first_cycle {
        pts.push(((preset.grid.omega, g0), g));
    }
    let omega = cell_means(&pts)
        .into_iter()
        .map(|((o, g0), m, se, n)| (o, g0, m, se, n))
        .collect();
    let sz_rows = table_rows("size_hooke", &mut missing);
    let mut pts: Vec<((u64, f64), f64)> = sz_rows
        .iter()
        .chain(at_phi.iter().copied())
        .filter_map(|r| r.g_storage.map(|g| ((r.n, r.gamma0), g)))
        .collect();
    for &(g0, g) in &first_cycle {
        pts.push(((preset.grid.n, g0), g));
    }
    let size = cell_means(&pts)
        .into_iter()
        .map(|((n, g0), m, se, k)| (n, g0, m, se, k))
        .collect();
    // G_lr of the packings of the smallest-γ0 grid cells (the same packing the run sheared).
    let mut hessian = Vec::new();
    if let Ok(runs) = sweep_runs(&out.join("grid_hooke")) {
        let mut taken: Vec<f64> = Vec::new();
        for (rd, rows) in &runs {
            let Some(r) = rows.first() else { continue };
            let k = taken.iter().filter(|&&p| same(p, r.phi_group())).count() as u64;
            if !same(r.gamma0, g0_min) || k >= e.hessian_seeds {
                continue;
            }
            taken.push(r.phi_group());
            let Some(g) = r.g_storage else { continue };
            let lr = static_engine(&rd.join("packing.data"), 1.0).and_then(|mut eng| {
                crate::modulus::linear_response(&mut eng, &crate::modulus::ModulusParams::default())
                    .map_err(|err| ReproduceError::Relax {
                        path: rd.display().to_string(),
                        msg: err.to_string(),
                    })
            });
            match lr {
                Ok((m, _)) => hessian.push((r.phi_group(), r.seed, g, m.g_lr, r.gamma0)),
                Err(err) => missing.push(format!("G_lr of {}: {err}", rd.display())),
            }
        }
    }
    hessian.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    Extras {
        conf,
        st_ga,
        hist,
        ep,
        mf,
        cycles,
        omega,
        size,
        hessian,
        trial: Vec::new(),
        missing,
        hist_n: preset.grid.n,
    }
}

/// Provenance of a report.
pub struct Provenance {
    pub commit: String,
    pub engine: String,
    pub lammps: String,
    pub cpu: String,
    pub threads: String,
    pub wall_s: f64,
    /// One line per invocation that ran sweeps (wall time, command, speed, load).
    pub wall_detail: Vec<String>,
    /// `wall_s` without the invocations that ran the N × ω trial alone (`--only
    /// trial_hooke`): what the preset's 30-minute target is about.
    pub wall_preset_s: f64,
    pub command: String,
}

impl Provenance {
    pub fn gather(workers: usize, threads: usize, wall_s: f64, command: String) -> Self {
        let cpu = fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|s| s.trim().to_string())
            })
            .unwrap_or_else(|| "unknown (no /proc/cpuinfo)".into());
        let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
        let lammps = std::process::Command::new("scripts/lmp")
            .arg("-h")
            .output()
            .ok()
            .filter(|o| o.status.success() || !o.stdout.is_empty())
            .map(|o| {
                let t = String::from_utf8_lossy(&o.stdout);
                let lines: Vec<&str> = t.lines().filter(|l| !l.trim().is_empty()).take(2).collect();
                lines.join(" / ")
            })
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| "not found (scripts/lmp absent or failed)".into());
        Self {
            commit: sweep::source_commit(),
            engine: format!("granshear {}", env!("CARGO_PKG_VERSION")),
            lammps,
            cpu: format!("{cpu} ({cores} logical cores visible)"),
            threads: format!("{workers} workers x {threads} engine thread(s)"),
            wall_s,
            wall_detail: Vec::new(),
            wall_preset_s: wall_s,
            command,
        }
    }
}

fn pm(v: Option<(f64, f64)>) -> String {
    match v {
        Some((x, e)) if e.is_finite() => format!("{} ± {}", sig(x), sig(e)),
        Some((x, _)) => format!("{} ± ?", sig(x)),
        None => "not measured".into(),
    }
}

fn sig(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e4).contains(&a) {
        format!("{x:.3e}")
    } else {
        let d = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.d$}")
    }
}

/// Agreement within the combined error (1 standard error each, added in quadrature).
pub fn agrees(paper: (f64, f64), ours: (f64, f64)) -> bool {
    let e = (paper.1 * paper.1 + ours.1 * ours.1).sqrt();
    (paper.0 - ours.0).abs() <= e
}

/// Write REPORT.md and the PNGs into `dir`; returns the report's path.
pub fn write_report(
    preset: &Preset,
    laws: &[LawResult],
    prov: &Provenance,
    dir: &Path,
) -> Result<PathBuf, ReproduceError> {
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# Reproduction of Otsuki & Hayakawa, PRE 2014 — preset `{}`\n",
        preset.name
    );
    let _ = writeln!(
        r,
        "Generated by `{}`; do not edit by hand. Units: {}.\n",
        prov.command,
        crate::run::UNITS
    );
    let _ = writeln!(r, "## How this differs from the paper\n");
    for d in &preset.differences {
        let _ = writeln!(r, "- {d}");
    }
    let _ = writeln!(r, "\n## Provenance\n");
    let _ = writeln!(r, "| | |\n|---|---|");
    let _ = writeln!(r, "| git commit | `{}` |", prov.commit);
    let _ = writeln!(r, "| engine | {} |", prov.engine);
    let _ = writeln!(r, "| LAMMPS (`scripts/lmp -h`) | {} |", prov.lammps);
    let _ = writeln!(r, "| CPU | {} |", prov.cpu);
    let _ = writeln!(r, "| threads | {} |", prov.threads);
    let atom: u64 = preset.atom_steps()?;
    let _ = writeln!(
        r,
        "| wall time | {:.1} s = {:.1} min, the sum over the invocations that ran sweeps into this folder (below); without the trial's: {:.1} min, {} the quick preset's target of 30 min on 2 cores |",
        prov.wall_s,
        prov.wall_s / 60.0,
        prov.wall_preset_s / 60.0,
        if prov.wall_preset_s <= 1800.0 {
            "within"
        } else {
            "over"
        }
    );
    let own = Preset::by_name(preset.name)
        .and_then(|p| p.atom_steps())
        .unwrap_or(atom);
    let _ = writeln!(
        r,
        "| shear atom-steps | {:.3e} as run (preparation not included); the preset without reductions: {:.3e} |",
        atom as f64, own as f64
    );
    let _ = writeln!(
        r,
        "| idle estimate | shear alone on 2 cores at {IDLE_SPEED:.0e} atom-steps/s per core (an earlier measurement on an idle core of this machine, not measured in this run): {:.1} min as run, {:.1} min without reductions |",
        atom as f64 / (2.0 * IDLE_SPEED) / 60.0,
        own as f64 / (2.0 * IDLE_SPEED) / 60.0
    );
    for (k, d) in prov.wall_detail.iter().enumerate() {
        let _ = writeln!(r, "| invocation {} | {d} |", k + 1);
    }
    let _ = writeln!(r, "\n## Preparation protocol\n");
    let _ = writeln!(
        r,
        "{} packings (`preparation.method = \"{}\"`), Δt = {} τ; the appendix's amplitude sequence γ0 = 1, 0.1, 1e-3, 1e-4 (one cosine cycle each at ωτ = {}) on one packing per seed, jammed if P > P_th = {:e} k d0^(Δ−2) once the configuration that ends the sequence is FIRE-relaxed; φ_J and α by Eqs. (f_scale), (F:eq) over N = {:?}, φ = {:?}, {} seeds per cell. Collapse grid: N = {}, ωτ = {}, {} cycle(s) per run (G′ of the first cycle, the paper's choice), φ = {:?}, γ0 = {:?}, {} seeds per cell, each from its own fresh packing. The collapse uses the φ_J measured here, never the paper's.\n",
        if preset.preparation == "damped" { "Damped-MD" } else { "FIRE" },
        preset.preparation,
        preset.dt,
        preset.fss.omega,
        preset.p_th,
        preset.fss.n,
        preset.fss.phi,
        preset.fss.seeds,
        preset.grid.n,
        preset.grid.omega,
        preset.grid.cycles,
        preset.grid.phi,
        preset.grid.gamma0,
        preset.grid.seeds,
    );
    let _ = writeln!(r, "## Every number the paper quotes\n");
    let _ = writeln!(
        r,
        "Agreement: |paper − ours| ≤ √(σ_paper² + σ_ours²) (1 s.e. each). Scaling parameters from the fit with φ_J fixed at our own FSS value.\n"
    );
    let _ = writeln!(
        r,
        "| quantity | Δ | paper | ours | agree | our preparation |\n|---|---|---|---|---|---|"
    );
    let main_prep = if preset.preparation == "damped" {
        "damped MD"
    } else {
        "FIRE"
    };
    for (q, d, pv, pe) in paper_values() {
        let protocol = if q.contains("damped-MD starts") {
            "damped-MD starts, the sequence, FIRE-relaxed P".to_string()
        } else if q == "phi_J" || q == "alpha" {
            format!("{main_prep} starts, the sequence, FIRE-relaxed P")
        } else {
            format!(
                "{main_prep} packings, N = {}, ωτ = {}",
                preset.grid.n, preset.grid.omega
            )
        };
        let ours = laws.iter().find(|l| l.delta == d).and_then(|l| l.ours(q));
        let failed = laws.iter().find(|l| l.delta == d).and_then(|l| l.failed(q));
        let verdict = match ours {
            Some(_) if failed.is_some() => "no (fit degenerate, see below)",
            Some(o) if o.1.is_finite() => {
                if agrees((pv, pe), o) {
                    "yes"
                } else {
                    "no"
                }
            }
            _ => "—",
        };
        let our_s = if q.contains("rho(s)") && ours.is_none() {
            laws.iter()
                .find(|l| l.delta == d)
                .and_then(|l| l.extras.as_ref())
                .map_or("not in this preset".to_string(), |x| match &x.hist {
                    Ok(h) => match &h.corrected.fixed_tau {
                        Ok(f) => format!("fit failed: {}", f.failure.clone().unwrap_or_default()),
                        Err(e) => format!("fit failed: {e}"),
                    },
                    Err(e) => format!("not measured: {e}"),
                })
        } else if !laws.iter().any(|l| l.delta == d) {
            "not in this preset".to_string()
        } else {
            pm(ours)
        };
        let pe_s = if pe == 0.0 {
            sig(pv)
        } else {
            format!("{} ± {}", sig(pv), sig(pe))
        };
        let _ = writeln!(
            r,
            "| {q} | {d} | {pe_s} | {our_s} | {verdict} | {protocol} |"
        );
    }
    let _ = writeln!(r, "\n## Fits law by law\n");
    for l in laws {
        let _ = writeln!(r, "### Δ = {}\n", l.delta);
        let _ = writeln!(
            r,
            "FSS rows (last stage): {}; grid rows: {}.\n",
            l.fss_rows.len(),
            l.grid_rows.len()
        );
        for m in &l.missing {
            let _ = writeln!(r, "**Missing sweep** {m}\n");
        }
        match &l.jam {
            Ok(j) => {
                let _ = writeln!(
                    r,
                    "φ_J = {}, α = {}, A0 = {}, A1 = {}{}\n",
                    pm(j.fit.get("phi_j")),
                    pm(j.fit.get("alpha")),
                    pm(j.fit.get("A0")),
                    pm(j.fit.get("A1")),
                    j.failure
                        .as_ref()
                        .map_or(String::new(), |f| format!(" — FAILED: {f}"))
                );
            }
            Err(e) => {
                let _ = writeln!(r, "Jamming fit FAILED: {e}\n");
            }
        }
        let _ = writeln!(
            r,
            "\"Jammed\" above: P > P_th after a FIRE relaxation of each run's final configuration ({} of {} relaxations ran out of steps; P there is the last reached). With App. A's literal P, the mean over the sheared last stage, the same fit gives: {}\n",
            l.relax_unconverged,
            l.fss_rows.len(),
            match &l.jam_sheared {
                Ok(j) => format!(
                    "φ_J = {}, α = {}{}",
                    pm(j.fit.get("phi_j")),
                    pm(j.fit.get("alpha")),
                    j.failure.as_ref().map_or(String::new(), |f| format!(" — FAILED: {f}"))
                ),
                Err(e) => format!("FAILED: {e}"),
            }
        );
        let crossings = |j: &JamFit| {
            let v: Vec<String> = jamming::half_crossings(&j.cells)
                .into_iter()
                .map(|(n, x)| {
                    format!(
                        "{} (N = {n})",
                        x.map_or("none in the grid".to_string(), |x| format!("{x:.4}"))
                    )
                })
                .collect();
            v.join(", ")
        };
        if let Ok(j) = &l.jam {
            let _ = writeln!(
                r,
                "Model-free check: the jammed fraction first reaches 1/2 (linear between grid points) at φ = {}; from damped-MD starts: {}.\n",
                crossings(j),
                match &l.jam_damped {
                    Some(Ok((jd, _))) => crossings(jd),
                    Some(Err(e)) => format!("not measured ({e})"),
                    None => "not run by this preset".to_string(),
                }
            );
        }
        if let Some(jd) = &l.jam_damped {
            let _ = writeln!(
                r,
                "From damped-MD starts (sweep `fssd_{}`: the same sequence, seeds and final FIRE relaxation; the start relaxed by the paper's damped MD, drag 0.01/τ, to grain KE ≤ 1e-8): {}\n",
                law(l.delta),
                match jd {
                    Ok((j, unconv)) => format!(
                        "φ_J = {}, α = {}, {unconv} final relaxation(s) out of steps{}",
                        pm(j.fit.get("phi_j")),
                        pm(j.fit.get("alpha")),
                        j.failure.as_ref().map_or(String::new(), |f| format!(" — FAILED: {f}"))
                    ),
                    Err(e) => format!("not measured: {e}"),
                }
            );
        }
        match &l.scaling {
            Some(Ok(s)) => {
                let fails = s.failures();
                let _ = writeln!(r, "```\n{}```\n", s.summary());
                if !fails.is_empty() {
                    let _ = writeln!(r, "Degenerate: {}\n", fails.join("; "));
                }
                let (a, b) = (s.fixed.get("a"), s.fixed.get("b"));
                let c = s.c.as_ref().ok().map(|c| c.c());
                if l.delta == 1.0 {
                    let within = |v: Option<(f64, f64)>, t: f64| {
                        v.map_or("not measured".to_string(), |(x, _)| {
                            format!(
                                "{} ({} 0.05 of {t})",
                                sig(x),
                                if (x - t).abs() <= 0.05 {
                                    "within"
                                } else {
                                    "not within"
                                }
                            )
                        })
                    };
                    let _ = writeln!(
                        r,
                        "Target of the issue (Δ = 1): a = {}, b = {}, c = {}.\n",
                        within(a, 0.5),
                        within(b, 1.0),
                        within(c, 0.5)
                    );
                }
            }
            Some(Err(e)) => {
                let _ = writeln!(r, "Scaling collapse FAILED: {e}\n");
            }
            None => {
                let _ = writeln!(r, "No collapse: no φ_J measured for this law.\n");
            }
        }
        let _ = writeln!(
            r,
            "G′ per (φ, γ0) cell (mean ± s.e. over seeds), G″ beside it:\n"
        );
        let _ = writeln!(
            r,
            "| φ | γ0 | G′ [k d0^(Δ−2)] | G″ [k d0^(Δ−2)] |\n|---|---|---|---|"
        );
        for (phi, g0, g, se, gl) in l.g_cells() {
            let _ = writeln!(
                r,
                "| {phi} | {g0:e} | {} ± {} | {} |",
                sig(g),
                sig(se),
                sig(gl)
            );
        }
        let _ = writeln!(r);
        figures(l, dir)?;
        let lw = law(l.delta);
        let _ = writeln!(
            r,
            "![G vs phi - phi_J](G_large_{lw}.png)\n![collapse](G_scale_{lw}.png)\n![jammed fraction](f_{lw}.png)\n"
        );
        if let Some(f) = loss_figure(l, dir)? {
            let _ = writeln!(r, "![G'' beside G'](<{f}>)\n");
        }
    }
    for l in laws {
        if let Some(x) = &l.extras {
            let pngs = extra_figures(x, l.phi_j().map(|p| p.0), dir)?;
            extras_section(&mut r, x, &pngs, l.phi_j());
        }
    }
    let p = dir.join("REPORT.md");
    write_string_atomic(&p, &r).map_err(io_err(&p))?;
    Ok(p)
}

/// Whole decades around positive values (a log axis then carries labelled ticks).
fn decades(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |a, x| (a.0.min(x), a.1.max(x)));
    // Padded so that no point sits on the frame and at least two decades carry labels.
    (lo.is_finite() && hi > 0.0).then(|| {
        let (a, b) = ((lo / 1.5).log10().floor(), (hi * 1.5).log10().ceil());
        (
            10f64.powf(a),
            10f64.powf(if b > a + 1.0 { b } else { a + 2.0 }),
        )
    })
}

fn fig_err(e: crate::plot::PlotError) -> ReproduceError {
    ReproduceError::Analysis(AnalysisError::from(e))
}

/// The PNGs of the side sweeps (Δ = 1); returns (file name, caption) of those written.
fn extra_figures(
    x: &Extras,
    phi_j: Option<f64>,
    dir: &Path,
) -> Result<Vec<(String, String)>, ReproduceError> {
    use crate::plot::Style;
    let mut out = Vec::new();
    if let Ok(c) = &x.conf {
        crate::analysis::contacts::figure(&dir.join("conf_fraction_hooke.png"), &c.rows)?;
        out.push((
            "conf_fraction_hooke.png".into(),
            "Fig. conf: fraction of the gamma = 0 contacts broken against gamma".into(),
        ));
        let mut panels = Vec::new();
        for ((g, got, k), (all, lost)) in c.picks.iter().zip(&c.frames) {
            let mut p = Panel::new(
                format!(
                    "gamma = {got:.2e} (paper {g:.1e}): {} of {} grains",
                    lost.len(),
                    all.len()
                ),
                "x [d0]",
                "y [d0]",
            )
            .legend_outside();
            p.x_range = Some((0.0, c.box_l));
            p.y_range = Some((0.0, c.box_l));
            p.push(Series::new("all grains", all.clone(), Style::Points).with_color(7));
            p.push(
                Series::new(
                    format!(
                        "lost a gamma = 0 contact ({:.3} of contacts)",
                        c.rows[*k].fraction_broken()
                    ),
                    lost.clone(),
                    Style::Points,
                )
                .with_color(1),
            );
            panels.push(p);
        }
        write_figure(&dir.join("conf_hooke.png"), &panels, 1, (900, 560)).map_err(fig_err)?;
        out.push(("conf_hooke.png".into(), "Fig. conf: grains (x-y projection) that lost a gamma = 0 contact at the paper's three strains".into()));
    }
    if let Ok((phi, g0, g, pts)) = &x.st_ga {
        let mut p = Panel::new(
            format!("S against gamma, phi = {phi}, gamma0 = {g0:e}, Delta = 1 (G' = {g:.3e})"),
            "gamma",
            "S [k d0^(Delta-2)]",
        )
        .legend_outside();
        p.push(Series::new(
            "S(gamma), first cycle",
            pts.clone(),
            Style::Line,
        ));
        write_figure(&dir.join("st_ga_hooke.png"), &[p], 1, (760, 520)).map_err(fig_err)?;
        out.push((
            "st_ga_hooke.png".into(),
            "Fig. st_ga: S against gamma".into(),
        ));
    }
    if let Ok(h) = &x.hist {
        h.figure_with_reference(
            &dir.join("hist_hooke.png"),
            Some((
                "paper Eq. (rhos): A = 2.0e-5, s_c = 1.4e-6",
                2.0e-5,
                1.5,
                1.4e-6,
            )),
        )?;
        out.push((
            "hist_hooke.png".into(),
            "Fig. hist: rho(s), corrected and raw sizes, fits and the paper's curve".into(),
        ));
    }
    if let Ok((_, r)) = &x.ep {
        r.figure(&dir.join("elastoplastic.png"))?;
        out.push((
            "elastoplastic.png".into(),
            "elastic-plastic model: F(x) and G(gamma0)".into(),
        ));
    }
    if let Ok(m) = &x.mf {
        crate::analysis::meanfield::figure(&dir.join("meanfield.png"), m)?;
        out.push((
            "meanfield.png".into(),
            "mean-field model (Appendix B): avalanche-size histogram".into(),
        ));
    }
    // G′ against ω per γ0, against N per γ0, first against later cycle.
    let scan = |name: &str,
                title: &str,
                xl: &str,
                logx: bool,
                series: Labelled|
     -> Result<(), ReproduceError> {
        if series.iter().all(|s| s.1.is_empty()) {
            return Ok(());
        }
        let mut p = Panel::new(title, xl, "G' [k d0^(Delta-2)]")
            .log_y()
            .legend_outside();
        if logx {
            p = p.log_x();
            p.x_range = decades(series.iter().flat_map(|s| s.1.iter().map(|q| q.0)));
        }
        p.y_range = decades(series.iter().flat_map(|s| s.1.iter().map(|q| q.1)));
        for (k, (lab, pts)) in series.into_iter().enumerate() {
            p.push(
                Series::new(lab, pts.iter().map(|q| (q.0, q.1)).collect(), Style::Points)
                    .with_errors(
                        pts.iter()
                            .map(|q| if q.2.is_finite() { q.2 } else { 0.0 })
                            .collect(),
                    )
                    .with_color(k),
            );
        }
        write_figure(&dir.join(name), &[p], 1, (820, 520)).map_err(fig_err)?;
        Ok(())
    };
    let g0s = |v: Vec<f64>| {
        let mut v = v;
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    if !x.trial.is_empty() {
        if let Some(pj) = phi_j {
            let mut p = Panel::new(
                "the N x omega trial: G' at the smallest gamma0 (Delta = 1)",
                "phi - phi_J",
                "G' [k d0^(Delta-2)]",
            )
            .log_x()
            .log_y()
            .legend_outside();
            let above = |c: &TrialCell| -> Vec<(f64, f64, f64)> {
                c.points
                    .iter()
                    .filter(|q| q.0 > pj && q.1 > 0.0)
                    .map(|q| (q.0 - pj, q.1, if q.2.is_finite() { q.2 } else { 0.0 }))
                    .collect()
            };
            let all: Vec<(f64, f64, f64)> = x.trial.iter().flat_map(above).collect();
            p.x_range = decades(all.iter().map(|q| q.0));
            p.y_range = decades(all.iter().map(|q| q.1));
            for (k, c) in x.trial.iter().enumerate() {
                let pts = above(c);
                let lab = match c.a {
                    Some((a, _)) => format!("N = {}, omega = {:e}: a = {a:.2}", c.n, c.omega),
                    None => format!("N = {}, omega = {:e}", c.n, c.omega),
                };
                p.push(
                    Series::new(lab, pts.iter().map(|q| (q.0, q.1)).collect(), Style::Points)
                        .with_errors(pts.iter().map(|q| q.2).collect())
                        .with_color(k),
                );
            }
            // Slope-1/2 guide through the geometric middle of the data.
            if !all.is_empty() {
                let x0 = all.iter().map(|q| q.0).fold(f64::INFINITY, f64::min);
                let x1 = all.iter().map(|q| q.0).fold(0.0, f64::max);
                let ym = (all.iter().map(|q| q.1.ln()).sum::<f64>() / all.len() as f64).exp();
                let xm = (x0 * x1).sqrt();
                p.push(Series::guide(
                    "slope 1/2 (a = 1/2)",
                    vec![(x0, ym * (x0 / xm).sqrt()), (x1, ym * (x1 / xm).sqrt())],
                ));
            }
            write_figure(&dir.join("trial_hooke.png"), &[p], 1, (900, 560)).map_err(fig_err)?;
            out.push((
                "trial_hooke.png".into(),
                "the N x omega trial of a: G' at the smallest gamma0 against phi - phi_J".into(),
            ));
        }
    }
    let gam = g0s(x.omega.iter().map(|c| c.1).collect());
    scan(
        "omega_hooke.png",
        "G' against omega (Delta = 1, fixed phi, first cycle)",
        "omega [1/tau]",
        true,
        gam.iter()
            .map(|&g| {
                (
                    format!("gamma0 = {g:e}"),
                    x.omega
                        .iter()
                        .filter(|c| c.1 == g)
                        .map(|c| (c.0, c.2, c.3))
                        .collect(),
                )
            })
            .collect(),
    )?;
    if !x.omega.is_empty() {
        out.push((
            "omega_hooke.png".into(),
            "beyond the paper: G' against omega".into(),
        ));
    }
    let gam = g0s(x.size.iter().map(|c| c.1).collect());
    scan(
        "size_hooke.png",
        "G' against N (Delta = 1, fixed phi, first cycle)",
        "N",
        true,
        gam.iter()
            .map(|&g| {
                (
                    format!("gamma0 = {g:e}"),
                    x.size
                        .iter()
                        .filter(|c| c.1 == g)
                        .map(|c| (c.0 as f64, c.2, c.3))
                        .collect(),
                )
            })
            .collect(),
    )?;
    if !x.size.is_empty() {
        out.push((
            "size_hooke.png".into(),
            "beyond the paper: G' against N".into(),
        ));
    }
    let mut ks: Vec<u64> = x.cycles.iter().map(|c| c.1).collect();
    ks.sort();
    ks.dedup();
    scan(
        "cycles_hooke.png",
        "G' of each cycle against gamma0 (Delta = 1, fixed phi)",
        "gamma0",
        true,
        ks.iter()
            .map(|&k| {
                (
                    format!("cycle {}", k + 1),
                    x.cycles
                        .iter()
                        .filter(|c| c.1 == k)
                        .map(|c| (c.0, c.2, c.3))
                        .collect(),
                )
            })
            .collect(),
    )?;
    if !x.cycles.is_empty() {
        out.push((
            "cycles_hooke.png".into(),
            "beyond the paper: first-cycle against later-cycle G'".into(),
        ));
    }
    if !x.hessian.is_empty() {
        let pj = phi_j.unwrap_or(0.0);
        let xs = |v: f64| if phi_j.is_some() { v - pj } else { v };
        let mut p = Panel::new(
            format!(
                "G' at gamma0 = {:e} and the Hessian G_lr of the same packings",
                x.hessian[0].4
            ),
            if phi_j.is_some() {
                "phi - phi_J"
            } else {
                "phi"
            },
            "modulus [k d0^(Delta-2)]",
        )
        .log_y()
        .legend_outside();
        if phi_j.is_some() {
            p = p.log_x();
            p.x_range = decades(x.hessian.iter().map(|h| xs(h.0)));
        }
        p.push(
            Series::points(
                "G' (MD, first cycle)",
                x.hessian.iter().map(|h| (xs(h.0), h.2)).collect(),
            )
            .with_color(0),
        );
        p.push(
            Series::points(
                "G_lr (Hessian)",
                x.hessian.iter().map(|h| (xs(h.0), h.3)).collect(),
            )
            .with_color(1),
        );
        p.y_range = decades(x.hessian.iter().flat_map(|h| [h.2, h.3]));
        write_figure(&dir.join("hessian_hooke.png"), &[p], 1, (820, 520)).map_err(fig_err)?;
        out.push((
            "hessian_hooke.png".into(),
            "beyond the paper: G' at the smallest gamma0 against G_lr".into(),
        ));
    }
    Ok(out)
}

/// G″ beside G′ against γ0, one series per φ (the grid).
fn loss_figure(l: &LawResult, dir: &Path) -> Result<Option<String>, ReproduceError> {
    let cells = l.g_cells();
    if cells.is_empty() {
        return Ok(None);
    }
    let mut phis: Vec<f64> = cells.iter().map(|c| c.0).collect();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    let mk = |t: &str, yl: &str| Panel::new(t, "gamma0", yl).log_x().log_y().legend_outside();
    let mut p1 = mk(&format!("G' (Delta = {})", l.delta), "G' [k d0^(Delta-2)]");
    let mut p2 = mk(
        &format!("G'' (Delta = {})", l.delta),
        "G'' [k d0^(Delta-2)]",
    );
    for (k, &phi) in phis.iter().enumerate() {
        let c: Vec<_> = cells.iter().filter(|c| c.0 == phi).collect();
        p1.push(
            Series::new(
                format!("phi = {phi}"),
                c.iter().filter(|c| c.2 > 0.0).map(|c| (c.1, c.2)).collect(),
                crate::plot::Style::LinePoints,
            )
            .with_color(k),
        );
        p2.push(
            Series::new(
                format!("phi = {phi}"),
                c.iter().filter(|c| c.4 > 0.0).map(|c| (c.1, c.4)).collect(),
                crate::plot::Style::LinePoints,
            )
            .with_color(k),
        );
    }
    let xr = decades(cells.iter().map(|c| c.1));
    let yr = decades(cells.iter().flat_map(|c| [c.2, c.4]));
    for p in [&mut p1, &mut p2] {
        p.x_range = xr;
        p.y_range = yr;
    }
    let name = format!("loss_{}.png", law(l.delta));
    write_figure(&dir.join(&name), &[p1, p2], 2, (760, 520)).map_err(fig_err)?;
    Ok(Some(name))
}

/// The report's section on the side sweeps.
fn extras_section(
    r: &mut String,
    x: &Extras,
    pngs: &[(String, String)],
    phi_j: Option<(f64, f64)>,
) {
    let _ = writeln!(
        r,
        "## Figs. conf, st_ga, hist, the models, and beyond the paper (Δ = 1)\n"
    );
    for m in &x.missing {
        let _ = writeln!(r, "**Missing** {m}\n");
    }
    match &x.conf {
        Ok(c) => {
            let _ = writeln!(r, "Fig. conf (broken γ = 0 contacts, nearest dump frame on the loading branch):\n\n| paper's γ | frame's γ | contacts broken | grains that lost one |\n|---|---|---|---|");
            for (g, got, k) in &c.picks {
                let b = &c.rows[*k];
                let _ = writeln!(
                    r,
                    "| {g:e} | {got:.3e} | {}/{} = {:.4} | {} of {} |",
                    b.broken,
                    b.reference_contacts,
                    b.fraction_broken(),
                    b.lost.len(),
                    b.grains
                );
            }
            let _ = writeln!(r);
        }
        Err(e) => {
            let _ = writeln!(r, "Fig. conf not drawn: {e}\n");
        }
    }
    match &x.st_ga {
        Ok((phi, g0, g, pts)) => {
            let smax = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let smin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let _ = writeln!(r, "Fig. st_ga: φ = {phi}, γ0 = {g0:e}, {} samples; S from {} to {} k d0^(Δ−2), G′ = {}.\n", pts.len(), sig(smin), sig(smax), sig(*g));
        }
        Err(e) => {
            let _ = writeln!(r, "Fig. st_ga not drawn: {e}\n");
        }
    }
    match &x.hist {
        Ok(h) => {
            if let Ok(f) = &h.corrected.fixed_tau {
                let sc = f.fit.value("s_c");
                let _ = writeln!(r, "A drop of one local rearrangement scales as 1/V ∝ 1/N: our s_c × N/16000 (the paper's N) = {} k d0^(Δ−2), against the paper's 1.4e-6 (its A depends on its normalisation and lower cut, which the paper does not state).\n", sig(sc * x.hist_n as f64 / 16000.0));
            }
            let _ = writeln!(r, "Fig. hist (sampled every step; sizes corrected for the loading during each event, G_load from the adjacent branch, and raw):\n\n```\n{}```\n", h.summary());
        }
        Err(e) => {
            let _ = writeln!(r, "Fig. hist not drawn: {e}\n");
        }
    }
    match &x.ep {
        Ok((src, rep)) => {
            let _ = writeln!(
                r,
                "Elastic–plastic model (Sec. c), {src}:\n\n```\n{}```\n",
                rep.summary()
            );
        }
        Err(e) => {
            let _ = writeln!(r, "Elastic–plastic model not evaluated: {e}\n");
        }
    }
    match &x.mf {
        Ok(v) => {
            let _ = writeln!(r, "Mean-field model (Appendix B):\n\n```");
            for m in v {
                let _ = write!(r, "{}", m.summary());
            }
            let _ = writeln!(r, "```\n");
        }
        Err(e) => {
            let _ = writeln!(r, "Mean-field model not run: {e}\n");
        }
    }
    if !x.omega.is_empty() {
        let _ = writeln!(r, "G′ against ω (first cycle, mean ± s.e. over seeds; at the grid's ω the grid's cell and the first cycles of the cycle runs):\n\n| ω [1/τ] | γ0 | G′ | samples |\n|---|---|---|---|");
        for c in &x.omega {
            let _ = writeln!(
                r,
                "| {:e} | {:e} | {} ± {} | {} |",
                c.0,
                c.1,
                sig(c.2),
                sig(c.3),
                c.4
            );
        }
        let mut gs: Vec<f64> = x.omega.iter().map(|c| c.1).collect();
        gs.sort_by(f64::total_cmp);
        gs.dedup();
        for g in gs {
            let v: Vec<_> = x.omega.iter().filter(|c| c.1 == g).collect();
            let (lo, hi) = (v.first(), v.last());
            if let (Some(lo), Some(hi)) = (lo, hi) {
                if lo.0 != hi.0 {
                    let z = (hi.2 - lo.2) / (hi.3.powi(2) + lo.3.powi(2)).sqrt();
                    let apart = if z.is_finite() {
                        format!("{z:.1} combined s.e. apart")
                    } else {
                        "a single sample on one side: no error estimate".into()
                    };
                    let _ = writeln!(
                        r,
                        "\nγ0 = {g:e}: G′(ω = {:e}) / G′(ω = {:e}) = {:.3} ({apart})",
                        hi.0,
                        lo.0,
                        hi.2 / lo.2
                    );
                }
            }
        }
        let _ = writeln!(r);
    }
    if !x.size.is_empty() {
        let _ = writeln!(r, "G′ against N (first cycle; at the grid's N the grid's cell and the first cycles of the cycle runs):\n\n| N | γ0 | G′ | samples |\n|---|---|---|---|");
        for c in &x.size {
            let _ = writeln!(
                r,
                "| {} | {:e} | {} ± {} | {} |",
                c.0,
                c.1,
                sig(c.2),
                sig(c.3),
                c.4
            );
        }
        let _ = writeln!(r);
    }
    if !x.trial.is_empty() {
        trial_section(r, &x.trial, phi_j);
    }
    if !x.cycles.is_empty() {
        let _ = writeln!(r, "G′ per cycle (one packing sheared through consecutive cycles):\n\n| γ0 | cycle | G′ | samples |\n|---|---|---|---|");
        for c in &x.cycles {
            let _ = writeln!(
                r,
                "| {:e} | {} | {} ± {} | {} |",
                c.0,
                c.1 + 1,
                sig(c.2),
                sig(c.3),
                c.4
            );
        }
        let mut gs: Vec<f64> = x.cycles.iter().map(|c| c.0).collect();
        gs.sort_by(f64::total_cmp);
        gs.dedup();
        for g in gs {
            let v: Vec<_> = x.cycles.iter().filter(|c| c.0 == g).collect();
            if v.len() >= 2 {
                let _ = writeln!(
                    r,
                    "\nγ0 = {g:e}: G′(cycle 1) / G′(cycle {}) = {:.3}",
                    v[v.len() - 1].1 + 1,
                    v[0].2 / v[v.len() - 1].2
                );
            }
        }
        let _ = writeln!(r);
    }
    if !x.hessian.is_empty() {
        let _ = writeln!(r, "G′ at the smallest γ0 against the Hessian G_lr of the packing that run sheared:\n\n| φ | γ0 | G′ (MD) | G_lr | G′/G_lr |\n|---|---|---|---|---|");
        for h in &x.hessian {
            let _ = writeln!(
                r,
                "| {} | {:e} | {} | {} | {:.3} |",
                h.0,
                h.4,
                sig(h.2),
                sig(h.3),
                h.2 / h.3
            );
        }
        let _ = writeln!(r);
    }
    for (f, cap) in pngs {
        let _ = writeln!(r, "![{cap}]({f})");
    }
    let _ = writeln!(r);
}

/// The PNGs of one law: G against φ − φ_J with the paper's slope guides, the collapse, the
/// jammed fraction.
fn figures(l: &LawResult, dir: &Path) -> Result<(), ReproduceError> {
    let lw = law(l.delta);
    if let Ok(j) = &l.jam {
        // φ_J against P_th (App. A's robustness check) beside the collapse.
        let scan = jamming::pth_scan(&l.fss_rows, &[1e-6, 3e-6, 1e-5, 3e-5, 1e-4]);
        jamming::figure(&dir.join(format!("f_{lw}.png")), j, &scan)?;
    }
    if let Some(Ok(s)) = &l.scaling {
        let b = if l.delta == 1.0 {
            [0.39, 1.1, -0.08, -0.008]
        } else {
            [0.76, 1.1, -0.089, -0.020]
        };
        s.figure_with_paper(&dir.join(format!("G_scale_{lw}.png")), Some(b))?;
    }
    // G′ and G″ against φ − φ_J per γ0 (Fig. G_large), with the paper's slopes: G ∝ (φ−φ_J)^a
    // (a = 1/2 for Δ = 1, a ≈ 1 for Δ = 3/2) at small γ0 and G ∝ (φ−φ_J)^(a+bc) at large γ0.
    let Some((pj, _)) = l.phi_j() else {
        return Ok(());
    };
    let cells = l.g_cells();
    let mut gam: Vec<f64> = cells.iter().map(|c| c.1).collect();
    gam.sort_by(f64::total_cmp);
    gam.dedup();
    let mut p1 = Panel::new(
        format!("G' vs phi - phi_J (Delta = {}, phi_J = {pj:.4})", l.delta),
        "phi - phi_J",
        "G' [k d0^(Delta-2)]",
    )
    .log_x()
    .log_y()
    .legend_outside();
    let mut p2 = Panel::new(
        format!("G'' vs phi - phi_J (Delta = {})", l.delta),
        "phi - phi_J",
        "G'' [k d0^(Delta-2)]",
    )
    .log_x()
    .log_y()
    .legend_outside();
    let mut xs = Vec::new();
    for (k, &g0) in gam.iter().enumerate() {
        let pts: Vec<_> = cells
            .iter()
            .filter(|c| c.1 == g0 && c.0 > pj && c.2 > 0.0)
            .collect();
        xs.extend(pts.iter().map(|c| c.0 - pj));
        p1.push(
            Series::points(
                format!("gamma0 = {g0:e}"),
                pts.iter().map(|c| (c.0 - pj, c.2)).collect(),
            )
            .with_errors(
                pts.iter()
                    .map(|c| if c.3.is_finite() { c.3 } else { 0.0 })
                    .collect(),
            )
            .with_color(k),
        );
        let lp: Vec<_> = pts
            .iter()
            .filter(|c| c.4 > 0.0)
            .map(|c| (c.0 - pj, c.4))
            .collect();
        p2.push(Series::points(format!("gamma0 = {g0:e}"), lp).with_color(k));
    }
    if let (Some(lo), Some(hi)) = (
        xs.iter().copied().reduce(f64::min),
        xs.iter().copied().reduce(f64::max),
    ) {
        let a_small = if l.delta == 1.0 { 0.5 } else { 0.99 };
        let g_ref = cells
            .iter()
            .filter(|c| c.1 == gam[0] && c.0 > pj && c.2 > 0.0)
            .map(|c| c.2 / (c.0 - pj).powf(a_small))
            .next();
        if let Some(k0) = g_ref {
            p1.push(Series::guide(
                format!("paper slope {a_small}"),
                vec![(lo, k0 * lo.powf(a_small)), (hi, k0 * hi.powf(a_small))],
            ));
        }
        let a_large = if l.delta == 1.0 { 1.0 } else { 1.48 };
        let g_ref = cells
            .iter()
            .filter(|c| c.1 == gam[gam.len() - 1] && c.0 > pj && c.2 > 0.0)
            .map(|c| c.2 / (c.0 - pj).powf(a_large))
            .next();
        if let Some(k1) = g_ref {
            p1.push(Series::guide(
                format!("paper slope a + bc = {a_large}"),
                vec![(lo, k1 * lo.powf(a_large)), (hi, k1 * hi.powf(a_large))],
            ));
        }
    }
    // Whole decades on the log φ − φ_J axis, so that it carries tick labels.
    if let (Some(lo), Some(hi)) = (
        xs.iter().copied().reduce(f64::min),
        xs.iter().copied().reduce(f64::max),
    ) {
        let r = (
            10f64.powf(lo.log10().floor()),
            10f64.powf(hi.log10().ceil()),
        );
        p1.x_range = Some(r);
        p2.x_range = Some(r);
    }
    write_figure(
        &dir.join(format!("G_large_{lw}.png")),
        &[p1, p2],
        2,
        (760, 520),
    )
    .map_err(AnalysisError::from)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_costs_what_its_grid_says() {
        // 2π/(ωΔt) = 314159 steps per cycle at ωτ = 1e-4, Δt = 0.2τ.
        let spc = 314_159u64;
        let fss = (1000 + 4000 + 16000) * 6 * 8 * 4 * spc;
        let grid = 16000 * 5 * 11 * 4 * spc;
        // Side sweeps (Δ = 1 only): conf (1 cycle), hist (2 cycles), cycles (3 γ0 × 4 seeds
        // × 2 cycles), omega (3 γ0 × 4 seeds at ωτ = 1e-3, 1e-2: 31416 and 3142 steps per
        // cycle), size (3 γ0 × 4 seeds at N = 1000, 4000).
        let extra = 16000 * spc * 3
            + 3 * 4 * 16000 * spc * 2
            + 3 * 4 * 16000 * (31416 + 3142)
            + 3 * 4 * (1000 + 4000) * spc;
        assert_eq!(
            Preset::paper().atom_steps().unwrap(),
            2 * (fss + grid) + extra
        );
    }

    #[test]
    fn agreement_uses_the_combined_error() {
        assert!(agrees((0.5, 0.02), (0.55, 0.05)));
        assert!(!agrees((0.5, 0.02), (0.56, 0.05)));
        assert!(!agrees((0.5, 0.0), (0.51, 0.0)));
    }

    #[test]
    fn bad_preset_and_seeds_are_named() {
        let e = Preset::by_name("huge").unwrap_err().to_string();
        assert!(
            e.contains("huge") && e.contains("tiny, quick, paper"),
            "{e}"
        );
        let e = Preset::tiny().with_seeds(1).unwrap_err().to_string();
        assert!(e.contains("--seeds 1") && e.contains(">= 2"), "{e}");
        let p = Preset::quick().with_seeds(2).unwrap();
        assert_eq!((p.fss.seeds, p.grid.seeds), (2, 2));
        assert!(p.differences.last().unwrap().contains("--seeds 2"));
    }

    #[test]
    fn the_trial_is_the_issues_grid_and_its_slope_is_least_squares() {
        let q = Preset::quick().with_trial().unwrap();
        let t = q.trial.as_ref().unwrap();
        assert_eq!(
            (t.n.clone(), t.omegas.clone()),
            (vec![1000, 2000, 4000], vec![1e-3, 1e-4])
        );
        let m = q.manifests().unwrap();
        let (_, tm) = m.iter().find(|(l, _)| l == "trial_hooke").unwrap();
        assert_eq!(tm.runs.len(), 3 * 2 * q.grid.phi.len() * 3);
        assert!(Preset::quick()
            .manifests()
            .unwrap()
            .iter()
            .all(|(l, _)| l != "trial_hooke"));
        let e = Preset::paper().with_trial().unwrap_err().to_string();
        assert!(e.contains("--trial") && e.contains("tiny and quick"), "{e}");
        // y = 0.5 x + 1 exactly: slope 0.5, zero error; then one point off the line.
        let line: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 0.5 * i as f64 + 1.0)).collect();
        let (b, e) = slope(&line).unwrap();
        assert!((b - 0.5).abs() < 1e-15 && e < 1e-15, "{b} {e}");
        let mut bent = line.clone();
        bent[4].1 += 1.0;
        // Least squares through (0,1) (1,1.5) (2,2) (3,2.5) (4,4): slope 0.7, s.e. sqrt(0.4/3/10).
        let (b, e) = slope(&bent).unwrap();
        assert!(
            (b - 0.7).abs() < 1e-12 && (e - 0.115_470_053_837_925_15).abs() < 1e-12,
            "{b} {e}"
        );
        assert!(slope(&line[..2]).is_none());
    }
}
