//! Training: the backward graph of a model in training mode (run by any executor), the official
//! loss, the optimizers and the training step.

pub mod autodiff;
pub mod checkpoint;
pub mod init;
pub mod metrics;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod optim;
pub mod run;
pub mod sparsification;
pub mod step;
