//! Pictures of disparity maps (`infer --color`, `colorize`): a colour map over a range of
//! disparities, and with `--colorbar` a scale with numbers beside the map (in px, or `--unit`'s
//! for depth and confidence maps).

use gastereo_core::{Error, Result, Tensor};
use gastereo_io::colormap::{paint, tick, with_unit, Colormap, Span};
use plotters::prelude::*;
use std::path::Path;

#[derive(clap::Args, Clone, Debug)]
pub struct PictureArgs {
    /// The colour map: kitti (the KITTI devkit's), turbo, magma or gray.
    #[arg(long, default_value = "kitti")]
    pub colormap: Colormap,
    /// The disparities at the colour map's two ends, LO:HI; by default 0 to the map's 99th
    /// percentile (printed).
    #[arg(long)]
    pub range: Option<Span>,
    /// Adds a scale with numbers to the right of the map.
    #[arg(long)]
    pub colorbar: bool,
    /// The unit on the scale and in the summary: px for disparities, the baseline's (m, say) for
    /// a depth map, '' (none) for a confidence map.
    #[arg(long, default_value = "px")]
    pub unit: String,
}

/// Writes the picture of `disp` (H × W) to `path`, whole or not at all; returns its colours in
/// words, "turbo, 0–62.4 px (0 to the map's 99th percentile)".
pub fn write(path: &Path, disp: &Tensor<f32>, args: &PictureArgs) -> Result<String> {
    let [h, w] = *disp.shape() else { panic!("a disparity map is H × W") };
    let (span, why) = match args.range {
        Some(span) => (span, "--range"),
        None => (Span::of(disp), "0 to the map's 99th percentile"),
    };
    let mut rgb = paint(disp, args.colormap, span);
    let mut width = w;
    if args.colorbar {
        (rgb, width) = with_colorbar(rgb, w, h, args, span).map_err(|e| Error::file(path, e))?;
    }
    let img = image::RgbImage::from_raw(width as u32, h as u32, rgb).expect("sized");
    gastereo_core::files::atomically(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| Error::file(path, e))
    })?;
    Ok(format!("{}, {} ({why})", args.colormap.name(), span.describe(&args.unit)))
}

/// The picture `rgb` (w × h) widened by a colour bar: the colour map from HI (top) to LO, with
/// five numbers in the unit.
fn with_colorbar(
    rgb: Vec<u8>,
    w: usize,
    h: usize,
    args: &PictureArgs,
    span: Span,
) -> std::result::Result<(Vec<u8>, usize), String> {
    let map = args.colormap;
    crate::curves::register_font();
    let font = (h / 24).clamp(11, 28) as u32;
    let bar_w = (font * 5 / 4) as usize;
    let (margin, pad) = (font as usize, font as usize / 2);
    let step = (span.hi - span.lo) / 4.0;
    let labels: Vec<String> = (0..5).map(|k| with_unit(tick(span.lo + k as f32 * step, step), &args.unit)).collect();
    // About 0.6 em a character, as wide as "62.4 px" at the least.
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0).max(7);
    let label_w = (chars * font as usize * 3).div_ceil(5);
    let width = w + pad + bar_w + pad + label_w;
    let mut out = vec![255u8; width * h * 3];
    for y in 0..h {
        out[y * width * 3..y * width * 3 + w * 3].copy_from_slice(&rgb[y * w * 3..(y + 1) * w * 3]);
    }
    // The bar runs from `margin` to `h − margin`, HI at the top.
    let (top, bottom) = (margin.min(h / 4), h - margin.min(h / 4));
    let x0 = w + pad;
    for y in top..bottom {
        let t = 1.0 - (y - top) as f32 / (bottom - top - 1).max(1) as f32;
        let c = map.at(t);
        for x in x0..x0 + bar_w {
            out[(y * width + x) * 3..(y * width + x) * 3 + 3].copy_from_slice(&c);
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut out, (width as u32, h as u32)).into_drawing_area();
        let style = ("sans-serif", font).into_font().color(&BLACK);
        for (k, text) in labels.into_iter().enumerate() {
            let f = k as f32 / 4.0;
            let y = bottom as f32 - 1.0 - f * (bottom - top - 1) as f32;
            let anchor = (x0 as i32 + bar_w as i32 + pad as i32, y as i32 - font as i32 / 2);
            root.draw(&Text::new(text, anchor, style.clone())).map_err(|e| e.to_string())?;
            root.draw(&PathElement::new(
                vec![(x0 as i32 + bar_w as i32 - 3, y as i32), (x0 as i32 + bar_w as i32 + 2, y as i32)],
                BLACK,
            ))
            .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok((out, width))
}
