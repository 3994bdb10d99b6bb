//! trepan-core: the drilling method, independent of any platform.
//!
//! The scenario format ([`scenario`]), the trajectory planner ([`planner`]) and its closed
//! splines ([`spline`]). See `../shared/DESIGN.md` §3 for the method made precise.

pub mod arm;
pub mod batch;
pub mod camera;
pub mod control;
pub mod kinematics;
pub mod outcome;
pub mod perception;
pub mod planner;
pub mod scenario;
pub mod session;
pub mod spline;
