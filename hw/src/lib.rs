//! The real platform: the b-CAP protocol, the COBOTTA slave-mode driver, cameras, the safety
//! envelope, and a fake b-CAP controller for tests and dry runs (`../shared/DESIGN.md` §5,
//! `docs/hardware.md`).

pub mod bcap;
pub mod camera;
pub mod cobotta;
pub mod fake;
pub mod real;
pub mod safety;
