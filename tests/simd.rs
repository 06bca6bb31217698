//! The AVX2 and AVX-512 pair loops give the scalar loop's bits (`forces`, `forces::avx2`
//! and `forces::avx512` module docs): forces, every pair sum and the contact flags of
//! single evaluations for each model they cover, in all three details and all three
//! dashpot frames at a Lees–Edwards offset; and whole trajectories of both explicit
//! integrators. A run thus does not depend on whether the CPU it lands on has AVX2 or
//! AVX-512. (`KernelPath::Avx2` is the AVX2 loop, `Auto` the AVX-512 one where the CPU has
//! it: on a CPU without AVX-512 both are the AVX2 loop, and the file says so.)

use granshear::md::contact::{ContactModel, ContactSpec, Damping, Normal};
use granshear::md::engine::{DashpotVelocity, Engine};
use granshear::md::forces::{kernel_in_use, Detail, ForceField, KernelPath, PairSums};
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par;
use granshear::prep::random_system;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

fn field(normal: Normal, damping: Damping) -> ForceField {
    let mut spec = ContactSpec::with_defaults(ContactModel::new(normal, damping));
    spec.normal_coeffs[0] = 1.3;
    if damping != Damping::None {
        spec.damping_coeff = 0.7;
    }
    ForceField::from_spec(&spec, 4).expect("valid spec")
}

/// Random placement at φ = 0.64 (overlaps up to a diameter), N not a multiple of 64 so
/// the last chunk is short, tilted box, uneven momenta.
fn engine(ff: ForceField, n: usize, seed: u64) -> Engine {
    let sys = random_system(n, 0.64, &[0.7, 0.8, 0.9, 1.0], seed);
    let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
    let mut eng = Engine::new(sorted, ff, 0.3);
    eng.set_strain(0.37);
    eng.refresh_neighbors().expect("list builds");
    eng.sys.mom.iter_mut().enumerate().for_each(|(i, p)| {
        *p = [
            ((i * 37) % 11) as f64 * 0.013 - 0.06,
            -(((i * 13) % 7) as f64) * 0.021 + 0.05,
            ((i * 5) % 3) as f64 * 0.007,
        ]
    });
    eng
}

fn bits(p: &PairSums) -> Vec<u64> {
    let mut b: Vec<u64> = p.virial.iter().map(|v| v.to_bits()).collect();
    b.extend([p.energy.to_bits(), p.contacts, p.max_overlap.to_bits()]);
    b
}

/// A value's bits, every NaN as the one quiet NaN (edge_pairs_give_the_same_bits).
fn nan_or_bits(v: f64) -> u64 {
    if v.is_nan() {
        f64::NAN.to_bits()
    } else {
        v.to_bits()
    }
}

fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vl")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The SIMD paths compared with the scalar one: the AVX2 loop, then the widest.
const SIMD: [KernelPath; 2] = [KernelPath::Avx2, KernelPath::Auto];

#[test]
fn the_paper_models_take_the_simd_path_where_the_cpu_has_it() {
    let expect_avx2 = if avx2() { "avx2" } else { "scalar" };
    let expect = if avx2() && avx512() {
        "avx512"
    } else {
        expect_avx2
    };
    println!(
        "AVX2 on this CPU: {}; AVX-512 (F, VL): {}; the widest loop: {expect}",
        avx2(),
        avx512()
    );
    for (n, d) in [
        (Normal::Hooke, Damping::Velocity),
        (Normal::Hertz, Damping::Velocity),
        (Normal::Hooke, Damping::None),
        (Normal::Hertz, Damping::None),
    ] {
        let ff = field(n, d);
        assert_eq!(kernel_in_use(&ff, KernelPath::Auto), expect, "{n:?}/{d:?}");
        assert_eq!(
            kernel_in_use(&ff, KernelPath::Avx2),
            expect_avx2,
            "{n:?}/{d:?}"
        );
        assert_eq!(kernel_in_use(&ff, KernelPath::Scalar), "scalar");
    }
    // Radius-dependent laws and per-pair tables stay scalar.
    assert_eq!(
        kernel_in_use(
            &field(Normal::Hooke, Damping::Viscoelastic),
            KernelPath::Auto
        ),
        "scalar"
    );
    let mut spec = ContactSpec::paper(Normal::Hooke, 1.0, 1.0);
    spec.pairs.push(granshear::md::contact::PairCoeffs {
        types: [1, 2],
        normal_coeffs: vec![2.0],
        damping_coeff: 0.5,
    });
    let table = ForceField::from_spec(&spec, 4).unwrap();
    assert_eq!(kernel_in_use(&table, KernelPath::Auto), "scalar");
    assert_eq!(kernel_in_use(&table, KernelPath::Avx2), "scalar");
    // On this project's machines (x86-64 with AVX2) the comparison below is not vacuous.
    #[cfg(target_arch = "x86_64")]
    assert!(
        avx2(),
        "the CI machine kind has AVX2; without it this file tests nothing"
    );
}

#[test]
fn one_evaluation_gives_the_same_bits_on_every_path() {
    let frames = [
        DashpotVelocity::Peculiar { rate: 0.31 },
        DashpotVelocity::Lab { image_vx: -0.9 },
        DashpotVelocity::Off,
    ];
    let mut compared = 0;
    for (n, d) in [
        (Normal::Hooke, Damping::Velocity),
        (Normal::Hertz, Damping::Velocity),
        (Normal::Hooke, Damping::None),
        (Normal::Hertz, Damping::None),
    ] {
        for (size, seed) in [(1000, 3), (2999, 8)] {
            let mut eng = engine(field(n, d), size, seed);
            for frame in frames {
                // `Forces` must give `Full`'s forces, count and overlap, not only agree
                // across paths.
                let mut full = None;
                for (detail, path) in [Detail::Full, Detail::Lean, Detail::Forces]
                    .into_iter()
                    .flat_map(|d| SIMD.map(|p| (d, p)))
                {
                    eng.detail = detail;
                    eng.kernel = KernelPath::Scalar;
                    let s = eng.compute_forces(frame);
                    let fs = eng.force.clone();
                    let cs = (detail == Detail::Full).then(|| eng.last_contacts());
                    eng.kernel = path;
                    eng.force.iter_mut().for_each(|f| *f = [f64::NAN; 3]);
                    let a = eng.compute_forces(frame);
                    let what = format!("{n:?}/{d:?} N={size} {frame:?} {detail:?} {path:?}");
                    assert!(s.contacts > size as u64, "{what}: too few contacts");
                    assert_eq!(bits(&a), bits(&s), "{what}: pair sums");
                    for (i, (x, y)) in eng.force.iter().zip(&fs).enumerate() {
                        let (bx, by) = (x.map(f64::to_bits), y.map(f64::to_bits));
                        assert_eq!(bx, by, "{what}: force on grain {i}");
                    }
                    if let Some(cs) = cs {
                        assert_eq!(eng.last_contacts(), cs, "{what}: contact flags");
                    }
                    match detail {
                        Detail::Full => {
                            if path == KernelPath::Auto {
                                full = Some((eng.force.clone(), a))
                            }
                        }
                        Detail::Forces => {
                            let (ff, fa) = full.as_ref().expect("Full ran first");
                            assert_eq!(
                                (a.contacts, a.max_overlap.to_bits()),
                                (fa.contacts, fa.max_overlap.to_bits()),
                                "{what}: against Full"
                            );
                            assert!(a.energy.is_nan() && a.virial.iter().all(|w| w.is_nan()));
                            let same = eng
                                .force
                                .iter()
                                .zip(ff)
                                .all(|(x, y)| x.map(f64::to_bits) == y.map(f64::to_bits));
                            assert!(same, "{what}: forces differ from Full's");
                        }
                        Detail::Lean => {}
                    }
                    compared += 1;
                }
            }
        }
    }
    assert_eq!(compared, 144);
}

/// A pair exactly at contact (r² = d_ij², not touching), one just inside, and one at
/// zero separation (non-finite normal): the three paths agree on each, bit for bit, and
/// NaN where one path has NaN (seven grains: one short group, lanes past the last slot
/// unused, on either SIMD loop), and a grain with no neighbour between them (the gather's
/// padding entry, in the middle of a stream) gets `+0.0`. A NaN's sign is not compared:
/// Rust (LLVM) does not keep it, and the SIMD gather forms `s − f` as `s + (−f)`
/// (`md::forces::gather`), which flips it for the grain that gathers the NaN pair force as
/// the larger id.
#[test]
fn edge_pairs_give_the_same_bits() {
    use granshear::md::space::LeBox;
    use granshear::md::system::{MomentumFrame, System};
    let sys = System {
        space: LeBox::new(12.0),
        pos: vec![
            [2.0, 2.0, 2.0],
            [3.0, 2.0, 2.0],  // exactly d = 1 from grain 0
            [2.0, 8.0, 10.0], // no grain within the cut-off
            [6.0, 6.0, 6.0],
            [6.0, 6.0, 6.999_999_999_999], // just inside
            [9.0, 9.0, 9.0],
            [9.0, 9.0, 9.0], // on top of grain 5
        ],
        mom: vec![[0.1, 0.0, 0.0]; 7],
        frame: MomentumFrame::Peculiar,
        diam: vec![1.0; 7],
        species: vec![0; 7],
        species_diameters: vec![1.0],
        mass: 1.0,
    };
    for normal in [Normal::Hooke, Normal::Hertz] {
        let mut eng = Engine::new(sys.clone(), ForceField::paper(normal, 1.0, 1.0), 0.2);
        eng.refresh_neighbors().unwrap();
        let mut out = Vec::new();
        for path in [KernelPath::Scalar, KernelPath::Avx2, KernelPath::Auto] {
            eng.kernel = path;
            let p = eng.compute_forces(DashpotVelocity::Peculiar { rate: 0.1 });
            let f: Vec<[u64; 3]> = eng.force.iter().map(|f| f.map(nan_or_bits)).collect();
            out.push((bits(&p), f, eng.last_contacts()));
        }
        assert_eq!(out[0], out[1], "{normal:?} AVX2");
        assert_eq!(out[0], out[2], "{normal:?} widest");
        assert_eq!(
            out[0].2,
            vec![(3, 4), (5, 6)],
            "{normal:?}: exact contact is not touching"
        );
        assert_eq!(
            out[0].1[2], [0; 3],
            "{normal:?}: a lone grain's force is +0.0"
        );
        assert!(f64::from_bits(out[0].1[5][0]).is_nan());
        assert!(f64::from_bits(out[0].1[6][0]).is_nan());
    }
}

fn trajectory(normal: Normal, mk: fn() -> Stepper, path: KernelPath) -> Vec<u64> {
    let mut eng = engine(ForceField::paper(normal, 1.0, 2.0), 2000, 11);
    eng.set_strain(0.0);
    eng.kernel = path;
    let sched = Schedule::new(
        0.02,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0: 0.5,
            omega: 0.5,
            cycles: 1,
            warmup: 0,
        }],
    );
    let mut st = mk();
    if let Stepper::Lammps(_) = st {
        LammpsVerlet::to_lab_frame(&mut eng, &sched);
    }
    let mut out = Vec::new();
    par::on_pool(|| {
        for n in 0..120u64 {
            eng.detail = if n % 4 == 0 {
                Detail::Full
            } else {
                Detail::Lean
            };
            let o = st.step(&mut eng, &sched, n).expect("step");
            out.extend(bits(&o.pair));
            out.extend(o.kinetic.iter().map(|v| v.to_bits()));
        }
    });
    for v in eng.sys.pos.iter().chain(&eng.sys.mom).chain(&eng.force) {
        out.extend(v.iter().map(|x| x.to_bits()));
    }
    out.push(eng.nl.builds);
    out
}

#[test]
fn trajectories_of_both_integrators_give_the_same_bits_on_every_path() {
    for normal in [Normal::Hooke, Normal::Hertz] {
        for (name, mk) in [
            (
                "sllod",
                (|| Stepper::Sllod(SllodLeapfrog::new())) as fn() -> Stepper,
            ),
            ("lammps", || Stepper::Lammps(LammpsVerlet::new(true))),
        ] {
            let s = trajectory(normal, mk, KernelPath::Scalar);
            for path in SIMD {
                let a = trajectory(normal, mk, path);
                assert!(s == a, "{normal:?} {name} {path:?}: trajectories differ");
            }
        }
    }
}
