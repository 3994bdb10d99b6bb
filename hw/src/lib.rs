//! The real platform of trepan (`../shared/DESIGN.md` §5).
//!
//! This package will hold the b-CAP client, the COBOTTA slave-mode driver, the V4L2 and
//! image-folder cameras, the safety wrappers and the fake b-CAP controller. It depends only on
//! `trepan-core`. Nothing is implemented yet: the package exists so that the workspace layout
//! and its one direction of dependency are fixed from the start.
