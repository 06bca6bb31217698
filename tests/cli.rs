//! The command line: bad input, outputs of a run, determinism across thread counts.
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

#[test]
fn bad_inputs_give_their_specific_error_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut seen = 0;
    for entry in std::fs::read_dir("tests/fixtures/bad").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} lacks an `# expect:` first line", path.display()));
        let out = dir.path().join(path.file_stem().unwrap());
        for verb in ["run", "info"] {
            let o = bin()
                .arg(verb)
                .arg(&path)
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{verb} {}: succeeded", path.display());
            assert_ne!(
                o.status.code(),
                Some(101),
                "{verb} {}: panicked: {err}",
                path.display()
            );
            assert!(
                !err.contains("panicked"),
                "{verb} {}: {err}",
                path.display()
            );
            assert!(
                err.contains(expect),
                "{verb} {}: stderr `{err}` lacks `{expect}`",
                path.display()
            );
        }
        assert!(
            !out.exists(),
            "{}: output folder created for bad input",
            path.display()
        );
        seen += 1;
    }
    assert!(seen >= 10, "only {seen} bad fixtures");
    let o = bin().args(["run", "no/such/scene.toml"]).output().unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("cannot read scene file no/such/scene.toml")
    );
}

const SMALL: &str = r#"
name = "small"
n = 256
phi = 0.66
seed = 3
[preparation]
method = "damped"
drag = 0.01
[[stage]]
protocol = "cosine"
gamma0 = 1e-3
omega = 0.05
cycles = 2
warmup = 1
[[stage]]
protocol = "sine"
gamma0 = 1e-2
omega = 0.1
[output]
sample_every = 5
"#;

#[test]
fn run_writes_every_output_with_units() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SMALL).unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("atom-steps/s"), "{stdout}");
    // Not a terminal: progress comes as plain lines, in order, while the run goes on.
    let stderr = String::from_utf8_lossy(&o.stderr);
    let at = |needle: &str| {
        stderr
            .find(needle)
            .unwrap_or_else(|| panic!("no `{needle}` in {stderr}"))
    };
    assert!(
        at("preparing the packing") < at("prepared: ")
            && at("prepared: ") < at("stage 1 from step")
    );
    assert!(at("stage 1 from step") < at("shear 100 %"), "{stderr}");
    for f in [
        "packing.data",
        "trace.csv",
        "cycles.csv",
        "summary.json",
        "final.data",
        "snapshots.lammpstrj",
        "trace.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.contains("partial"), "left-over temporary {name}");
    }
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.contains("# units: reduced, m = k = d0 = 1"));
    let header = trace.lines().find(|l| !l.starts_with('#')).unwrap();
    assert!(
        header.starts_with(
            "step,t[tau],gamma[1],gamma_dot[1/tau],S[k*d0^(Delta-2)],P[k*d0^(Delta-2)]"
        ),
        "{header}"
    );
    let cycles = std::fs::read_to_string(out.join("cycles.csv")).unwrap();
    assert_eq!(
        cycles.lines().filter(|l| !l.starts_with('#')).count(),
        1 + 3,
        "{cycles}"
    );
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(js["engine"], "granshear");
    assert_eq!(js["stages"].as_array().unwrap().len(), 2);
    let g = js["stages"][0]["g_storage"].as_f64().unwrap();
    assert!(g > 0.0 && g.is_finite(), "G' = {g}");
    assert!(js["timing"]["atom_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(js["preparation"]["pressure"].as_f64().unwrap() > 1e-6);
    // The stage mean leaves out the warm-up cycle: it equals cycle 1 of stage 0.
    let rows: Vec<Vec<String>> = cycles
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows[0][12], "true");
    let g1: f64 = rows[1][6].parse().unwrap();
    println!(
        "cycle 1 G' {g1:e} vs stage mean {g:e}: diff {:e}",
        (g1 - g).abs()
    );
    assert!((g1 - g).abs() <= 1e-15 * g.abs(), "{g1} vs {g}");
    // The run table reads back through the analysis' own reader: one row per stage.
    let runs = granshear::io::table::read_run_table(&out.join("runs.csv")).unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0].g_storage, Some(g));
    assert_eq!(runs[1].protocol, "sine");
    // The nominal phi of the scene groups samples; the measured one is recorded beside it.
    let phi_nominal: f64 = SMALL
        .lines()
        .find_map(|l| l.strip_prefix("phi = "))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(runs[0].phi_nominal, Some(phi_nominal));
    assert!((runs[0].phi - phi_nominal).abs() < 1e-12, "{}", runs[0].phi);
    // The final configuration reads back.
    let d = granshear::io::data::read_data(&out.join("final.data")).unwrap();
    assert_eq!(d.system.n(), 256);
    assert!(d.velocities.is_some());
}

#[test]
fn info_prints_box_and_cost() {
    let o = bin()
        .args(["info", "scenes/paper_hooke.toml"])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        s.contains("N = 16000") && s.contains("L = ") && s.contains("atom-steps"),
        "{s}"
    );
    assert!(
        s.contains("estimated shear time: ")
            && s.contains("(stated: README Performance")
            && s.contains("estimated preparation time: at most"),
        "{s}"
    );
    let o = bin()
        .args(["info", "scenes/paper_hooke.toml", "--speed", "1e7"])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("at 1.000e7 atom-steps/s (given by --speed)"),
        "{s}"
    );
}

#[test]
fn one_and_two_threads_give_bit_identical_traces() {
    // Large enough (4000 grains = 63 chunks of 64, at least 24 chunks per task) that every
    // parallel loop is split between the two threads.
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("t.toml");
    std::fs::write(
        &scene,
        "name = \"threads\"\nn = 4000\nphi = 0.66\nseed = 9\n[preparation]\nmethod = \"damped\"\ndrag = 0.01\n\
         [[stage]]\nprotocol = \"sine\"\ngamma0 = 0.05\nomega = 0.05\n[output]\nsample_every = 1\nplots = false\n",
    )
    .unwrap();
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("out{threads}"));
        let o = bin()
            .env("RAYON_NUM_THREADS", threads)
            .arg("run")
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("({threads} threads")));
        outs.push(out);
    }
    for f in ["trace.csv", "final.data", "packing.data", "cycles.csv"] {
        let a = std::fs::read(outs[0].join(f)).unwrap();
        let b = std::fs::read(outs[1].join(f)).unwrap();
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    assert!(
        Path::new(&outs[0])
            .join("trace.csv")
            .metadata()
            .unwrap()
            .len()
            > 10_000
    );
}
