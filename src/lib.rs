//! MASC: multi-level adaptation for engine-out landing of fixed-wing aircraft.
//!
//! Data flows one way: [`link`] → [`telemetry`] → monitor → [`planner`] →
//! [`guidance`] → [`control`] → [`link`]. The pure cores ([`model`],
//! [`guidance`], [`control`], [`planner`]) have no I/O and no clock of their
//! own; [`daemon`], [`sim`] and the binaries are the thin edges.

pub mod airports;
pub mod audit;
pub mod control;
pub mod daemon;
pub mod demo;
pub mod executive;
pub mod fuzzing;
pub mod geo;
pub mod guidance;
pub mod link;
pub mod model;
pub mod monitor;
pub mod params;
pub mod planner;
pub mod plot;
pub mod rally;
pub mod recorder;
pub mod replay;
pub mod report;
pub mod sim;
pub mod telemetry;
pub mod units;
