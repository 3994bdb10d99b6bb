//! trepan's library side: the scenario file as the binary reads it ([`scenario`]), composed of
//! the sections each crate owns, and the roles of the seeds experiments draw from ([`seeds`]).
//! The `trepan` binary, its tests and benches build on it.

pub mod scenario;
pub mod seeds;
