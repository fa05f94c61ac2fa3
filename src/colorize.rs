//! `gastereo colorize`: a disparity map, or its errors against ground truth, as a picture.

use crate::picture::{self, PictureArgs};
use gastereo_core::Result;
use gastereo_io::{colormap, disparity, outputs};
use std::path::Path;

pub fn run(disp: &Path, output: &Path, args: &PictureArgs, gt: Option<&Path>, threshold: f32) -> Result<()> {
    outputs::check_file("-o", output)?;
    let d = disparity::read(disp)?;
    match gt {
        Some(gt) => colormap::write_error_png(output, &d, &disparity::read(gt)?, threshold),
        None => {
            let colours = picture::write(output, &d, args)?;
            eprintln!("{} written in {colours}", output.display());
            Ok(())
        }
    }
}
