//! The mean-field slip model of Appendix B (Eqs. si … lambda:final).
//!
//! N′ sites carry stresses σ_i ∈ [σ_a, σ_y]. The drive raises all σ_i together (K V t); a
//! site with σ_i ≥ σ_y slips to σ_a and raises every other site by
//! s_oth = C (σ_y − σ_a)/N′ (the paper's uniform redistribution), which can make further
//! sites slip: an avalanche of n slips, stress drop s = (1 − C)(σ_y − σ_a) n/N′ (Eq. dsn).
//!
//! **Exact arithmetic.** Stresses are integers in units of (σ_y − σ_a)/2^52, with σ_a = 0
//! and σ_y = 2^52, so ties (sites slipping in the same avalanche stay exactly s_oth apart)
//! are decided exactly rather than by rounding. C is represented as round(C·2^52/N′)·N′/2^52.
//!
//! **Exact cycle.** With a fixed σ_a the slipped site lands below all others, so the sites
//! keep their order (a FIFO); after one rotation (N′ slips) the gaps inside each past
//! avalanche are exactly s_oth and the dynamics repeats the first rotation exactly. The
//! "steady state" of the fixed-σ_a model is that cycle, and counting many rotations would
//! count the same avalanches again. [`MeanField::find_cycle`] detects it by comparing the
//! full relative state. Honest statistics therefore come from
//! [`sample_realisations`] (independent random initial states, iid uniform σ_i, which is the
//! Poisson state the paper assumes in Eq. X:dis; only avalanches that never reach a site
//! that already slipped are kept), or from [`sample_disorder`] (σ_a,i drawn uniformly in
//! [σ_a, σ_a + w(σ_y − σ_a)] at every slip, redistribution C(σ_y − σ_a,i)/N′, which has a
//! genuine mixing steady state).
//!
//! **Theory.** λ_2n (the paper's first-passage probabilities of the ±Δx walk), their
//! asymptote and n_c = 1/ln(1 + (C−1)²), and for comparison the exact law of the
//! Poisson-gap process: the number of sites within reach after n slips is Poisson(nC), so
//! the avalanche size is Borel distributed, P(n) = e^(−Cn)(Cn)^(n−1)/n!, whose tail is
//! n^(−3/2) e^(−n/n_B) with n_B = 1/(C − 1 − ln C).

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp1};

use super::avalanche::fit_binned_power_law;
use super::lsq::FitResult;
use super::quad::gauss_legendre;
use super::{positive, AnalysisError};
use crate::io::atomic::write_atomic;
use crate::plot::{write_figure, Panel, Series};

/// σ_y − σ_a in integer stress units.
const UNIT: i64 = 1 << 52;
/// Renormalise the running offset before it can overflow.
const OFFSET_LIMIT: i64 = 1 << 61;

/// Max-priority queue for the disordered model. A slipped site returns to
/// σ_a,i ≤ σ_a + w(σ_y − σ_a), far below the maximum at σ_y, so the popped maxima move
/// down through the values almost monotonically: values are kept in a ring of coarse
/// buckets (width (σ_y − σ_a)/64, unsorted appends), and the bucket holding the maximum is
/// sorted once when the maximum reaches it. Rare insertions into that bucket (w close to 1)
/// go in by binary search. O(1) amortised with sequential memory access; a binary heap of
/// 10⁶ sites is several times slower here.
struct BucketQueue {
    buckets: Vec<Vec<i64>>,
    /// Absolute coarse index of the bucket holding the maximum.
    ptr: i64,
    /// Ring slot that is currently sorted ascending (the one at `ptr`).
    sorted: Option<usize>,
}

/// Coarse bucket width 2^46 = (σ_y − σ_a)/64 in integer stress units.
const BUCKET_SHIFT: u32 = 46;
/// Ring size: 256 buckets span 4 (σ_y − σ_a), more than the live range of values.
const RING: i64 = 256;

impl BucketQueue {
    fn new(values: Vec<i64>) -> Self {
        let mut q = Self {
            buckets: vec![Vec::new(); RING as usize],
            ptr: values.iter().map(|v| v >> BUCKET_SHIFT).max().unwrap_or(0),
            sorted: None,
        };
        for v in values {
            let s = q.slot(v >> BUCKET_SHIFT);
            q.buckets[s].push(v);
        }
        q
    }
    fn slot(&self, k: i64) -> usize {
        k.rem_euclid(RING) as usize
    }
    fn push(&mut self, v: i64) {
        let k = v >> BUCKET_SHIFT;
        let s = self.slot(k);
        if k > self.ptr {
            self.ptr = k;
            self.sorted = None;
            self.buckets[s].push(v);
        } else if self.sorted == Some(s) && k == self.ptr {
            let b = &mut self.buckets[s];
            let pos = b.partition_point(|&x| x < v);
            b.insert(pos, v);
        } else {
            self.buckets[s].push(v);
        }
    }
    /// Slot of the bucket with the maximum, sorted ascending (maximum last).
    fn locate(&mut self) -> usize {
        loop {
            let s = self.slot(self.ptr);
            if self.sorted != Some(s) {
                self.buckets[s].sort_unstable();
                self.sorted = Some(s);
            }
            if !self.buckets[s].is_empty() {
                return s;
            }
            self.ptr -= 1;
        }
    }
    fn peek(&mut self) -> i64 {
        let s = self.locate();
        *self.buckets[s].last().expect("non-empty")
    }
    fn pop(&mut self) -> i64 {
        let s = self.locate();
        self.buckets[s].pop().expect("non-empty")
    }
    fn drain(&mut self) -> Vec<i64> {
        self.sorted = None;
        self.buckets.iter_mut().flat_map(std::mem::take).collect()
    }
}

/// A mean-field lattice of N′ sites.
pub struct MeanField {
    sites: usize,
    c: f64,
    /// Disorder width w of σ_a (fraction of σ_y − σ_a); 0 = fixed σ_a.
    disorder: f64,
    kick: i64,
    offset: i64,
    fifo: VecDeque<i64>,
    queue: BucketQueue,
    rng: ChaCha8Rng,
    /// Total number of slips so far.
    pub slips: u64,
    pub avalanches: u64,
}

/// An exact cycle of the fixed-σ_a dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cycle {
    /// Slips after which the reference state was taken.
    pub reference_slips: u64,
    /// Period in slips (a multiple of N′) and in avalanches.
    pub period_slips: u64,
    pub period_avalanches: u64,
}

impl MeanField {
    /// New lattice with iid uniform stresses in [σ_a, σ_y). 0 < C < 1, N′ ≥ 2, 0 ≤ w ≤ 1.
    pub fn new(sites: usize, c: f64, disorder: f64, seed: u64) -> Result<Self, AnalysisError> {
        if !(c > 0.0 && c < 1.0) {
            return Err(AnalysisError::param(
                "C",
                c,
                "must satisfy 0 < C < 1 (C >= 1 gives infinite avalanches)",
            ));
        }
        if !(2..=100_000_000).contains(&sites) {
            return Err(AnalysisError::param("sites", sites, "N' must be 2 ..= 1e8"));
        }
        if !(0.0..=1.0).contains(&disorder) {
            return Err(AnalysisError::param(
                "disorder",
                disorder,
                "w must be in [0, 1]",
            ));
        }
        let kick = (c * UNIT as f64 / sites as f64).round() as i64;
        if kick < 1 {
            return Err(AnalysisError::param(
                "sites",
                sites,
                "too many sites for the integer stress resolution",
            ));
        }
        let mut m = Self {
            sites,
            c,
            disorder,
            kick,
            offset: 0,
            fifo: VecDeque::new(),
            queue: BucketQueue::new(Vec::new()),
            rng: ChaCha8Rng::seed_from_u64(seed),
            slips: 0,
            avalanches: 0,
        };
        m.randomise();
        Ok(m)
    }

    /// The C actually simulated (kick·N′/2^52).
    pub fn c_effective(&self) -> f64 {
        self.kick as f64 * self.sites as f64 / UNIT as f64
    }

    /// Fresh random stresses: iid uniform in [σ_a, σ_y) for a fixed σ_a (the stationary
    /// density of that model, and the Poisson state of Eq. X:dis); with disorder w, iid from
    /// the stationary density of the disordered model, ∝ min(σ/(wΔ), 1), so that the
    /// branching ratio starts at its steady value (a uniform start would carry a density
    /// excess of order w that relaxes only over ~1/(πw)² rotations).
    pub fn randomise(&mut self) {
        let n = self.sites;
        self.offset = 0;
        self.slips = 0;
        self.avalanches = 0;
        if self.disorder == 0.0 {
            // Sorted uniforms from exponential spacings, O(N′); descending (front = largest).
            let e: Vec<f64> = (0..=n).map(|_| Exp1.sample(&mut self.rng)).collect();
            let total: f64 = e.iter().sum();
            let mut acc = total;
            let mut vals = Vec::with_capacity(n);
            for x in e.iter().take(n) {
                acc -= x;
                vals.push(
                    ((acc / total) * UNIT as f64)
                        .floor()
                        .clamp(0.0, (UNIT - 1) as f64) as i64,
                );
            }
            self.fifo = vals.into();
            self.queue = BucketQueue::new(Vec::new());
        } else {
            // Inverse CDF of p(σ) ∝ min(σ/w, 1) on [0, 1): F = σ²/(2w)/(1 − w/2) below w.
            let w = self.disorder;
            let norm = 1.0 - 0.5 * w;
            let vals: Vec<i64> = (0..n)
                .map(|_| {
                    let u: f64 = self.rng.gen::<f64>() * norm;
                    let s = if u < 0.5 * w {
                        (2.0 * w * u).sqrt()
                    } else {
                        u + 0.5 * w
                    };
                    (s * UNIT as f64).floor().clamp(0.0, (UNIT - 1) as f64) as i64
                })
                .collect();
            self.fifo.clear();
            self.queue = BucketQueue::new(vals);
        }
    }

    fn top(&mut self) -> i64 {
        if self.disorder == 0.0 {
            self.fifo[0]
        } else {
            self.queue.peek()
        }
    }

    fn renormalise(&mut self) {
        let o = self.offset;
        self.offset = 0;
        if self.disorder == 0.0 {
            self.fifo.iter_mut().for_each(|v| *v += o);
        } else {
            let v: Vec<i64> = self.queue.drain().into_iter().map(|v| v + o).collect();
            self.queue = BucketQueue::new(v);
        }
    }

    /// Drive to the next slip and run the avalanche; returns its size n (number of slips).
    pub fn next_avalanche(&mut self) -> u64 {
        if self.offset > OFFSET_LIMIT {
            self.renormalise();
        }
        let drive = UNIT - (self.top() + self.offset);
        self.offset += drive.max(0);
        let mut n = 0u64;
        loop {
            n += 1;
            if self.disorder == 0.0 {
                self.fifo.pop_front();
                self.offset += self.kick;
                self.fifo.push_back(-self.offset);
            } else {
                self.queue.pop();
                let land = (self.rng.gen::<f64>() * self.disorder * UNIT as f64).floor() as i64;
                let kick = (self.c * (UNIT - land) as f64 / self.sites as f64).round() as i64;
                self.offset += kick;
                self.queue.push(land - self.offset);
            }
            if self.top() + self.offset < UNIT {
                break;
            }
        }
        self.slips += n;
        self.avalanches += 1;
        n
    }

    /// Look for an exact cycle of the fixed-σ_a dynamics: after one rotation, take the state
    /// relative to its largest stress at an avalanche start, then compare at every later
    /// avalanche start that is a whole number of rotations later, for up to `rotations`.
    pub fn find_cycle(&mut self, rotations: u64) -> Option<Cycle> {
        if self.disorder != 0.0 {
            return None;
        }
        let n = self.sites as u64;
        while self.slips < n {
            self.next_avalanche();
        }
        let rel = |f: &VecDeque<i64>| {
            let t = f[0];
            f.iter().map(|v| v - t).collect::<Vec<i64>>()
        };
        let snap = rel(&self.fifo);
        let (s0, a0) = (self.slips, self.avalanches);
        while self.slips < s0 + rotations * n {
            self.next_avalanche();
            let d = self.slips - s0;
            if d.is_multiple_of(n) && rel(&self.fifo) == snap {
                return Some(Cycle {
                    reference_slips: s0,
                    period_slips: d,
                    period_avalanches: self.avalanches - a0,
                });
            }
        }
        None
    }
}

/// Avalanche sizes drawn from the model.
#[derive(Debug, Clone)]
pub struct MfSample {
    pub sizes: Vec<u64>,
    pub realisations: usize,
    /// Avalanches dropped because they reached an already slipped site (realisations).
    pub discarded: usize,
    pub slips: u64,
    pub c_effective: f64,
}

/// Independent realisations: a fresh iid uniform state each, keeping the avalanches of its
/// first rotation that touch only sites that have not slipped yet.
pub fn sample_realisations(
    sites: usize,
    c: f64,
    n_avalanches: usize,
    seed: u64,
) -> Result<MfSample, AnalysisError> {
    let mut m = MeanField::new(sites, c, 0.0, seed)?;
    let mut out = MfSample {
        sizes: Vec::with_capacity(n_avalanches),
        realisations: 0,
        discarded: 0,
        slips: 0,
        c_effective: m.c_effective(),
    };
    while out.sizes.len() < n_avalanches {
        if out.realisations > 0 {
            m.randomise();
        }
        out.realisations += 1;
        loop {
            let n = m.next_avalanche();
            // The avalanche is clean if its slips and its stopping site were all original.
            if m.slips < sites as u64 {
                out.sizes.push(n);
                if out.sizes.len() == n_avalanches {
                    break;
                }
            } else {
                out.discarded += 1;
                break;
            }
        }
        out.slips += m.slips;
        if out.realisations > 10_000_000 {
            return Err(AnalysisError::Data(
                "too many realisations; increase sites".into(),
            ));
        }
    }
    Ok(out)
}

/// Steady state of the model with disorder w in σ_a: `warmup` rotations, then record.
pub fn sample_disorder(
    sites: usize,
    c: f64,
    w: f64,
    warmup: u64,
    n_avalanches: usize,
    seed: u64,
) -> Result<MfSample, AnalysisError> {
    if !(w > 0.0 && w <= 1.0) {
        return Err(AnalysisError::param(
            "disorder",
            w,
            "must be in (0, 1] for the disorder mode",
        ));
    }
    let mut m = MeanField::new(sites, c, w, seed)?;
    while m.slips < warmup * sites as u64 {
        m.next_avalanche();
    }
    let s0 = m.slips;
    let sizes: Vec<u64> = (0..n_avalanches).map(|_| m.next_avalanche()).collect();
    Ok(MfSample {
        sizes,
        realisations: 1,
        discarded: 0,
        slips: m.slips - s0,
        c_effective: m.c_effective(),
    })
}

/// The paper's p of the ±Δx walk: p = (1 + (C−1)/√(1 + (C−1)²))/2.
pub fn p_of_c(c: f64) -> f64 {
    let d = c - 1.0;
    0.5 * (1.0 + d / (1.0 + d * d).sqrt())
}

/// The paper's n_c = 1/ln(1 + (C−1)²) (Eq. lambda:final).
pub fn n_c_paper(c: f64) -> f64 {
    1.0 / (1.0 + (c - 1.0).powi(2)).ln()
}

/// Cut-off of the Borel law, 1/(C − 1 − ln C).
pub fn n_c_borel(c: f64) -> f64 {
    1.0 / (c - 1.0 - c.ln())
}

/// λ_2n for n = 1..=n_max (index 0 holds n = 1): (1/2p)(−1)^(n+1) binom(1/2, n)(4p(1−p))^n.
pub fn lambda_2n(p: f64, n_max: usize) -> Vec<f64> {
    let ln_q = (4.0 * p * (1.0 - p)).ln();
    let mut out = Vec::with_capacity(n_max);
    // a_n = (−1)^(n+1) binom(1/2, n) > 0: a_1 = 1/2, a_{n+1} = a_n (n − 1/2)/(n + 1); kept in logs.
    let mut ln_a = 0.5f64.ln();
    for n in 1..=n_max {
        out.push((ln_a + n as f64 * ln_q).exp() / (2.0 * p));
        ln_a += ((n as f64 - 0.5) / (n as f64 + 1.0)).ln();
    }
    out
}

/// Σ_n λ_2n, summed until the remaining tail is below 1e-17 (bounded by the geometric
/// majorant term·q/(1−q)).
pub fn lambda_sum(p: f64) -> f64 {
    let q = 4.0 * p * (1.0 - p);
    let mut ln_a = 0.5f64.ln();
    let (mut sum, mut comp) = (0.0f64, 0.0f64);
    let mut n = 1usize;
    loop {
        let term = (ln_a + n as f64 * q.ln()).exp() / (2.0 * p);
        // Kahan summation.
        let y = term - comp;
        let t = sum + y;
        comp = (t - sum) - y;
        sum = t;
        if q < 1.0 && term * q / (1.0 - q) < 1e-17 || n > 100_000_000 {
            return sum;
        }
        ln_a += ((n as f64 - 0.5) / (n as f64 + 1.0)).ln();
        n += 1;
    }
}

/// The asymptote (Eq. lambda:final): λ_2n ≈ n^(−3/2) e^(−n/n_c) / (4 √π p).
pub fn lambda_asymptote(c: f64, n: f64) -> f64 {
    n.powf(-1.5) * (-n / n_c_paper(c)).exp() / (4.0 * std::f64::consts::PI.sqrt() * p_of_c(c))
}

fn ln_factorial(n: u64) -> f64 {
    if n < 25 {
        (1..=n).map(|k| (k as f64).ln()).sum()
    } else {
        let x = n as f64;
        x * x.ln() - x + 0.5 * (2.0 * std::f64::consts::PI * x).ln() + 1.0 / (12.0 * x)
            - 1.0 / (360.0 * x.powi(3))
            + 1.0 / (1260.0 * x.powi(5))
    }
}

/// Borel probability P(n) = e^(−Cn)(Cn)^(n−1)/n!.
pub fn borel_pmf(c: f64, n: u64) -> f64 {
    let x = n as f64;
    (-c * x + (x - 1.0) * (c * x).ln() - ln_factorial(n)).exp()
}

/// Integer log bins [e_k, e_{k+1}) from n0, `per_decade` per decade, up to ≥ n_hi.
pub fn integer_edges(n0: u64, n_hi: u64, per_decade: usize) -> Vec<u64> {
    let mut e = vec![n0];
    let mut k = 1;
    loop {
        let next = (n0 as f64 * 10f64.powf(k as f64 / per_decade as f64)).ceil() as u64;
        let last = *e.last().expect("non-empty");
        if next > last {
            e.push(next);
        }
        if next > n_hi {
            break;
        }
        k += 1;
    }
    e
}

/// Σ_{n=a}^{b−1} n^(−τ) e^(−n/n_c): exact below n = 400, and ∫_{a−1/2}^{b−1/2} (midpoint
/// Euler–Maclaurin, relative error ~ 1/(24 n²)) above, by Gauss–Legendre in ln n.
fn bin_sum(tau: f64, nc: f64, a: u64, b: u64, gl: &(Vec<f64>, Vec<f64>)) -> f64 {
    const EXACT: u64 = 400;
    let f = |x: f64| x.powf(-tau) * (-x / nc).exp();
    let mut s = 0.0;
    let mut lo = a;
    while lo < b && lo < EXACT {
        s += f(lo as f64);
        lo += 1;
    }
    if lo < b {
        let (u0, u1) = ((lo as f64 - 0.5).ln(), (b as f64 - 0.5).ln());
        let (c, h) = (0.5 * (u0 + u1), 0.5 * (u1 - u0));
        s +=
            gl.0.iter()
                .zip(&gl.1)
                .map(|(x, w)| {
                    let y = (c + h * x).exp();
                    w * y * f(y)
                })
                .sum::<f64>()
                * h;
    }
    s
}

/// Fit of P(n) = A n^(−τ) e^(−n/n_c) to the sizes n ≥ n0 (binned Poisson ML).
#[derive(Debug, Clone)]
pub struct SizeFit {
    /// Parameters `A`, `tau`, `n_c`.
    pub fit: FitResult,
    pub n0: u64,
}

/// Binned size counts.
#[derive(Debug, Clone)]
pub struct SizeHistogram {
    pub edges: Vec<u64>,
    pub counts: Vec<u64>,
    pub total: u64,
}

impl SizeHistogram {
    pub fn new(sizes: &[u64], n_lo: u64, per_decade: usize) -> Self {
        let n_max = sizes.iter().copied().max().unwrap_or(1);
        let edges = integer_edges(
            n_lo.max(1),
            n_max.saturating_mul(10).max(n_lo * 10),
            per_decade,
        );
        let mut counts = vec![0u64; edges.len() - 1];
        for &n in sizes {
            let k = edges.partition_point(|&e| e <= n);
            if k >= 1 && k < edges.len() {
                counts[k - 1] += 1;
            }
        }
        Self {
            edges,
            counts,
            total: sizes.len() as u64,
        }
    }
    pub fn width(&self, k: usize) -> f64 {
        (self.edges[k + 1] - self.edges[k]) as f64
    }
    /// Geometric centre of the integers in the bin.
    pub fn center(&self, k: usize) -> f64 {
        (self.edges[k] as f64 * (self.edges[k + 1] - 1) as f64).sqrt()
    }
    pub fn density(&self, k: usize) -> f64 {
        self.counts[k] as f64 / (self.total as f64 * self.width(k))
    }
    pub fn density_err(&self, k: usize) -> f64 {
        (self.counts[k] as f64).sqrt() / (self.total as f64 * self.width(k))
    }
}

/// Fit the histogram bins with lower edge ≥ n0; τ = 3/2 fixed unless `tau_free`.
pub fn fit_sizes(
    h: &SizeHistogram,
    n0: u64,
    tau_free: bool,
    nc_guess: f64,
) -> Result<SizeFit, AnalysisError> {
    let bins: Vec<usize> = (0..h.counts.len()).filter(|&k| h.edges[k] >= n0).collect();
    let n_above: u64 = bins.iter().map(|&k| h.counts[k]).sum();
    if n_above < 20 || bins.len() < 4 {
        return Err(AnalysisError::Data(format!(
            "{n_above} avalanches in {} bins with n >= {n0}",
            bins.len()
        )));
    }
    let gl = gauss_legendre(16);
    let total = h.total as f64;
    let nc0 = if positive(nc_guess) { nc_guess } else { 100.0 };
    let fit = fit_binned_power_law(
        &h.counts,
        &bins,
        total,
        n_above,
        nc0,
        tau_free,
        "n_c",
        |tau, nc, k| bin_sum(tau, nc, h.edges[k], h.edges[k + 1], &gl),
    )?;
    Ok(SizeFit { fit, n0 })
}

/// Pearson χ² per bin of the histogram (bins with n ≥ n0 and expected count ≥ 5) against a
/// parameter-free pmf.
pub fn pearson_vs(h: &SizeHistogram, n0: u64, pmf: impl Fn(u64) -> f64) -> (f64, usize) {
    let mut chi2 = 0.0;
    let mut nb = 0;
    for k in 0..h.counts.len() {
        if h.edges[k] < n0 {
            continue;
        }
        let mu: f64 = (h.edges[k]..h.edges[k + 1]).map(&pmf).sum::<f64>() * h.total as f64;
        if mu >= 5.0 {
            chi2 += (h.counts[k] as f64 - mu).powi(2) / mu;
            nb += 1;
        }
    }
    (chi2 / nb.max(1) as f64, nb)
}

/// One C of `granshear model meanfield`.
#[derive(Debug, Clone)]
pub struct MfResult {
    pub c: f64,
    pub mode: String,
    /// Disorder width w (0 = fixed σ_a, realisations).
    pub disorder: f64,
    pub sample: MfSample,
    pub sites: usize,
    pub hist: SizeHistogram,
    pub fit_fixed: Result<SizeFit, String>,
    pub fit_free: Result<SizeFit, String>,
    pub cycle: Option<Cycle>,
    pub cycle_checked_rotations: u64,
    /// Reduced χ² per bin of the histogram vs Borel, vs λ with size = 2n, vs λ with size = n.
    pub chi2_borel: (f64, usize),
    pub chi2_lambda_steps: (f64, usize),
    pub chi2_lambda_index: (f64, usize),
}

/// Options for [`run`].
#[derive(Debug, Clone)]
pub struct MfOptions {
    /// N′; 0 = automatic, max(1e5, 100·2 n_c(C)) rounded up.
    pub sites: usize,
    pub avalanches: usize,
    /// 0 = independent realisations of the fixed-σ_a model; > 0 = steady state with this w.
    pub disorder: f64,
    pub warmup_rotations: u64,
    pub n0: u64,
    pub bins_per_decade: usize,
    pub seed: u64,
    pub cycle_rotations: u64,
}

impl Default for MfOptions {
    fn default() -> Self {
        Self {
            sites: 0,
            avalanches: 300_000,
            disorder: 0.0,
            warmup_rotations: 3,
            n0: 10,
            bins_per_decade: 8,
            seed: 1,
            cycle_rotations: 3,
        }
    }
}

pub fn auto_sites(c: f64) -> usize {
    let n = (200.0 * n_c_paper(c)).max(1e5);
    ((n / 1e5).ceil() * 1e5) as usize
}

pub fn run(c: f64, o: &MfOptions) -> Result<MfResult, AnalysisError> {
    let sites = if o.sites == 0 { auto_sites(c) } else { o.sites };
    if !(1..=100).contains(&o.bins_per_decade) {
        return Err(AnalysisError::param(
            "bins_per_decade",
            o.bins_per_decade,
            "must be 1..=100",
        ));
    }
    if o.avalanches < 100 {
        return Err(AnalysisError::param(
            "avalanches",
            o.avalanches,
            "must be >= 100",
        ));
    }
    let (sample, mode) = if o.disorder > 0.0 {
        (
            sample_disorder(
                sites,
                c,
                o.disorder,
                o.warmup_rotations,
                o.avalanches,
                o.seed,
            )?,
            format!(
                "steady state, disorder w = {} in sigma_a, warm-up {} rotations",
                o.disorder, o.warmup_rotations
            ),
        )
    } else {
        (
            sample_realisations(sites, c, o.avalanches, o.seed)?,
            "independent realisations (fixed sigma_a)".to_string(),
        )
    };
    // Exact-cycle check of the fixed-σ_a dynamics on a separate lattice of the same N′.
    let cycle = if o.disorder == 0.0 && o.cycle_rotations > 0 {
        MeanField::new(sites, c, 0.0, o.seed ^ 0x5eed)?.find_cycle(o.cycle_rotations)
    } else {
        None
    };
    let hist = SizeHistogram::new(&sample.sizes, 1, o.bins_per_decade);
    let ce = sample.c_effective;
    let fit_fixed = fit_sizes(&hist, o.n0, false, n_c_borel(ce)).map_err(|e| e.to_string());
    let guess = fit_fixed
        .as_ref()
        .map_or(n_c_borel(ce), |f| f.fit.value("n_c"));
    let fit_free = fit_sizes(&hist, o.n0, true, guess).map_err(|e| e.to_string());
    let p = p_of_c(ce);
    let n_max = hist.edges[hist.edges.len() - 1] as usize + 2;
    let lam = lambda_2n(p, n_max);
    let chi2_borel = pearson_vs(&hist, o.n0, |n| borel_pmf(ce, n));
    let chi2_lambda_steps = pearson_vs(&hist, o.n0, |n| {
        if n % 2 == 0 {
            lam[(n / 2 - 1) as usize]
        } else {
            0.0
        }
    });
    let chi2_lambda_index = pearson_vs(&hist, o.n0, |n| lam[(n - 1) as usize]);
    Ok(MfResult {
        c,
        mode,
        disorder: o.disorder,
        sample,
        sites,
        hist,
        fit_fixed,
        fit_free,
        cycle,
        cycle_checked_rotations: o.cycle_rotations,
        chi2_borel,
        chi2_lambda_steps,
        chi2_lambda_index,
    })
}

impl MfResult {
    pub fn summary(&self) -> String {
        let ce = self.sample.c_effective;
        let ncp = n_c_paper(ce);
        let ncb = n_c_borel(ce);
        let mut s = format!(
            "C = {} (simulated {:.9}), N' = {}, {}: {} avalanches, {} realisations, {} discarded, {} slips\n",
            self.c, ce, self.sites, self.mode, self.sample.sizes.len(), self.sample.realisations, self.sample.discarded, self.sample.slips
        );
        s.push_str(&format!(
            "  theory: p = {:.9}, n_c(paper) = 1/ln(1+(C-1)^2) = {:.4}, 2 n_c(paper) = {:.4}, Borel cut-off 1/(C-1-ln C) = {:.4}\n",
            p_of_c(ce), ncp, 2.0 * ncp, ncb
        ));
        if self.cycle_checked_rotations > 0 && self.mode.starts_with("independent") {
            match self.cycle {
                Some(c) => s.push_str(&format!(
                    "  exact cycle of the fixed-sigma_a dynamics: yes, state after {} slips recurs with period {} slips = {} N' ({} avalanches)\n",
                    c.reference_slips, c.period_slips, c.period_slips as f64 / self.sites as f64, c.period_avalanches
                )),
                None => s.push_str(&format!("  exact cycle: none found within {} rotations\n", self.cycle_checked_rotations)),
            }
        }
        for (name, f) in [
            ("tau = 3/2 fixed", &self.fit_fixed),
            ("tau free", &self.fit_free),
        ] {
            match f {
                Ok(f) => {
                    let (nc, e) = f.fit.get("n_c").expect("n_c");
                    let (tau, te) = f.fit.get("tau").expect("tau");
                    s.push_str(&format!(
                        "  fit A n^-tau exp(-n/n_c), n >= {}, {name}: tau = {tau:.4} ± {te:.4}, n_c = {nc:.4} ± {e:.4}, chi2/dof = {:.3}\n      n_c/n_c(paper) = {:.4} ± {:.4}, n_c/(2 n_c(paper)) = {:.4} ± {:.4}, n_c/n_c(Borel) = {:.4} ± {:.4}, N'/n_c = {:.1}{}\n",
                        f.n0, f.fit.reduced_chi2,
                        nc / ncp, e / ncp, nc / (2.0 * ncp), e / (2.0 * ncp), nc / ncb, e / ncb,
                        self.sites as f64 / nc,
                        if (self.sites as f64) < 50.0 * nc { "  (N' may cut the distribution: N' < 50 n_c)" } else { "" }
                    ));
                }
                Err(e) => s.push_str(&format!("  fit {name}: {e}\n")),
            }
        }
        let lam = lambda_2n(p_of_c(ce), 1000);
        s.push_str(&format!(
            "  asymptote (lambda:final) / exact lambda_2n at n = 10, 100, 1000: {:.4}, {:.4}, {:.4}\n",
            lambda_asymptote(ce, 10.0) / lam[9],
            lambda_asymptote(ce, 100.0) / lam[99],
            lambda_asymptote(ce, 1000.0) / lam[999]
        ));
        s.push_str(&format!(
            "  parameter-free comparison, Pearson chi2 per bin (n >= n0, expected >= 5): Borel {:.3} ({} bins); lambda_2n with size = 2n {:.3} ({} bins); lambda_2n with size = n {:.3} ({} bins)\n",
            self.chi2_borel.0, self.chi2_borel.1, self.chi2_lambda_steps.0, self.chi2_lambda_steps.1, self.chi2_lambda_index.0, self.chi2_lambda_index.1
        ));
        s
    }
}

/// Write the histograms of several C to one CSV.
pub fn write_csv(path: &Path, results: &[MfResult]) -> Result<(), AnalysisError> {
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(
            w,
            "C,mode,n_lo,n_hi,count,P_n,P_n_err,P_borel,P_lambda_size_2n,P_lambda_size_n"
        )?;
        for r in results {
            let ce = r.sample.c_effective;
            let lam = lambda_2n(
                p_of_c(ce),
                r.hist.edges[r.hist.edges.len() - 1] as usize + 2,
            );
            let h = &r.hist;
            for k in 0..h.counts.len() {
                let (a, b) = (h.edges[k], h.edges[k + 1]);
                let wdt = (b - a) as f64;
                let borel: f64 = (a..b).map(|n| borel_pmf(ce, n)).sum::<f64>() / wdt;
                let l2: f64 = (a..b)
                    .filter(|n| n % 2 == 0)
                    .map(|n| lam[(n / 2 - 1) as usize])
                    .sum::<f64>()
                    / wdt;
                let l1: f64 = (a..b).map(|n| lam[(n - 1) as usize]).sum::<f64>() / wdt;
                writeln!(
                    w,
                    "{},{},{},{},{},{:e},{:e},{:e},{:e},{:e}",
                    r.c,
                    if r.mode.starts_with("independent") {
                        "realisations"
                    } else {
                        "disorder"
                    },
                    a,
                    b - 1,
                    h.counts[k],
                    h.density(k),
                    h.density_err(k),
                    borel,
                    l2,
                    l1
                )?;
            }
        }
        Ok(())
    })
    .map_err(|e| AnalysisError::io(path, e))
}

/// One panel per C: simulated P(n) with counting errors, Borel, λ_2n (both readings of n),
/// and the n^(−3/2) guide.
pub fn figure(path: &Path, results: &[MfResult]) -> Result<(), AnalysisError> {
    let mut panels = Vec::new();
    for r in results {
        let ce = r.sample.c_effective;
        let h = &r.hist;
        let ks: Vec<usize> = (0..h.counts.len()).filter(|&k| h.counts[k] > 0).collect();
        let pts: Vec<(f64, f64)> = ks.iter().map(|&k| (h.center(k), h.density(k))).collect();
        let ymin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) * 0.3;
        let n_top = h.edges[h.edges.len() - 1] as f64;
        let grid: Vec<f64> = (0..=120).map(|i| n_top.powf(i as f64 / 120.0)).collect();
        let lam = lambda_2n(p_of_c(ce), n_top as usize + 2);
        let keep = |v: Vec<(f64, f64)>| {
            v.into_iter()
                .filter(|p| p.1 > ymin && p.1.is_finite())
                .collect::<Vec<_>>()
        };
        let mode = if r.mode.starts_with("independent") {
            "realisations".to_string()
        } else {
            format!("steady state, w = {}", r.disorder)
        };
        let mut p = Panel::new(
            format!("mean field, C = {}, N' = {}, {mode}", r.c, r.sites),
            "avalanche size n (slips)",
            "P(n)",
        )
        .log_x()
        .log_y()
        .with(
            Series::points("simulation", pts)
                .with_errors(ks.iter().map(|&k| h.density_err(k)).collect()),
        )
        .with(Series::line(
            "Borel e^-Cn (Cn)^(n-1)/n!",
            keep(
                grid.iter()
                    .map(|&n| (n.round(), borel_pmf(ce, n.round() as u64)))
                    .collect(),
            ),
        ))
        .with(Series::line(
            "lambda_2n at size 2n (per unit size)",
            keep(
                grid.iter()
                    .filter(|&&n| n >= 2.0)
                    .map(|&n| {
                        let m = (n / 2.0).round().max(1.0) as usize;
                        (2.0 * m as f64, lam[m - 1] / 2.0)
                    })
                    .collect(),
            ),
        ))
        .with(Series::line(
            "lambda_2n at size n",
            keep(
                grid.iter()
                    .map(|&n| (n.round(), lam[n.round() as usize - 1]))
                    .collect(),
            ),
        ))
        .with(Series::line(
            "asymptote (lambda:final) at size 2n",
            keep(
                grid.iter()
                    .filter(|&&n| n >= 2.0)
                    .map(|&n| (n, lambda_asymptote(ce, n / 2.0) / 2.0))
                    .collect(),
            ),
        ))
        .with(Series::guide(
            "n^-3/2",
            vec![(1.0, 0.4), (n_top, 0.4 * n_top.powf(-1.5))],
        ));
        p.y_range = Some((ymin, 1.0));
        panels.push(p);
    }
    write_figure(path, &panels, panels.len().min(3), (640, 520))?;
    Ok(())
}
