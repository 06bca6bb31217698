//! Refactors change no result: every shipped scene (scenes/*.toml), scaled down so the
//! suite stays fast, run through the CLI with both integrators, must reproduce the
//! trace.csv, cycles.csv and runs.csv recorded before the contact-model / pipeline
//! refactor (issue 9), byte for byte.
//!
//! Scaling: N = 128 grains, ωτ = 2e-2 (157 steps a cycle), `max_steps` and every other key
//! as shipped. For runs.csv only the columns the run table had when the hashes were
//! recorded are compared (later issues add columns, such as the contact model, that are
//! not results); trace.csv and cycles.csv are compared whole.
//!
//! To re-record after an intended change of results, run with `GRANSHEAR_GOLDEN_PRINT=1`
//! and `--nocapture`; the test prints the new table.

use std::path::Path;
use std::process::Command;

/// The run-table columns of the recorded hashes, in order.
const RUN_TABLE_COLUMNS: &[&str] = &[
    "phi",
    "gamma0",
    "delta",
    "n",
    "seed",
    "omega",
    "protocol",
    "g_storage",
    "g_loss",
    "pressure",
    "z",
    "g_storage_err",
    "cycles",
    "source",
];

/// (scene, integrator, file) → FNV-1a 64 of the bytes.
const GOLDEN: &[(&str, &str, &str, u64)] = &[
    ("paper_hertz", "sllod", "trace.csv", 0x5aa7ced93850a553),
    ("paper_hertz", "sllod", "cycles.csv", 0x8102ff45aa757f7e),
    ("paper_hertz", "sllod", "runs.csv", 0xcd229037813b45bd),
    ("paper_hertz", "lammps", "trace.csv", 0x37c5ee6f383a92e9),
    ("paper_hertz", "lammps", "cycles.csv", 0xb7b3c23ceec80158),
    ("paper_hertz", "lammps", "runs.csv", 0x07b69a7a6fc57c0e),
    ("paper_hooke", "sllod", "trace.csv", 0x3486f497b3dd845b),
    ("paper_hooke", "sllod", "cycles.csv", 0x62ca36ab311b3258),
    ("paper_hooke", "sllod", "runs.csv", 0xdc352644007a9e1a),
    ("paper_hooke", "lammps", "trace.csv", 0xb99d901539915d19),
    ("paper_hooke", "lammps", "cycles.csv", 0x776b4371df088faf),
    ("paper_hooke", "lammps", "runs.csv", 0xcf2cf7ffb6c1d39f),
    ("paper_sequence", "sllod", "trace.csv", 0x70aa1280d8b9061d),
    ("paper_sequence", "sllod", "cycles.csv", 0x3390cf7987f1b5f8),
    ("paper_sequence", "sllod", "runs.csv", 0x54130a8cf6e54194),
    ("paper_sequence", "lammps", "trace.csv", 0x4fb5f4403eace75d),
    ("paper_sequence", "lammps", "cycles.csv", 0x53b5e750b24a2e34),
    ("paper_sequence", "lammps", "runs.csv", 0x6f2d29cb3baaec4f),
    ("quick", "sllod", "trace.csv", 0x65b59c00b7fe3fb6),
    ("quick", "sllod", "cycles.csv", 0x25dd9d9c1c80cef3),
    ("quick", "sllod", "runs.csv", 0xedceb2540a83f0a4),
    ("quick", "lammps", "trace.csv", 0xabfd58bdcffe5843),
    ("quick", "lammps", "cycles.csv", 0x69b5e9237f882f83),
    ("quick", "lammps", "runs.csv", 0xa7efb1ae9ab01fab),
];

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// The scene text with N, ω and the integrator replaced (TOML rewritten through `toml`).
fn scaled(text: &str, integrator: &str) -> String {
    let mut v: toml::Table = text.parse().expect("shipped scene parses");
    v.insert("n".into(), toml::Value::Integer(128));
    v.insert("integrator".into(), toml::Value::String(integrator.into()));
    if let Some(toml::Value::Array(stages)) = v.get_mut("stage") {
        for s in stages {
            if let toml::Value::Table(t) = s {
                t.insert("omega".into(), toml::Value::Float(2e-2));
            }
        }
    }
    let out = v
        .entry("output")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = out {
        t.insert("sample_every".into(), toml::Value::Integer(5));
        t.insert("plots".into(), toml::Value::Boolean(false));
    }
    toml::to_string(&v).expect("scene serialises")
}

/// runs.csv reduced to the recorded columns (header and rows).
fn run_table_projection(text: &str) -> String {
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let idx: Vec<usize> = RUN_TABLE_COLUMNS
        .iter()
        .map(|c| {
            header
                .iter()
                .position(|h| h.split('[').next() == Some(*c))
                .unwrap_or_else(|| panic!("runs.csv lost column {c}"))
        })
        .collect();
    let mut out = RUN_TABLE_COLUMNS.join(",") + "\n";
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let row: Vec<&str> = idx.iter().map(|&i| f[i]).collect();
        out += &row.join(",");
        out.push('\n');
    }
    out
}

#[test]
fn shipped_scenes_reproduce_their_recorded_outputs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let mut names: Vec<_> = std::fs::read_dir(root.join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 4, "shipped scenes: {names:?}");
    let print = std::env::var_os("GRANSHEAR_GOLDEN_PRINT").is_some();
    let mut got = Vec::new();
    for path in &names {
        let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
        for integ in ["sllod", "lammps"] {
            let text = scaled(&std::fs::read_to_string(path).unwrap(), integ);
            let scene = tmp.path().join(format!("{stem}_{integ}.toml"));
            std::fs::write(&scene, text).unwrap();
            let out = tmp.path().join(format!("{stem}_{integ}"));
            let st = Command::new(env!("CARGO_BIN_EXE_granshear"))
                .args([
                    "run",
                    scene.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ])
                .env("RAYON_NUM_THREADS", "2")
                .output()
                .unwrap();
            assert!(
                st.status.success(),
                "{stem} {integ}: {}",
                String::from_utf8_lossy(&st.stderr)
            );
            for file in ["trace.csv", "cycles.csv", "runs.csv"] {
                let text = std::fs::read_to_string(out.join(file)).unwrap();
                let bytes = if file == "runs.csv" {
                    run_table_projection(&text)
                } else {
                    text
                };
                got.push((stem.clone(), integ, file, fnv1a(bytes.as_bytes())));
            }
        }
    }
    if print {
        for (s, i, f, h) in &got {
            println!("    (\"{s}\", \"{i}\", \"{f}\", 0x{h:016x}),");
        }
    }
    for (s, i, f, h) in &got {
        let want = GOLDEN
            .iter()
            .find(|g| g.0 == s && g.1 == *i && g.2 == *f)
            .unwrap_or_else(|| panic!("no recorded hash for {s} {i} {f}"));
        assert_eq!(*h, want.3, "{s} ({i}) {f} changed");
    }
}
