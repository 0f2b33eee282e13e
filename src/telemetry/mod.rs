//! Telemetry: MAVLink messages decoded into one vehicle-state snapshot.

pub mod decode;
pub mod mode;
pub mod state;
pub mod throttle_check;

pub use decode::{TelemetryDecoder, TelemetryEvent, TelemetryStats};
pub use state::VehicleState;
