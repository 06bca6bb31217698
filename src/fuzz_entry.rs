//! Entry points of the fuzz targets (fuzz/, `cargo +nightly fuzz`), kept in the library so
//! that tests/fuzz_corpus.rs replays the committed corpus and every crash input through the
//! very same code on stable, without a fuzzer. Each takes raw bytes as a file would give
//! them: not UTF-8 is what `read_to_string` refuses, so it ends there; anything else must
//! end in `Ok` or in a typed error, never a panic, an abort or an allocation the content
//! does not justify. After a successful parse the result is pushed one step further (the
//! first thing the CLI does with it), since that is where unchecked values would bite.

use crate::md::engine::DashpotVelocity;
use std::path::Path;

use crate::analysis::contacts::{frame_contacts, frames_of_dump};
use crate::io::data::parse_data;
use crate::io::dump::parse_dump;
use crate::lammps::analyze::{analyze, frame_z};
use crate::lammps::parse_lammps_trace;
use crate::md::contact::Normal;
use crate::modulus::static_engine;
use crate::run::scene::Scene;
use crate::shear::protocol::Schedule;

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// Scene TOML: parse, validate, build the schedule.
pub fn scene(data: &[u8]) {
    let Some(t) = text(data) else { return };
    if let Ok(s) = Scene::from_toml(t, Path::new("fuzz.toml")) {
        let sched = Schedule::new(s.scene().dt, &s.scene().stage_specs());
        let _ = sched.total_steps();
    }
}

/// LAMMPS data file: parse, then build the engine and its neighbour list as `granshear
/// modulus` and `run` with `method = "file"` do.
pub fn data(data: &[u8]) {
    let Some(t) = text(data) else { return };
    if let Ok(d) = parse_data(t, "fuzz.data") {
        let _ = d.system.phi();
        let mut eng = static_engine(d.system, Normal::Hooke, 1.0);
        if eng.refresh_neighbors().is_ok() {
            eng.compute_forces(DashpotVelocity::Off);
        }
    }
}

/// LAMMPS text dump: the one parser, then what `granshear contacts` and `lammps analyze`
/// compute from a frame.
pub fn dump(data: &[u8]) {
    let Some(t) = text(data) else { return };
    if let Ok(frames) = parse_dump(t, "fuzz.lammpstrj") {
        for f in &frames {
            let _ = f.positions();
            let _ = frame_z(f);
        }
        if let Ok(frames) = frames_of_dump(&frames, "fuzz.lammpstrj") {
            for f in &frames {
                let _ = frame_contacts(f);
            }
        }
    }
}

/// The trace readers: LAMMPS trace ingest (then the per-cycle analysis of `granshear
/// lammps analyze`), granshear's trace.csv table and the analysis' trace reader.
pub fn trace(data: &[u8]) {
    let Some(t) = text(data) else { return };
    if let Ok(tr) = parse_lammps_trace(t, "fuzz.trace") {
        let _ = analyze(&tr, None);
    }
    let _ = crate::io::trace::parse_table(t, "fuzz.csv");
    let _ = crate::analysis::trace::parse_trace(t, "fuzz.csv", None, false);
}
