//! The simulated platform of trepan (`../shared/DESIGN.md` §4).
//!
//! This package will hold the rapier world with the CVR038 arm, the parametric eggshell with
//! voxel material removal, the offscreen wgpu camera with ground-truth labels, the oracle
//! estimator and the judge. It depends only on `trepan-core`. Nothing is implemented yet: the
//! package exists so that the workspace layout and its one direction of dependency
//! (`trepan → {trepan-sim, trepan-hw} → trepan-core`) are fixed from the start.
