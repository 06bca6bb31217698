//! `granshear sweep`: many runs from one sweep file, on a local pool or as a Slurm job array.
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use granshear::run::sweep::{self, Event, Outcome, SlurmOptions, TaskRun};

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    cmd: Option<SweepCmd>,
    /// Sweep file (TOML): a scene template and the axes phi, gamma0, delta, n, omega, seeds.
    #[arg(required = true)]
    sweep: Option<PathBuf>,
    /// Sweep folder (default: out/<sweep name>); same as --out.
    dir: Option<PathBuf>,
    /// Sweep folder (default: out/<sweep name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Runs at a time on this machine (default: the number of cores).
    #[arg(long)]
    workers: Option<usize>,
    /// Engine threads per run (default: cores / workers, at least 1; with --emit: 1).
    #[arg(long)]
    threads: Option<usize>,
    /// Run failed runs again (a failed run is otherwise final).
    #[arg(long)]
    retry_failed: bool,
    /// Do not run: write a job script for a cluster scheduler into the folder.
    #[arg(long, value_enum)]
    emit: Option<Emit>,
    /// Slurm partition of the job array (default: the cluster's default partition).
    #[arg(long, requires = "emit")]
    partition: Option<String>,
    /// Only the runs not yet done (and not running): resubmit what an array left.
    #[arg(long, requires = "emit")]
    only_missing: bool,
    /// Runs per array task.
    #[arg(long, default_value_t = 1, requires = "emit")]
    runs_per_task: usize,
    /// Speed for the time limit, atom-steps per second per run (default: measured on the
    /// folder's finished runs, else an assumed 1e6).
    #[arg(long, requires = "emit")]
    speed: Option<f64>,
}

#[derive(Clone, Copy, ValueEnum)]
enum Emit {
    /// A Slurm job array (`sbatch`).
    Slurm,
}

#[derive(Subcommand)]
enum SweepCmd {
    /// Done / running / left runs, remaining atom-steps and an estimated time.
    Status { dir: PathBuf },
    /// Merge the finished runs into DIR/table.csv (fails, naming them, while runs are missing).
    Collect { dir: PathBuf },
    /// Run one Slurm array task's share (the emitted script calls this).
    RunTask {
        dir: PathBuf,
        /// Array task index ($SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        task: usize,
        /// Which emitted array (DIR/slurm/array-E.json; default: the newest).
        #[arg(long)]
        array: Option<u32>,
        /// Engine threads (default: the array's --cpus-per-task).
        #[arg(long)]
        threads: Option<usize>,
    },
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn human_s(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

pub fn run(a: SweepArgs) -> Result<()> {
    match a.cmd {
        Some(SweepCmd::Status { dir }) => status(&dir),
        Some(SweepCmd::Collect { dir }) => collect(&dir),
        Some(SweepCmd::RunTask {
            dir,
            task,
            array,
            threads,
        }) => run_task(&dir, task, array, threads),
        None => {
            let file = a.sweep.expect("required by clap");
            let m = sweep::load_sweep(&file)?;
            let dir = match (a.out, a.dir) {
                (Some(_), Some(_)) => bail!("give the sweep folder once: as DIR or as --out"),
                (Some(d), None) | (None, Some(d)) => d,
                (None, None) => PathBuf::from("out").join(&m.name),
            };
            sweep::init_folder(&dir, &m)?;
            match a.emit {
                Some(Emit::Slurm) => emit(
                    &dir,
                    &m,
                    &a.partition,
                    a.only_missing,
                    a.retry_failed,
                    a.runs_per_task,
                    a.threads,
                    a.speed,
                ),
                None => local(&dir, &m, a.workers, a.threads, a.retry_failed),
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn emit(
    dir: &Path,
    m: &sweep::Manifest,
    partition: &Option<String>,
    only_missing: bool,
    retry_failed: bool,
    runs_per_task: usize,
    threads: Option<usize>,
    speed: Option<f64>,
) -> Result<()> {
    if runs_per_task == 0 {
        bail!("--runs-per-task 0: allowed an integer >= 1");
    }
    if threads == Some(0) {
        bail!("--threads 0: allowed an integer >= 1");
    }
    if let Some(v) = speed {
        if !(v.is_finite() && v > 0.0) {
            bail!("--speed {v}: allowed a finite number > 0 (atom-steps per second)");
        }
    }
    let exe = std::env::current_exe().context("locating the granshear binary")?;
    let e = sweep::emit_slurm(
        dir,
        m,
        &exe,
        &SlurmOptions {
            partition: partition.clone(),
            only_missing,
            retry_failed,
            runs_per_task,
            threads: threads.unwrap_or(1),
            speed,
        },
    )?;
    let runs: usize = e.array.tasks.iter().map(Vec::len).sum();
    println!(
        "job array {}: {} tasks, {runs} runs, {} cpus per task, time limit {} s (speed {:.3e} atom-steps/s, {})",
        e.array.array,
        e.array.tasks.len(),
        e.array.threads,
        e.array.time_limit_s,
        e.array.speed,
        e.array.speed_source
    );
    println!("submit with: sbatch {}", e.script.display());
    println!("then: granshear sweep collect {}", dir.display());
    Ok(())
}

fn local(
    dir: &Path,
    m: &sweep::Manifest,
    workers: Option<usize>,
    threads: Option<usize>,
    retry_failed: bool,
) -> Result<()> {
    let workers = workers.unwrap_or_else(cores);
    if workers == 0 {
        bail!("--workers 0: allowed an integer >= 1");
    }
    let threads = threads.unwrap_or_else(|| (cores() / workers).max(1));
    if threads == 0 {
        bail!("--threads 0: allowed an integer >= 1");
    }
    let todo = sweep::runs_to_do(dir, m, retry_failed);
    let total_steps: u64 = todo.iter().map(|r| r.atom_steps).sum();
    let n_todo = todo.len();
    let already = m.runs.len() - n_todo;
    let tty = std::io::stderr().is_terminal();
    eprintln!(
        "sweep \"{}\" in {}: {} runs, {already} already finished, {n_todo} to run on {workers} workers x {threads} threads",
        m.name,
        dir.display(),
        m.runs.len()
    );
    let bar = tty.then(|| {
        let b = ProgressBar::new(total_steps.max(1));
        b.set_style(
            ProgressStyle::with_template(
                "{msg} {bar:40} {human_pos}/{human_len} atom-steps [{elapsed} < {eta}]",
            )
            .expect("template"),
        );
        b.set_message(format!("0/{n_todo} runs"));
        b
    });
    let finished = AtomicUsize::new(0);
    let on_event = |e: Event<'_>| match e {
        Event::Started { .. } => {}
        Event::Advance { atom_steps } => {
            if let Some(b) = &bar {
                b.inc(atom_steps);
            }
        }
        Event::Finished { id, outcome } => {
            let k = finished.fetch_add(1, Ordering::SeqCst) + 1;
            let line = match outcome {
                Outcome::Done { wall_s } => format!("[{k}/{n_todo}] {id}: done in {wall_s:.2} s"),
                Outcome::Failed { reason } => format!("[{k}/{n_todo}] {id}: FAILED: {reason}"),
            };
            match &bar {
                Some(b) => {
                    b.set_message(format!("{k}/{n_todo} runs"));
                    if matches!(outcome, Outcome::Failed { .. }) {
                        b.println(line);
                    }
                }
                None => println!("{line}"),
            }
        }
    };
    let res = sweep::run_pool(dir, m, workers, threads, retry_failed, &on_event);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    res?;
    collect(dir)
}

fn collect(dir: &Path) -> Result<()> {
    let c = sweep::collect(dir)?;
    println!(
        "{} rows of {} finished runs in {} (timings in {})",
        c.rows,
        c.done,
        c.table.display(),
        dir.join("timings.csv").display()
    );
    if !c.failed.is_empty() {
        for (id, why) in &c.failed {
            eprintln!("failed: {id}: {why}");
        }
        bail!(
            "{} runs failed (listed in {}); `--retry-failed` runs them again",
            c.failed.len(),
            dir.join("failed.csv").display()
        );
    }
    Ok(())
}

fn status(dir: &Path) -> Result<()> {
    let s = sweep::status(dir)?;
    println!(
        "{}: {} runs: {} done, {} running, {} left, {} failed",
        dir.display(),
        s.total,
        s.done,
        s.running.len(),
        s.left,
        s.failed
    );
    for (id, host, pid) in &s.running {
        println!("  running: {id} (pid {pid} on {host})");
    }
    match (s.speed, s.eta_s) {
        _ if s.left == 0 && s.running.is_empty() => println!("remaining: nothing; every run has finished"),
        (Some(v), Some(eta)) => println!(
            "remaining: {:.3e} atom-steps; measured {v:.3e} atom-steps/s per run, {} at a time: about {} left",
            s.remaining_atom_steps as f64,
            s.workers,
            human_s(eta)
        ),
        _ => println!(
            "remaining: {:.3e} atom-steps; no finished run yet to measure the speed",
            s.remaining_atom_steps as f64
        ),
    }
    Ok(())
}

fn run_task(dir: &Path, task: usize, array: Option<u32>, threads: Option<usize>) -> Result<()> {
    let arr = sweep::load_array(dir, array)?;
    let threads = threads.unwrap_or(arr.threads).max(1);
    let share = arr.tasks.get(task).with_context(|| {
        format!(
            "--task {task}: allowed 0 ..= {}",
            arr.tasks.len().saturating_sub(1)
        )
    })?;
    println!(
        "granshear sweep run-task: array {} task {task} on {} (slurm job {}), {threads} threads: share {}",
        arr.array,
        sweep::host_name(),
        std::env::var("SLURM_ARRAY_JOB_ID").unwrap_or_else(|_| "-".into()),
        share.join(" ")
    );
    let on_event = |_: Event<'_>| {};
    let out = sweep::run_task(dir, &arr, task, threads, &on_event)?;
    let mut failed = 0;
    for (id, o) in &out {
        match o {
            TaskRun::Skipped(why) => println!("run {id}: skipped ({why})"),
            TaskRun::Ran(Outcome::Done { wall_s }) => println!("run {id}: done in {wall_s:.2} s"),
            TaskRun::Ran(Outcome::Failed { reason }) => {
                failed += 1;
                println!("run {id}: FAILED: {reason}");
            }
        }
    }
    if failed > 0 {
        bail!("{failed} of {} runs of task {task} failed", out.len());
    }
    Ok(())
}
