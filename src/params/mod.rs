//! Parameter, aircraft-profile, scenario and sites files: loading and
//! validation. A bad file is refused at start with the key, the value, the
//! unit and the allowed range.

pub mod aircraft;
pub mod check;
pub mod daemon;
pub mod doc;
pub mod scenario;

use std::path::Path;

use serde::de::DeserializeOwned;

pub use aircraft::AircraftProfile;
pub use check::ParamError;
pub use daemon::DaemonParams;
pub use scenario::{Scenario, Site, SitePosition, SiteSet};

/// Reads one TOML file through the `config` crate (so every file type gets
/// the same error wording) and deserialises it.
pub(crate) fn load_toml<T: DeserializeOwned>(file: &Path) -> Result<T, ParamError> {
    if let Err(source) = std::fs::metadata(file) {
        return Err(ParamError::Read {
            file: file.to_path_buf(),
            source,
        });
    }
    config::Config::builder()
        .add_source(config::File::from(file).format(config::FileFormat::Toml))
        .build()
        .and_then(config::Config::try_deserialize)
        .map_err(|e| check::from_config(file, e))
}
