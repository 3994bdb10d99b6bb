//! trepan-core: the drilling method, independent of any platform.
//!
//! The scenario format ([`scenario`]), the trajectory planner ([`planner`]) and its closed
//! splines ([`spline`]), the arm's kinematics ([`kinematics`]) and task-space controller
//! ([`control`]), the perception's data ([`perception`]), the closed loop and its set-up
//! ([`session`]), what a force sensor reports ([`force`]) and what it says of contact and the
//! surface ([`contact`], [`surface`], [`tracking`]), the drilling methods ([`method`]), and what
//! a trial and a batch report ([`outcome`], [`batch`]). It knows
//! nothing of rapier, wgpu, burn or b-CAP. docs/design.md has the method as built.

pub mod annotation;
pub mod arm;
pub mod batch;
pub mod breakthrough;
pub mod calibration;
pub mod camera;
pub mod circle;
pub mod contact;
pub mod control;
pub mod envelope;
pub mod error;
pub mod estimate;
pub mod fingerprint;
pub mod force;
pub mod force_window;
pub mod kinematics;
pub mod method;
pub mod outcome;
pub mod paired;
pub mod perception;
pub mod planner;
pub mod scenario;
pub mod session;
pub mod spline;
pub mod surface;
pub mod tracking;
