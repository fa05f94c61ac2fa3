//! Training: the backward graph of a model in training mode (run by any executor), the official
//! loss, the optimizers and the training step.

pub mod autodiff;
pub mod optim;
pub mod step;
