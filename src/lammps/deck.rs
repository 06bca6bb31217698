//! The deck family `lammps_inputs/in.oscillatory_shear`, its include files, and running it.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::io::data::fmt17;
use crate::md::contact::{ContactModel, ContactSpec, Damping};
use crate::shear::protocol::Waveform;

/// The deck, embedded so that `granshear lammps export` and `validate` can write it next to
/// the data they produce (the file in lammps_inputs/ is the source).
pub const DECK: &str = include_str!("../../lammps_inputs/in.oscillatory_shear");
/// The deck's default hook (nothing extra before `run`).
pub const EMPTY_HOOK: &str = include_str!("../../lammps_inputs/hooks/none.in");

#[derive(Debug, thiserror::Error)]
pub enum LammpsError {
    #[error(
        "LAMMPS executable not found (looked at $GRANSHEAR_LMP and {looked}): run scripts/install-lammps or set GRANSHEAR_LMP"
    )]
    NotFound { looked: String },
    #[error("running {cmd}")]
    Spawn {
        cmd: String,
        #[source]
        source: std::io::Error,
    },
    #[error("LAMMPS failed (exit {code:?}) running {cmd}; last lines of its log:\n{tail}")]
    Failed {
        cmd: String,
        code: Option<i32>,
        tail: String,
    },
    #[error("contact model {model} has no LAMMPS equivalent (its registry entry says so)")]
    NoEquivalent { model: String },
    #[error("reading LAMMPS trace {path}: {msg}")]
    Trace { path: String, msg: String },
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// The species/contact include file for LAMMPS types 1..=S with the given diameters:
/// `set type I diameter`, then `set type I density 1/(π/6 d³)` (mass 1; diameter first,
/// since `set density` uses the current volume), and one `pair_coeff` per type pair with
/// the normal and damping styles and arguments of the model's registry entries (for the
/// paper's laws `hooke k η` or `hertz k/√R_IJ η`, R_IJ = r_I r_J/(r_I + r_J), so that
/// LAMMPS' hertz force k_n √(R δ) δ is exactly k δ^{3/2}; docs/models.md lists every
/// mapping), `damping STYLE` (LAMMPS' default is viscoelastic, so it is always written) and
/// `tangential linear_nohistory 0 0` (frictionless); every number at 17 significant
/// digits. Same expressions, same order as docs/lammps.md §4. A model with no LAMMPS
/// equivalent is an error.
pub fn coeffs_include(spec: &ContactSpec, diameters: &[f64]) -> Result<String, LammpsError> {
    let model = spec.model;
    let (ln, ld) = match (model.normal.info().lammps, model.damping.info().lammps) {
        (Some(n), Some(d)) => (n, d),
        _ => {
            return Err(LammpsError::NoEquivalent {
                model: model.to_string(),
            })
        }
    };
    let mut s = String::new();
    s.push_str("# granshear species and contact coefficients for LAMMPS (include file)\n");
    // The paper's laws keep the header they always had (the shipped include files).
    let head = if model.damping == Damping::Velocity && spec.pairs.is_empty() {
        format!("law = {}", model.normal.name())
    } else {
        format!("model = {model}")
    };
    s.push_str(&format!(
        "# {head}, {}, types 1..{} = diameters {}\n",
        spec.coeffs_in_words_17(),
        diameters.len(),
        diameters
            .iter()
            .map(|d| fmt17(*d))
            .collect::<Vec<_>>()
            .join(" ")
    ));
    s.push_str(&format!(
        "# normal: {}; damping: {}; frictionless (no tangential force)\n",
        model.normal.info().doc,
        model.damping.info().doc
    ));
    s.push_str("pair_style granular\n");
    for (i, &d) in diameters.iter().enumerate() {
        let rho = 1.0 / (std::f64::consts::PI / 6.0 * d * d * d);
        s.push_str(&format!("set type {} diameter {}\n", i + 1, fmt17(d)));
        s.push_str(&format!("set type {} density {}\n", i + 1, fmt17(rho)));
    }
    for i in 0..diameters.len() {
        for j in i..diameters.len() {
            let (ri, rj) = (0.5 * diameters[i], 0.5 * diameters[j]);
            let (nc, dc) = spec.pair_coeffs(i as u32 + 1, j as u32 + 1);
            let args = (ln.args)(nc, ri, rj, (ld.damp)(dc));
            s.push_str(&format!(
                "pair_coeff {} {} {} {} damping {} tangential linear_nohistory 0 0\n",
                i + 1,
                j + 1,
                ln.style,
                args.iter().map(|x| fmt17(*x)).collect::<Vec<_>>().join(" "),
                ld.style
            ));
        }
    }
    Ok(s)
}

/// Every `-var` of one deck run.
#[derive(Debug, Clone)]
pub struct DeckParams {
    pub data: PathBuf,
    pub model: ContactModel,
    pub coeffs: PathBuf,
    pub gamma0: f64,
    pub omega: f64,
    pub steps: u64,
    pub protocol: Waveform,
    pub dt: f64,
    pub every: u64,
    pub out: PathBuf,
    pub skin: f64,
    pub sllod_force: bool,
    pub ramp: bool,
    pub flip: bool,
    pub hook: PathBuf,
    pub dump_every: u64,
    pub dump: PathBuf,
    pub final_data: Option<PathBuf>,
}

impl DeckParams {
    /// The `lmp` arguments: `-in DECK -var NAME VALUE ... -log LOG -screen none`.
    pub fn args(&self, deck: &Path, log: &Path) -> Vec<String> {
        let yn = |b: bool| if b { "yes" } else { "no" }.to_string();
        let p = |x: &Path| x.display().to_string();
        let mut v: Vec<(&str, String)> = vec![
            ("data", p(&self.data)),
            (
                "law",
                self.model
                    .normal
                    .info()
                    .lammps
                    .map_or("none", |l| l.deck_law)
                    .into(),
            ),
            ("coeffs", p(&self.coeffs)),
            // Shortest strings that read back as the same doubles (Rust's Display).
            ("gamma0", format!("{}", self.gamma0)),
            ("omega", format!("{}", self.omega)),
            ("steps", self.steps.to_string()),
            ("protocol", self.protocol.name().to_string()),
            ("dt", format!("{}", self.dt)),
            ("every", self.every.to_string()),
            ("out", p(&self.out)),
            ("skin", format!("{}", self.skin)),
            ("sllod_force", yn(self.sllod_force)),
            ("ramp", yn(self.ramp)),
            ("flip", yn(self.flip)),
            ("hook", p(&self.hook)),
            ("dump_every", self.dump_every.to_string()),
            ("dump", p(&self.dump)),
        ];
        if let Some(f) = &self.final_data {
            v.push(("write_final", "yes".into()));
            v.push(("final", p(f)));
        }
        let mut a = vec!["-in".to_string(), p(deck)];
        for (k, val) in v {
            a.push("-var".into());
            a.push(k.into());
            a.push(val);
        }
        a.extend([
            "-log".to_string(),
            p(log),
            "-screen".to_string(),
            "none".to_string(),
        ]);
        a
    }
}

/// The pinned LAMMPS: `$GRANSHEAR_LMP`, else `.venv/bin/lmp` in the current directory or
/// in the repository the granshear binary was built in.
pub fn find_lmp() -> Result<PathBuf, LammpsError> {
    if let Some(p) = std::env::var_os("GRANSHEAR_LMP").filter(|s| !s.is_empty()) {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Ok(std::fs::canonicalize(&p).unwrap_or(p));
        }
        return Err(LammpsError::NotFound {
            looked: p.display().to_string(),
        });
    }
    let candidates = [
        PathBuf::from(".venv/bin/lmp"),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/lmp"),
    ];
    for c in &candidates {
        if c.is_file() {
            // Absolute, since LAMMPS runs are started in their own working directories.
            return Ok(std::fs::canonicalize(c).unwrap_or_else(|_| c.clone()));
        }
    }
    Err(LammpsError::NotFound {
        looked: candidates
            .iter()
            .map(|c| c.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// The version line LAMMPS prints for `-h` (e.g. "22 Jul 2025 - Update 4").
pub fn lammps_version(lmp: &Path) -> String {
    let out = Command::new(lmp).arg("-h").output();
    match out {
        Ok(o) => {
            let s = String::from_utf8_lossy(&o.stdout);
            s.lines()
                .find(|l| l.contains("Large-scale Atomic/Molecular Massively Parallel Simulator"))
                .map(|l| {
                    l.trim()
                        .trim_start_matches(
                            "Large-scale Atomic/Molecular Massively Parallel Simulator - ",
                        )
                        .to_string()
                })
                .unwrap_or_else(|| "unknown".into())
        }
        Err(_) => "unknown".into(),
    }
}

/// Write the deck and the empty hook into `dir` (returns the deck path).
pub fn write_deck(dir: &Path) -> Result<(PathBuf, PathBuf), LammpsError> {
    let deck = dir.join("in.oscillatory_shear");
    let hook = dir.join("hook_none.in");
    for (p, text) in [(&deck, DECK), (&hook, EMPTY_HOOK)] {
        crate::io::atomic::write_string_atomic(p, text).map_err(|source| LammpsError::Io {
            path: p.display().to_string(),
            source,
        })?;
    }
    Ok((deck, hook))
}

/// Run one deck in `dir` (its working directory); fails with the end of the log.
pub fn run_lmp(
    lmp: &Path,
    dir: &Path,
    params: &DeckParams,
    deck: &Path,
    log: &Path,
) -> Result<(), LammpsError> {
    let args = params.args(deck, log);
    let cmd = format!("{} {}", lmp.display(), args.join(" "));
    let out = Command::new(lmp)
        .args(&args)
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|source| LammpsError::Spawn {
            cmd: cmd.clone(),
            source,
        })?;
    if !out.status.success() {
        let logp = if log.is_absolute() {
            log.to_path_buf()
        } else {
            dir.join(log)
        };
        let text = std::fs::read_to_string(&logp).unwrap_or_default()
            + &String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = text.lines().rev().take(15).collect();
        return Err(LammpsError::Failed {
            cmd,
            code: out.status.code(),
            tail: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        });
    }
    Ok(())
}

/// A shell-quoted command line for people (`granshear lammps export` prints it).
pub fn command_line(lmp: &str, args: &[String]) -> String {
    let q = |s: &str| {
        if s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=+:".contains(c))
        {
            s.to_string()
        } else {
            format!("'{}'", s.replace('\'', "'\\''"))
        }
    };
    std::iter::once(q(lmp))
        .chain(args.iter().map(|a| q(a)))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_match_the_shipped_include_files() {
        // Same numbers as lammps_inputs/coeffs/*_4species.in (written by the Python
        // reference tools/species_coeffs.py), line for line below the comments.
        for (law, file) in [
            (
                crate::md::contact::Normal::Hooke,
                include_str!("../../lammps_inputs/coeffs/hooke_4species.in"),
            ),
            (
                crate::md::contact::Normal::Hertz,
                include_str!("../../lammps_inputs/coeffs/hertz_4species.in"),
            ),
        ] {
            let ours =
                coeffs_include(&ContactSpec::paper(law, 1.0, 1.0), &[0.7, 0.8, 0.9, 1.0]).unwrap();
            let strip = |s: &str| {
                s.lines()
                    .filter(|l| !l.starts_with('#'))
                    .map(String::from)
                    .collect::<Vec<_>>()
            };
            assert_eq!(strip(&ours), strip(file), "{law:?}");
        }
    }
}
