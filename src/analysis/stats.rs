//! Small statistics helpers shared by the analyses: log-spaced bins, binomial errors,
//! coverage counting, ln n!.

/// Geometric bin edges from `lo` to at least `hi` with `per_decade` bins per decade; the
/// first edge is exactly `lo`, so a lower cut s0 is always a bin edge.
pub fn log_edges(lo: f64, hi: f64, per_decade: usize) -> Vec<f64> {
    assert!(lo > 0.0 && hi > lo && per_decade > 0);
    let n = ((hi / lo).log10() * per_decade as f64).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| lo * 10f64.powf(k as f64 / per_decade as f64))
        .collect()
}

/// Index of the bin of `x` for sorted `edges` (bins are [e_k, e_{k+1})), or None outside.
pub fn bin_index(edges: &[f64], x: f64) -> Option<usize> {
    if edges.len() < 2 || x.is_nan() || x < edges[0] || x >= edges[edges.len() - 1] {
        return None;
    }
    let k = edges.partition_point(|&e| e <= x);
    Some(k - 1)
}

/// Standard error of a binomial fraction k/n, sqrt(f(1 − f)/n).
pub fn binomial_se(k: usize, n: usize) -> f64 {
    if n == 0 {
        return f64::NAN;
    }
    let f = k as f64 / n as f64;
    (f * (1.0 - f) / n as f64).sqrt()
}

/// ln n! for n = 0..=n_max (exact sums of logs; cheap for the sizes we need).
pub fn ln_factorials(n_max: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(n_max + 1);
    let mut acc = 0.0;
    v.push(0.0);
    for n in 1..=n_max {
        acc += (n as f64).ln();
        v.push(acc);
    }
    v
}

/// Mean and sample standard deviation.
pub fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, v.sqrt())
}
