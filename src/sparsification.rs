//! `eval`'s sparsification figures: a line, JSON, a CSV and a picture of the curves.

use gastereo_core::{Error, Result};
use gastereo_train::sparsification::{removed, Curve, Sparsification, STEPS};
use plotters::prelude::*;
use std::path::Path;

/// "bad-2 area 3.10 % (0.30× random's 10.45 %; oracle 0.52 %), EPE area …".
pub fn describe(s: &Sparsification) -> String {
    let one = |name: &str, c: &Curve, unit: &str, digits: usize| {
        format!(
            "{name} area {:.digits$}{unit} ({:.2}× random's {:.digits$}{unit}; oracle {:.digits$}{unit})",
            c.area(),
            c.area() / c.random,
            c.random,
            c.oracle_area()
        )
    };
    format!(
        "sparsification (the least confident 0 to 95 % removed): {}, {}",
        one("bad-2", &s.bad2, " %", 2),
        one("EPE", &s.epe, " px", 3)
    )
}

/// `"sparsification": {…}` for `eval --json`.
pub fn json(s: &Sparsification) -> String {
    let list = |v: &[f64]| v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(", ");
    let one = |c: &Curve| {
        format!(
            "{{\"area\": {:.6}, \"random\": {:.6}, \"oracle_area\": {:.6}, \"curve\": [{}], \"oracle\": [{}]}}",
            c.area(),
            c.random,
            c.oracle_area(),
            list(&c.model),
            list(&c.oracle)
        )
    };
    let removed: Vec<f64> = (0..STEPS).map(removed).collect();
    format!(
        "\"sparsification\": {{\"removed\": [{}], \"bad2\": {}, \"epe\": {}}}",
        list(&removed),
        one(&s.bad2),
        one(&s.epe)
    )
}

/// The curves as CSV: the fraction removed, then bad-2 and EPE of the model and the oracle.
pub fn csv(s: &Sparsification) -> String {
    let mut out = String::from("removed,bad2,bad2_oracle,bad2_random,epe,epe_oracle,epe_random\n");
    for k in 0..STEPS {
        out.push_str(&format!(
            "{:.2},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5}\n",
            removed(k),
            s.bad2.model[k],
            s.bad2.oracle[k],
            s.bad2.random,
            s.epe.model[k],
            s.epe.oracle[k],
            s.epe.random
        ));
    }
    out
}

/// Draws both metrics' curves, the model's beside the oracle's and a random order's.
pub fn draw(path: &Path, s: &Sparsification) -> Result<()> {
    crate::curves::register_font();
    let failed = |e: &dyn std::fmt::Display| Error::file(path, format!("drawing the sparsification: {e}"));
    let tmp = path.with_extension("png.tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1100, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&e))?;
        let panels = root.split_evenly((1, 2));
        for (panel, (name, c)) in panels.iter().zip([("bad-2 of the kept pixels (%)", &s.bad2), ("EPE (px)", &s.epe)]) {
            let top = c.model.iter().chain(&c.oracle).fold(c.random, |m, &v| m.max(v)).max(1e-6) * 1.1;
            let mut chart = ChartBuilder::on(panel)
                .caption(name, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(52)
                .build_cartesian_2d(0.0..100.0, 0.0..top)
                .map_err(|e| failed(&e))?;
            chart
                .configure_mesh()
                .x_desc("least confident removed (%)")
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|e| failed(&e))?;
            let points = |v: &[f64]| -> Vec<(f64, f64)> {
                v.iter().enumerate().map(|(k, &y)| (100.0 * removed(k), y)).collect()
            };
            let lines = [
                ("random", vec![(0.0, c.random), (100.0 * removed(STEPS - 1), c.random)], RGBColor(150, 150, 150)),
                ("confidence", points(&c.model), RGBColor(20, 60, 160)),
                ("oracle", points(&c.oracle), RGBColor(200, 80, 40)),
            ];
            for (label, line, colour) in lines {
                chart
                    .draw_series(LineSeries::new(line, colour.stroke_width(2)))
                    .map_err(|e| failed(&e))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(|e| failed(&e))?;
        }
        root.present().map_err(|e| failed(&e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::file(path, e))
}
