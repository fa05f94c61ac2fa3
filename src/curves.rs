//! `curves.png`: the loss and the EPE of every step of `log.jsonl`, with their running means.

use gastereo_core::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// (step, loss, EPE) of every line of a log.
fn read_log(path: &Path) -> Result<Vec<(f64, f64, f64)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v["step"].as_f64()?, v["loss"].as_f64()?, v["epe"].as_f64().unwrap_or(f64::NAN))))
        .collect())
}

/// The mean of each value and the `window − 1` before it.
fn running_mean(values: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    (0..values.len())
        .map(|i| {
            let part = &values[i.saturating_sub(window - 1)..=i];
            (values[i].0, part.iter().map(|p| p.1).sum::<f64>() / part.len() as f64)
        })
        .collect()
}

/// Makes the bundled font plotters' "sans-serif" (once).
pub fn register_font() {
    static REGISTERED: std::sync::Once = std::sync::Once::new();
    REGISTERED.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

pub fn draw(log: &Path, out: &Path) -> Result<()> {
    register_font();
    let rows = read_log(log)?;
    if rows.is_empty() {
        return Ok(());
    }
    let tmp = out.with_extension("png.tmp.png");
    let failed = |e: &dyn std::fmt::Display| Error::file(out, format!("drawing the curves: {e}"));
    {
        let root = BitMapBackend::new(&tmp, (1200, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&e))?;
        let panels = root.split_evenly((1, 2));
        let last = rows.last().expect("not empty").0.max(1.0);
        for (panel, (name, pick)) in panels.iter().zip([("loss", 1usize), ("EPE (px)", 2)]) {
            let points: Vec<(f64, f64)> =
                rows.iter().map(|r| (r.0, if pick == 1 { r.1 } else { r.2 })).filter(|p| p.1.is_finite()).collect();
            if points.is_empty() {
                continue;
            }
            let top = points.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-6) * 1.05;
            let mut chart = ChartBuilder::on(panel)
                .caption(name, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..last, 0.0..top)
                .map_err(|e| failed(&e))?;
            chart.configure_mesh().x_desc("step").label_style(("sans-serif", 14)).draw().map_err(|e| failed(&e))?;
            chart.draw_series(LineSeries::new(points.clone(), RGBColor(170, 190, 230))).map_err(|e| failed(&e))?;
            let window = (points.len() / 20).clamp(1, 200);
            chart
                .draw_series(LineSeries::new(running_mean(&points, window), RGBColor(20, 60, 160).stroke_width(2)))
                .map_err(|e| failed(&e))?;
        }
        root.present().map_err(|e| failed(&e))?;
    }
    std::fs::rename(&tmp, out).map_err(|e| Error::file(out, e))
}
