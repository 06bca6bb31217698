//! Contact models between frictionless spheres: a normal sub-model × a damping sub-model,
//! each one file, and the ONE registry of their names (the `registry!` invocation below).
//!
//! A contact with overlap `δ = d_ij − r_ij > 0` (`d_ij = (d_i + d_j)/2`) carries the
//! central force `F = F_el(δ) − c_pre · v_n` along `n_ij` (paper Eqs. Fel, Fdis), where the
//! normal sub-model gives the elastic part `F_el` (with its energy and stiffness) and the
//! damping sub-model gives the prefactor `c_pre` of the full relative normal velocity
//! `v_n` (streaming part included). As in LAMMPS' `pair granular`, the damping may read the
//! normal model's state: it receives δ, the contact radius `a = √(R_eff δ)`, the elastic
//! force `F_el` and the effective mass `m_eff` ([`ContactState`]).
//!
//! Everything else reads the registry: the scene (`[contact] normal = "…"`), the force
//! kernel (monomorphised per model through [`ContactModel::visit`], no per-pair dispatch),
//! the Hessian (the normal part's stiffness), the LAMMPS deck writer (each sub-model's
//! LAMMPS mapping), `granshear validate` and the outputs. No other file matches a model
//! name. docs/models.md walks through adding a model.

pub mod damping;
pub mod normal;

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// What a damping sub-model may read of one contact (LAMMPS' `GranularModel` state).
#[derive(Debug, Clone, Copy)]
pub struct ContactState {
    /// Overlap δ > 0.
    pub overlap: f64,
    /// Contact radius `a = √(R_eff δ)`; only filled when a sub-model asks for it
    /// (`USES_RADIUS`), 0 otherwise.
    pub radius: f64,
    /// Elastic normal force `F_el(δ)` of the normal sub-model.
    pub f_el: f64,
    /// Effective mass `m_i m_j/(m_i + m_j)`.
    pub m_eff: f64,
}

/// A normal sub-model as a type: the force kernel is compiled once per model.
///
/// `kn` is the kernel coefficient ([`NormalInfo::kernel_coeff`] of the user's
/// coefficients), `r_eff = R_i R_j/(R_i + R_j)` from the radii (passed as 0 unless
/// `USES_RADIUS`).
pub trait NormalLaw: Copy + Send + Sync + 'static {
    const INFO: NormalInfo;
    /// Whether the force depends on `r_eff` (the kernel computes it only then).
    const USES_RADIUS: bool;
    /// Elastic force magnitude, δ > 0.
    fn force(kn: f64, overlap: f64, r_eff: f64) -> f64;
    /// Elastic energy, whose δ-derivative is the force.
    fn energy(kn: f64, overlap: f64, r_eff: f64) -> f64;
    /// Contact stiffness `dF/dδ` (the Hessian's normal term).
    fn stiffness(kn: f64, overlap: f64, r_eff: f64) -> f64;
}

/// A damping sub-model as a type. The damping force is `−prefactor · v_n`; the prefactor
/// is linear in the kernel coefficient `c`, so scaling `c` by 0 switches the damping off
/// (FIRE) for every model.
pub trait DampingLaw: Copy + Send + Sync + 'static {
    const INFO: DampingInfo;
    /// Whether the prefactor reads the contact radius.
    const USES_RADIUS: bool;
    fn prefactor(c: f64, st: &ContactState) -> f64;
}

/// How a normal sub-model appears in LAMMPS' `pair_coeff … <style> <args>`.
#[derive(Debug, Clone, Copy)]
pub struct LammpsNormal {
    /// LAMMPS' normal style name.
    pub style: &'static str,
    /// The deck's `-var law` (`hooke` or `hertz`: the family of its default include file
    /// and a label in the trace header; LAMMPS' `if` cannot compare strings with '/').
    pub deck_law: &'static str,
    /// The style's arguments for one type pair, given our coefficients, the two radii and
    /// LAMMPS' damping argument (which sits among the normal arguments in LAMMPS' syntax).
    pub args: fn(coeffs: &[f64], r_i: f64, r_j: f64, damp: f64) -> Vec<f64>,
}

/// How a damping sub-model appears in LAMMPS (`damping <style>`, value of the normal
/// style's damping argument).
#[derive(Debug, Clone, Copy)]
pub struct LammpsDamping {
    pub style: &'static str,
    pub damp: fn(coeff: f64) -> f64,
}

/// Registry entry of a normal sub-model.
#[derive(Debug, Clone, Copy)]
pub struct NormalInfo {
    /// Scene name (`[contact] normal = "…"`).
    pub name: &'static str,
    /// Exponent Δ of `F ∝ δ^Δ`: fixes the unit system (τ = √(m d0^(1−Δ)/k)).
    pub delta: f64,
    /// Names of the user's coefficients, in order, and their allowed ranges.
    pub coeffs: &'static [Coeff],
    /// The kernel coefficient `kn` from the user's coefficients.
    pub kernel_coeff: fn(&[f64]) -> f64,
    /// LAMMPS equivalent; `None` when LAMMPS has none (the model is then not validated
    /// against LAMMPS but still gets every registry test).
    pub lammps: Option<LammpsNormal>,
    pub doc: &'static str,
}

/// Registry entry of a damping sub-model.
#[derive(Debug, Clone, Copy)]
pub struct DampingInfo {
    pub name: &'static str,
    /// The user's coefficient (none for `none`).
    pub coeff: Option<Coeff>,
    /// The kernel coefficient `c` from the user's coefficient and the normal sub-model
    /// (LAMMPS' `coeff_restitution` picks its constant by the normal model).
    pub kernel_coeff: fn(coeff: f64, normal: &NormalInfo) -> f64,
    pub lammps: Option<LammpsDamping>,
    pub doc: &'static str,
}

/// One named coefficient with its allowed range (checked when a scene is read).
#[derive(Debug, Clone, Copy)]
pub struct Coeff {
    pub name: &'static str,
    /// Lower bound and whether it is included.
    pub min: (f64, bool),
    /// Upper bound and whether it is included.
    pub max: (f64, bool),
    /// Value when a legacy scene (top-level k, eta) or a test does not give it.
    pub default: f64,
    pub doc: &'static str,
}

impl Coeff {
    pub fn allows(&self, v: f64) -> bool {
        let lo = if self.min.1 {
            v >= self.min.0
        } else {
            v > self.min.0
        };
        let hi = if self.max.1 {
            v <= self.max.0
        } else {
            v < self.max.0
        };
        v.is_finite() && lo && hi
    }

    /// The allowed range in words, for error messages.
    pub fn range(&self) -> String {
        let lo = if self.min.1 { '[' } else { '(' };
        let hi = if self.max.1 { ']' } else { ')' };
        let num = |x: f64| {
            if x.is_infinite() {
                "inf".to_string()
            } else {
                format!("{x}")
            }
        };
        format!(
            "a finite number in {lo}{}, {}{hi}",
            num(self.min.0),
            num(self.max.0)
        )
    }
}

/// Calls back with the concrete sub-model types of a [`ContactModel`].
pub trait ModelVisitor {
    type Output;
    fn visit<N: NormalLaw, D: DampingLaw>(self) -> Self::Output;
}

/// The registry: one line per sub-model. The enum variants, the name lists, the lookups
/// and the type dispatch below are all generated from it.
macro_rules! registry {
    (normal { $($nv:ident => $nt:ty),* $(,)? } damping { $($dv:ident => $dt:ty),* $(,)? }) => {
        /// A registered normal sub-model.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Normal { $($nv),* }
        /// A registered damping sub-model.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Damping { $($dv),* }

        impl Normal {
            pub const ALL: &'static [Normal] = &[$(Normal::$nv),*];
            pub fn info(self) -> &'static NormalInfo {
                match self { $(Normal::$nv => &<$nt as NormalLaw>::INFO),* }
            }
        }
        impl Damping {
            pub const ALL: &'static [Damping] = &[$(Damping::$dv),*];
            pub fn info(self) -> &'static DampingInfo {
                match self { $(Damping::$dv => &<$dt as DampingLaw>::INFO),* }
            }
        }
        impl ContactModel {
            /// Run `v` with this model's concrete types (one match here, none per pair).
            pub fn visit<V: ModelVisitor>(self, v: V) -> V::Output {
                match self.normal { $(Normal::$nv => self.visit_damping::<$nt, V>(v)),* }
            }
            fn visit_damping<N: NormalLaw, V: ModelVisitor>(self, v: V) -> V::Output {
                match self.damping { $(Damping::$dv => v.visit::<N, $dt>()),* }
            }
        }
    };
}

registry! {
    normal {
        Hooke => normal::hooke::Hooke,
        Hertz => normal::hertz::Hertz,
        HertzMaterial => normal::hertz_material::HertzMaterial,
    }
    damping {
        Velocity => damping::velocity::Velocity,
        None => damping::none::NoDamping,
        MassVelocity => damping::mass_velocity::MassVelocity,
        Viscoelastic => damping::viscoelastic::Viscoelastic,
        Tsuji => damping::tsuji::Tsuji,
        CoeffRestitution => damping::coeff_restitution::CoeffRestitution,
    }
}

/// An unknown name; the message lists the registered ones.
#[derive(Debug, Clone, thiserror::Error)]
#[error("unknown {kind} model {name:?}: registered are {}", known.join(", "))]
pub struct UnknownModel {
    pub kind: &'static str,
    pub name: String,
    pub known: Vec<&'static str>,
}

impl Normal {
    pub fn name(self) -> &'static str {
        self.info().name
    }
    pub fn delta(self) -> f64 {
        self.info().delta
    }
    pub fn from_name(name: &str) -> Result<Self, UnknownModel> {
        Self::ALL
            .iter()
            .copied()
            .find(|m| m.name() == name)
            .ok_or_else(|| UnknownModel {
                kind: "normal",
                name: name.into(),
                known: Self::ALL.iter().map(|m| m.name()).collect(),
            })
    }
    /// The first registered model with exponent Δ (legacy scenes give only Δ).
    pub fn from_delta(delta: f64) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.delta() == delta)
    }
    /// The exponents that `from_delta` accepts, in words.
    pub fn deltas_in_words() -> String {
        let mut v: Vec<String> = Vec::new();
        for m in Self::ALL {
            if Self::from_delta(m.delta()) == Some(*m) {
                v.push(format!("{} ({})", m.delta(), m.name()));
            }
        }
        v.join(" or ")
    }
    /// Elastic force, without monomorphisation (setup code, Hessian).
    pub fn force(self, kn: f64, overlap: f64, r_eff: f64) -> f64 {
        ContactModel::new(self, Damping::None).visit(Eval(Quantity::Force, kn, overlap, r_eff))
    }
    pub fn energy(self, kn: f64, overlap: f64, r_eff: f64) -> f64 {
        ContactModel::new(self, Damping::None).visit(Eval(Quantity::Energy, kn, overlap, r_eff))
    }
    pub fn stiffness(self, kn: f64, overlap: f64, r_eff: f64) -> f64 {
        ContactModel::new(self, Damping::None).visit(Eval(Quantity::Stiffness, kn, overlap, r_eff))
    }
}

#[derive(Clone, Copy)]
enum Quantity {
    Force,
    Energy,
    Stiffness,
}

struct Eval(Quantity, f64, f64, f64);

impl ModelVisitor for Eval {
    type Output = f64;
    fn visit<N: NormalLaw, D: DampingLaw>(self) -> f64 {
        let Eval(q, kn, d, r) = self;
        match q {
            Quantity::Force => N::force(kn, d, r),
            Quantity::Energy => N::energy(kn, d, r),
            Quantity::Stiffness => N::stiffness(kn, d, r),
        }
    }
}

struct Prefactor(f64, ContactState);

impl ModelVisitor for Prefactor {
    type Output = f64;
    fn visit<N: NormalLaw, D: DampingLaw>(self) -> f64 {
        D::prefactor(self.0, &self.1)
    }
}

impl Damping {
    pub fn name(self) -> &'static str {
        self.info().name
    }
    pub fn from_name(name: &str) -> Result<Self, UnknownModel> {
        Self::ALL
            .iter()
            .copied()
            .find(|m| m.name() == name)
            .ok_or_else(|| UnknownModel {
                kind: "damping",
                name: name.into(),
                known: Self::ALL.iter().map(|m| m.name()).collect(),
            })
    }
    /// Damping prefactor, without monomorphisation (tests, setup code).
    pub fn prefactor(self, c: f64, st: &ContactState) -> f64 {
        ContactModel::new(Normal::Hooke, self).visit(Prefactor(c, *st))
    }
}

/// A contact model: a normal × a damping sub-model. Written `NORMAL/DAMPING` on the
/// command line and in outputs (`hertz/material/tsuji`: the damping name never has a '/').
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ContactModel {
    pub normal: Normal,
    pub damping: Damping,
}

impl ContactModel {
    pub const fn new(normal: Normal, damping: Damping) -> Self {
        Self { normal, damping }
    }

    /// Every registered combination.
    pub fn all() -> Vec<ContactModel> {
        let mut v = Vec::new();
        for &n in Normal::ALL {
            for &d in Damping::ALL {
                v.push(Self::new(n, d));
            }
        }
        v
    }

    /// Parse `NORMAL/DAMPING` (split at the last '/').
    pub fn parse(s: &str) -> Result<Self, UnknownModel> {
        let (n, d) = s.rsplit_once('/').ok_or_else(|| UnknownModel {
            kind: "contact (NORMAL/DAMPING)",
            name: s.into(),
            known: vec!["e.g. hooke/velocity, hertz/tsuji, hertz/material/none"],
        })?;
        Ok(Self::new(Normal::from_name(n)?, Damping::from_name(d)?))
    }

    /// Whether LAMMPS has both sub-models (then `granshear validate` can cross-check it).
    pub fn in_lammps(self) -> bool {
        self.normal.info().lammps.is_some() && self.damping.info().lammps.is_some()
    }
}

impl fmt::Display for ContactModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.normal.name(), self.damping.name())
    }
}

impl Serialize for ContactModel {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for ContactModel {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::parse(&s).map_err(serde::de::Error::custom)
    }
}

/// A model with its coefficients, as the user wrote them (validated): the global ones
/// and optional per-type-pair overrides (LAMMPS' `pair_coeff i j`). Serialised into
/// summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactSpec {
    pub model: ContactModel,
    /// The normal sub-model's coefficients, in the order of `NormalInfo::coeffs`.
    pub normal_coeffs: Vec<f64>,
    /// The damping coefficient (0 for `none`).
    pub damping_coeff: f64,
    /// Overrides for type pairs (1-based LAMMPS types, i ≤ j).
    pub pairs: Vec<PairCoeffs>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairCoeffs {
    pub types: [u32; 2],
    pub normal_coeffs: Vec<f64>,
    pub damping_coeff: f64,
}

/// A coefficient outside its range, a type pair that does not exist, or an unknown name.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SpecError {
    #[error(transparent)]
    Unknown(#[from] UnknownModel),
    #[error("contact coefficient {field} = {value}: must be {allowed}")]
    Range {
        field: String,
        value: String,
        allowed: String,
    },
}

impl ContactSpec {
    /// The model with every coefficient at its registry default (k = 1, η = 1, e = 0.9, …).
    pub fn with_defaults(model: ContactModel) -> Self {
        Self {
            model,
            normal_coeffs: model
                .normal
                .info()
                .coeffs
                .iter()
                .map(|c| c.default)
                .collect(),
            damping_coeff: model.damping.info().coeff.map_or(0.0, |c| c.default),
            pairs: Vec::new(),
        }
    }

    /// The paper's law: normal model of exponent Δ with stiffness k, velocity damping η
    /// (the legacy top-level `delta`, `k`, `eta` of a scene).
    pub fn paper(normal: Normal, k: f64, eta: f64) -> Self {
        Self {
            model: ContactModel::new(normal, Damping::Velocity),
            normal_coeffs: vec![k],
            damping_coeff: eta,
            pairs: Vec::new(),
        }
    }

    /// The kernel coefficients `(kn, c)` of one type pair (0-based species).
    pub fn kernel_coeffs(&self, si: u32, sj: u32) -> (f64, f64) {
        let (a, b) = (si.min(sj) + 1, si.max(sj) + 1);
        let (nc, dc) = self
            .pairs
            .iter()
            .rev()
            .find(|p| p.types == [a, b])
            .map_or((&self.normal_coeffs[..], self.damping_coeff), |p| {
                (&p.normal_coeffs[..], p.damping_coeff)
            });
        let ni = self.model.normal.info();
        (
            (ni.kernel_coeff)(nc),
            (self.model.damping.info().kernel_coeff)(dc, ni),
        )
    }

    /// The user's coefficients of one type pair (1-based types).
    pub fn pair_coeffs(&self, ti: u32, tj: u32) -> (&[f64], f64) {
        let (a, b) = (ti.min(tj), ti.max(tj));
        self.pairs
            .iter()
            .rev()
            .find(|p| p.types == [a, b])
            .map_or((&self.normal_coeffs[..], self.damping_coeff), |p| {
                (&p.normal_coeffs[..], p.damping_coeff)
            })
    }

    /// Check every coefficient against its registry range; `field` prefixes names.
    pub fn validate(&self, field: &str) -> Result<(), SpecError> {
        let ni = self.model.normal.info();
        let di = self.model.damping.info();
        let check = |f: String, c: &Coeff, v: f64| {
            if c.allows(v) {
                Ok(())
            } else {
                Err(SpecError::Range {
                    field: f,
                    value: format!("{v}"),
                    allowed: c.range(),
                })
            }
        };
        let mut sets = vec![(
            field.to_string(),
            &self.normal_coeffs[..],
            self.damping_coeff,
        )];
        for (i, p) in self.pairs.iter().enumerate() {
            sets.push((
                format!("{field}.pair[{i}]"),
                &p.normal_coeffs[..],
                p.damping_coeff,
            ));
        }
        for (f, nc, dc) in sets {
            for (c, &v) in ni.coeffs.iter().zip(nc) {
                check(format!("{f}.{}", c.name), c, v)?;
            }
            if let Some(c) = &di.coeff {
                check(format!("{f}.{}", c.name), c, dc)?;
            }
        }
        Ok(())
    }

    /// As `coeffs_in_words`, every number at 17 significant digits (LAMMPS include files).
    pub fn coeffs_in_words_17(&self) -> String {
        self.words(crate::io::data::fmt17)
    }

    /// The coefficients in words for output headers: `k = 1, eta = 1` (+ pair overrides).
    pub fn coeffs_in_words(&self) -> String {
        self.words(|x| format!("{x}"))
    }

    fn words(&self, num: fn(f64) -> String) -> String {
        let ni = self.model.normal.info();
        let di = self.model.damping.info();
        let one = |nc: &[f64], dc: f64| {
            let mut v: Vec<String> = ni
                .coeffs
                .iter()
                .zip(nc)
                .map(|(c, x)| format!("{} = {}", c.name, num(*x)))
                .collect();
            if let Some(c) = &di.coeff {
                v.push(format!("{} = {}", c.name, num(dc)));
            }
            v.join(", ")
        };
        let mut s = one(&self.normal_coeffs, self.damping_coeff);
        for p in &self.pairs {
            s += &format!(
                "; types {} {}: {}",
                p.types[0],
                p.types[1],
                one(&p.normal_coeffs, p.damping_coeff)
            );
        }
        s
    }
}

impl Serialize for Normal {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl Serialize for Damping {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}
