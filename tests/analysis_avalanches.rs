//! Stress-drop detection on synthetic sawtooth traces with known drops, through the trace
//! reader (header with units in a `#` line), for both protocols.

use granshear::analysis::avalanche::detect_events;
use granshear::analysis::synthetic::{sawtooth, trace_csv, Drop};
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
        for (e, d) in ev.iter().zip(drops()) {
            assert_eq!((e.start, e.end), (d.at, d.at + d.steps), "sine = {sine}");
            assert!(
                (e.size - d.size).abs() < 1e-12 * d.size.max(1.0),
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
