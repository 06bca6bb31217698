//! The plastic amplitude: at γ0 = 0.1 a run rearranges, and rearrangements are chaotic, so
//! two runs that differ by round-off give different G′ after a cycle. A single run's error
//! against a reference is then meaningless; what a method must reproduce is the mean over
//! packings. Each (method, Δt) is run on the same `seeds` packings as the reference (the
//! trapezoidal scheme at the smallest Δt halved); the error of the mean carries the combined
//! standard error of the two means as its floor: below it, no difference is measurable.
//!
//! LAMMPS itself runs the same packings at each Δt too, which is also the statistical
//! comparison of granshear's `sllod` with LAMMPS at the plastic amplitude (means within
//! their combined standard error, or not). The runs themselves are tasks of `runs.rs`.

use serde::{Deserialize, Serialize};

/// Mean and standard error of the mean.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct MeanSe {
    #[serde(deserialize_with = "super::null_as_nan")]
    pub mean: f64,
    #[serde(deserialize_with = "super::null_as_nan")]
    pub se: f64,
}

impl MeanSe {
    pub fn of(v: &[f64]) -> Self {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            f64::NAN
        };
        Self {
            mean,
            se: (var / n).sqrt(),
        }
    }
    /// |self − reference| / reference, and the floor √(se² + se_ref²) / reference.
    pub fn rel_err(&self, r: &MeanSe) -> (f64, f64) {
        (
            ((self.mean - r.mean) / r.mean).abs(),
            (self.se.powi(2) + r.se.powi(2)).sqrt() / r.mean.abs(),
        )
    }
}

/// One (method, Δt) at the plastic amplitude, over the seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlasticPoint {
    pub method: String,
    pub delta: f64,
    pub phi: f64,
    pub dt: f64,
    /// Seeds whose run stayed finite (the means are over these).
    pub seeds: usize,
    pub g_storage: MeanSe,
    pub g_loss: MeanSe,
    pub pressure: MeanSe,
    /// Relative error of each mean against the reference's, and its floor.
    #[serde(deserialize_with = "super::nulls_as_nan")]
    pub err: [f64; 3],
    #[serde(deserialize_with = "super::nulls_as_nan")]
    pub floor: [f64; 3],
    #[serde(deserialize_with = "super::null_as_nan")]
    pub wall_per_cycle: f64,
    /// (G′, G″, P) of each packing in seed order (NaN for a failed run), kept so that a
    /// later reading can pool packings across studies or pair methods on one packing.
    /// Empty in studies written before it was kept.
    #[serde(default, deserialize_with = "per_seed_nan")]
    pub per_seed: Vec<[f64; 3]>,
}

fn per_seed_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
    Ok(<Vec<[Option<f64>; 3]>>::deserialize(d)?
        .into_iter()
        .map(|r| r.map(|x| x.unwrap_or(f64::NAN)))
        .collect())
}

/// One (method, Δt) over its seeds' runs `rs` (G′, G″, P, wall per cycle; NaN for a failed
/// run), against the reference `r` (None: this is the reference).
pub fn summarise(
    method: &str,
    (delta, phi, dt): (f64, f64, f64),
    rs: &[(f64, f64, f64, f64)],
    r: Option<&PlasticPoint>,
) -> PlasticPoint {
    let ok: Vec<_> = rs.iter().filter(|x| x.0.is_finite()).collect();
    let q = |f: fn(&(f64, f64, f64, f64)) -> f64| {
        MeanSe::of(&ok.iter().map(|x| f(x)).collect::<Vec<_>>())
    };
    let (g1, g2, p) = (q(|x| x.0), q(|x| x.1), q(|x| x.2));
    let (mut err, mut floor) = ([0.0; 3], [0.0; 3]);
    if let Some(r) = r {
        for (i, (a, b)) in [(g1, r.g_storage), (g2, r.g_loss), (p, r.pressure)]
            .iter()
            .enumerate()
        {
            (err[i], floor[i]) = a.rel_err(b);
        }
    }
    PlasticPoint {
        method: method.into(),
        delta,
        phi,
        dt,
        seeds: ok.len(),
        g_storage: g1,
        g_loss: g2,
        pressure: p,
        err,
        floor,
        wall_per_cycle: rs.iter().map(|x| x.3).sum::<f64>() / rs.len() as f64,
        per_seed: rs.iter().map(|x| [x.0, x.1, x.2]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_standard_error() {
        let m = MeanSe::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m.mean, 2.5);
        // s² = 5/3, se = sqrt(5/12).
        assert!((m.se - (5.0f64 / 12.0).sqrt()).abs() < 1e-15);
        let (e, f) = MeanSe { mean: 2.0, se: 0.3 }.rel_err(&MeanSe { mean: 2.5, se: 0.4 });
        assert!((e - 0.2).abs() < 1e-15 && (f - 0.2).abs() < 1e-15);
    }

    #[test]
    fn per_seed_values_survive_json_with_a_failed_run() {
        let rs = [
            (1.0, 2.0, 3.0, 0.5),
            (f64::NAN, f64::NAN, f64::NAN, 0.5),
            (3.0, 4.0, 5.0, 0.5),
        ];
        let p = summarise("sllod", (1.0, 0.66, 0.2), &rs, None);
        assert_eq!(p.seeds, 2);
        assert_eq!(p.g_storage.mean, 2.0);
        let back: PlasticPoint = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back.per_seed.len(), 3);
        assert_eq!(back.per_seed[2], [3.0, 4.0, 5.0]);
        assert!(back.per_seed[1].iter().all(|x| x.is_nan()));
        // A study written before per-seed values were kept still reads.
        let mut v = serde_json::to_value(&p).unwrap();
        v.as_object_mut().unwrap().remove("per_seed");
        let old: PlasticPoint = serde_json::from_value(v).unwrap();
        assert!(old.per_seed.is_empty());
    }
}
