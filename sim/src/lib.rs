//! trepan-sim: the simulated platform (docs/simulator.md).
//!
//! The parametric egg ([`egg`]) and mouse skull ([`skull`]), the voxel band of shell and membrane with material removal
//! ([`band`]), the burr's compliance against the shell ([`compliance`]), the force/torque
//! sensor ([`force_sensor`]), the rapier scene with the arm ([`scene`]), the platform that
//! steps them together ([`platform`]), the offscreen camera ([`render`]), the judge that decides a trial
//! ([`judge`]) and one judged trial ([`trial`]). Depends only on `trepan-core`.

pub mod band;
pub mod compliance;
pub mod egg;
pub mod field;
pub mod force_sensor;
pub mod judge;
pub mod platform;
pub mod render;
pub mod scene;
pub mod settings;
pub mod skull;
pub mod specimen;
pub mod streams;
pub mod trial;
