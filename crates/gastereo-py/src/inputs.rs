//! A stereo pair from Python: image files (str or os.PathLike) or numpy arrays, H×W (gray) or
//! H×W×C (C = 1 to 4: gray, gray and alpha, RGB, RGBA).
//!
//! uint8 and uint16 arrays span their type's range. Float arrays (float32, float64) are in 0–1,
//! or in 0–255 where a value of either image exceeds 1 (both are then divided by 255).

use gastereo_core::{Error, Result};
use gastereo_io::images::{read_rgb, Pixels, RgbImage};
use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

/// One image as Python gave it, copied out of the array (so that it can be read without the GIL).
enum Input {
    File(PathBuf),
    Pixels { height: usize, width: usize, channels: usize, pixels: Pixels },
}

/// The two images of a pair, ready to be decoded without the GIL.
pub struct Pair {
    left: Input,
    right: Input,
}

/// (height, width, channels) of an array shaped H×W or H×W×C.
fn layout(name: &str, shape: &[usize]) -> PyResult<(usize, usize, usize)> {
    match *shape {
        [h, w] => Ok((h, w, 1)),
        [h, w, c] if (1..=4).contains(&c) => Ok((h, w, c)),
        _ => Err(PyValueError::new_err(format!(
            "{name}: an array of shape {shape:?} is not an image (H×W, or H×W×C with C = 1 to 4)"
        ))),
    }
}

/// The pixels of `obj` if it is an array of `T`, copied in logical order (any strides).
fn array<T: numpy::Element + Copy>(
    name: &str,
    obj: &Bound<'_, PyAny>,
    pixels: fn(Vec<T>) -> Pixels,
) -> Option<PyResult<Input>> {
    let array = obj.extract::<PyReadonlyArrayDyn<'_, T>>().ok()?;
    Some(layout(name, array.shape()).map(|(height, width, channels)| {
        let pixels = pixels(array.as_array().iter().copied().collect());
        Input::Pixels { height, width, channels, pixels }
    }))
}

fn input(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Input> {
    let found = array(name, obj, Pixels::U8)
        .or_else(|| array(name, obj, Pixels::U16))
        .or_else(|| array(name, obj, Pixels::F32))
        .or_else(|| array::<f64>(name, obj, |v| Pixels::F32(v.into_iter().map(|x| x as f32).collect())));
    if let Some(input) = found {
        return input;
    }
    if let Ok(dtype) = obj.getattr("dtype") {
        return Err(PyValueError::new_err(format!(
            "{name}: an array of {dtype} is not an image (uint8, uint16, float32 or float64)"
        )));
    }
    match obj.extract::<PathBuf>() {
        Ok(path) => Ok(Input::File(path)),
        Err(_) => Err(PyValueError::new_err(format!(
            "{name}: {} is neither an image file's path nor a numpy array",
            obj.get_type().name()?
        ))),
    }
}

/// Float pixels in 0–255 brought to 0–1: checks each value, then divides by 255.
fn from_255(name: &str, pixels: &mut Pixels) -> Result<()> {
    if let Pixels::F32(values) = pixels {
        if let Some(v) = values.iter().find(|v| !(0.0..=255.0).contains(*v)) {
            return Err(Error::Invalid(format!("{name}: the value {v} is outside 0–255 (or 0–1)")));
        }
        values.iter_mut().for_each(|v| *v /= 255.0);
    }
    Ok(())
}

impl Input {
    fn above_one(&self) -> bool {
        matches!(self, Input::Pixels { pixels: Pixels::F32(v), .. } if v.iter().any(|&x| x > 1.0))
    }

    fn image(self, name: &str, in_255: bool) -> Result<RgbImage> {
        match self {
            Input::File(path) => read_rgb(&path),
            Input::Pixels { height, width, channels, mut pixels } => {
                if in_255 {
                    from_255(name, &mut pixels)?;
                }
                RgbImage::from_pixels(name, width, height, channels, pixels)
            }
        }
    }
}

impl Pair {
    /// Copies the pair out of Python's objects (this needs the GIL).
    pub fn of(left: &Bound<'_, PyAny>, right: &Bound<'_, PyAny>) -> PyResult<Pair> {
        Ok(Pair { left: input("left", left)?, right: input("right", right)? })
    }

    /// Both images decoded, in [0, 1] (this does not need the GIL).
    pub fn images(self) -> Result<(RgbImage, RgbImage)> {
        let in_255 = self.left.above_one() || self.right.above_one();
        Ok((self.left.image("left", in_255)?, self.right.image("right", in_255)?))
    }
}

/// One image (a path or an array), ready to be decoded without the GIL.
pub struct Image {
    name: &'static str,
    input: Input,
}

impl Image {
    /// Copies the image out of Python's object (this needs the GIL); `name` says which in errors.
    pub fn of(name: &'static str, obj: &Bound<'_, PyAny>) -> PyResult<Image> {
        Ok(Image { name, input: input(name, obj)? })
    }

    /// Decoded, in [0, 1] (this does not need the GIL).
    pub fn decode(self) -> Result<RgbImage> {
        let in_255 = self.input.above_one();
        self.input.image(self.name, in_255)
    }
}
