//! Writes synthetic inputs with known answers into a folder, to try the analysis verbs
//! without running the engine: `cargo run --release --example synthetic_inputs -- DIR`, then
//! `granshear fit scaling DIR/runs.csv`, `granshear fit jamming DIR/jam.csv`,
//! `granshear avalanches DIR/trace.csv --noise-floor 1e-9 --s0 1e-6`.
//! runs.csv: the paper's Δ = 1 collapse (Eqs. G_scale, G_fit), 3 seeds, 5 % scatter;
//! jam.csv: per-sample pressures around φ_J = 0.6494 (Eq. F:eq), N = 1000, 4000, 16000;
//! trace.csv: 600 drops from Eq. (rhos) (s_c = 1e-3) under steady loading, G = 0.01.
use granshear::analysis::synthetic::{
    avalanche_sizes, jamming_rows, sawtooth_loaded, scaling_rows, trace_csv, Drop, PAPER_COLLAPSE,
};
use granshear::io::table::write_run_table;

fn main() -> anyhow::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("synthetic".into()));
    std::fs::create_dir_all(&dir)?;
    let mut rows = scaling_rows(&PAPER_COLLAPSE, 3, 0.05, 11);
    for r in &mut rows {
        r.phi_nominal = Some(r.phi);
    }
    write_run_table(&dir.join("runs.csv"), &rows)?;
    let phis: Vec<f64> = (0..39).map(|i| 0.640 + 0.0005 * i as f64).collect();
    let mut jam = jamming_rows(
        &[0.6494, 0.66, 0.4, 2.0],
        &[1000, 4000, 16000],
        &phis,
        30,
        0.5,
        5,
    );
    for r in &mut jam {
        r.phi_nominal = Some(r.phi);
    }
    write_run_table(&dir.join("jam.csv"), &jam)?;
    let sizes = avalanche_sizes(600, 1.5, 1e-6, 1e-3, 0.0, 3);
    let per_cycle = 4000;
    let (mut drops, mut k) = (Vec::new(), 0);
    for (i, &size) in sizes.iter().enumerate() {
        loop {
            k += 23;
            let ph = k % (per_cycle / 2);
            if ph > 40 && ph < per_cycle / 2 - 40 {
                break;
            }
        }
        drops.push(Drop {
            at: k,
            steps: 1 + i % 3,
            size,
        });
    }
    let tr = sawtooth_loaded(k / per_cycle + 1, per_cycle, &drops, 0.01);
    std::fs::write(dir.join("trace.csv"), trace_csv(&tr))?;
    println!("wrote runs.csv, jam.csv, trace.csv in {}", dir.display());
    Ok(())
}
