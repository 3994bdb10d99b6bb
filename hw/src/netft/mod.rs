//! An ATI Net F/T force/torque sensor over RDT (docs/hardware.md, "Force/torque sensor"): the
//! protocol's codec, the client the real platform reads, and a fake sensor for tests and dry
//! runs.

pub mod client;
pub mod codec;
pub mod fake;

pub use client::{NetFtClient, NetFtConfig, NetFtError, NetFtStats};
