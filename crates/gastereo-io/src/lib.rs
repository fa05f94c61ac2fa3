//! Stereo images in, disparity maps out.

pub mod camera;
pub mod colormap;
pub mod disparity;
pub mod images;
pub mod outputs;
pub mod ply;
