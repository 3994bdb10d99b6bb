//! The completion network of the paper (§IV-B; docs/network.md) in burn: the model,
//! its default boxes, the losses, datasets and augmentation, training with checkpoints,
//! evaluation, and the estimator that drives the drill from camera images.
//!
//! The CPU backend is burn's `flex`; nothing here needs a GPU.

pub mod boxes;
pub mod calibration_file;
pub mod coco;
pub mod cpu;
pub mod data;
pub mod estimator;
pub mod eval;
pub mod force_net;
pub mod force_train;
pub mod loss;
pub mod model;
pub mod model_dir;
pub mod predict;
pub mod provenance;
pub mod store;
pub mod train;

/// The shipped egg model's directory, for the tests that open it.
#[cfg(test)]
pub(crate) fn shipped_model() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/models/completion-net-frame")
}
