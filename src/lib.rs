//! MASC: multi-level adaptation for engine-out landing of fixed-wing aircraft.
//!
//! Data flows one way: [`link`] → [`telemetry`] → monitor → planner →
//! guidance → control → [`link`]. The pure cores have no I/O and no clock of
//! their own; [`daemon`] and the binaries are the thin edges.

pub mod daemon;
pub mod geo;
pub mod link;
pub mod params;
pub mod telemetry;
pub mod units;
