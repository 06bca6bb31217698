//! Adaptive quadrature (Gauss–Kronrod 7/15, global bisection of the worst interval).
//!
//! Used for the elastic–plastic model (Eq. G3: the integral over stress drops spans many
//! decades, so it is done in ln s) and for bin integrals of ρ(s). Breakpoints are passed
//! where the integrand has kinks or jumps (F at x = 1 or 2), which keeps the rule exact to
//! rounding on each smooth piece.

/// Kronrod nodes (positive half, descending from 1) and weights for the 15-point rule.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// Gauss 7-point weights, for the Kronrod nodes with odd index (1, 3, 5, 7).
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

fn gk15<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64) -> (f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    for j in 0..7 {
        let x = h * XGK[j];
        let s = f(c - x) + f(c + x);
        k += WGK[j] * s;
        if j % 2 == 1 {
            g += WG[j / 2] * s;
        }
    }
    (k * h, ((k - g) * h).abs())
}

/// Result of [`integrate`].
#[derive(Debug, Clone, Copy)]
pub struct Quad {
    pub value: f64,
    /// Estimated absolute error (sum of |K15 − G7| over the final intervals).
    pub error: f64,
    pub intervals: usize,
}

/// ∫ f over [a, b] split at `breaks` (points outside (a, b) are ignored), to
/// |error| ≤ max(abs_tol, rel_tol·|∫|f||), with at most `max_intervals` intervals.
pub fn integrate<F: Fn(f64) -> f64>(
    f: F,
    a: f64,
    b: f64,
    breaks: &[f64],
    abs_tol: f64,
    rel_tol: f64,
    max_intervals: usize,
) -> Quad {
    let mut pts = vec![a];
    let mut bs: Vec<f64> = breaks.iter().copied().filter(|&x| x > a && x < b).collect();
    bs.sort_by(f64::total_cmp);
    pts.extend(bs);
    pts.push(b);
    let mut ivs: Vec<(f64, f64, f64, f64)> = pts
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| {
            let (v, e) = gk15(&f, w[0], w[1]);
            (w[0], w[1], v, e)
        })
        .collect();
    loop {
        let total: f64 = ivs.iter().map(|iv| iv.2).sum();
        let abs_total: f64 = ivs.iter().map(|iv| iv.2.abs()).sum();
        let err: f64 = ivs.iter().map(|iv| iv.3).sum();
        if err <= abs_tol.max(rel_tol * abs_total) || ivs.len() >= max_intervals {
            return Quad {
                value: total,
                error: err,
                intervals: ivs.len(),
            };
        }
        let (worst, _) = ivs
            .iter()
            .enumerate()
            .max_by(|x, y| x.1 .3.total_cmp(&y.1 .3))
            .expect("at least one interval");
        let (lo, hi, _, _) = ivs.swap_remove(worst);
        let mid = 0.5 * (lo + hi);
        if !(mid > lo && mid < hi) {
            // Interval at rounding resolution: accept what we have.
            return Quad {
                value: total,
                error: err,
                intervals: ivs.len() + 1,
            };
        }
        let (v1, e1) = gk15(&f, lo, mid);
        let (v2, e2) = gk15(&f, mid, hi);
        ivs.push((lo, mid, v1, e1));
        ivs.push((mid, hi, v2, e2));
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n), for fixed-order rules.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n.div_ceil(2) {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p1, mut p2) = (1.0, 0.0);
            for j in 0..n {
                let p3 = p2;
                p2 = p1;
                p1 = ((2 * j + 1) as f64 * z * p2 - j as f64 * p3) / (j + 1) as f64;
            }
            dp = n as f64 * (z * p1 - p2) / (z * z - 1.0);
            let z1 = z;
            z = z1 - p1 / dp;
            if (z - z1).abs() < 1e-16 {
                break;
            }
        }
        x[i] = -z;
        x[n - 1 - i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
        w[n - 1 - i] = w[i];
    }
    (x, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_known_integrals() {
        let q = integrate(
            |x: f64| x.sin(),
            0.0,
            std::f64::consts::PI,
            &[],
            1e-14,
            1e-13,
            1000,
        );
        let e1 = (q.value - 2.0).abs();
        assert!(e1 < 1e-13, "{q:?}");
        // Jump at 1: split there.
        let q = integrate(
            |x: f64| if x < 1.0 { 0.0 } else { 1.0 },
            0.0,
            3.0,
            &[1.0],
            1e-14,
            1e-13,
            1000,
        );
        let e2 = (q.value - 2.0).abs();
        assert!(e2 < 1e-13, "{q:?}");
        let (x, w) = gauss_legendre(8);
        let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(14)).sum();
        let e3 = (s - 2.0 / 15.0).abs();
        println!("quadrature errors: sin {e1:.2e}, step {e2:.2e}, GL8 x^14 {e3:.2e}");
        // Measured: 0, 0 (at the requested tolerance, the quadrature's own promise) and
        // 2.8e-17 (8 Gauss points integrate x^14 exactly; round-off only; was 1e-14).
        assert!(e3 < 3e-15);
    }
}
