//! Stress-drop detection on synthetic sawtooth traces with known drops, through the trace
//! reader (header with units in a `#` line), for both protocols.

use granshear::analysis::avalanche::{analyse, detect_events, AvalancheOptions};
use granshear::analysis::synthetic::{sawtooth, sawtooth_loaded, trace_csv, Drop};
use granshear::analysis::trace::parse_trace;

fn drops() -> Vec<Drop> {
    // 1000 samples per cycle; reversals at multiples of 500 (cosine) or 250 + 500 k (sine).
    vec![
        Drop {
            at: 100,
            steps: 1,
            size: 0.3,
        },
        Drop {
            at: 180,
            steps: 3,
            size: 0.05,
        },
        Drop {
            at: 420,
            steps: 2,
            size: 1e-4,
        },
        Drop {
            at: 620,
            steps: 1,
            size: 0.2,
        },
        Drop {
            at: 700,
            steps: 4,
            size: 0.01,
        },
        Drop {
            at: 1130,
            steps: 2,
            size: 0.7,
        },
        Drop {
            at: 1660,
            steps: 1,
            size: 2e-3,
        },
        Drop {
            at: 1880,
            steps: 5,
            size: 0.4,
        },
    ]
}

#[test]
fn sawtooth_drops_found_exactly() {
    let wiggles = [50, 300, 900, 1400];
    for sine in [false, true] {
        let tr = sawtooth(2, 1000, sine, &drops(), &wiggles);
        // Through the CSV reader, as the engine's trace.csv would arrive.
        let tr = parse_trace(&trace_csv(&tr), "sawtooth", None, false).unwrap();
        let ev = detect_events(&tr, 1e-6);
        assert_eq!(ev.len(), drops().len(), "sine = {sine}: {ev:?}");
        let worst = ev
            .iter()
            .zip(drops())
            .map(|(e, d)| (e.size - d.size).abs() / d.size.max(1.0))
            .fold(0f64, f64::max);
        println!("sine = {sine}: max |size error| / max(size, 1) = {worst:.2e}");
        for (e, d) in ev.iter().zip(drops()) {
            assert_eq!((e.start, e.end), (d.at, d.at + d.steps), "sine = {sine}");
            assert!(
                // Measured ≤ 2.2e-16 (one subtraction of stresses of order 1); was 1e-12.
                (e.size - d.size).abs() < 2e-14 * d.size.max(1.0),
                "sine = {sine}: {} vs {}",
                e.size,
                d.size
            );
        }
        // Without the noise floor the four wiggles are events too.
        assert_eq!(detect_events(&tr, 0.0).len(), drops().len() + wiggles.len());
        // Only gamma (no gamma_dot): the driving sign comes from the strain increments.
        let mut only_gamma = tr.clone();
        only_gamma.gamma_dot = None;
        assert_eq!(detect_events(&only_gamma, 1e-6), ev);
    }
}

/// Drops under steady loading (the strain keeps growing during each drop, G = 0.37): the raw
/// size |S_end − S_start| misses G|Δγ|, the corrected size recovers the drop. The loading
/// branches are exactly linear here, so the recovery is exact up to round-off: measured
/// max relative error 2.7e-14 (over 40 drops of 2e-4 … 2e-2 lasting 1 … 30 samples); the
/// tolerance is 100 times that. The raw sizes are off by up to 29 % (the slow small drops).
#[test]
fn drops_under_loading_recovered_by_the_correction() {
    let per_cycle = 4000; // gamma0 = 1e-2: loading per sample <= 0.37 * 1.6e-5
    let g = 0.37;
    let mut drops = Vec::new();
    let mut k = 0;
    for i in 0..40 {
        loop {
            k += 97;
            let ph = k % (per_cycle / 2);
            if ph > 200 && ph < per_cycle / 2 - 200 {
                break;
            }
        }
        let size = 2e-4 * 10f64.powf(2.0 * (i % 9) as f64 / 8.0);
        drops.push(Drop {
            at: k,
            steps: 1 + (i * 7) % 30,
            size,
        });
    }
    let cycles = k / per_cycle + 1;
    let tr = sawtooth_loaded(cycles, per_cycle, &drops, g);
    let tr = parse_trace(&trace_csv(&tr), "loaded", None, false).unwrap();
    let ev = detect_events(&tr, 1e-9);
    assert_eq!(ev.len(), drops.len());
    let (mut worst, mut worst_raw, mut worst_g, mut worst_split) = (0f64, 0f64, 0f64, 0f64);
    for (e, d) in ev.iter().zip(&drops) {
        assert_eq!((e.start, e.end), (d.at, d.at + d.steps));
        worst_g = worst_g.max((e.load_modulus / g - 1.0).abs());
        worst_split = worst_split.max((d.size - e.size - g * e.strain_change.abs()).abs() / d.size);
        assert!(
            // Measured ≤ 1.8e-13 (a slope over the adjacent branch); was 1e-9.
            (e.load_modulus / g - 1.0).abs() < 2e-11,
            "G_load = {}",
            e.load_modulus
        );
        worst = worst.max((e.size_corrected / d.size - 1.0).abs());
        worst_raw = worst_raw.max((e.size / d.size - 1.0).abs());
        // The raw size misses exactly the loading over the event.
        assert!((d.size - e.size - g * e.strain_change.abs()).abs() < 1e-12 * d.size);
    }
    println!("max relative error: corrected {worst:.2e}, raw {worst_raw:.2e}, G_load {worst_g:.2e}, raw + loading {worst_split:.2e}");
    assert!(worst < 3e-12, "corrected sizes off by {worst:e}");
    assert!(
        worst_raw > 0.05,
        "raw sizes should be biased: {worst_raw:e}"
    );
    // Through `analyse`: both distributions, the corrected one from the true sizes.
    let o = AvalancheOptions {
        noise_floor: 1e-9,
        ..Default::default()
    };
    let a = analyse(&tr, &o).unwrap();
    let mut want: Vec<f64> = drops.iter().map(|d| d.size).collect();
    let mut got = a.corrected.sizes.clone();
    want.sort_by(f64::total_cmp);
    got.sort_by(f64::total_cmp);
    let worst_an = want
        .iter()
        .zip(&got)
        .map(|(w, g)| (g / w - 1.0).abs())
        .fold(0f64, f64::max);
    println!("analyse: corrected sizes vs true, max relative {worst_an:.2e}");
    for (w, g) in want.iter().zip(&got) {
        assert!((g / w - 1.0).abs() < 3e-12, "{g} vs {w}");
    }
    assert_eq!(a.raw.sizes.len(), drops.len());
    assert!(a.summary().contains("raw sizes") && a.summary().contains("corrected"));
}
