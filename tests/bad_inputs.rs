//! Hostile files, one fixture per case (tests/fixtures/bad/{data,dump,trace}/): each verb
//! that reads the file exits ≠ 0 with the message that names the line, the field, the value
//! and the allowed range, never panics or aborts (exit 101 / 134), and leaves no output
//! folder. Data files and traces carry their expected message on the first line
//! (`# expect: …`, a title or a comment to the readers); dumps cannot, so theirs are below.
//! Scene fixtures are in tests/cli.rs. Also: a plot that fails costs no data.
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granshear"))
}

fn fixtures(dir: &str, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(Path::new("tests/fixtures/bad").join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(ext))
        .collect();
    v.sort();
    v
}

fn first_line_expect(p: &Path) -> String {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| panic!("{} lacks an `# expect:` first line", p.display()))
        .to_string()
}

/// Run `args` with `--out OUT`, expect failure with `expect` in stderr and no OUT.
fn refused(args: &[&str], path: &Path, expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .args(args)
        .arg(path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let what = format!("{} {}", args.join(" "), path.display());
    assert!(!o.status.success(), "{what}: succeeded");
    assert!(
        o.status.code() == Some(2),
        "{what}: exit {:?} (panic or abort): {err}",
        o.status.code()
    );
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert!(
        err.contains(&path.display().to_string()),
        "{what}: stderr `{err}` does not name the file"
    );
    assert!(
        err.contains(expect),
        "{what}: stderr `{err}` lacks `{expect}`"
    );
    assert!(!out.exists(), "{what}: output folder created for bad input");
}

#[test]
fn bad_data_files_are_refused_by_modulus_with_their_message() {
    let files = fixtures("data", "data");
    assert!(files.len() >= 12, "{} data fixtures", files.len());
    for p in files {
        refused(&["modulus"], &p, &first_line_expect(&p));
    }
}

#[test]
fn bad_traces_are_refused_by_analyze_with_their_message() {
    let files = fixtures("trace", "trace");
    assert!(files.len() >= 9, "{} trace fixtures", files.len());
    for p in files {
        refused(&["analyze"], &p, &first_line_expect(&p));
    }
}

#[test]
fn bad_dumps_are_refused_by_contacts_with_their_message() {
    let expect: &[(&str, &str)] = &[
        (
            "duplicate_id",
            "line 11: atom id 1 appears twice in the frame",
        ),
        ("empty", "line 1: no frames (expected `ITEM: TIMESTEP`)"),
        (
            "huge_count",
            "line 4: atom count 99999999999999: allowed 0 ..= 1, the lines left after ITEM: ATOMS",
        ),
        ("inf_box", "line 6: `inf`: allowed a finite number"),
        (
            "inverted_box",
            "line 7: box edge ly = -10: allowed a finite number > 0",
        ),
        ("missing_box", "line 4: atom count 2: allowed 0 ..= 0"),
        (
            "missing_diameter",
            "line 9: ATOMS needs a `diameter` (or `radius`) column",
        ),
        (
            "nan",
            "line 10: column `y` = `nan`: allowed a finite number",
        ),
        ("negative_diameter", "line 10: diameter -1: allowed > 0"),
        (
            "negative_timestep",
            "line 2: timestep `-3`: allowed an integer >= 0",
        ),
        (
            "not_periodic",
            "line 5: boundary `ff pp pp`: only fully periodic boxes (pp pp pp)",
        ),
        ("truncated", "line 4: atom count 2: allowed 0 ..= 1"),
        (
            "wrong_count",
            "line 11: 5 values for the 6 columns of ITEM: ATOMS (line 9)",
        ),
    ];
    let files = fixtures("dump", "lammpstrj");
    assert_eq!(
        files.len(),
        expect.len(),
        "one expectation per dump fixture"
    );
    for p in files {
        let stem = p.file_stem().unwrap().to_str().unwrap();
        let (_, msg) = expect
            .iter()
            .find(|(n, _)| *n == stem)
            .unwrap_or_else(|| panic!("no expectation for {stem}"));
        refused(&["contacts"], &p, msg);
    }
}

#[test]
fn the_issue_repro_huge_atom_count_is_a_message_not_an_abort() {
    // Issue 14: `99999999999999 atoms` aborted `contacts` and `modulus` with an OOM abort.
    refused(
        &["modulus"],
        Path::new("tests/fixtures/bad/data/huge_count.data"),
        "`99999999999999 atoms`, but the file has only 11 lines",
    );
    refused(
        &["contacts"],
        Path::new("tests/fixtures/bad/dump/huge_count.lammpstrj"),
        "atom count 99999999999999",
    );
}

#[test]
fn a_scene_without_stage_does_not_validate() {
    use granshear::run::scene::Scene;
    let e = Scene::from_toml("n = 64\nphi = 0.66\n", Path::new("x.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.toml")
            && e.contains("`stage` = none")
            && e.contains("at least one [[stage]]"),
        "{e}"
    );
}

const TINY: &str = r#"
name = "tiny"
n = 64
phi = 0.7
[species]
diameters = [0.8, 1.0]
[[stage]]
gamma0 = 1e-2
omega = 0.1
[output]
sample_every = 40
"#;

/// Outputs first, pictures second: when trace.png cannot be written (here its name is
/// taken by a folder), the run still succeeds with every data file, the summary carries
/// the warning, stderr says it, and no partial picture is left.
#[test]
fn a_plot_that_fails_is_a_warning_and_costs_no_data() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("tiny.toml");
    std::fs::write(&scene, TINY).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("trace.png").join("blocker")).unwrap();
    let o = bin()
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("warning: trace.png not drawn"), "{err}");
    for f in [
        "trace.csv",
        "cycles.csv",
        "runs.csv",
        "summary.json",
        "final.data",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let js = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(
        js.contains("\"warnings\"") && js.contains("trace.png not drawn"),
        "{js}"
    );
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.contains("partial"), "left-over temporary {name}");
    }
}

/// The font is compiled in: with fontconfig pointed at an empty configuration the run
/// draws trace.png all the same (a PNG of plausible size: text and axes, not a blank).
#[test]
fn plots_draw_without_system_fonts() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("tiny.toml");
    std::fs::write(&scene, TINY).unwrap();
    let conf = dir.path().join("fonts.conf");
    std::fs::write(
        &conf,
        "<?xml version=\"1.0\"?>\n<fontconfig></fontconfig>\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .env("FONTCONFIG_FILE", &conf)
        .env("FONTCONFIG_PATH", dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("warning"), "{err}");
    let png = std::fs::read(out.join("trace.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 20_000, "trace.png is only {} bytes", png.len());
}
