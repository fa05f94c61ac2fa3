//! `gastereo adapt`: a model fitted to a user's own unlabeled pairs, self-supervised. The pairs'
//! views are resized as `infer` would run them, the starting model's confident disparities kept
//! as an anchor, and the model trained on random crops by the loss of [`loss`] (photometric
//! reconstruction through the `warp` op, edge-aware smoothness, the anchor), its gradient fed
//! into the training graph's backward. Ground truth is never read.

pub mod job;
pub mod loss;
pub mod pairs;
pub mod prepared;
pub mod run;
