//! Stored LAMMPS references (validation/reference/): the regression half of the
//! validation, which runs without LAMMPS.
//!
//! One TOML file per case holds LAMMPS' output (S, P, KE every `stride` steps, G′ and G″
//! of the whole trace, the restitution coefficient of a collision) for each seed, with
//! its provenance: the LAMMPS version line, a deck hash (FNV-1a 64 of the exact deck
//! text, hook, include file, data file and every non-path `-var`), the granshear commit
//! that wrote it and the date. The data files (packings relaxed by granshear, the
//! collision) are stored beside it under `data/`, named by the FNV-1a 64 of their bytes.
//!
//! - [`write_references`] (`granshear validate --write-reference`) runs LAMMPS and writes
//!   them;
//! - [`compare_references`] (`granshear validate --reference`) runs granshear's
//!   LAMMPS-order mode on the stored data and compares with the stored output, with the
//!   targets of the live comparison; a data file or deck that is not the one the
//!   reference was made from is a failure that names the case;
//! - [`reproduce_references`] reruns the pinned LAMMPS on the same inputs and compares
//!   with what is stored, value by value (tests/validation_reference_lammps.rs).
//!
//! Cases: for every registered model with a LAMMPS equivalent (registry defaults), the
//! collision of the two-grain stage and a small packing (N = [`REF_N`], φ = 0.66, cosine,
//! ωτ = [`REF_OMEGA`], Δt = 0.2) at small amplitude γ₀ = 1e-5 (seed 1) and at large
//! amplitude γ₀ = 1e-2 (seeds 1–8); plus the LAMMPS-order cases of `validate --quick`
//! (N = 256, ωτ = 1e-2). Smaller than the live cases so that the stored files stay small.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::two_grain::{self, COLLISION_DT, DIAMETERS};
use super::{
    base_scene, cases, deck_params, granshear_run, io_err, lammps_run, model_label, paired,
    Amplitude, Case, Paired, Traces, ValidateError,
};
use crate::io::data::{read_data, write_data};
use crate::lammps::coeffs_include;
use crate::lammps::deck::{DECK, EMPTY_HOOK};
use crate::md::contact::{ContactModel, ContactSpec};
use crate::run::scene::IntegratorKind;
use crate::shear::protocol::Waveform;

/// Version of the reference file layout.
pub const FORMAT: u32 = 1;
/// Grains of the reference packings.
pub const REF_N: usize = 64;
/// ωτ of the reference packings (628 steps a cycle at Δt = 0.2).
pub const REF_OMEGA: f64 = 0.05;
/// Time step of the packing cases.
pub const DT: f64 = 0.2;

/// Targets of the live comparison (validation/REPORT.md), applied to the stored rows.
pub const SMALL_DS: f64 = 1e-6;
pub const SMALL_DP: f64 = 1e-8;
pub const SMALL_DG: f64 = 1e-6;

/// FNV-1a 64 (the hash tests/golden.rs uses): a change detector, not a signature.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn hex(h: u64) -> String {
    format!("{h:016x}")
}

/// One reference case and the stride of its stored rows.
#[derive(Debug, Clone)]
pub struct RefCase {
    pub case: Case,
    pub stride: usize,
}

fn kind_name(k: Amplitude) -> &'static str {
    match k {
        Amplitude::Small => "small",
        Amplitude::Large => "large",
        Amplitude::TwoGrain => "two_grain",
    }
}

fn kind_of(s: &str) -> Option<Amplitude> {
    match s {
        "small" => Some(Amplitude::Small),
        "large" => Some(Amplitude::Large),
        "two_grain" => Some(Amplitude::TwoGrain),
        _ => None,
    }
}

/// The reference packing case of a model.
fn packing_case(spec: &ContactSpec, g0: f64, kind: Amplitude, seeds: Vec<u64>) -> Case {
    Case {
        name: format!("{}_cosine_phi0.66_g{g0:e}_n{REF_N}", model_label(spec)),
        contact: spec.clone(),
        protocol: Waveform::Cosine,
        phi: 0.66,
        gamma0: g0,
        omega: REF_OMEGA,
        n: REF_N,
        kind,
        seeds,
        convergence: false,
    }
}

/// Every reference case (module docs).
pub fn reference_cases() -> Vec<RefCase> {
    let mut v = Vec::new();
    for model in ContactModel::all().into_iter().filter(|m| m.in_lammps()) {
        let spec = ContactSpec::with_defaults(model);
        v.push(RefCase {
            case: two_grain::collision_case(&spec),
            stride: 4,
        });
        v.push(RefCase {
            case: packing_case(&spec, 1e-5, Amplitude::Small, vec![1]),
            stride: 8,
        });
        v.push(RefCase {
            case: packing_case(&spec, 1e-2, Amplitude::Large, (1..=8).collect()),
            stride: 32,
        });
    }
    for case in cases(false) {
        v.push(RefCase { case, stride: 32 });
    }
    v
}

/// Who wrote a reference, with what.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Provenance {
    /// `lmp -h` version line.
    pub lammps: String,
    pub granshear_version: String,
    /// `git rev-parse HEAD` of the tree that wrote it, "+dirty" when src/ or
    /// lammps_inputs/ differed from that commit.
    pub granshear_commit: String,
    pub date: String,
    pub command: String,
}

/// One seed of a reference case.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RefSeed {
    pub seed: u64,
    /// Data file, relative to the reference folder.
    pub data: String,
    /// FNV-1a 64 of the data file's bytes.
    pub data_hash: String,
    /// FNV-1a 64 of deck + hook + include file + data file + `-var`s ([`deck_hash`]).
    pub deck_hash: String,
    /// G′, G″ of LAMMPS' whole trace (`granshear analyze`); NaN for a collision.
    pub g_storage: f64,
    pub g_loss: f64,
    /// Restitution √(KE_end/KE_0) of a collision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// `step S P KE` every `stride` steps, shortest round-trip decimals.
    pub rows: Vec<String>,
}

/// A reference file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RefFile {
    pub format: u32,
    pub case: String,
    /// two_grain | small | large.
    pub kind: String,
    pub model: String,
    pub coeffs: String,
    pub protocol: String,
    pub phi: f64,
    pub gamma0: f64,
    pub omega: f64,
    pub dt: f64,
    pub n: usize,
    pub steps: u64,
    pub stride: usize,
    pub units: String,
    pub provenance: Provenance,
    pub seeds: Vec<RefSeed>,
}

fn dt_of(case: &Case) -> f64 {
    if case.kind == Amplitude::TwoGrain {
        COLLISION_DT
    } else {
        DT
    }
}

/// The deck hash of one run: the deck, the hook, the include file, the data file and
/// every `-var` that is not a path (paths differ from machine to machine).
pub fn deck_hash(case: &Case, coeffs: &str, data: &str) -> String {
    let p = deck_params(
        case,
        Path::new("d"),
        Path::new("c"),
        dt_of(case),
        true,
        Path::new("."),
        PathBuf::from("h"),
    );
    let vars = format!(
        "law={} gamma0={} omega={} steps={} protocol={} dt={} every={} skin={} sllod_force={} ramp={} flip={} dump_every={}",
        p.model.normal.info().lammps.map_or("none", |l| l.deck_law),
        p.gamma0,
        p.omega,
        p.steps,
        p.protocol.name(),
        p.dt,
        p.every,
        p.skin,
        p.sllod_force,
        p.ramp,
        p.flip,
        p.dump_every
    );
    let mut all = Vec::new();
    for (tag, text) in [
        ("deck", DECK),
        ("hook", EMPTY_HOOK),
        ("coeffs", coeffs),
        ("data", data),
        ("vars", vars.as_str()),
    ] {
        all.extend_from_slice(tag.as_bytes());
        all.push(0);
        all.extend_from_slice(text.as_bytes());
        all.push(0);
    }
    hex(fnv1a64(&all))
}

fn steps_of(case: &Case) -> u64 {
    deck_params(
        case,
        Path::new("d"),
        Path::new("c"),
        dt_of(case),
        true,
        Path::new("."),
        PathBuf::from("h"),
    )
    .steps
}

fn git_commit() -> String {
    let run = |args: &[&str]| std::process::Command::new("git").args(args).output().ok();
    let head = run(&["rev-parse", "HEAD"])
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let dirty = run(&["diff", "--quiet", "HEAD", "--", "src", "lammps_inputs"])
        .map(|o| !o.status.success())
        .unwrap_or(false);
    if dirty {
        head + "+dirty"
    } else {
        head
    }
}

fn row_text(step: usize, t: &Traces) -> String {
    format!("{step} {:e} {:e} {:e}", t.s[step], t.p[step], t.ke[step])
}

/// Stored rows back as (step, S, P, KE).
fn parse_rows(file: &RefFile, seed: &RefSeed) -> Result<Vec<(usize, f64, f64, f64)>, String> {
    seed.rows
        .iter()
        .map(|r| {
            let w: Vec<&str> = r.split_whitespace().collect();
            let num = |s: &str| s.parse::<f64>().map_err(|_| s.to_string());
            match w.as_slice() {
                [k, s, p, ke] => Ok((
                    k.parse::<usize>().map_err(|_| k.to_string())?,
                    num(s)?,
                    num(p)?,
                    num(ke)?,
                )),
                _ => Err(r.clone()),
            }
        })
        .collect::<Result<_, _>>()
        .map_err(|bad| {
            format!(
                "{}: seed {}: row {bad:?} is not `step S P KE`",
                file.case, seed.seed
            )
        })
}

/// The data file text of one seed of a case: the collision, or the packing granshear
/// relaxes (FIRE), as `validate` prepares it.
fn make_data(case: &Case, seed: u64, work: &Path) -> Result<String, ValidateError> {
    if case.kind == Amplitude::TwoGrain {
        return Ok(two_grain::collision_data());
    }
    let scene = base_scene(case, seed)
        .validate()
        .map_err(|e| ValidateError::Other(e.to_string()))?;
    let (eng, _) = crate::run::prepare(&scene, &mut |_| {})?;
    let p = work.join(format!("{}_s{seed}.data", case.name));
    // The title names only what the packing depends on (FIRE relaxes the elastic energy
    // alone), so that the models sharing a normal sub-model share the data file.
    let ni = case.contact.model.normal.info();
    let coeffs: Vec<String> = ni
        .coeffs
        .iter()
        .zip(&case.contact.normal_coeffs)
        .map(|(c, v)| format!("{} = {v}", c.name))
        .collect();
    write_data(
        &p,
        &eng.sys,
        None,
        &format!(
            "granshear validation packing: N = {}, phi = {}, seed {seed}, normal {} ({}), relaxed by FIRE",
            case.n,
            case.phi,
            ni.name,
            coeffs.join(", ")
        ),
    )
    .map_err(io_err(&p))?;
    std::fs::read_to_string(&p).map_err(io_err(&p))
}

/// The include file of a case for the data file at `path`.
fn coeffs_for(case: &Case, data: &Path) -> Result<String, ValidateError> {
    let diam = if case.kind == Amplitude::TwoGrain {
        DIAMETERS.to_vec()
    } else {
        read_data(data)
            .map_err(|e| ValidateError::Other(e.to_string()))?
            .system
            .species_diameters
    };
    Ok(coeffs_include(&case.contact, &diam)?)
}

const UNITS: &str = "lj reduced: m = k = d0 = 1, tau = sqrt(m d0^(1-Delta)/k); S, P [k d0^(Delta-2)], KE [k d0^(1+Delta)], G', G'' [k d0^(Delta-2)]";

/// Run LAMMPS on every reference case (those whose name contains `filter`) and write
/// the references into `dir` (progress to `log`).
pub fn write_references(
    dir: &Path,
    work: &Path,
    lmp: &Path,
    filter: Option<&str>,
    log: &mut dyn FnMut(&str),
) -> Result<usize, ValidateError> {
    let data_dir = dir.join("data");
    std::fs::create_dir_all(&data_dir).map_err(io_err(&data_dir))?;
    std::fs::create_dir_all(work).map_err(io_err(work))?;
    // Absolute: LAMMPS runs in its own working directory.
    let dir = &std::fs::canonicalize(dir).map_err(io_err(dir))?;
    let work = &std::fs::canonicalize(work).map_err(io_err(work))?;
    let prov = Provenance {
        lammps: crate::lammps::deck::lammps_version(lmp),
        granshear_version: crate::run::ENGINE_VERSION.to_string(),
        granshear_commit: git_commit(),
        date: super::report::now_utc(),
        command: "granshear validate --write-reference".into(),
    };
    let mut written = 0;
    for rc in reference_cases() {
        let case = &rc.case;
        if filter.is_some_and(|f| !case.name.contains(f)) {
            continue;
        }
        let steps = steps_of(case);
        let mut seeds = Vec::new();
        for &seed in &case.seeds {
            let text = make_data(case, seed, work)?;
            let hash = hex(fnv1a64(text.as_bytes()));
            let rel = format!("data/{hash}.data");
            let data = dir.join(&rel);
            if !data.is_file() {
                crate::io::atomic::write_string_atomic(&data, &text).map_err(io_err(&data))?;
            }
            let coeffs = coeffs_for(case, &data)?;
            let run_dir = work.join(&case.name).join(format!("seed{seed}"));
            std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
            let cpath = run_dir.join("coeffs.in");
            std::fs::write(&cpath, &coeffs).map_err(io_err(&cpath))?;
            let (tr, gs, gl) = lammps_run(
                case,
                &data,
                &cpath,
                dt_of(case),
                true,
                &run_dir.join("lammps"),
                lmp,
            )?;
            let n = (steps as usize).min(tr.s.len());
            let rows = (0..n)
                .step_by(rc.stride)
                .map(|k| row_text(k, &tr))
                .collect();
            seeds.push(RefSeed {
                seed,
                data: rel,
                data_hash: hash,
                deck_hash: deck_hash(case, &coeffs, &text),
                g_storage: gs,
                g_loss: gl,
                restitution: (case.kind == Amplitude::TwoGrain)
                    .then(|| (tr.ke[n - 1] / tr.ke[0]).sqrt()),
                rows,
            });
        }
        let file = RefFile {
            format: FORMAT,
            case: case.name.clone(),
            kind: kind_name(case.kind).into(),
            model: case.contact.model.to_string(),
            coeffs: case.contact.coeffs_in_words(),
            protocol: case.protocol.name().into(),
            phi: case.phi,
            gamma0: case.gamma0,
            omega: case.omega,
            dt: dt_of(case),
            n: case.n,
            steps,
            stride: rc.stride,
            units: UNITS.into(),
            provenance: prov.clone(),
            seeds,
        };
        let text =
            toml::to_string_pretty(&file).map_err(|e| ValidateError::Other(e.to_string()))?;
        let head = format!(
            "# granshear validation reference: LAMMPS' output for case {} (written by `{}`; do not edit: regenerate).\n# Units: {UNITS}.\n",
            case.name, prov.command
        );
        let path = dir.join(format!("{}.toml", case.name));
        crate::io::atomic::write_string_atomic(&path, &(head + &text)).map_err(io_err(&path))?;
        log(&format!("wrote {}", path.display()));
        written += 1;
    }
    Ok(written)
}

/// Every reference file of `dir`, sorted by name.
pub fn read_references(dir: &Path) -> Result<Vec<RefFile>, ValidateError> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(ValidateError::Other(format!(
            "no reference files (*.toml) in {}: run `granshear validate --write-reference`",
            dir.display()
        )));
    }
    paths
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).map_err(io_err(p))?;
            toml::from_str::<RefFile>(&text)
                .map_err(|e| ValidateError::Other(format!("reference {}: {e}", p.display())))
        })
        .collect()
}

/// The case a reference file describes, with the registry's default coefficients (which
/// must be the coefficients it was written with).
fn case_of(file: &RefFile) -> Result<Case, String> {
    let model = ContactModel::parse(&file.model).map_err(|e| e.to_string())?;
    let spec = ContactSpec::with_defaults(model);
    if spec.coeffs_in_words() != file.coeffs {
        return Err(format!(
            "coefficients {:?} are not the registry defaults of {model} ({:?})",
            file.coeffs,
            spec.coeffs_in_words()
        ));
    }
    let kind = kind_of(&file.kind).ok_or_else(|| format!("unknown kind {:?}", file.kind))?;
    let protocol = match file.protocol.as_str() {
        "cosine" => Waveform::Cosine,
        "sine" => Waveform::Sine,
        p => return Err(format!("unknown protocol {p:?}")),
    };
    Ok(Case {
        name: file.case.clone(),
        contact: spec,
        protocol,
        phi: file.phi,
        gamma0: file.gamma0,
        omega: file.omega,
        n: file.n,
        kind,
        seeds: file.seeds.iter().map(|s| s.seed).collect(),
        convergence: false,
    })
}

/// Check that a seed's inputs are the ones its reference was made from; returns the
/// data file's path and the include file text.
fn check_inputs(
    dir: &Path,
    file: &RefFile,
    case: &Case,
    seed: &RefSeed,
) -> Result<(PathBuf, String), String> {
    let data = dir.join(&seed.data);
    let text = std::fs::read_to_string(&data)
        .map_err(|e| format!("seed {}: data file {}: {e}", seed.seed, data.display()))?;
    let h = hex(fnv1a64(text.as_bytes()));
    if h != seed.data_hash {
        return Err(format!(
            "seed {}: data file {} has hash {h}, the reference was made from {}",
            seed.seed, seed.data, seed.data_hash
        ));
    }
    let coeffs = coeffs_for(case, &data).map_err(|e| e.to_string())?;
    let dh = deck_hash(case, &coeffs, &text);
    if dh != seed.deck_hash {
        return Err(format!(
            "seed {}: deck hash {dh} differs from the reference's {} (deck, include file or -var changed since it was written: regenerate with --write-reference)",
            seed.seed, seed.deck_hash
        ));
    }
    if steps_of(case) != file.steps {
        return Err(format!(
            "{} steps now, {} when written",
            steps_of(case),
            file.steps
        ));
    }
    Ok((data, coeffs))
}

/// granshear against one stored reference.
#[derive(Debug, Clone, Serialize)]
pub struct RefComparison {
    pub case: String,
    pub kind: String,
    pub seeds: usize,
    /// Over the stored rows and the seeds: max|ΔS|/max|S|, max|ΔP|/P (a collision:
    /// max|ΔP|/max|P|), |ΔG′|/G′ (packings), max|ΔKE|/KE₀ (a packing: /max KE) and
    /// |Δe| (collision).
    pub ds_rel: f64,
    pub dp_rel: f64,
    pub dg_rel: f64,
    pub dke_rel: f64,
    pub de: f64,
    /// Large amplitude: the paired G′ test over the seeds.
    pub paired: Option<Paired>,
    pub pass: bool,
    /// Why it failed, when it did (a changed input, a difference above its target).
    pub problems: Vec<String>,
}

impl RefComparison {
    fn failed(file: &RefFile, why: String) -> Self {
        Self {
            case: file.case.clone(),
            kind: file.kind.clone(),
            seeds: file.seeds.len(),
            ds_rel: f64::NAN,
            dp_rel: f64::NAN,
            dg_rel: f64::NAN,
            dke_rel: f64::NAN,
            de: f64::NAN,
            paired: None,
            pass: false,
            problems: vec![why],
        }
    }
}

/// Differences of one trace against the stored rows.
struct RowDiff {
    ds: f64,
    dp: f64,
    dke: f64,
}

fn row_diff(
    rows: &[(usize, f64, f64, f64)],
    t: &Traces,
    collision: bool,
) -> Result<RowDiff, String> {
    let mut d = RowDiff {
        ds: 0.0,
        dp: 0.0,
        dke: 0.0,
    };
    let (mut smax, mut pmax) = (0.0f64, 0.0f64);
    // A collision's KE against its initial value; a packing starts at rest, so against
    // the largest.
    let ke0 = if collision {
        rows.first().map_or(1.0, |r| r.3)
    } else {
        rows.iter().fold(0.0f64, |m, r| m.max(r.3.abs()))
    };
    for &(k, s, p, ke) in rows {
        if k >= t.s.len() {
            return Err(format!(
                "stored step {k} beyond granshear's {} steps",
                t.s.len()
            ));
        }
        smax = smax.max(s.abs());
        pmax = pmax.max(p.abs());
        d.ds = d.ds.max((t.s[k] - s).abs());
        d.dp = if collision {
            d.dp.max((t.p[k] - p).abs())
        } else {
            d.dp.max((t.p[k] - p).abs() / p.abs())
        };
        d.dke = d.dke.max((t.ke[k] - ke).abs() / ke0);
    }
    d.ds /= smax;
    if collision {
        d.dp /= pmax;
    }
    Ok(d)
}

/// Compare granshear (LAMMPS-order mode) with every stored reference in `dir` whose
/// case name contains `filter`; nothing here runs LAMMPS.
pub fn compare_references(
    dir: &Path,
    work: &Path,
    filter: Option<&str>,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<RefComparison>, ValidateError> {
    std::fs::create_dir_all(work).map_err(io_err(work))?;
    let mut out = Vec::new();
    for file in read_references(dir)? {
        if filter.is_some_and(|f| !file.case.contains(f)) {
            continue;
        }
        let r = compare_one(dir, work, &file);
        log(&format!(
            "{}: max|dS|/max|S| {:.2e}, |dP|/P {:.2e}, |dG'|/G' {:.2e}{}",
            r.case,
            r.ds_rel,
            r.dp_rel,
            r.dg_rel,
            if r.pass {
                String::new()
            } else {
                format!(" FAILED: {}", r.problems.join("; "))
            }
        ));
        out.push(r);
    }
    Ok(out)
}

fn compare_one(dir: &Path, work: &Path, file: &RefFile) -> RefComparison {
    let case = match case_of(file) {
        Ok(c) => c,
        Err(e) => return RefComparison::failed(file, e),
    };
    let collision = case.kind == Amplitude::TwoGrain;
    let mut r = RefComparison::failed(file, String::new());
    r.problems.clear();
    r.ds_rel = 0.0;
    r.dp_rel = 0.0;
    r.dg_rel = 0.0;
    r.dke_rel = 0.0;
    r.de = 0.0;
    let mut pairs = Vec::new();
    for seed in &file.seeds {
        let (data, _) = match check_inputs(dir, file, &case, seed) {
            Ok(x) => x,
            Err(e) => return RefComparison::failed(file, e),
        };
        let rows = match parse_rows(file, seed) {
            Ok(x) => x,
            Err(e) => return RefComparison::failed(file, e),
        };
        let run_dir = work.join(&file.case).join(format!("seed{}", seed.seed));
        let g = match granshear_run(
            &case,
            &data,
            file.dt,
            IntegratorKind::Lammps,
            true,
            &run_dir,
        ) {
            Ok(g) => g,
            Err(e) => return RefComparison::failed(file, format!("seed {}: {e}", seed.seed)),
        };
        let d = match row_diff(&rows, &g.0, collision) {
            Ok(d) => d,
            Err(e) => return RefComparison::failed(file, format!("seed {}: {e}", seed.seed)),
        };
        r.ds_rel = r.ds_rel.max(d.ds);
        r.dp_rel = r.dp_rel.max(d.dp);
        r.dke_rel = r.dke_rel.max(d.dke);
        if collision {
            let n = (file.steps as usize).min(g.0.ke.len());
            let e = (g.0.ke[n - 1] / g.0.ke[0]).sqrt();
            r.de = r.de.max((e - seed.restitution.unwrap_or(f64::NAN)).abs());
        } else {
            r.dg_rel = r
                .dg_rel
                .max(((g.1 - seed.g_storage) / seed.g_storage).abs());
            pairs.push((g.1, seed.g_storage));
        }
    }
    let tol = |what: &str, v: f64, t: f64, probs: &mut Vec<String>| {
        // NaN fails too.
        if v.is_nan() || v > t {
            probs.push(format!("{what} = {v:.3e} > {t:e}"));
        }
    };
    let mut probs = Vec::new();
    match case.kind {
        Amplitude::TwoGrain => {
            tol(
                "max|dS|/max|S|",
                r.ds_rel,
                two_grain::COLLISION_TRACE_TOL,
                &mut probs,
            );
            tol(
                "max|dP|/max|P|",
                r.dp_rel,
                two_grain::COLLISION_TRACE_TOL,
                &mut probs,
            );
            tol(
                "max|dKE|/KE0",
                r.dke_rel,
                two_grain::COLLISION_TRACE_TOL,
                &mut probs,
            );
            tol("|de|", r.de, two_grain::COLLISION_E_TOL, &mut probs);
        }
        Amplitude::Small => {
            tol("max|dS|/max|S|", r.ds_rel, SMALL_DS, &mut probs);
            tol("max|dP|/P", r.dp_rel, SMALL_DP, &mut probs);
            tol("|dG'|/G'", r.dg_rel, SMALL_DG, &mut probs);
        }
        Amplitude::Large => {
            let p = paired(&pairs);
            if !p.pass {
                probs.push(format!(
                    "paired G' test: mean {:.3e}, s.e. {:.3e} over {} seeds",
                    p.mean, p.se, p.n
                ));
            }
            r.paired = Some(p);
        }
    }
    r.pass = probs.is_empty();
    r.problems = probs;
    r
}

/// The pinned LAMMPS rerun on a reference's inputs against what is stored.
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    pub case: String,
    /// Stored values (S, P, KE of every stored row, G′, G″, e) that differ from the rerun.
    pub values: usize,
    pub differing: usize,
    /// Largest relative difference over them (0: bit for bit).
    pub max_rel: f64,
    pub problems: Vec<String>,
}

/// Rerun LAMMPS on every stored reference (name containing `filter`) and compare.
pub fn reproduce_references(
    dir: &Path,
    work: &Path,
    lmp: &Path,
    filter: Option<&str>,
) -> Result<Vec<Reproduction>, ValidateError> {
    std::fs::create_dir_all(work).map_err(io_err(work))?;
    let dir = &std::fs::canonicalize(dir).map_err(io_err(dir))?;
    let work = &std::fs::canonicalize(work).map_err(io_err(work))?;
    let mut out = Vec::new();
    for file in read_references(dir)? {
        if filter.is_some_and(|f| !file.case.contains(f)) {
            continue;
        }
        let mut rep = Reproduction {
            case: file.case.clone(),
            values: 0,
            differing: 0,
            max_rel: 0.0,
            problems: Vec::new(),
        };
        let case = match case_of(&file) {
            Ok(c) => c,
            Err(e) => {
                rep.problems.push(e);
                out.push(rep);
                continue;
            }
        };
        for seed in &file.seeds {
            let (data, coeffs) = match check_inputs(dir, &file, &case, seed) {
                Ok(x) => x,
                Err(e) => {
                    rep.problems.push(e);
                    continue;
                }
            };
            let rows = match parse_rows(&file, seed) {
                Ok(x) => x,
                Err(e) => {
                    rep.problems.push(e);
                    continue;
                }
            };
            let run_dir = work.join(&file.case).join(format!("seed{}", seed.seed));
            std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
            let cpath = run_dir.join("coeffs.in");
            std::fs::write(&cpath, &coeffs).map_err(io_err(&cpath))?;
            let (tr, gs, gl) = lammps_run(
                &case,
                &data,
                &cpath,
                file.dt,
                true,
                &run_dir.join("lammps"),
                lmp,
            )?;
            let mut cmp = |a: f64, b: f64| {
                rep.values += 1;
                if a.to_bits() != b.to_bits() && !(a.is_nan() && b.is_nan()) {
                    rep.differing += 1;
                    rep.max_rel = rep.max_rel.max(((a - b) / b).abs());
                }
            };
            for &(k, s, p, ke) in &rows {
                if k >= tr.s.len() {
                    cmp(f64::INFINITY, s);
                    continue;
                }
                cmp(tr.s[k], s);
                cmp(tr.p[k], p);
                cmp(tr.ke[k], ke);
            }
            cmp(gs, seed.g_storage);
            cmp(gl, seed.g_loss);
            if let Some(e) = seed.restitution {
                let n = (file.steps as usize).min(tr.ke.len());
                cmp((tr.ke[n - 1] / tr.ke[0]).sqrt(), e);
            }
        }
        out.push(rep);
    }
    Ok(out)
}
