//! Checkpoints: the complete state of a shear run between two steps, so that a killed run
//! continues (`granshear run --resume DIR`) and writes byte for byte what an uninterrupted
//! run writes.
//!
//! What is saved: positions, momenta (in the integrator's frame), the Lees–Edwards offset,
//! the neighbour list as built (its rows fix the summation order, hence every rounding),
//! the last forces (velocity Verlet starts a step from them), the integrator's own state,
//! the spatial renumbering, the preparation report, the measurements (cycle integrals,
//! finished cycles and stages, energy balance) and each output's resume state (the length
//! of a streaming file, the points of a plot). The configuration (scene) is not saved: it
//! is read again from the run folder's `scene.toml`, and its hash must match.
//!
//! Format: `bincode` of [`Checkpoint`] (f64 as their exact bits), behind an 8-byte magic
//! and a format version, written with write → fsync → rename (`io::atomic`), so a kill at
//! any moment leaves either the previous checkpoint or the new one, never a torn file. A
//! run killed before its first checkpoint (during the preparation, say) starts again from
//! the scene: preparation is deterministic.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::pipeline::Measurements;
use super::RunError;
use crate::io::atomic::AtomicFile;
use crate::md::integrate::Stepper;
use crate::md::neighbor::NeighborList;
use crate::md::order::Reorder;
use crate::md::system::System;
use crate::prep::PrepReport;

const MAGIC: &[u8; 8] = b"GSCKPT\0\x02";

/// File name of the checkpoint in a run folder.
pub const FILE: &str = "checkpoint.bin";
/// File name of the scene a run folder was started with.
pub const SCENE_FILE: &str = "scene.toml";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// FNV-1a of the scene's TOML echo: a resume with another scene is refused.
    pub scene_hash: u64,
    pub sys: System,
    pub nl: NeighborList,
    pub force: Vec<[f64; 3]>,
    pub offset0: f64,
    pub integ: Stepper,
    pub order: Option<Reorder>,
    pub prep: PrepReport,
    pub title: String,
    pub meas: Measurements,
    pub warnings: Vec<String>,
    pub dt_stable: Option<f64>,
    /// Resume state of each output, in the order of `outputs::standard`, with its name.
    pub outputs: Vec<(String, Vec<u8>)>,
}

pub fn path(dir: &Path) -> PathBuf {
    dir.join(FILE)
}

pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl Checkpoint {
    /// Write atomically into `dir` (write, fsync, rename, fsync of the folder).
    pub fn write(&self, dir: &Path) -> Result<(), RunError> {
        let p = path(dir);
        let err = |e: std::io::Error| RunError::Io {
            path: p.display().to_string(),
            source: e,
        };
        let mut f = AtomicFile::create(&p).map_err(err)?;
        use std::io::Write;
        let bytes = bincode::serialize(self)
            .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))?;
        let half = bytes.len() / 2;
        f.write_all(MAGIC).map_err(err)?;
        f.write_all(&bytes[..half]).map_err(err)?;
        f.flush().map_err(err)?;
        crate::io::atomic::fault_point("checkpoint-write");
        f.write_all(&bytes[half..]).map_err(err)?;
        f.commit().map_err(err)
    }

    /// Read the checkpoint of `dir`, if there is one.
    pub fn read(dir: &Path) -> Result<Option<Self>, RunError> {
        let p = path(dir);
        let bytes = match std::fs::read(&p) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(RunError::Io {
                    path: p.display().to_string(),
                    source,
                })
            }
        };
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(RunError::Checkpoint(format!(
                "{}: not a granshear checkpoint of this version",
                p.display()
            )));
        }
        bincode::deserialize(&bytes[MAGIC.len()..])
            .map(Some)
            .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))
    }
}
