//! Connection strings as the MAVLink ecosystem writes them (MAVProxy,
//! pymavlink, mavlink-router): `udpin:HOST:PORT`, `udpout:HOST:PORT`,
//! `tcpin:HOST:PORT`, `tcpout:HOST:PORT`, `serial:/dev/ttyX:BAUD`.
//!
//! [`ConnectionString`]'s `Display` prints exactly what `FromStr` accepts, so a
//! string read from a parameter file can be logged and pasted back.

use std::fmt;
use std::str::FromStr;

/// Where and how the daemon meets the autopilot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConnectionString {
    /// Listen for UDP datagrams on HOST:PORT; reply to whoever sent last.
    UdpIn { host: String, port: u16 },
    /// Send UDP datagrams to HOST:PORT from an ephemeral local port.
    UdpOut { host: String, port: u16 },
    /// Accept one TCP client at a time on HOST:PORT.
    TcpIn { host: String, port: u16 },
    /// Connect to a TCP server at HOST:PORT, reconnecting with backoff.
    TcpOut { host: String, port: u16 },
    /// A serial device at a baud rate, reopened with backoff if it vanishes.
    Serial { path: String, baud: u32 },
}

/// Why a connection string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad connection string `{input}`: {reason} (expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT or serial:/dev/DEVICE:BAUD)")]
pub struct ConnectionStringError {
    pub input: String,
    pub reason: String,
}

impl FromStr for ConnectionString {
    type Err = ConnectionStringError;

    fn from_str(input: &str) -> Result<Self, Self::Err> {
        let fail = |reason: &str| ConnectionStringError {
            input: input.to_string(),
            reason: reason.to_string(),
        };
        let (scheme, rest) = input.split_once(':').ok_or_else(|| fail("no scheme"))?;
        // The port or baud is after the *last* colon, so IPv6 hosts in
        // brackets and device paths with colons still parse.
        let (target, number) = rest
            .rsplit_once(':')
            .ok_or_else(|| fail("missing `:PORT` or `:BAUD`"))?;
        if target.is_empty() {
            return Err(fail(if scheme == "serial" {
                "empty device path"
            } else {
                "empty host"
            }));
        }
        if target.chars().any(char::is_whitespace) {
            return Err(fail("whitespace in the address"));
        }
        let port = || -> Result<u16, ConnectionStringError> {
            match number.parse::<u16>() {
                Ok(0) => Err(fail("port 0 is not a port to connect to")),
                Ok(p) => Ok(p),
                Err(_) => Err(fail(&format!("`{number}` is not a port (1–65535)"))),
            }
        };
        let host = target.to_string();
        match scheme {
            "udpin" => Ok(Self::UdpIn {
                host,
                port: port()?,
            }),
            "udpout" | "udp" => Ok(Self::UdpOut {
                host,
                port: port()?,
            }),
            "tcpin" => Ok(Self::TcpIn {
                host,
                port: port()?,
            }),
            "tcpout" | "tcp" => Ok(Self::TcpOut {
                host,
                port: port()?,
            }),
            "serial" => {
                let baud = number
                    .parse::<u32>()
                    .ok()
                    .filter(|b| (50..=12_000_000).contains(b))
                    .ok_or_else(|| fail(&format!("`{number}` is not a baud rate (50–12000000)")))?;
                Ok(Self::Serial { path: host, baud })
            }
            other => Err(fail(&format!("unknown scheme `{other}`"))),
        }
    }
}

impl fmt::Display for ConnectionString {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UdpIn { host, port } => write!(f, "udpin:{host}:{port}"),
            Self::UdpOut { host, port } => write!(f, "udpout:{host}:{port}"),
            Self::TcpIn { host, port } => write!(f, "tcpin:{host}:{port}"),
            Self::TcpOut { host, port } => write!(f, "tcpout:{host}:{port}"),
            Self::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

impl ConnectionString {
    /// `HOST:PORT` for socket connections, in the form tokio resolves
    /// (brackets kept for IPv6).
    pub fn socket_address(&self) -> Option<String> {
        match self {
            Self::UdpIn { host, port }
            | Self::UdpOut { host, port }
            | Self::TcpIn { host, port }
            | Self::TcpOut { host, port } => Some(format!("{host}:{port}")),
            Self::Serial { .. } => None,
        }
    }

    /// Links that can drop and be re-established (a UDP socket cannot "drop").
    pub fn reconnects(&self) -> bool {
        matches!(
            self,
            Self::TcpIn { .. } | Self::TcpOut { .. } | Self::Serial { .. }
        )
    }
}

impl<'de> serde::Deserialize<'de> for ConnectionString {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl serde::Serialize for ConnectionString {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_round_trips_through_parse_and_display() {
        for s in [
            "udpin:0.0.0.0:14550",
            "udpin:127.0.0.1:14540",
            "udpout:127.0.0.1:14550",
            "tcpin:0.0.0.0:5760",
            "tcpout:127.0.0.1:5762",
            "tcpout:localhost:5760",
            "udpout:[::1]:14550",
            "serial:/dev/ttyAMA0:921600",
            "serial:/dev/serial/by-id/usb-ArduPilot_Pixhawk1_1E0032-if00:57600",
        ] {
            let parsed: ConnectionString = s.parse().unwrap_or_else(|e| panic!("{s}: {e}"));
            assert_eq!(parsed.to_string(), s);
            assert_eq!(
                parsed.to_string().parse::<ConnectionString>().unwrap(),
                parsed
            );
        }
    }

    #[test]
    fn aliases_normalise_to_the_explicit_scheme() {
        assert_eq!(
            "tcp:127.0.0.1:5760"
                .parse::<ConnectionString>()
                .unwrap()
                .to_string(),
            "tcpout:127.0.0.1:5760"
        );
        assert_eq!(
            "udp:10.0.0.2:14550"
                .parse::<ConnectionString>()
                .unwrap()
                .to_string(),
            "udpout:10.0.0.2:14550"
        );
    }

    #[test]
    fn bad_strings_are_refused_with_the_reason() {
        for (s, why) in [
            ("", "no scheme"),
            ("udpin", "no scheme"),
            ("udpin:14550", "missing `:PORT`"),
            ("udpin::14550", "empty host"),
            ("udpin:0.0.0.0:0", "port 0"),
            ("udpin:0.0.0.0:70000", "not a port"),
            ("udpin:0.0.0.0:abc", "not a port"),
            ("ftp:host:21", "unknown scheme `ftp`"),
            ("serial:/dev/ttyS0:fast", "not a baud rate"),
            ("serial::57600", "empty device path"),
            ("tcpout:bad host:5760", "whitespace"),
        ] {
            let err = s.parse::<ConnectionString>().expect_err(s);
            assert!(err.to_string().contains(why), "{s}: {err}");
            assert!(err.to_string().contains(&format!("`{s}`")), "{s}: {err}");
        }
    }
}
