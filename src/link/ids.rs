//! MAVLink addressing as types, so a system id can never be passed where a
//! component id belongs.

use std::fmt;

use serde::Serialize;

/// A MAVLink system id (1–255; 0 is broadcast).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct SystemId(pub u8);

/// A MAVLink component id (1–255; 0 is broadcast).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct ComponentId(pub u8);

/// One component on the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct ComponentAddr {
    pub system: SystemId,
    pub component: ComponentId,
}

impl fmt::Display for ComponentAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.system.0, self.component.0)
    }
}

/// Addresses the unit tests use: a companion (245/191) and its autopilot (1/1).
#[cfg(test)]
pub(crate) mod test_addrs {
    use super::{ComponentAddr, ComponentId, SystemId};

    pub const ME: ComponentAddr = ComponentAddr {
        system: SystemId(245),
        component: ComponentId(191),
    };
    pub const AP: ComponentAddr = ComponentAddr {
        system: SystemId(1),
        component: ComponentId(1),
    };
}
