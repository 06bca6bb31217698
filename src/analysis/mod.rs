//! Analysis of run tables and traces (issue 4): fits, scaling collapse, jamming point,
//! avalanches and the paper's models. Never imports the engine: it reads tables, so output
//! of granshear and data ingested from LAMMPS feed it alike.
//!
//! | module | paper | what |
//! |---|---|---|
//! | [`lsq`] | — | Levenberg–Marquardt with covariance, value ± s.e., χ²/dof |
//! | [`table`] | — | the run-table CSV schema (one row per run), reader and writer |
//! | [`scaling`] | Eqs. (G_scale), (G_fit), (G:eq1) | scaling collapse of G(φ, γ0), c and a + b·c |
//! | [`jamming`] | App. A, Eqs. (f_scale), (F:eq) | φ_J by finite-size scaling of the jammed fraction |
//! | [`trace`] | — | reader of stress traces (`trace.csv`) by column name |
//! | [`avalanche`] | App. B, Eq. (rhos) | stress-drop events, ρ(s), fits |
//! | [`elastoplastic`] | Eqs. (EP), (sigmat), (Gt2), (G3) | element modulus F(x), G(γ0) of the EP model |
//! | [`meanfield`] | App. B, Eqs. (si) … (lambda:final) | mean-field slip model and first-passage λ_2n |
//! | [`contacts`] | Fig. (conf) | broken γ = 0 contacts, LAMMPS dump in and out |
//! | [`quad`], [`stats`] | — | adaptive quadrature, binning and small statistics helpers |
//! | [`synthetic`] | — | data with known answers (tests, demos) |

pub mod avalanche;
pub mod contacts;
pub mod elastoplastic;
pub mod jamming;
pub mod lsq;
pub mod meanfield;
pub mod quad;
pub mod scaling;
pub mod stats;
pub mod synthetic;
pub mod trace;

use crate::plot::PlotError;

/// Errors of the analysis library. Input errors name the file, the line and the column, and
/// say what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line}, column `{column}`: {msg}")]
    Field {
        path: String,
        line: u64,
        column: String,
        msg: String,
    },
    #[error("{path}: {msg}")]
    Format { path: String, msg: String },
    #[error("parameter `{name}` = {value}: {allowed}")]
    Param {
        name: String,
        value: String,
        allowed: String,
    },
    #[error("fit failed: {0}")]
    Fit(String),
    #[error("not enough data: {0}")]
    Data(String),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Table(#[from] crate::io::table::TableError),
}

impl AnalysisError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        AnalysisError::Io {
            path: path.display().to_string(),
            source,
        }
    }
    pub(crate) fn param(name: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        AnalysisError::Param {
            name: name.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }
}

/// Column names are matched as the run table matches them (`"S [k d0^(Delta-2)]"` → `"s"`).
pub use crate::io::table::column_key;

/// True for a finite number > 0.
pub(crate) fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}
