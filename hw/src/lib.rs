//! The real platform: the b-CAP protocol, the COBOTTA slave-mode driver, cameras, the set-up
//! of a real run from its scenario, its settings (`[backend.real]`, [`settings`]), and a fake
//! b-CAP controller for tests and dry runs
//! (docs/hardware.md). The safety envelope the driver checks is trepan-core's.

pub mod bcap;
pub mod camera;
pub mod cobotta;
pub mod fake;
pub mod netft;
pub mod real;
pub mod realtime;
pub mod schedule;
pub mod settings;
