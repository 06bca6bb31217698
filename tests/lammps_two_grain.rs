//! Two-grain checks inside the real LAMMPS (issue 3): for every type pair of the default
//! four-species mix and both contact laws, LAMMPS' `pair granular` force on two overlapping
//! grains (known overlap, known relative velocity) must equal the paper's
//! f = (k δ^Δ − η v_n) n_ij (Eqs. Fel, Fdis) to 1e-12 relative, and its virial must be
//! Σ r_ij,a f_ij,b / V (the convention of Eq. S:calc with V = L³).
//!
//! The LAMMPS binary is `$GRANSHEAR_LMP`, else `<repo>/.venv/bin/lmp` (installed by
//! `scripts/install-lammps`). If it is missing the test FAILS: a skipped LAMMPS comparison
//! is not a pass.
//!
//! Fixtures: `tests/fixtures/lammps/two_grain_*.data` (made by `make_fixtures.py` there);
//! coefficients: the shipped include files `lammps_inputs/coeffs/{hooke,hertz}_4species.in`,
//! so this also checks the coefficient files the decks use.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use granshear::md::contact::{ContactModel, ContactSpec, Normal};
use granshear::validate::two_grain;

const K: f64 = 1.0; // the coefficient files are written for k = 1, η = 1
const ETA: f64 = 1.0;
const REL_TOL: f64 = 1e-12;
/// with the positions LAMMPS used (after its lamda round trip) the force is round-off exact
const ROUNDOFF_TOL: f64 = 1e-14;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The LAMMPS executable; panics (test failure) with instructions when it is missing.
fn lmp() -> PathBuf {
    let p = match std::env::var_os("GRANSHEAR_LMP") {
        Some(s) if !s.is_empty() => PathBuf::from(s),
        _ => repo().join(".venv/bin/lmp"),
    };
    assert!(
        p.is_file(),
        "LAMMPS executable not found at {} — run scripts/install-lammps (or set GRANSHEAR_LMP). \
         A skipped LAMMPS comparison is not a pass.",
        p.display()
    );
    p
}

#[derive(Debug, Clone)]
struct Grain {
    ty: usize,
    d: f64,
    x: [f64; 3],
    v: [f64; 3],
}

#[derive(Debug)]
struct DataFile {
    lo: [f64; 3],
    hi: [f64; 3],
    xy: f64,
    grains: Vec<Grain>,
}

/// Minimal reader of the granshear/LAMMPS data format (atom_style sphere).
fn read_data(path: &Path) -> DataFile {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    let mut xy = 0.0;
    let mut atoms: HashMap<usize, Grain> = HashMap::new();
    let mut section = "";
    for line in text.lines().skip(1) {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |s: &str| s.parse::<f64>().unwrap_or_else(|e| panic!("{s}: {e}"));
        match w.as_slice() {
            [a, b, "xlo", "xhi"] => (lo[0], hi[0]) = (num(a), num(b)),
            [a, b, "ylo", "yhi"] => (lo[1], hi[1]) = (num(a), num(b)),
            [a, b, "zlo", "zhi"] => (lo[2], hi[2]) = (num(a), num(b)),
            [a, _, _, "xy", "xz", "yz"] => xy = num(a),
            [_, "atoms"] | [_, "atom", "types"] => {}
            ["Atoms"] => section = "atoms",
            ["Velocities"] => section = "vel",
            _ if section == "atoms" => {
                let id: usize = w[0].parse().unwrap();
                atoms.insert(
                    id,
                    Grain {
                        ty: w[1].parse().unwrap(),
                        d: num(w[2]),
                        x: [num(w[4]), num(w[5]), num(w[6])],
                        v: [0.0; 3],
                    },
                );
            }
            _ if section == "vel" => {
                let id: usize = w[0].parse().unwrap();
                atoms.get_mut(&id).expect("velocity of unknown atom").v =
                    [num(w[1]), num(w[2]), num(w[3])];
            }
            _ => panic!("{}: unexpected line {line:?}", path.display()),
        }
    }
    let mut ids: Vec<usize> = atoms.keys().copied().collect();
    ids.sort();
    DataFile {
        lo,
        hi,
        xy,
        grains: ids.iter().map(|i| atoms[i].clone()).collect(),
    }
}

/// x_1 − x_2 under the minimum image of the tilted periodic box (tilt xy only).
fn min_image(data: &DataFile, a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    let l = [
        data.hi[0] - data.lo[0],
        data.hi[1] - data.lo[1],
        data.hi[2] - data.lo[2],
    ];
    let mut d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let kz = (d[2] / l[2]).round();
    d[2] -= kz * l[2];
    let ky = (d[1] / l[1]).round();
    d[1] -= ky * l[1];
    d[0] -= ky * data.xy;
    let kx = (d[0] / l[0]).round();
    d[0] -= kx * l[0];
    d
}

/// The image of `b` nearest to `a` built the way LAMMPS builds ghost atoms in a triclinic
/// box: lamda = H⁻¹(x − lo), shift lamda by whole periods, x = H lamda + lo. Returns a − image.
fn lammps_image(data: &DataFile, a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    let h = [
        data.hi[0] - data.lo[0],
        data.hi[1] - data.lo[1],
        data.hi[2] - data.lo[2],
    ];
    let h_inv5 = -data.xy / (h[0] * h[1]);
    let d = [b[0] - data.lo[0], b[1] - data.lo[1], b[2] - data.lo[2]];
    let lam = [d[0] / h[0] + h_inv5 * d[1], d[1] / h[1], d[2] / h[2]];
    // integer shifts of the minimum image
    let mi = min_image(data, a, b);
    let direct = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let ky = ((direct[1] - mi[1]) / h[1]).round();
    let kz = ((direct[2] - mi[2]) / h[2]).round();
    let kx = ((direct[0] - mi[0] - ky * data.xy) / h[0]).round();
    let l = [lam[0] + kx, lam[1] + ky, lam[2] + kz];
    let img = [
        h[0] * l[0] + data.xy * l[1] + data.lo[0],
        h[1] * l[1] + data.lo[1],
        h[2] * l[2] + data.lo[2],
    ];
    [a[0] - img[0], a[1] - img[1], a[2] - img[2]]
}

struct Expected {
    f1: [f64; 3],
    virial: [f64; 6], // xx yy zz xy xz yz, divided by V
    delta: f64,
    vn: f64,
}

/// The paper's force on grain 1 (Eqs. Fel + Fdis): (k δ^Δ − η v_n) n, n = r_12/|r_12|,
/// v_n = (v_1 − v_2)·n; Δ = 1 (Hooke) or 3/2 (Hertz).
fn expected(data: &DataFile, law: &str) -> Expected {
    expected_with(
        data,
        law,
        min_image(data, &data.grains[0].x, &data.grains[1].x),
    )
}

fn expected_with(data: &DataFile, law: &str, r12: [f64; 3]) -> Expected {
    let (g1, g2) = (&data.grains[0], &data.grains[1]);
    let r = (r12[0] * r12[0] + r12[1] * r12[1] + r12[2] * r12[2]).sqrt();
    let n = [r12[0] / r, r12[1] / r, r12[2] / r];
    let delta = 0.5 * (g1.d + g2.d) - r;
    assert!(delta > 0.0, "fixture grains do not overlap");
    let vn: f64 = (0..3).map(|a| (g1.v[a] - g2.v[a]) * n[a]).sum();
    let fel = match law {
        "hooke" => K * delta,
        "hertz" => K * delta.powf(1.5),
        _ => unreachable!(),
    };
    let fmag = fel - ETA * vn;
    let f1 = [fmag * n[0], fmag * n[1], fmag * n[2]];
    let vol = (data.hi[0] - data.lo[0]) * (data.hi[1] - data.lo[1]) * (data.hi[2] - data.lo[2]);
    let p = |a: usize, b: usize| r12[a] * f1[b] / vol;
    Expected {
        f1,
        virial: [p(0, 0), p(1, 1), p(2, 2), p(0, 1), p(0, 2), p(1, 2)],
        delta,
        vn,
    }
}

/// LAMMPS' `run 0` of a fixture: the library's, which `granshear validate`'s two-grain
/// stage runs for every registered model.
fn run_lammps(dir: &Path, data: &Path, coeffs: &Path) -> two_grain::Run0 {
    two_grain::run0(&lmp(), dir, data, coeffs)
        .unwrap_or_else(|e| panic!("LAMMPS run 0 on {}: {e}", data.display()))
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn check_fixture(file: &str, law: &str) -> f64 {
    let data_path = repo().join("tests/fixtures/lammps").join(file);
    let coeffs = repo().join(format!("lammps_inputs/coeffs/{law}_4species.in"));
    let data = read_data(&data_path);
    let exp = expected(&data, law);
    let dir = tempfile::tempdir().unwrap();
    let res = run_lammps(dir.path(), &data_path, &coeffs);
    let a1 = &res.atoms[&1];
    let a2 = &res.atoms[&2];
    let f1 = [a1["fx"], a1["fy"], a1["fz"]];
    let f2 = [a2["fx"], a2["fy"], a2["fz"]];
    let fscale = norm(&exp.f1);
    let err_f1 = norm(&[f1[0] - exp.f1[0], f1[1] - exp.f1[1], f1[2] - exp.f1[2]]) / fscale;
    let err_f2 = norm(&[f2[0] + exp.f1[0], f2[1] + exp.f1[1], f2[2] + exp.f1[2]]) / fscale;
    let vscale = exp.virial.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err_v = (0..6)
        .map(|i| (res.virial[i] - exp.virial[i]).abs())
        .fold(0.0, f64::max)
        / vscale;
    // The same formula evaluated at the positions LAMMPS actually used: its setup maps every
    // atom of a triclinic box to lamda coordinates and back, which moves coordinates by an
    // ulp or two; with those positions the force law itself must hold to round-off.
    let mut used = DataFile {
        lo: data.lo,
        hi: data.hi,
        xy: data.xy,
        grains: data.grains.clone(),
    };
    for (g, a) in used.grains.iter_mut().zip([a1, a2]) {
        g.x = [a["x"], a["y"], a["z"]];
    }
    // LAMMPS keeps the pair once, as (1, image of 2) or (2, image of 1): try both images
    let (x1, x2) = (used.grains[0].x, used.grains[1].x);
    let r_a = lammps_image(&used, &x1, &x2);
    let r_b = lammps_image(&used, &x2, &x1);
    let err_used = [(r_a, 1.0), (r_b, -1.0)]
        .iter()
        .map(|(r, sign)| {
            let r12 = [sign * r[0], sign * r[1], sign * r[2]];
            let e = expected_with(&used, law, r12);
            norm(&[f1[0] - e.f1[0], f1[1] - e.f1[1], f1[2] - e.f1[2]]) / fscale
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "{file:28} {law}: delta = {:.4e}, v_n = {:+.3e}, |f| = {:.6e}, rel err f1 = {err_f1:.2e}, \
         f2 = {err_f2:.2e}, virial = {err_v:.2e}; at LAMMPS' positions {err_used:.2e}; \
         masses - 1 = {:.1e} {:.1e}",
        exp.delta,
        exp.vn,
        fscale,
        a1["mass"] - 1.0,
        a2["mass"] - 1.0
    );
    assert!(
        err_f1 <= REL_TOL,
        "{file} {law}: force on grain 1 {f1:?} vs analytic {:?}",
        exp.f1
    );
    assert!(
        err_f2 <= REL_TOL,
        "{file} {law}: force on grain 2 {f2:?} vs analytic -{:?}",
        exp.f1
    );
    assert!(
        err_v <= REL_TOL,
        "{file} {law}: virial {:?} vs analytic {:?}",
        res.virial,
        exp.virial
    );
    assert!(
        err_used <= ROUNDOFF_TOL,
        "{file} {law}: force law at LAMMPS' positions: {err_used:e}"
    );
    for (g, a) in data.grains.iter().zip([a1, a2]) {
        assert_eq!(a["type"], g.ty as f64, "{file}: type");
        assert_eq!(a["radius"], 0.5 * g.d, "{file}: radius is not d/2");
        assert!(
            (a["mass"] - 1.0).abs() <= 4.0 * f64::EPSILON,
            "{file}: mass {} != 1",
            a["mass"]
        );
    }
    err_f1.max(err_f2).max(err_v)
}

fn fixtures() -> Vec<String> {
    let mut v = vec![];
    for i in 1..=4 {
        for j in i..=4 {
            v.push(format!("two_grain_{i}_{j}.data"));
        }
    }
    v
}

#[test]
fn lammps_is_installed_and_pinned() {
    let out = Command::new(lmp())
        .arg("-h")
        .output()
        .expect("could not run lmp -h");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("22 Jul 2025"),
        "LAMMPS is not the pinned 22 Jul 2025 release"
    );
    assert!(
        text.contains("GRANULAR"),
        "LAMMPS lacks the GRANULAR package"
    );
}

#[test]
fn two_grain_hooke_every_type_pair() {
    let worst = fixtures()
        .iter()
        .map(|f| check_fixture(f, "hooke"))
        .fold(0.0, f64::max);
    println!("hooke: worst relative error {worst:.2e}");
}

#[test]
fn two_grain_hertz_every_type_pair() {
    let worst = fixtures()
        .iter()
        .map(|f| check_fixture(f, "hertz"))
        .fold(0.0, f64::max);
    println!("hertz: worst relative error {worst:.2e}");
}

#[test]
fn two_grain_through_tilted_boundary() {
    for law in ["hooke", "hertz"] {
        check_fixture("two_grain_tilted_1_4.data", law);
    }
}

/// The deck family runs end to end on a tiny system and writes the trace it documents:
/// header lines, one row per sampled step from step 0, 12 columns at full precision,
/// t = step·dt and γ(t) of the protocol, S = −Pxy consistent with the thermo output.
#[test]
fn deck_runs_and_writes_its_trace() {
    for (protocol, law) in [("cosine", "hooke"), ("sine", "hertz")] {
        let dir = tempfile::tempdir().unwrap();
        let trace = dir.path().join("trace.txt");
        let log = dir.path().join("log.lammps");
        let out = Command::new(lmp())
            .current_dir(repo())
            .args([
                "-in",
                "lammps_inputs/in.oscillatory_shear",
                "-screen",
                "none",
                "-nocite",
            ])
            .arg("-log")
            .arg(&log)
            .args([
                "-var",
                "data",
                "tests/fixtures/lammps/two_grain_tilted_1_4.data",
            ])
            .args(["-var", "law", law, "-var", "protocol", protocol])
            .args([
                "-var", "gamma0", "0.01", "-var", "omega", "0.5", "-var", "dt", "0.1",
            ])
            .args([
                "-var",
                "steps",
                "6",
                "-var",
                "every",
                "2",
                "-var",
                "thermo_every",
                "2",
            ])
            .arg("-var")
            .arg("out")
            .arg(&trace)
            .output()
            .expect("could not start LAMMPS");
        let log_text = fs::read_to_string(&log).unwrap_or_default();
        assert!(
            out.status.success(),
            "deck failed ({protocol}, {law}):\n{log_text}"
        );
        let text = fs::read_to_string(&trace).expect("no trace written");
        let head: Vec<&str> = text.lines().filter(|l| l.starts_with('#')).collect();
        assert_eq!(head.len(), 3, "three header lines expected:\n{text}");
        assert!(
            head[0].contains(&format!("protocol {protocol}"))
                && head[0].contains(&format!("law {law}"))
        );
        let rows: Vec<Vec<f64>> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split_whitespace().map(|s| s.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 4, "steps 0, 2, 4, 6 expected:\n{text}");
        // thermo columns: Step v_t v_gam Pxy Press KinEng v_ncontacts Xy
        let mut thermo: HashMap<i64, Vec<f64>> = HashMap::new();
        let mut in_thermo = false;
        for l in log_text.lines() {
            let w: Vec<&str> = l.split_whitespace().collect();
            if w.first() == Some(&"Step") {
                in_thermo = true;
            } else if w.first() == Some(&"Loop") {
                in_thermo = false;
            } else if in_thermo && w.len() == 8 {
                if let Ok(step) = w[0].parse::<i64>() {
                    thermo.insert(step, w[1..].iter().map(|s| s.parse().unwrap()).collect());
                }
            }
        }
        for r in &rows {
            assert_eq!(r.len(), 12, "12 columns expected: {r:?}");
            let step = r[0];
            assert_eq!(r[1], step * 0.1, "t = elapsed*dt");
            let wt = 0.5 * (step * 0.1);
            let gamma = match protocol {
                "cosine" => 0.01 * (1.0 - wt.cos()),
                _ => 0.01 * wt.sin(),
            };
            assert!(
                (r[2] - gamma).abs() <= 1e-15 * gamma.abs().max(1e-300),
                "gamma {} vs {gamma}",
                r[2]
            );
            let th = &thermo[&(step as i64)];
            assert_eq!(
                r[5], -th[2],
                "trace S must be -Pxy of thermo at step {step}"
            );
            assert_eq!(r[6], th[3], "trace P must be thermo press at step {step}");
            assert_eq!(r[7], th[4], "trace KE must be thermo ke at step {step}");
            assert_eq!(r[4], th[6], "trace xy must be thermo xy at step {step}");
            assert_eq!(r[8], 1.0, "the fixture has one contact");
        }
    }
}

/// The step-order spec (docs/lammps_step_order.md) reproduces LAMMPS bit for bit on the
/// experiments of lammps_inputs/experiments/step_order.py, and the wrong variants do not.
#[test]
fn step_order_spec_matches_lammps() {
    let out = Command::new("python3")
        .current_dir(repo())
        .arg("lammps_inputs/experiments/step_order.py")
        .env("GRANSHEAR_LMP", lmp())
        .output()
        .expect("could not run python3 lammps_inputs/experiments/step_order.py");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "step_order.py failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let spec_rows: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("LAMMPS order (spec)"))
        .collect();
    assert_eq!(spec_rows.len(), 4, "four scenarios expected:\n{text}");
    for row in &spec_rows {
        println!("{row}");
        let nums: Vec<f64> = row
            .split_whitespace()
            .skip(3)
            .take(6)
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(
            &nums[..4],
            &[0.0; 4],
            "positions, velocities, forces, tilt must be bitwise equal: {row}"
        );
        assert!(
            nums[4] <= 1e-14 && nums[5] <= 1e-14,
            "Pxy and KE to round-off: {row}"
        );
    }
    assert!(
        spec_rows[3].contains("y-wraps done by a flip: 1"),
        "flip scenario lost its crossing grain"
    );
    for row in text
        .lines()
        .filter(|l| l.contains("wrong: tilt_current") || l.contains("wrong: dashpot_full_step"))
    {
        let df: f64 = row.split_whitespace().nth(4).unwrap().parse().unwrap();
        println!("{row}");
        assert!(df > 1e-6, "a wrong variant matched LAMMPS: {row}");
    }
}

/// The library's contact force (the registry's sub-models, what the stage compares with
/// LAMMPS) is the paper's formula for the paper's laws, on every fixture.
#[test]
fn library_pair_force_is_the_papers_for_the_papers_laws() {
    for file in fixtures() {
        let data = read_data(&repo().join("tests/fixtures/lammps").join(&file));
        for (law, normal) in [("hooke", Normal::Hooke), ("hertz", Normal::Hertz)] {
            let exp = expected(&data, law);
            let r12 = min_image(&data, &data.grains[0].x, &data.grains[1].x);
            let vol =
                (data.hi[0] - data.lo[0]) * (data.hi[1] - data.lo[1]) * (data.hi[2] - data.lo[2]);
            let types = [data.grains[0].ty as u32, data.grains[1].ty as u32];
            let lib = two_grain::pair_force(
                &ContactSpec::paper(normal, K, ETA),
                types,
                r12,
                [data.grains[0].v, data.grains[1].v],
                vol,
            );
            let err = norm(&[0, 1, 2].map(|a| lib.f1[a] - exp.f1[a])) / norm(&exp.f1);
            // Measured 0 to 1.1e-16 (the same operations in another order).
            assert!(
                err <= 1e-14,
                "{file} {law}: library force {:?} vs paper {:?}",
                lib.f1,
                exp.f1
            );
        }
    }
}

/// The two-grain stage of `granshear validate --model` for every registered model with a
/// LAMMPS equivalent: the static force on every type pair and the head-on collision
/// against the pinned LAMMPS, at the stage's targets (≈100× the measured round-off,
/// src/validate/two_grain.rs). A model added to the registry is checked with no new test.
#[test]
fn two_grain_stage_every_registered_model() {
    let dir = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for model in ContactModel::all() {
        if !model.in_lammps() {
            println!("{model}: no LAMMPS equivalent, no two-grain stage");
            continue;
        }
        let spec = ContactSpec::with_defaults(model);
        let r = two_grain::run_stage(&spec, &lmp(), dir.path())
            .unwrap_or_else(|e| panic!("{model}: {e}"));
        let c = &r.collision;
        println!(
            "{model}: static |df|/|f| {:.2e} |dW|/|W| {:.2e}; collision dS {:.2e} dP {:.2e} dKE {:.2e} e {:.6} |de| {:.2e} (closed form {:?})",
            r.static_check.max_rel_force, r.static_check.max_rel_virial, c.ds_rel, c.dp_rel, c.dke_rel, c.e_lammps, c.de, c.e_closed
        );
        assert_eq!(r.static_check.pairs, 10, "{model}");
        // The grains do collide (the overdamped Hertz contacts are still creeping apart at
        // the end: up to 397 of 400 steps).
        assert!(
            c.contact_steps > 10,
            "{model}: contact over {} of {} steps",
            c.contact_steps,
            c.steps
        );
        assert!(r.pass, "{model}: two-grain stage missed a target: {r:?}");
        checked += 1;
    }
    assert!(checked >= 2);
}
