//! The MAVLink link: connection strings, framing, transports with reconnect,
//! autopilot discovery and heartbeat tracking, message-interval requests.

pub mod commands;
pub mod conn;
pub mod frame;
pub mod ids;
pub mod intervals;
pub mod mission;
pub mod peer;
pub mod signing;
pub mod tlog;
pub mod transport;

pub use conn::{ConnectionString, ConnectionStringError};
pub use frame::{Frame, FrameDecoder, FrameEncoder, FrameStats, MavMessage};
pub use ids::{ComponentAddr, ComponentId, SystemId};
pub use peer::{Autopilot, Flavour, PeerEvent, PeerTracker};
