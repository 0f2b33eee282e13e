//! Telemetry: MAVLink messages decoded into one vehicle-state snapshot.

pub mod decode;
pub mod mode;
pub mod state;

pub use decode::{TelemetryDecoder, TelemetryEvent, TelemetryStats};
pub use state::VehicleState;
