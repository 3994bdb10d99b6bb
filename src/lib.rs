//! trepan's library side: the scenario file as the binary reads it ([`scenario`]), composed of
//! the sections each crate owns. The `trepan` binary, its tests and benches build on it.

pub mod scenario;
