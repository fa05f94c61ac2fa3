//! GA-Net architectures written once as graphs (run on the CPU reference or the GPU), with the
//! official parameter names so that the official checkpoints load unchanged.

pub mod arch;
mod builder;
pub mod ganet;
pub mod ganet1;
pub mod ganet_n;
pub mod preprocess;
pub mod synthetic;
pub mod weights;

pub use arch::Arch;
