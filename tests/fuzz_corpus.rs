//! Replays the fuzz corpus (fuzz/corpus/<target>/, minimised by `cargo fuzz cmin`) and
//! every input that ever crashed a reader (fuzz/regressions/<target>/) through the same
//! entry functions the fuzz targets call (`granshear::fuzz_entry`), on stable and without
//! a fuzzer. An input passes when the reader returns, Ok or a typed error; a panic fails
//! the test and names the file.
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use granshear::fuzz_entry;

fn replay(target: &str, entry: fn(&[u8])) {
    let mut n = 0;
    let mut failed = Vec::new();
    for dir in ["corpus", "regressions"] {
        let d = Path::new("fuzz").join(dir).join(target);
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut paths: Vec<_> = rd.map(|e| e.unwrap().path()).collect();
        paths.sort();
        for p in paths {
            let bytes = std::fs::read(&p).unwrap();
            n += 1;
            if catch_unwind(AssertUnwindSafe(|| entry(&bytes))).is_err() {
                failed.push(p.display().to_string());
            }
        }
    }
    assert!(
        n >= 5,
        "{target}: only {n} inputs under fuzz/corpus and fuzz/regressions"
    );
    assert!(failed.is_empty(), "{target}: panicked on {failed:?}");
    println!("{target}: {n} inputs replayed");
}

#[test]
fn scene_corpus() {
    replay("scene", fuzz_entry::scene);
}

#[test]
fn data_corpus() {
    replay("data", fuzz_entry::data);
}

#[test]
fn dump_corpus() {
    replay("dump", fuzz_entry::dump);
}

#[test]
fn trace_corpus() {
    replay("trace", fuzz_entry::trace);
}
