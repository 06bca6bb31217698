//! The paper's models against known answers: the element modulus F(x) against a direct
//! integration of the element cycle, the EP model's γ0^(-1/2) window, the first-passage
//! probabilities λ_2n, and the simulated mean-field exponent.

use granshear::analysis::elastoplastic::{
    element_modulus_numeric, f_element, f_moment, flattest_slope, half_power_window, scan,
    window_threshold, EpModel, FVariant,
};
use granshear::analysis::meanfield::{
    fit_sizes, lambda_2n, lambda_sum, p_of_c, sample_realisations, MeanField, SizeHistogram,
};

#[test]
fn element_modulus_matches_direct_cycle_integration() {
    let mut worst = 0f64;
    for x in [0.01, 0.5, 0.99, 1.0, 1.5, 1.99, 2.0, 3.0] {
        let closed = f_element(x, FVariant::Direct);
        let numeric = element_modulus_numeric(x, 4000);
        worst = worst.max((closed - numeric).abs());
        assert!(
            // Measured max 3.9e-15 abs over these x (the cycle integral is piecewise exact).
            (closed - numeric).abs() < 5e-13,
            "x = {x}: F = {closed}, cycle integral = {numeric}"
        );
    }
    println!("F closed vs cycle integral: max abs {worst:.2e}");
    // The paper's printed F (= 1 for x >= 1) is not what the cycle gives for 1 <= x < 2.
    for x in [1.0, 1.5, 1.99] {
        let paper = f_element(x, FVariant::Paper);
        let numeric = element_modulus_numeric(x, 4000);
        println!("x = {x}: paper F − cycle = {:.4}", paper - numeric);
        assert!(
            (paper - numeric).abs() > 0.01,
            "x = {x}: paper F = {paper}, cycle = {numeric}"
        );
    }
    // Small x: F ≈ −(2x)^(3/2)/(3π) < 0.
    let x = 1e-4f64;
    let asym = -(2.0 * x).powf(1.5) / (3.0 * std::f64::consts::PI);
    let ea = (f_element(x, FVariant::Direct) / asym - 1.0).abs();
    println!("small-x asymptote at x = 1e-4: relative {ea:.2e}");
    // The next order of the expansion is O(x): measured 4.5e-5 = 0.45 x at x = 1e-4.
    assert!(ea < 1e-3);
    // Moments: the elastic tails alone are 2/sqrt(2) and 2; the yielding part is negative.
    let (md, mp) = (f_moment(FVariant::Direct), f_moment(FVariant::Paper));
    println!("int x^-3/2 F: direct {md:.12}, paper {mp:.12}");
    assert!(md > 0.0 && md < 2f64.sqrt() && mp > md && mp < 2.0);
    // The same moments by an independent rule: x = u², ∫ 2 u⁻² F(u²) du by composite
    // Simpson on [0, √x_e] (x_e = 2 direct, 1 paper), plus the elastic tail 2/√x_e. F is not
    // smooth at x_e (a square-root edge for the direct F, a jump to 1 for the paper's), so
    // Simpson converges as h^p, p = 3/2 and 1: the error must shrink by 4^p = 8 and 4 per
    // 4× the points (measured 8.00 and 4.00; tolerance ±5 %), and the Richardson limit
    // S₃ + (S₃ − S₂)/(4^p − 1) must meet f_moment (measured 1.7e-14 direct, 9.8e-15 paper;
    // tolerance 2e-12 and 1e-12).
    for (v, xe, m, ratio, tol) in [
        (FVariant::Direct, 2f64, md, 8.0, 2e-12),
        (FVariant::Paper, 1.0, mp, 4.0, 1e-12),
    ] {
        let simpson = |n: usize| {
            let (ue, h) = (xe.sqrt(), xe.sqrt() / n as f64);
            let g = |u: f64| {
                if u == 0.0 {
                    0.0
                } else {
                    2.0 * f_element(u * u, v) / (u * u)
                }
            };
            let mut sum = g(0.0) + g(ue);
            for i in 1..n {
                sum += if i % 2 == 1 { 4.0 } else { 2.0 } * g(i as f64 * h);
            }
            sum * h / 3.0 + 2.0 / ue
        };
        let s: Vec<f64> = [200_000, 800_000, 3_200_000].map(simpson).to_vec();
        let r1 = (s[0] - s[1]) / (s[1] - s[2]);
        let limit = s[2] + (s[2] - s[1]) / (ratio - 1.0);
        println!(
            "{v:?}: f_moment {m:.15}, Simpson {:.15} … {:.15}, error ratio {r1:.4}, Richardson limit − f_moment {:.2e}",
            s[0],
            s[2],
            limit - m
        );
        assert!((r1 / ratio - 1.0).abs() < 0.05, "{v:?}: ratio {r1}");
        assert!((limit - m).abs() < tol, "{v:?}: {limit} vs {m}");
    }
}

#[test]
fn ep_model_has_half_power_window_and_flat_below_s0() {
    let (s0, sc) = (1e-12, 1e-4); // s_c/s0 = 1e8
    for v in [FVariant::Direct, FVariant::Paper] {
        let m = EpModel::new(1.0, s0, sc, v).unwrap();
        // Well inside s0/G0 << gamma0 << s_c/G0. ±0.02 is the window's definition (the
        // claim of docs/analysis.md), a criterion: measured |slope + 1/2| ≤ 0.0082.
        for g in [1e2 * s0, 3e2 * s0, 1e3 * s0, 3e3 * s0] {
            let sl = m.slope(g);
            println!("{v:?}: gamma0 = {g:e}, slope = {sl:.5}");
            assert!(
                (sl + 0.5).abs() <= 0.02,
                "{v:?}: slope {sl} at gamma0 = {g:e}"
            );
        }
        // Below s0: every element stays elastic, G = G0 and the slope vanishes.
        for g in [1e-2 * s0, 1e-1 * s0, 0.3 * s0] {
            let sl = m.slope(g);
            println!(
                "{v:?}: gamma0 = {g:e} (< s0): slope {sl:e}, G − 1 = {:e}",
                m.g(g) - 1.0
            );
            // Measured: slope 0 exactly, G − 1 = 2.2e-16 (round-off of the normalisation).
            assert!(sl.abs() < 1e-13, "{v:?}: slope {sl} at gamma0 = {g:e}");
            assert!((m.g(g) - 1.0).abs() < 2e-14, "{v:?}: G = {}", m.g(g));
        }
    }
}

/// The ±tol window of slope −1/2 needs the *sum* of the two leading corrections below tol:
/// s_c/s0 > 27 k π/(4 tol³ I²). The model's own scan must agree: bisect s_c/s0 for the
/// least steep slope reaching −1/2 − tol and compare. Measured (tol = 0.02, 40 points per
/// decade): 4.679e5 vs 4.599e5 predicted (direct F, +1.7 %), 1.433e5 vs 1.420e5 (paper's F,
/// +0.9 %), the next order of the expansion; the old criterion (each correction bounded
/// separately, 4/27 of this) is off by a factor 6.75.
#[test]
fn ep_window_threshold_matches_the_model_scan() {
    let tol = 0.02;
    for v in [FVariant::Direct, FVariant::Paper] {
        let predicted = window_threshold(f_moment(v), tol);
        let flattest = |ratio: f64| {
            let s0 = 1e-12;
            let m = EpModel::new(1.0, s0, ratio * s0, v).unwrap();
            let pts = scan(&m, 0.1 * s0, 1e4 * ratio * s0, 40);
            (
                flattest_slope(&m, &pts)
                    .expect("a local maximum of the slope")
                    .1,
                half_power_window(&pts, tol),
            )
        };
        // No window at the old criterion's threshold (4/27 of the new one).
        let (sl, w) = flattest(predicted * 4.0 / 27.0);
        assert!(sl < -0.5 - tol && w.is_none(), "{v:?}: {sl}, {w:?}");
        let (mut lo, mut hi) = (0.5 * predicted, 2.0 * predicted);
        for _ in 0..14 {
            let mid = (lo * hi).sqrt();
            if flattest(mid).0 >= -0.5 - tol {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let measured = (lo * hi).sqrt();
        println!(
            "{v:?}: window needs s_c/s0 > {measured:.4e} (scan), {predicted:.4e} (leading order)"
        );
        assert!(
            (measured / predicted - 1.0).abs() < 0.05,
            "{v:?}: scan {measured:e} vs predicted {predicted:e}"
        );
        assert!(half_power_window(
            &scan(
                &EpModel::new(1.0, 1e-12, 1.3 * measured * 1e-12, v).unwrap(),
                1e-13,
                1e-4,
                40
            ),
            tol
        )
        .is_some());
    }
}

#[test]
fn lambda_2n_sums_to_one_below_half() {
    for p in [
        0.05,
        0.25,
        0.4,
        0.49,
        p_of_c(0.9),
        p_of_c(0.95),
        p_of_c(0.99),
    ] {
        let s = lambda_sum(p);
        println!("p = {p}: sum lambda_2n − 1 = {:e}", s - 1.0);
        // Measured ≤ 1.2e-15.
        assert!((s - 1.0).abs() < 1e-13, "p = {p}: sum = {s}");
    }
    // For p > 1/2 the walk escapes: the sum is (1 − |2p − 1|)/(2p) = (1 − p)/p.
    let s = lambda_sum(0.6);
    println!("p = 0.6: sum − (1 − p)/p = {:e}", s - 0.4 / 0.6);
    assert!((s - 0.4 / 0.6).abs() < 1e-14, "p = 0.6: {s}"); // measured 1.1e-16
                                                            // First terms: λ_2 = (1/2p)(1/2)(4pq), λ_4 = (1/2p)(1/8)(4pq)^2.
    let p = 0.3f64;
    let q4 = 4.0 * p * (1.0 - p);
    let l = lambda_2n(p, 2);
    println!(
        "lambda_2, lambda_4 vs closed form: {:e}, {:e}",
        l[0] - 0.5 * q4 / (2.0 * p),
        l[1] - q4 * q4 / 8.0 / (2.0 * p)
    );
    assert!(
        (l[0] - 0.5 * q4 / (2.0 * p)).abs() < 1e-15
            && (l[1] - q4 * q4 / 8.0 / (2.0 * p)).abs() < 1e-15
    );
}

#[test]
fn mean_field_exponent_is_three_halves() {
    for c in [0.9, 0.95] {
        let s = sample_realisations(100_000, c, 300_000, 7).unwrap();
        let h = SizeHistogram::new(&s.sizes, 1, 8);
        let fit = fit_sizes(&h, 10, true, 200.0).unwrap();
        let (tau, se) = fit.fit.get("tau").unwrap();
        println!(
            "C = {c}: tau = {tau:.4} ± {se:.4}, n_c = {:?}, {} realisations",
            fit.fit.get("n_c"),
            s.realisations
        );
        // Statistical: within 3 s.e. of the fit (fixed seed, so deterministic). Measured
        // 1.4819 ± 0.0093 (1.9 s.e.), 1.4924 ± 0.0054 (1.4 s.e.); was ±0.05 flat.
        assert!((tau - 1.5).abs() <= 3.0 * se, "C = {c}: tau = {tau} ± {se}");
    }
}

#[test]
fn fixed_arrest_stress_falls_into_an_exact_cycle() {
    let mut m = MeanField::new(20_000, 0.9, 0.0, 3).unwrap();
    let cyc = m.find_cycle(3).expect("exact cycle with fixed sigma_a");
    assert_eq!(cyc.period_slips % 20_000, 0);
    // With disorder in sigma_a the same search finds nothing.
    let mut d = MeanField::new(20_000, 0.9, 0.1, 3).unwrap();
    assert!(d.find_cycle(3).is_none());
}
