//! Kernels for inference on the CPU that stand in for burn `flex`'s ops where those are slow
//! at this network's sizes: the 3×3 convolutions, the stem's strided one, and the bilinear
//! upsampling of the branch.

mod conv3x3;
mod conv_rows;
mod lanes;
mod upsample;

pub use conv_rows::ConvRows;
pub use conv3x3::{Conv3x3, Epilogue};
pub use upsample::upsample_bilinear;
