//! granshear against the stored LAMMPS references (validation/reference/), without
//! LAMMPS: `granshear validate --reference` passes for every stored case, every reference
//! case is stored, and a tampered reference or a changed input is caught and named.

use std::path::{Path, PathBuf};

use granshear::validate::reference::{compare_references, read_references, reference_cases};

fn refdir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("validation/reference")
}

#[test]
fn every_reference_case_is_stored_and_granshear_matches_it() {
    let work = tempfile::tempdir().unwrap();
    let files = read_references(&refdir()).expect("validation/reference");
    let mut want: Vec<String> = reference_cases().into_iter().map(|c| c.case.name).collect();
    want.sort();
    let mut have: Vec<String> = files.iter().map(|f| f.case.clone()).collect();
    have.sort();
    assert_eq!(
        have, want,
        "stored references differ from the reference cases (a new model? run `granshear validate --write-reference`)"
    );
    let res = granshear::md::par::on_pool(|| {
        compare_references(&refdir(), work.path(), None, &mut |l| println!("{l}"))
    })
    .unwrap();
    assert_eq!(res.len(), want.len());
    // Largest differences, (small amplitude and collisions, large amplitude).
    let mut m = [[0.0f64; 5]; 2];
    for r in &res {
        assert!(r.pass, "{}: {}", r.case, r.problems.join("; "));
        let k = usize::from(r.kind == "large");
        for (slot, v) in [r.ds_rel, r.dp_rel, r.dg_rel, r.dke_rel, r.de]
            .iter()
            .enumerate()
        {
            m[k][slot] = m[k][slot].max(*v);
        }
    }
    println!(
        "max [dS, dP, dG', dKE, de]: small and collision {:?}, large {:?}",
        m[0], m[1]
    );
    // Measured (docs/tests.md), held at ≈100× (the command's own targets are those of the
    // live comparison, 1e-6/1e-8/1e-6): small and collision max|dS|/max|S| 9.8e-13,
    // |dP|/P 3.3e-14, |dG'|/G' 6.4e-11, |dKE|/KE0 2.0e-10 (packings: / max KE), |de|
    // 6.9e-15; large amplitude (8 seeds, 628 steps: the traces do not part) 5.8e-11,
    // 3.8e-12, 4.6e-12, 4.6e-11.
    for (k, what, tol) in [
        (
            0,
            "small amplitude and collisions",
            [1e-10, 3e-12, 6e-9, 2e-8, 7e-13],
        ),
        (1, "large amplitude", [6e-9, 4e-10, 5e-10, 5e-9, 0.0]),
    ] {
        let names = ["max|dS|/max|S|", "|dP|/P", "|dG'|/G'", "|dKE|/KE0", "|de|"];
        for slot in 0..5 {
            assert!(
                m[k][slot] <= tol[slot],
                "{what}: {} = {:e} > {:e}",
                names[slot],
                m[k][slot],
                tol[slot]
            );
        }
    }
}

/// Copy the reference files of `cases` (and their data files) into `to`.
fn copy_cases(cases: &[&str], to: &Path) {
    std::fs::create_dir_all(to.join("data")).unwrap();
    for c in cases {
        let text = std::fs::read_to_string(refdir().join(format!("{c}.toml"))).unwrap();
        std::fs::write(to.join(format!("{c}.toml")), &text).unwrap();
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("data = \"") {
                let rel = rest.trim_end_matches('"');
                std::fs::copy(refdir().join(rel), to.join(rel)).unwrap();
            }
        }
    }
}

fn run(dir: &Path, work: &Path) -> Vec<granshear::validate::reference::RefComparison> {
    granshear::md::par::on_pool(|| compare_references(dir, work, None, &mut |l| println!("{l}")))
        .unwrap()
}

fn verdict<'a>(
    res: &'a [granshear::validate::reference::RefComparison],
    case: &str,
) -> &'a granshear::validate::reference::RefComparison {
    res.iter().find(|r| r.case == case).unwrap()
}

#[test]
fn a_tampered_reference_or_input_fails_and_names_its_case() {
    const PACK: &str = "hertz_cosine_phi0.66_g1e-5_n64";
    const TWO: &str = "hooke_two_grain";
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");

    // Untouched copies pass.
    let a = tmp.path().join("a");
    copy_cases(&[PACK, TWO], &a);
    let res = run(&a, &work);
    assert!(res.iter().all(|r| r.pass), "{res:?}");

    // One stored S value changed in its 7th significant digit: that case fails (S above
    // 1e-6 of max|S|), the other passes.
    let b = tmp.path().join("b");
    copy_cases(&[PACK, TWO], &b);
    let p = b.join(format!("{PACK}.toml"));
    let text = std::fs::read_to_string(&p).unwrap();
    let i = text.find("\"40 ").expect("row of step 40");
    let row_end = i + text[i..].find("\",").unwrap();
    let row: Vec<&str> = text[i + 1..row_end].split_whitespace().collect();
    let s: f64 = row[1].parse().unwrap();
    let new_row = format!("40 {:e} {} {}", s * (1.0 + 3e-6), row[2], row[3]);
    std::fs::write(&p, format!("{}\"{new_row}{}", &text[..i], &text[row_end..])).unwrap();
    let res = run(&b, &work);
    let r = verdict(&res, PACK);
    assert!(!r.pass, "tampered S passed: {r:?}");
    assert!(
        r.problems.iter().any(|m| m.contains("max|dS|/max|S|")),
        "{r:?}"
    );
    assert!(verdict(&res, TWO).pass);

    // A perturbed data file (one coordinate digit): the data hash names the case.
    let c = tmp.path().join("c");
    copy_cases(&[PACK, TWO], &c);
    let rel = std::fs::read_to_string(c.join(format!("{TWO}.toml")))
        .unwrap()
        .lines()
        .find_map(|l| {
            l.strip_prefix("data = \"")
                .map(|r| r.trim_end_matches('"').to_string())
        })
        .unwrap();
    let dp = c.join(&rel);
    let data = std::fs::read_to_string(&dp).unwrap();
    // z of grain 1 moved by 1e-9 of itself.
    let a0 = data.find("Atoms # sphere\n\n").unwrap() + "Atoms # sphere\n\n".len();
    let a1 = a0 + data[a0..].find('\n').unwrap();
    let mut w: Vec<String> = data[a0..a1].split_whitespace().map(String::from).collect();
    let z: f64 = w[6].parse().unwrap();
    w[6] = format!("{}", z * (1.0 + 1e-9));
    std::fs::write(
        &dp,
        format!("{}{}{}", &data[..a0], w.join(" "), &data[a1..]),
    )
    .unwrap();
    let res = run(&c, &work);
    let r = verdict(&res, TWO);
    assert!(
        !r.pass && r.problems.iter().any(|m| m.contains("data file")),
        "{r:?}"
    );
    assert!(verdict(&res, PACK).pass);

    // A deck hash that is not the one of these inputs (as after a change of the deck, an
    // include file or a -var): named as such.
    let d = tmp.path().join("d");
    copy_cases(&[PACK], &d);
    let p = d.join(format!("{PACK}.toml"));
    let text = std::fs::read_to_string(&p).unwrap();
    let i = text.find("deck_hash = \"").unwrap() + "deck_hash = \"".len();
    let flipped = if &text[i..i + 1] == "0" { "1" } else { "0" };
    std::fs::write(&p, format!("{}{flipped}{}", &text[..i], &text[i + 1..])).unwrap();
    let res = run(&d, &work);
    let r = verdict(&res, PACK);
    assert!(
        !r.pass && r.problems.iter().any(|m| m.contains("deck hash")),
        "{r:?}"
    );
}
