//! Redraw validation/figures/convergence.png from validation/results.json without
//! rerunning LAMMPS (the same two panels as `validate::report`'s convergence figure), for
//! when only the plotting changed:
//! `cargo run --release --example redraw_convergence [validation]`.
use granshear::plot::{write_figure, Panel, Series, Style};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("validation".into()));
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json"))?)?;
    let mut p1 = Panel::new("SLLOD mode vs LAMMPS: |dG'|/G'", "dt [tau]", "|dG'|/G'")
        .log_x()
        .log_y();
    let mut p2 = Panel::new(
        "SLLOD mode vs LAMMPS: mean |dS| / range of S",
        "dt [tau]",
        "mean |dS|/(max S - min S)",
    )
    .log_x()
    .log_y();
    let dts = granshear::validate::DTS;
    let mut lo = f64::INFINITY;
    let cases = js["cases"].as_array().ok_or("no cases")?;
    for (k, c) in cases
        .iter()
        .filter(|c| c["case"]["convergence"] == true)
        .enumerate()
    {
        let s = c["seeds"][0]["sllod"].as_array().ok_or("no sllod")?;
        if s.len() < 2 {
            continue;
        }
        let get = |key: &str| -> Vec<(f64, f64)> {
            s.iter()
                .map(|e| {
                    (
                        e[0].as_f64().unwrap_or(f64::NAN),
                        e[1][key].as_f64().unwrap_or(f64::NAN),
                    )
                })
                .collect()
        };
        let a = get("dg_storage_rel");
        lo = lo.min(a.last().map(|p| p.1).unwrap_or(1.0));
        let name = c["case"]["name"].as_str().unwrap_or("?").to_string();
        p1.push(Series::new(name, a, Style::LinePoints).with_color(k));
        p2.push(Series::new("", get("ds_mean_range"), Style::LinePoints).with_color(k));
    }
    let guide: Vec<(f64, f64)> = dts
        .iter()
        .map(|&dt| (dt, lo * dt / dts[dts.len() - 1]))
        .collect();
    p1.push(Series::guide("slope 1", guide));
    // Two decades of headroom above the data: the legend (upper right) sits there.
    let (mut ymin, mut ymax) = (f64::INFINITY, 0.0f64);
    for s in &p1.series {
        for &(_, y) in &s.points {
            if y.is_finite() && y > 0.0 {
                ymin = ymin.min(y);
                ymax = ymax.max(y);
            }
        }
    }
    if ymax > 0.0 {
        let lo = 10f64.powf(ymin.log10().floor());
        let hi = 10f64.powf(ymax.log10().ceil() + 2.0);
        p1.y_range = Some((lo * (1.0 - 1e-9), hi * (1.0 + 1e-9)));
    }
    let out = dir.join("figures").join("convergence.png");
    write_figure(&out, &[p1, p2], 2, (640, 460))?;
    println!("wrote {}", out.display());
    Ok(())
}
