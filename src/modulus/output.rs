//! Outputs of a linear-response calculation: `moduli.csv` (one row per packing, the
//! units of every column in its header, `#` comment lines first as in trace.csv) and a
//! LAMMPS dump of the non-affine displacement fields that OVITO can colour. Both are
//! written atomically.

use std::path::Path;

use super::{Fields, Moduli};
use crate::io::atomic::write_atomic;
use crate::io::data::fmt17;
use crate::io::dump::write_frame;
use crate::md::system::System;

pub const CSV_COLUMNS: &[&str] = &[
    "config",
    "n",
    "phi[1]",
    "law",
    "Delta[1]",
    "k[k]",
    "L[d0]",
    "P[k*d0^(Delta-2)]",
    "S[k*d0^(Delta-2)]",
    "G_lr[k*d0^(Delta-2)]",
    "G_affine[k*d0^(Delta-2)]",
    "G_born[k*d0^(Delta-2)]",
    "G_prestress[k*d0^(Delta-2)]",
    "G_nonaffine[k*d0^(Delta-2)]",
    "K_lr[k*d0^(Delta-2)]",
    "K_affine[k*d0^(Delta-2)]",
    "K_born[k*d0^(Delta-2)]",
    "K_prestress[k*d0^(Delta-2)]",
    "K_nonaffine[k*d0^(Delta-2)]",
    "Z[1]",
    "contacts[1]",
    "backbone_contacts[1]",
    "rattlers[1]",
    "min_overlap[d0]",
    "max_overlap[d0]",
    "max_force[k*d0^Delta]",
    "cg_tol[1]",
    "cg_shear_residual[1]",
    "cg_shear_iterations[1]",
    "cg_shear_converged",
    "cg_shear_lambda_min[k*d0^(Delta-1)]",
    "cg_shear_lambda_max[k*d0^(Delta-1)]",
    "cg_bulk_residual[1]",
    "cg_bulk_iterations[1]",
    "cg_bulk_converged",
];

pub const CSV_NOTE: &str = "# linear-response moduli from the Hessian (granshear modulus; docs/modulus.md)\n\
# units: reduced, m = k = d0 = 1; stress and moduli in k*d0^(Delta-2); Hessian eigenvalues in k*d0^(Delta-1)\n\
# S = -P_xy, P = tr(P)/3 with P_ab = V^-1 sum_{i<j} r_ij,a f_ij,b, V = L^3; G_lr = dS/dgamma under x += gamma*y after relaxation = G_affine - G_nonaffine, G_affine = G_born + G_prestress = V^-1 d2U/dgamma2 (affine)\n\
# K_lr = -V dP/dV under isotropic compression after relaxation = K_affine - K_nonaffine, K_born = (9V)^-1 sum phi'' r^2, K_prestress = 2P/3 (backbone contacts)\n\
# rattlers (< 4 contacts, removed iteratively) and their contacts are excluded from all moduli; cg residual = |Xi - H u| / |Xi| (true residual); lambda_min/max: extreme Ritz values of H on the Krylov space of Xi";

/// The CSV cells of one packing.
pub fn csv_row(config: &str, m: &Moduli) -> Vec<String> {
    let law = m.law.name();
    let mut row = vec![
        config.replace([',', '\n'], "_"),
        m.n.to_string(),
        fmt17(m.phi),
        law.to_string(),
        fmt17(m.delta),
        fmt17(m.k),
        fmt17(m.l),
    ];
    for v in [
        m.pressure,
        m.shear_stress,
        m.g_lr,
        m.g_affine,
        m.g_born,
        m.g_prestress,
        m.g_nonaffine,
        m.k_lr,
        m.k_affine,
        m.k_born,
        m.k_prestress,
        m.k_nonaffine,
        m.z,
    ] {
        row.push(fmt17(v));
    }
    row.push(m.contacts.to_string());
    row.push(m.backbone_contacts.to_string());
    row.push(m.rattlers.to_string());
    for v in [m.min_overlap, m.max_overlap, m.max_force, m.cg_shear.tol] {
        row.push(fmt17(v));
    }
    row.push(fmt17(m.cg_shear.residual));
    row.push(m.cg_shear.iterations.to_string());
    row.push(m.cg_shear.converged.to_string());
    row.push(fmt17(m.cg_shear.lambda_min));
    row.push(fmt17(m.cg_shear.lambda_max));
    row.push(fmt17(m.cg_bulk.residual));
    row.push(m.cg_bulk.iterations.to_string());
    row.push(m.cg_bulk.converged.to_string());
    row
}

/// Write `moduli.csv` with one row per (config label, moduli).
pub fn write_csv(path: &Path, rows: &[(String, Moduli)]) -> std::io::Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "{CSV_NOTE}")?;
        writeln!(w, "{}", CSV_COLUMNS.join(","))?;
        for (label, m) in rows {
            writeln!(w, "{}", csv_row(label, m).join(","))?;
        }
        Ok(())
    })
}

/// Per-atom columns of the field dump: non-affine displacement per unit shear strain
/// (`ux uy uz u`, d0), per unit compression strain ε (`ukx uky ukz uk`, d0), rattler flag
/// and contact count.
pub const DUMP_COLUMNS: &[&str] = &[
    "ux", "uy", "uz", "u", "ukx", "uky", "ukz", "uk", "rattler", "contacts",
];

/// Write the fields as one LAMMPS dump frame (positions of the packing).
pub fn write_fields(path: &Path, sys: &System, f: &Fields) -> std::io::Result<()> {
    let n = sys.n();
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(n); DUMP_COLUMNS.len()];
    for i in 0..n {
        let (a, b) = (f.u_shear[i], f.u_bulk[i]);
        let vals = [
            a[0],
            a[1],
            a[2],
            (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt(),
            b[0],
            b[1],
            b[2],
            (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt(),
            if f.rattler[i] { 1.0 } else { 0.0 },
            f.z[i] as f64,
        ];
        for (c, v) in cols.iter_mut().zip(vals) {
            c.push(v);
        }
    }
    let extra: Vec<(&str, &[f64])> = DUMP_COLUMNS
        .iter()
        .zip(&cols)
        .map(|(n, c)| (*n, c.as_slice()))
        .collect();
    write_atomic(path, |w| write_frame(w, 0, sys, None, &extra))
}
