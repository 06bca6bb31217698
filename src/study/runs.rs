//! The accuracy study's runs as one list: every (packing, method, Δt) is an independent
//! task, so they run `jobs` at a time, and each finished run is appended to a checkpoint
//! file, so that an interrupted study resumes where it stopped instead of starting over.
//!
//! Why a list: at N = 1000 every loop of the step runs inline on one thread (the packing is
//! below the engine's split size, `md::par::MIN_TASK_CHUNKS`), and LAMMPS runs on one rank,
//! so a single run uses one core; two runs side by side on the two cores double the
//! throughput without sharing a core. Each run's wall time is still measured on its own
//! (it is the time of its own step loop, or LAMMPS' own loop time), and the report says how
//! many ran at a time. Results do not depend on the order or the number of jobs: each run
//! starts from its own copy of its packing.
//!
//! Longest runs first (steps × a per-method cost factor), so that the last runs to finish
//! are short ones and the two cores stay busy to the end.

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;

use serde::{Deserialize, Serialize};

use super::{lammps, measure_cycle, method_name, StudyError, LAMMPS};
use crate::md::engine::Engine;
use crate::run::scene::IntegratorKind;

/// A granshear integrator or LAMMPS itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    Gran(IntegratorKind),
    Lammps,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Gran(m) => method_name(m),
            Method::Lammps => LAMMPS,
        }
    }
    /// Cost of a step relative to `sllod` (measured at N = 1000, docs/accuracy): only the
    /// order of the runs depends on it.
    fn cost_factor(self) -> f64 {
        match self {
            Method::Gran(IntegratorKind::Trapezoid) => 6.0,
            Method::Gran(_) => 1.0,
            Method::Lammps => 7.0,
        }
    }
}

/// A packing the runs start from, with its LAMMPS copy when LAMMPS runs on it.
pub struct Packing {
    /// None when every run on it came from the checkpoint.
    pub eng: Option<Engine>,
    pub lammps: Option<lammps::LammpsPacking>,
}

/// One run: packing, method, Δt, amplitude; `key` names it in the checkpoint.
#[derive(Debug, Clone)]
pub struct Task {
    pub packing: usize,
    pub method: Method,
    pub dt: f64,
    pub gamma0: f64,
    pub omega: f64,
    pub key: String,
}

impl Task {
    fn cost(&self) -> f64 {
        self.method.cost_factor() / (self.dt * self.omega)
    }
}

/// What a run measured: G′, G″, P of the measured cycle (NaN if it failed), wall seconds
/// per cycle, mean CG iterations per step (trapezoid; else 0).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Outcome {
    pub g_storage: f64,
    pub g_loss: f64,
    pub pressure: f64,
    pub wall_per_cycle: f64,
    pub cg_per_step: f64,
}

impl Outcome {
    pub fn tuple(&self) -> (f64, f64, f64, f64) {
        (
            self.g_storage,
            self.g_loss,
            self.pressure,
            self.wall_per_cycle,
        )
    }
}

#[derive(Serialize, Deserialize)]
struct Line {
    key: String,
    /// The outcome's five values as IEEE bit patterns: exact through the text file (a
    /// decimal float may not parse back to the same bits) and NaN-safe.
    bits: [u64; 5],
}

fn to_line(key: &str, o: &Outcome) -> Line {
    Line {
        key: key.to_string(),
        bits: [
            o.g_storage,
            o.g_loss,
            o.pressure,
            o.wall_per_cycle,
            o.cg_per_step,
        ]
        .map(f64::to_bits),
    }
}

fn from_line(l: &Line) -> Outcome {
    let [g_storage, g_loss, pressure, wall_per_cycle, cg_per_step] = l.bits.map(f64::from_bits);
    Outcome {
        g_storage,
        g_loss,
        pressure,
        wall_per_cycle,
        cg_per_step,
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// The runs finished by an earlier, interrupted study with the same configuration
/// (`header`, the configuration as JSON, is the checkpoint's first line; a checkpoint of
/// another configuration is ignored and overwritten). A torn last line is dropped.
pub fn load_checkpoint(path: &Path, header: &str) -> HashMap<String, Outcome> {
    let mut done = HashMap::new();
    let Ok(f) = std::fs::File::open(path) else {
        return done;
    };
    let mut lines = std::io::BufReader::new(f).lines();
    match lines.next() {
        Some(Ok(h)) if h == header => {}
        _ => return done,
    }
    for l in lines.map_while(Result::ok) {
        if let Ok(line) = serde_json::from_str::<Line>(&l) {
            done.insert(line.key.clone(), from_line(&line));
        }
    }
    done
}

fn run_one(t: &Task, packings: &[Packing], lmp: Option<&Path>) -> Result<Outcome, StudyError> {
    let p = &packings[t.packing];
    Ok(match t.method {
        Method::Gran(m) => {
            let eng = p
                .eng
                .as_ref()
                .ok_or_else(|| StudyError::Prep(format!("{}: packing not built", t.key)))?;
            let (a, b, c, w) = measure_cycle(eng, m, t.dt, t.gamma0, t.omega)?;
            Outcome {
                g_storage: a,
                g_loss: b,
                pressure: c,
                wall_per_cycle: w,
                cg_per_step: super::last_cg_per_step(),
            }
        }
        Method::Lammps => {
            let (lp, lmp) = match (&p.lammps, lmp) {
                (Some(lp), Some(lmp)) => (lp, lmp),
                _ => return Err(StudyError::Lammps("no LAMMPS packing or binary".into())),
            };
            let (a, b, c, w) = lammps::measure_cycle(lp, lmp, t.dt, t.gamma0, t.omega)?;
            Outcome {
                g_storage: a,
                g_loss: b,
                pressure: c,
                wall_per_cycle: w,
                cg_per_step: 0.0,
            }
        }
    })
}

/// Run every task not already in `done`, `jobs` at a time (longest first), appending each
/// result to `checkpoint` (whose first line is `header`) and logging it; returns the
/// outcome of every task by key.
pub fn run_tasks(
    tasks: &[Task],
    packings: &[Packing],
    lmp: Option<&Path>,
    jobs: usize,
    checkpoint: Option<(&PathBuf, &str)>,
    mut done: HashMap<String, Outcome>,
    log: &mut dyn FnMut(String),
) -> Result<HashMap<String, Outcome>, StudyError> {
    let mut todo: Vec<&Task> = tasks
        .iter()
        .filter(|t| !done.contains_key(&t.key))
        .collect();
    todo.sort_by(|a, b| b.cost().total_cmp(&a.cost()));
    let total = tasks.len();
    log(format!(
        "{} runs, {} from the checkpoint, {} to do, {jobs} at a time",
        total,
        total - todo.len(),
        todo.len()
    ));
    let mut file = match checkpoint {
        Some((path, header)) => {
            let mut f = std::fs::File::create(path).map_err(io(path))?;
            writeln!(f, "{header}").map_err(io(path))?;
            let mut keys: Vec<&String> = done.keys().collect();
            keys.sort();
            for k in keys {
                let l = serde_json::to_string(&to_line(k, &done[k])).expect("serialisable");
                writeln!(f, "{l}").map_err(io(path))?;
            }
            f.flush().map_err(io(path))?;
            Some((f, path))
        }
        None => None,
    };
    let t0 = std::time::Instant::now();
    let mut first_err = None;
    let mut k = total - todo.len();
    par_queue(
        &todo,
        jobs,
        |t| run_one(t, packings, lmp).map_err(|e| e.to_string()),
        |i, r| {
            let key = todo[i].key.clone();
            k += 1;
            match r {
                Ok(o) => {
                    log(format!(
                        "[{k}/{total}, {:.0} s] {key}: G' {:.6e} G'' {:.6e} P {:.6e}, {:.3} s/cycle{}",
                        t0.elapsed().as_secs_f64(),
                        o.g_storage,
                        o.g_loss,
                        o.pressure,
                        o.wall_per_cycle,
                        if o.cg_per_step > 0.0 {
                            format!(", CG {:.1}/step", o.cg_per_step)
                        } else {
                            String::new()
                        }
                    ));
                    if let Some((f, path)) = &mut file {
                        let l = serde_json::to_string(&to_line(&key, &o)).expect("serialisable");
                        writeln!(f, "{l}").map_err(io(path))?;
                        f.flush().map_err(io(path))?;
                    }
                    done.insert(key, o);
                }
                Err(e) => {
                    log(format!("[{k}/{total}] {key}: failed: {e}"));
                    first_err.get_or_insert(StudyError::Prep(format!("{key}: {e}")));
                }
            }
            Ok(())
        },
    )?;
    match first_err {
        Some(e) => Err(e),
        None => Ok(done),
    }
}

/// Run `work` on every item, `jobs` at a time, from a shared queue in the items' order
/// (each worker takes the next item when it is free: rayon's splitting of a parallel
/// iterator would start the second worker in the middle of the list), and hand each
/// result to `done` on the calling thread as it arrives, with the item's index. An error
/// from `done` stops the queue (runs in flight finish) and is returned.
pub fn par_queue<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    work: impl Fn(&T) -> R + Sync,
    mut done: impl FnMut(usize, R) -> Result<(), StudyError>,
) -> Result<(), StudyError> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let jobs = jobs.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| StudyError::Prep(format!("thread pool: {e}")))?;
    let (tx, rx) = mpsc::channel::<(usize, R)>();
    let next = AtomicUsize::new(0);
    std::thread::scope(|sc| {
        let (work, next) = (&work, &next);
        sc.spawn(move || {
            pool.scope(|s| {
                for _ in 0..jobs {
                    let tx = tx.clone();
                    s.spawn(move |_| loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(t) = items.get(i) else { break };
                        let _ = tx.send((i, work(t)));
                    });
                }
            });
            drop(tx);
        });
        for (i, r) in rx {
            if let Err(e) = done(i, r) {
                next.store(items.len(), Ordering::Relaxed);
                return Err(e);
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoint_lines_are_exact_and_keep_nan() {
        let o = Outcome {
            g_storage: 0.1 + 0.2,
            g_loss: f64::NAN,
            pressure: 1e-300,
            wall_per_cycle: 2.0 / 3.0,
            cg_per_step: 0.0,
        };
        let text = serde_json::to_string(&to_line("k", &o)).unwrap();
        let back = from_line(&serde_json::from_str(&text).unwrap());
        assert_eq!(back.g_storage.to_bits(), o.g_storage.to_bits());
        assert!(back.g_loss.is_nan());
        assert_eq!(back.pressure, o.pressure);
        assert_eq!(back.wall_per_cycle, o.wall_per_cycle);
    }

    #[test]
    fn a_checkpoint_of_another_configuration_or_a_torn_line_is_not_used() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.jsonl");
        let o = Outcome {
            g_storage: 1.0,
            g_loss: 2.0,
            pressure: 3.0,
            wall_per_cycle: 4.0,
            cg_per_step: 5.0,
        };
        let a = serde_json::to_string(&to_line("a", &o)).unwrap();
        let b = serde_json::to_string(&to_line("b", &o)).unwrap();
        std::fs::write(&path, format!("{{\"n\":1}}\n{a}\n{}", &b[..b.len() / 2])).unwrap();
        let done = load_checkpoint(&path, "{\"n\":1}");
        assert_eq!(done.len(), 1, "the torn line is dropped");
        assert_eq!(done["a"], o);
        assert!(load_checkpoint(&path, "{\"n\":2}").is_empty());
        assert!(load_checkpoint(&dir.path().join("none"), "{\"n\":1}").is_empty());
    }
}
