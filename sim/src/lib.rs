//! trepan-sim: the simulated platform (`../shared/DESIGN.md` §4).
//!
//! The parametric egg ([`egg`]), the voxel band of shell and membrane with material removal
//! ([`band`]). Depends only on `trepan-core`.

pub mod band;
pub mod egg;
