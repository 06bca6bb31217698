//! One core's streaming bandwidth against the size of the data, for the memory roof of
//! BENCHMARKS.md §3: how many bytes per second one thread can read, write, and read-and-
//! write when its arrays fit L1, L2, L3 or only memory. A shear step at N = 16000 streams
//! about 0.8 kB per atom-step through arrays of a few MB (§3 counts them), so the rate it
//! reaches is set against the rate this prints for a working set of that size.
//!
//!     cargo run --release --example bandwidth [SIZES_KIB...]
//!
//! Per size: `read` sums the array (eight independent integer sums: no dependent chain),
//! `write` fills it, `triad` does a[i] = b[i] + s·c[i] over three arrays of that total
//! size (two read, one written). Bytes counted are those the loop names (a written line
//! is also read for ownership, not counted). Median of 7 timings of ≥ 20 ms each, GB/s
//! = 1e9 B/s.

use std::hint::black_box;
use std::time::Instant;

/// Median GB/s of `f`, which moves `bytes` per call.
fn rate(bytes: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut reps = 1usize;
    loop {
        let t0 = Instant::now();
        for _ in 0..reps {
            f();
        }
        if t0.elapsed().as_secs_f64() >= 0.02 {
            break;
        }
        reps *= 2;
    }
    let mut r: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..reps {
                f();
            }
            (bytes * reps) as f64 / t0.elapsed().as_secs_f64() / 1e9
        })
        .collect();
    r.sort_by(f64::total_cmp);
    r[3]
}

/// Eight independent wrapping sums over `a` (vectorised with AVX2 where the CPU has it:
/// the build targets baseline x86-64, whose 16-byte loads would cap an L1 or L2 read
/// below the cache's rate).
fn sum8(a: &[u64]) -> [u64; 8] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was just detected.
        return unsafe { sum8_avx2(a) };
    }
    sum8_plain(a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sum8_avx2(a: &[u64]) -> [u64; 8] {
    sum8_plain(a)
}

#[inline(always)]
fn sum8_plain(a: &[u64]) -> [u64; 8] {
    let mut s = [0u64; 8];
    for c in a.chunks_exact(8) {
        for k in 0..8 {
            s[k] = s[k].wrapping_add(c[k]);
        }
    }
    s
}

fn main() {
    let mut sizes = Vec::new();
    for a in std::env::args().skip(1) {
        match a.parse::<usize>() {
            Ok(v) if (4..=16 * 1024 * 1024).contains(&v) => sizes.push(v),
            _ => {
                eprintln!("error: each size is KiB, an integer in 4..=16777216, got {a:?}");
                std::process::exit(2);
            }
        }
    }
    if sizes.is_empty() {
        sizes = vec![
            32, 256, 512, 768, 1024, 2048, 4096, 8192, 16384, 65536, 262144,
        ];
    }
    println!("# one thread; GB/s = 1e9 bytes/s of the bytes each loop names");
    println!("size_KiB,read_GBps,write_GBps,triad_GBps");
    for kib in sizes {
        let n = kib * 1024 / 8;
        let a: Vec<u64> = (0..n as u64).collect();
        let read = rate(8 * n, || {
            black_box(sum8(&a));
        });
        let mut w = vec![0.0f64; n];
        let mut v = 0.0;
        let write = rate(8 * n, || {
            v += 1.0;
            w.fill(v);
            black_box(&mut w);
        });
        let m = n / 3;
        let b = vec![1.0f64; m];
        let c = vec![2.0f64; m];
        let mut d = vec![0.0f64; m];
        let triad = rate(24 * m, || {
            let s = black_box(3.0);
            for ((x, y), z) in d.iter_mut().zip(&b).zip(&c) {
                *x = y + s * z;
            }
            black_box(&mut d);
        });
        println!("{kib},{read:.1},{write:.1},{triad:.1}");
    }
}
