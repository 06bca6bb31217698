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
}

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

/// A preset: what is run, for which laws, prepared how.
#[derive(Debug, Clone)]
pub struct Preset {
    pub name: &'static str,
    pub deltas: Vec<f64>,
    /// `fire` or `damped` (the paper's damped MD).
    pub preparation: &'static str,
    pub dt: f64,
    /// Threshold on P after the sequence [k d0^(Δ−2)]; App. A's P_TH unless overridden.
    pub p_th: f64,
    pub fss: FssPlan,
    pub grid: GridPlan,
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
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![64, 256],
                phi: vec![0.63, 0.635, 0.6375, 0.64, 0.6425, 0.645, 0.65, 0.655],
                seeds: 6,
                omega: 1e-2,
            },
            grid: GridPlan {
                n: 256,
                phi: vec![0.66, 0.68, 0.70],
                gamma0: vec![1e-3, 1e-2, 3e-2, 1e-1],
                seeds: 2,
                omega: 1e-3,
                cycles: 1,
            },
            differences: vec![
                "Delta = 1 only (the paper: Delta = 1 and 3/2)".into(),
                "N = 64, 256 for the finite-size scaling, 6 seeds per (N, phi) (paper: 1000, 4000, 16000); N = 256 for the collapse grid (paper: 16000)".into(),
                "omega tau = 1e-2 for the appendix's sequence, 1e-3 for the grid (paper: 1e-4)".into(),
                "FIRE packings (paper: damped MD)".into(),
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
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![256, 1000, 2000],
                phi: vec![0.63, 0.635, 0.6375, 0.64, 0.6425, 0.645, 0.65, 0.655],
                seeds: 6,
                omega: 1e-2,
            },
            grid: GridPlan {
                n: 1000,
                phi: vec![0.647, 0.652, 0.66, 0.67, 0.69],
                gamma0: log_grid(1e-4, 1e-1, 7),
                seeds: 3,
                omega: 1e-3,
                cycles: 1,
            },
            differences: vec![
                "N = 256, 1000, 2000 for the finite-size scaling, 6 seeds per (N, phi) cell (paper: 1000, 4000, 16000); N = 1000 for the collapse grid (paper: 16000)".into(),
                "omega tau = 1e-2 for the appendix's amplitude sequence, 1e-3 for the collapse grid (paper: 1e-4 for both; the paper says G depends little on omega for gamma0 <= 1e-2)".into(),
                "FIRE packings (paper: damped MD)".into(),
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
            dt: 0.2,
            p_th: P_TH,
            fss: FssPlan {
                n: vec![1000, 4000, 16000],
                phi: vec![0.645, 0.6475, 0.649, 0.65, 0.6525, 0.655],
                seeds: 8,
                omega: 1e-4,
            },
            grid: GridPlan {
                n: 16000,
                phi: vec![0.650, 0.652, 0.655, 0.660, 0.670],
                gamma0: log_grid(1e-5, 1.0, 11),
                seeds: 4,
                omega: 1e-4,
                cycles: 1,
            },
            differences: vec![
                "none intended: N = 16000, FSS at N = 1000, 4000, 16000, omega tau = 1e-4, damped MD; the number of seeds (8 per FSS cell, 4 per grid cell) is this preset's choice".into(),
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

    /// Only `k` seeds per cell of the collapse grid (a documented reduction, k >= 1).
    pub fn with_grid_seeds(mut self, k: u64) -> Result<Self, ReproduceError> {
        if k < 1 {
            return Err(ReproduceError::GridSeeds(k));
        }
        if k != self.grid.seeds {
            self.differences.push(format!(
                "--grid-seeds {k}: {k} seed(s) per (phi, gamma0) cell of the collapse grid (the preset's own: {})",
                self.grid.seeds
            ));
        }
        self.grid.seeds = k;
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
        let prep = match self.preparation {
            "damped" => {
                "method = \"damped\"\nke_threshold = 1e-14\ndrag = 0.01\nmax_steps = 2000000\n"
            }
            _ => "method = \"fire\"\nke_threshold = 1e-14\nforce_tolerance = 1e-12\n",
        };
        format!(
            "[scene]\nname = \"{}\"\nn = {n}\nphi = {phi}\ndelta = {delta}\nk = 1.0\neta = 1.0\ndt = {}\nseed = 1\n\n[scene.preparation]\n{prep}\n[scene.output]\nsample_every = 100\n\n",
            self.name, self.dt
        )
    }

    fn list(v: &[f64]) -> String {
        let s: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        format!("[{}]", s.join(", "))
    }

    /// The FSS sweep file of law Δ (the appendix's sequence, `sequence = true`).
    pub fn fss_sweep(&self, delta: f64) -> String {
        let f = &self.fss;
        let mut t = format!(
            "name = \"{}_fss_{}\"\nsequence = true\n\n",
            self.name,
            law(delta)
        );
        t += &self.scene_table(delta, f.n[0], f.phi[0]);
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
            g.seeds
        );
        t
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

    /// Our value ± error of a quantity named as in [`paper_values`].
    pub fn ours(&self, q: &str) -> Option<(f64, f64)> {
        match q {
            "phi_J" => self.phi_j(),
            "alpha" => self.jam.as_ref().ok()?.fit.get("alpha"),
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

/// The appendix's last stage (γ0 = 1e-4) of every sequence run: P there decides "jammed".
fn last_stage(rows: Vec<RunRow>) -> Vec<RunRow> {
    let last = SEQUENCE[SEQUENCE.len() - 1];
    rows.into_iter()
        .filter(|r| (r.gamma0 - last).abs() <= 1e-9 * last)
        .collect()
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
}

/// Run (or resume) every sweep of the preset into `out/<label>` and analyse them.
pub fn run(preset: &Preset, plan: &RunPlan) -> Result<Vec<LawResult>, ReproduceError> {
    let sweeps = preset.manifests()?;
    for (label, m) in &sweeps {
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
        let fss_rows = last_stage(table("fss")?);
        let grid_rows = table("grid")?;
        let jam = jamming::fit_table(&fss_rows, preset.p_th).map_err(|e| e.to_string());
        let mut lr = LawResult {
            delta: d,
            fss_rows,
            grid_rows,
            jam,
            scaling: None,
            missing,
        };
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

/// Provenance of a report.
pub struct Provenance {
    pub commit: String,
    pub engine: String,
    pub lammps: String,
    pub cpu: String,
    pub threads: String,
    pub wall_s: f64,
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
    let _ = writeln!(r, "| wall time | {:.1} s |", prov.wall_s);
    let atom: u64 = preset.atom_steps()?;
    let _ = writeln!(r, "| shear atom-steps | {atom:.3e} |", atom = atom as f64);
    let _ = writeln!(r, "\n## Preparation protocol\n");
    let _ = writeln!(
        r,
        "{} packings (`preparation.method = \"{}\"`), Δt = {} τ; the appendix's amplitude sequence γ0 = 1, 0.1, 1e-3, 1e-4 (one cosine cycle each at ωτ = {}) on one packing per seed, jammed if P of the last stage > P_th = {:e} k d0^(Δ−2); φ_J and α by Eqs. (f_scale), (F:eq) over N = {:?}, φ = {:?}, {} seeds per cell. Collapse grid: N = {}, ωτ = {}, {} cycle(s) per run (G′ of the first cycle, the paper's choice), φ = {:?}, γ0 = {:?}, {} seeds per cell, each from its own fresh packing. The collapse uses the φ_J measured here, never the paper's.\n",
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
        "| quantity | Δ | paper | ours | agree |\n|---|---|---|---|---|"
    );
    for (q, d, pv, pe) in paper_values() {
        let ours = laws.iter().find(|l| l.delta == d).and_then(|l| {
            if q.contains("rho(s)") {
                None
            } else {
                l.ours(q)
            }
        });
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
        let our_s = if q.contains("rho(s)") {
            "not measured by this command (needs every-step avalanche runs)".to_string()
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
        let _ = writeln!(r, "| {q} | {d} | {pe_s} | {our_s} | {verdict} |");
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
    }
    let _ = writeln!(r, "## Not produced by this command yet\n");
    let _ = writeln!(
        r,
        "Figs. conf (broken bonds), st_ga (S against γ), hist (ρ(s)), the elastic–plastic model's F and G(γ0), the mean-field histogram; beyond the paper: G′ against ω and against N, G′ at the smallest γ0 against the Hessian G_lr, first-cycle against later-cycle G′. Each has a library function or CLI verb (`avalanches`, `contacts`, `model`, `modulus`), but the presets do not run them yet."
    );
    let p = dir.join("REPORT.md");
    write_string_atomic(&p, &r).map_err(io_err(&p))?;
    Ok(p)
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
        s.figure(&dir.join(format!("G_scale_{lw}.png")))?;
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
        assert_eq!(Preset::paper().atom_steps().unwrap(), 2 * (fss + grid));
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
}
