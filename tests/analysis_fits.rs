//! Fits recover the parameters of noisy synthetic data within 3 s.e., and their errors are
//! right in size: over 100 seeds, pooled over the free parameters, the true value lies
//! within ±1 s.e. in 68% ± 3 binomial standard deviations of the cases.

use granshear::analysis::avalanche::{fit_rho, Histogram};
use granshear::analysis::elastoplastic::norm_integral;
use granshear::analysis::jamming::fit_cells;
use granshear::analysis::lsq::{curve_fit, CovScale, FitResult, LsqOptions};
use granshear::analysis::scaling::{estimate_c, fit_scaling, LogBase, ScalingData};
use granshear::analysis::stats::log_edges;
use granshear::analysis::synthetic::{
    avalanche_sizes, jamming_cells, scaling_rows, PAPER_COLLAPSE,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const SEEDS: u64 = 100;

/// Pooled coverage of ±1 s.e. for the free parameters; also checks the 3 s.e. recovery of
/// the first seed. Prints the numbers (run with --nocapture to see them).
struct Coverage {
    name: &'static str,
    inside: usize,
    total: usize,
}

impl Coverage {
    fn new(name: &'static str) -> Self {
        Self {
            name,
            inside: 0,
            total: 0,
        }
    }
    fn add(&mut self, fit: &FitResult, truth: &[f64], seed: u64) {
        for (k, &t) in truth.iter().enumerate() {
            if fit.fixed[k] {
                continue;
            }
            let dev = (fit.values[k] - t).abs();
            let se = fit.std_errors[k];
            if seed == 0 {
                assert!(
                    dev < 3.0 * se,
                    "{}: seed 0, {} = {} ± {} is {:.2} s.e. from the truth {}",
                    self.name,
                    fit.names[k],
                    fit.values[k],
                    se,
                    dev / se,
                    t
                );
            }
            self.total += 1;
            if dev <= se {
                self.inside += 1;
            }
        }
    }
    fn check(&self) {
        let f = self.inside as f64 / self.total as f64;
        let sd = (0.6827 * (1.0 - 0.6827) / self.total as f64).sqrt();
        println!(
            "coverage {}: {}/{} = {:.4} (target 0.6827 ± {:.4} = 3 binomial s.d.)",
            self.name,
            self.inside,
            self.total,
            f,
            3.0 * sd
        );
        assert!(
            (f - 0.6827).abs() <= 3.0 * sd,
            "{}: coverage {f:.4} outside 0.6827 ± {:.4}",
            self.name,
            3.0 * sd
        );
    }
}

#[test]
fn weighted_curve_fit_with_known_errors() {
    // y = p0 exp(-x/p1) + p2 with heteroscedastic, known Gaussian errors.
    let truth = [2.0, 3.0, 0.5];
    let xs: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
    let sig: Vec<f64> = xs.iter().map(|x| 0.02 + 0.01 * x).collect();
    let mut cov = Coverage::new("weighted curve fit (known sigma)");
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ys: Vec<f64> = xs
            .iter()
            .zip(&sig)
            .map(|(x, s)| {
                let e: f64 = StandardNormal.sample(&mut rng);
                truth[0] * (-x / truth[1]).exp() + truth[2] + s * e
            })
            .collect();
        let opts = LsqOptions {
            cov_scale: CovScale::Known,
            ..Default::default()
        };
        let fit = curve_fit(
            &["p0", "p1", "p2"],
            &[1.0, 1.0, 0.0],
            &[false; 3],
            (&xs, &ys, Some(&sig)),
            |p, x| Some(p[0] * (-x / p[1]).exp() + p[2]),
            &opts,
        )
        .unwrap();
        cov.add(&fit, &truth, seed);
    }
    cov.check();
}

fn scaling_data(seed: u64) -> ScalingData {
    ScalingData::from_rows(&scaling_rows(&PAPER_COLLAPSE, 3, 0.05, seed), false)
        .unwrap()
        .0
}

#[test]
fn scaling_collapse_phi_j_fixed() {
    let mut cov = Coverage::new("scaling collapse, phi_J fixed");
    for seed in 0..SEEDS {
        let fit = fit_scaling(
            &scaling_data(seed),
            PAPER_COLLAPSE[0],
            false,
            LogBase::E,
            None,
        )
        .unwrap();
        cov.add(&fit, &PAPER_COLLAPSE, seed);
    }
    cov.check();
}

#[test]
fn scaling_collapse_phi_j_free() {
    let mut cov = Coverage::new("scaling collapse, phi_J free");
    for seed in 0..SEEDS {
        // Start phi_J away from the truth (0.6480 vs 0.6494).
        let fit = fit_scaling(&scaling_data(seed), 0.6480, true, LogBase::E, None).unwrap();
        cov.add(&fit, &PAPER_COLLAPSE, seed);
    }
    cov.check();
}

#[test]
fn power_law_estimator_of_c() {
    // Collapsed data that follow y = K x^(-c) exactly above x*, with 5% scatter; the
    // estimator must recover ln K and c. The collapse parameters are the identity
    // (phi_J = 0, a = b = 0), so the points are used as given.
    let (k, c) = (0.2f64, 0.5);
    let mut cov = Coverage::new("power-law c estimator");
    for seed in 0..SEEDS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut d = ScalingData::default();
        for i in 0..30 {
            let x = 10f64.powf(1.0 + 2.0 * i as f64 / 29.0);
            let e: f64 = StandardNormal.sample(&mut rng);
            d.phi.push(0.66);
            d.gamma0.push(x);
            d.g.push(k * x.powf(-c) * (0.05 * e).exp());
        }
        let est = estimate_c(&d, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 5.0).unwrap();
        assert_eq!(est.n_points, 30);
        cov.add(&est.fit, &[k.ln(), c], seed);
    }
    cov.check();
}

#[test]
fn jamming_fss_fit() {
    let truth = [0.6494, 0.66, 0.4, 2.0];
    let phis: Vec<f64> = (0..39).map(|i| 0.640 + 0.0005 * i as f64).collect();
    let mut cov = Coverage::new("jamming FSS (binomial ML)");
    for seed in 0..SEEDS {
        let cells = jamming_cells(&truth, &[1000, 4000, 16000], &phis, 50, seed);
        let fit = fit_cells(&cells, 1e-6).unwrap();
        cov.add(&fit.fit, &truth, seed);
    }
    cov.check();
}

fn rho_fit_coverage(tau_free: bool, name: &'static str) {
    let (s0, sc) = (1e-8, 1e-5);
    let below = 0.2;
    // A normalises rho over all events, of which a fraction 1 - below lies above s0.
    let a_true = (1.0 - below) / norm_integral(s0, sc);
    let truth = [a_true, 1.5, sc];
    let mut cov = Coverage::new(name);
    for seed in 0..SEEDS {
        let sizes = avalanche_sizes(20_000, 1.5, s0, sc, below, seed);
        let smax = sizes.iter().copied().fold(0.0, f64::max);
        let h = Histogram::new(&sizes, log_edges(s0, smax * 10.0, 5), sizes.len() as u64);
        let fit = fit_rho(&h, s0, tau_free).unwrap();
        cov.add(&fit.fit, &truth, seed);
    }
    cov.check();
}

#[test]
fn avalanche_density_fit_tau_fixed() {
    rho_fit_coverage(false, "rho(s) fit, tau = 3/2 fixed");
}

#[test]
fn avalanche_density_fit_tau_free() {
    rho_fit_coverage(true, "rho(s) fit, tau free");
}

#[test]
fn half_crossing_interpolates_the_first_upward_crossing() {
    use granshear::analysis::jamming::{half_crossings, Cell};
    let phis = [0.640, 0.641, 0.642, 0.643];
    let mut cells = Vec::new();
    // N = 1000: 0, 1/4, 3/4, 1 of 4 samples; N = 2000 starts jammed; N = 500 goes up,
    // down, up (the first crossing counts).
    for (n, jammed) in [
        (1000, [0, 1, 3, 4]),
        (2000, [2, 4, 4, 4]),
        (500, [0, 3, 1, 4]),
    ] {
        let samples = if n == 500 { 5 } else { 4 };
        for (&phi, &j) in phis.iter().zip(&jammed) {
            cells.push(Cell {
                n,
                phi,
                jammed: j,
                samples,
            });
        }
    }
    let h = half_crossings(&cells);
    assert_eq!(h.len(), 3);
    assert_eq!(h[0].0, 500);
    let x500 = h[0].1.unwrap();
    assert!((x500 - (0.640 + 0.5 / 0.6 * 0.001)).abs() < 1e-12, "{x500}");
    assert!((h[1].1.unwrap() - 0.6415).abs() < 1e-12, "{:?}", h[1]);
    assert_eq!(h[2], (2000, None));
}
