//! Conjugate gradients for `H u = b` on the space orthogonal to global translations.
//!
//! H (the backbone Hessian, rattlers already removed) is symmetric positive semi-definite
//! with the three translations as zero modes; every right-hand side used here sums to zero
//! over the grains, so it lies in the range of H and the system is consistent. CG started
//! from u = 0 with every vector projected orthogonal to the translations (mean of each
//! Cartesian component removed) then converges to the pseudo-inverse solution `u = H⁺ b`.
//!
//! **Tolerance and why it suffices.** CG stops when the residual `‖b − H u‖ ≤ tol ‖b‖`; the
//! default tol is 1e-10. The quantity wanted is the quadratic form `bᵀH⁺b`. For CG iterates
//! `bᵀu = uᵀHu` (the residual is orthogonal to the Krylov space), and
//! `bᵀH⁺b − bᵀu = rᵀH⁺r ≤ ‖r‖²/λ_min`, so the relative error of the non-affine term is at
//! most `tol² λ_max/λ_min`: below 1e-12 even for a condition number of 1e8, which is how
//! close to jamming the small eigenvalues go for the systems tested. The recursively updated
//! residual of CG drifts from the true one in floating point; the true residual is
//! recomputed at the end and CG is restarted from the current u (up to 8 times) while it
//! is above tol, so the residual reported is the true one.
//!
//! **Eigenvalue estimates.** The CG coefficients define the Lanczos tridiagonal matrix of H
//! on the Krylov space of b; its extreme eigenvalues (Ritz values, found by Sturm bisection)
//! estimate the largest and the smallest eigenvalue of H *that the response excites* (the
//! smallest converges from above). Their ratio is the condition number that governs the
//! number of iterations, and λ_min is the small eigenvalue that near jamming makes
//! "quasistatic" slow (docs/modulus.md).

use super::hessian::BlockCsr;

/// What a CG solve did.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct CgReport {
    /// Total CG iterations (matrix–vector products), restarts included.
    pub iterations: usize,
    /// Restarts from the true residual.
    pub restarts: usize,
    /// True relative residual `‖b − H u‖/‖b‖` at the end (0 for b = 0).
    pub residual: f64,
    /// The tolerance asked for.
    pub tol: f64,
    pub converged: bool,
    /// Smallest and largest Ritz value of H on the Krylov space of b (first pass; NaN if
    /// no iteration ran).
    pub lambda_min: f64,
    pub lambda_max: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum CgError {
    #[error(
        "the Hessian is not positive semi-definite: CG direction {iteration} has curvature pᵀHp/pᵀp = {curvature:.3e} (the packing is not at an energy minimum; relax it, e.g. --relax)"
    )]
    NotPositive { iteration: usize, curvature: f64 },
}

fn dot(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        s += x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    }
    s
}

/// Remove the mean of each component (the projection orthogonal to translations).
pub fn project(v: &mut [[f64; 3]]) {
    if v.is_empty() {
        return;
    }
    let mut m = [0.0; 3];
    for x in v.iter() {
        for c in 0..3 {
            m[c] += x[c];
        }
    }
    let inv = 1.0 / v.len() as f64;
    for x in v.iter_mut() {
        for c in 0..3 {
            x[c] -= m[c] * inv;
        }
    }
}

const MAX_RESTARTS: usize = 8;

/// Solve `H u = b` (module docs). Returns u (orthogonal to translations) and the report.
pub fn solve(
    h: &BlockCsr,
    b: &[[f64; 3]],
    tol: f64,
    max_iter: usize,
) -> Result<(Vec<[f64; 3]>, CgReport), CgError> {
    let n = h.n;
    let mut rhs = b.to_vec();
    project(&mut rhs);
    let bnorm = dot(&rhs, &rhs).sqrt();
    let mut x = vec![[0.0; 3]; n];
    let mut rep = CgReport {
        tol,
        lambda_min: f64::NAN,
        lambda_max: f64::NAN,
        ..Default::default()
    };
    if bnorm == 0.0 {
        rep.converged = true;
        return Ok((x, rep));
    }
    let target = tol * bnorm;
    let mut r = rhs.clone();
    let mut p = vec![[0.0; 3]; n];
    let mut hp = vec![[0.0; 3]; n];
    let mut alphas = Vec::new();
    let mut betas = Vec::new();
    let mut first_pass = true;
    loop {
        // One CG pass from the current x with residual r.
        p.copy_from_slice(&r);
        let mut rr = dot(&r, &r);
        while rr.sqrt() > target && rep.iterations < max_iter {
            h.matvec(&p, &mut hp);
            project(&mut hp);
            let php = dot(&p, &hp);
            let pp = dot(&p, &p);
            if php <= 0.0 {
                return Err(CgError::NotPositive {
                    iteration: rep.iterations,
                    curvature: php / pp,
                });
            }
            let alpha = rr / php;
            for a in 0..n {
                for c in 0..3 {
                    x[a][c] += alpha * p[a][c];
                    r[a][c] -= alpha * hp[a][c];
                }
            }
            let rr_new = dot(&r, &r);
            let beta = rr_new / rr;
            if first_pass {
                alphas.push(alpha);
                betas.push(beta);
            }
            for a in 0..n {
                for c in 0..3 {
                    p[a][c] = r[a][c] + beta * p[a][c];
                }
            }
            rr = rr_new;
            rep.iterations += 1;
        }
        if first_pass && !alphas.is_empty() {
            let (lo, hi) = ritz_extremes(&alphas, &betas);
            rep.lambda_min = lo;
            rep.lambda_max = hi;
        }
        first_pass = false;
        // True residual.
        h.matvec(&x, &mut hp);
        for a in 0..n {
            for c in 0..3 {
                r[a][c] = rhs[a][c] - hp[a][c];
            }
        }
        project(&mut r);
        let true_norm = dot(&r, &r).sqrt();
        rep.residual = true_norm / bnorm;
        if true_norm <= target {
            rep.converged = true;
            break;
        }
        if rep.iterations >= max_iter || rep.restarts >= MAX_RESTARTS {
            break;
        }
        rep.restarts += 1;
    }
    project(&mut x);
    Ok((x, rep))
}

/// Extreme eigenvalues of the Lanczos tridiagonal matrix built from CG coefficients:
/// diagonal `1/α_k + β_{k−1}/α_{k−1}`, off-diagonal `√β_k/α_k`.
fn ritz_extremes(alphas: &[f64], betas: &[f64]) -> (f64, f64) {
    let m = alphas.len();
    let mut d = vec![0.0; m];
    let mut e = vec![0.0; m.saturating_sub(1)];
    for k in 0..m {
        d[k] = 1.0 / alphas[k]
            + if k > 0 {
                betas[k - 1] / alphas[k - 1]
            } else {
                0.0
            };
        if k + 1 < m {
            e[k] = betas[k].sqrt() / alphas[k];
        }
    }
    // Gershgorin bounds, then bisection on the Sturm count.
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for k in 0..m {
        let rad =
            if k > 0 { e[k - 1].abs() } else { 0.0 } + if k + 1 < m { e[k].abs() } else { 0.0 };
        lo = lo.min(d[k] - rad);
        hi = hi.max(d[k] + rad);
    }
    // Number of eigenvalues below x.
    let count = |x: f64| -> usize {
        let mut c = 0;
        let mut q = d[0] - x;
        if q < 0.0 {
            c += 1;
        }
        for k in 1..m {
            let qq = if q == 0.0 {
                f64::EPSILON * (e[k - 1].abs() + 1e-300)
            } else {
                q
            };
            q = d[k] - x - e[k - 1] * e[k - 1] / qq;
            if q < 0.0 {
                c += 1;
            }
        }
        c
    };
    let bisect = |target: usize| -> f64 {
        // Smallest x with count(x) > target, i.e. the (target+1)-th eigenvalue.
        let (mut a, mut b) = (lo, hi);
        for _ in 0..200 {
            let mid = 0.5 * (a + b);
            if mid <= a || mid >= b {
                break;
            }
            if count(mid) > target {
                b = mid;
            } else {
                a = mid;
            }
        }
        0.5 * (a + b)
    };
    (bisect(0), bisect(m - 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ritz_extremes_of_a_known_tridiagonal() {
        // CG on H = diag(1, 2, ..., 6) (per Cartesian component) projected orthogonal to
        // the translations: the operator is P H P on the 5-dimensional zero-mean space,
        // whose eigenvalues interlace 1..6 (one in each of (1, 2), ..., (5, 6)). The
        // alternating right-hand side excites all five, so CG reaches the whole Krylov space
        // and by Kaniel–Paige the Ritz extremes are then the exact extremes of P H P, up to
        // round-off; the reference is a dense eigendecomposition of P H P.
        let n = 6;
        let diag: Vec<[[f64; 3]; 3]> = (0..n)
            .map(|a| {
                let v = (a + 1) as f64;
                [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, v]]
            })
            .collect();
        let h = BlockCsr {
            n,
            diag,
            row_start: vec![0; n + 1],
            cols: vec![],
            blocks: vec![],
        };
        // A right-hand side with zero mean per component (the projection leaves it alone).
        let b: Vec<[f64; 3]> = (0..n)
            .map(|a| {
                let s = if a % 2 == 0 { 1.0 } else { -1.0 };
                [s, s, s]
            })
            .collect();
        let (x, rep) = solve(&h, &b, 1e-12, 100).unwrap();
        assert!(rep.converged, "{rep:?}");
        assert!(rep.residual < 1e-12);
        // The projected system differs from the diagonal one; check H x = P b directly.
        let mut hx = vec![[0.0; 3]; n];
        h.matvec(&x, &mut hx);
        project(&mut hx);
        let mut worst = 0.0f64;
        for a in 0..n {
            for c in 0..3 {
                worst = worst.max((hx[a][c] - b[a][c]).abs());
            }
        }
        // Dense reference: eigenvalues of P diag(1..6) P, minus the zero of the translation.
        let pm = nalgebra::DMatrix::<f64>::from_fn(n, n, |i, j| {
            (if i == j { 1.0 } else { 0.0 }) - 1.0 / n as f64
        });
        let d = nalgebra::DMatrix::<f64>::from_fn(
            n,
            n,
            |i, j| {
                if i == j {
                    (i + 1) as f64
                } else {
                    0.0
                }
            },
        );
        let mut ev: Vec<f64> = (&pm * d * &pm)
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .copied()
            .collect();
        ev.sort_by(f64::total_cmp);
        assert!(ev[0].abs() < 1e-12, "translation mode {}", ev[0]);
        let (lmin, lmax) = (ev[1], ev[n - 1]);
        assert!((1.0..2.0).contains(&lmin) && (5.0..6.0).contains(&lmax));
        let (emin, emax) = (
            (rep.lambda_min - lmin).abs() / lmin,
            (rep.lambda_max - lmax).abs() / lmax,
        );
        println!(
            "CG {} its, residual {:.2e}, |Hx - b| {worst:.2e}; Ritz [{:.17}, {:.17}], dense [{lmin:.17}, {lmax:.17}], rel err {emin:.2e}, {emax:.2e}",
            rep.iterations, rep.residual, rep.lambda_min, rep.lambda_max
        );
        // Measured (5 iterations): |Hx - b| 1.1e-16, Ritz errors 1.0e-15 and 0 (round-off
        // of the CG coefficients); held at about 100× that.
        assert_eq!(rep.iterations, 5, "the Krylov space has dimension 5");
        assert!(worst < 1e-14, "|Hx - b| = {worst:e}");
        assert!(
            emin < 1e-13 && emax < 1e-13,
            "{rep:?} vs dense [{lmin}, {lmax}]"
        );
    }
}
