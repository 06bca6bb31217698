//! Time the trapezoidal-dashpot integrator against `sllod` on one study packing, for
//! before/after comparisons of its linear solve. Usage:
//! `cargo run --release --example trapezoid_timing -- [N] [PHI] [DELTA] [OMEGA] [GAMMA0]`
//! (defaults 1000, 0.66, 1, 0.05, 1e-4). Prints, per Δt, each method's wall time per cycle
//! (median of 3), the trapezoid/sllod ratio, CG iterations per step and G′, G″, P.
use granshear::md::par::on_pool;
use granshear::run::scene::IntegratorKind;
use granshear::study::{measure_cycle, packing};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("a number"))
        .collect();
    let arg = |i: usize, d: f64| a.get(i).copied().unwrap_or(d);
    let (n, phi, delta, omega, gamma0) = (
        arg(0, 1000.0) as usize,
        arg(1, 0.66),
        arg(2, 1.0),
        arg(3, 0.05),
        arg(4, 1e-4),
    );
    let packed = packing(n, phi, delta, 1.0, 1).expect("packing");
    println!("N {n} phi {phi} Delta {delta} omega {omega} gamma0 {gamma0} (times in s per cycle)");
    for dt in [0.02, 0.1, 0.2] {
        let mut row = Vec::new();
        for m in [IntegratorKind::Sllod, IntegratorKind::Trapezoid] {
            let mut walls = Vec::new();
            let mut last = (0.0, 0.0, 0.0);
            let mut cg = 0.0;
            for _ in 0..3 {
                let (r, c) = on_pool(|| {
                    let r = measure_cycle(&packed, m, dt, gamma0, omega);
                    (r, granshear::study::last_cg_per_step())
                });
                let r = r.expect("run");
                walls.push(r.3);
                last = (r.0, r.1, r.2);
                cg = c;
            }
            walls.sort_by(f64::total_cmp);
            row.push((walls[1], last, cg));
        }
        let cg = row[1].2;
        println!(
            "dt {dt}: sllod {:.4} trapezoid {:.4} ratio {:.2} CG/step {cg:.2} | trapezoid G' {:.9e} G'' {:.9e} P {:.9e}",
            row[0].0,
            row[1].0,
            row[1].0 / row[0].0,
            row[1].1 .0,
            row[1].1 .1,
            row[1].1 .2
        );
    }
}
