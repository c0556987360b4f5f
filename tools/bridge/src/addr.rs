//! Where the links listen or send. None of their protocols has authentication or
//! encryption: loopback unless the user asks for more, explicitly.

use std::net::{SocketAddr, ToSocketAddrs};

/// Foxglove's default port, on loopback.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Where `fgfs --native-fdm=socket,in,60,,5500,udp` listens.
pub const DEFAULT_FLIGHTGEAR_ADDR: &str = "127.0.0.1:5500";
/// Where QGroundControl listens for a vehicle.
pub const DEFAULT_MAVLINK_ADDR: &str = "udpout:127.0.0.1:14550";

/// Which link an address is for (what its consent message says).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peer {
    /// The Foxglove WebSocket server: the address it binds.
    Foxglove,
    /// FlightGear's native FDM: the address the packets go to.
    FlightGear,
    /// A MAVLink ground station (`udpout:HOST:PORT`): where the telemetry goes and
    /// the only address whose commands are read.
    Mavlink,
}

/// Why an address to listen on was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AddrError {
    Malformed { given: String, why: String },
    Unresolved { given: String },
    /// Not loopback, and `--allow-remote` was not given.
    Remote { given: String, addr: SocketAddr, peer: Peer },
}

impl core::fmt::Display for AddrError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            AddrError::Malformed { given, why } => write!(f, "`{given}` is no ADDR:PORT ({why}); e.g. {DEFAULT_ADDR}"),
            AddrError::Unresolved { given } => write!(f, "`{given}` resolves to no address"),
            AddrError::Remote { given, addr, peer: Peer::Foxglove } => write!(
                f,
                "`{given}` is not a loopback address: the Foxglove WebSocket protocol has no authentication, so anyone who can reach {addr} could watch the flight. Add --allow-remote to bind it anyway"
            ),
            AddrError::Remote { given, addr, peer: Peer::Mavlink } => write!(
                f,
                "`{given}` is not a loopback address: MAVLink over UDP has no authentication and no encryption, so the flight's state would cross the network to {addr} and whoever sends from there could arm the motors. Add --allow-remote to use it anyway"
            ),
            AddrError::Remote { given, addr, peer: Peer::FlightGear } => write!(
                f,
                "`{given}` is not a loopback address: FlightGear's native FDM is plain UDP, so the flight's state would cross the network to {addr} unencrypted. Add --allow-remote to send it there anyway"
            ),
        }
    }
}

impl std::error::Error for AddrError {}

/// `ADDR:PORT` (or `[v6]:PORT`) to one socket address. A non-loopback address is
/// refused unless `allow_remote`: anyone who reaches it sees the flight.
pub fn parse_addr(s: &str, allow_remote: bool) -> Result<SocketAddr, AddrError> {
    parse_peer(s, allow_remote, Peer::Foxglove)
}

/// [`parse_addr`] for a given link.
pub fn parse_peer(s: &str, allow_remote: bool, peer: Peer) -> Result<SocketAddr, AddrError> {
    // MAVLink's connection-string form, as MAVProxy and pymavlink write it.
    let s = if peer == Peer::Mavlink { s.strip_prefix("udpout:").unwrap_or(s) } else { s };
    let mut addrs = s.to_socket_addrs().map_err(|e| AddrError::Malformed { given: s.to_string(), why: e.to_string() })?;
    let a = addrs.next().ok_or_else(|| AddrError::Unresolved { given: s.to_string() })?;
    if !a.ip().is_loopback() && !allow_remote {
        return Err(AddrError::Remote { given: s.to_string(), addr: a, peer });
    }
    Ok(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_is_the_default_and_anything_else_must_be_asked_for() {
        assert_eq!(parse_addr(DEFAULT_ADDR, false).unwrap().port(), 8765);
        assert!(parse_addr("[::1]:9000", false).unwrap().ip().is_loopback());
        let e = parse_addr("0.0.0.0:8765", false).unwrap_err().to_string();
        assert!(e.contains("--allow-remote") && e.contains("no authentication"), "{e}");
        assert!(parse_addr("0.0.0.0:8765", true).is_ok());
        let e = parse_peer("192.0.2.7:5500", false, Peer::FlightGear).unwrap_err().to_string();
        assert!(e.contains("--allow-remote") && e.contains("plain UDP"), "{e}");
        assert!(parse_peer(DEFAULT_FLIGHTGEAR_ADDR, false, Peer::FlightGear).is_ok());
        assert_eq!(parse_peer(DEFAULT_MAVLINK_ADDR, false, Peer::Mavlink).unwrap().port(), 14550);
        let e = parse_peer("udpout:192.0.2.7:14550", false, Peer::Mavlink).unwrap_err().to_string();
        assert!(e.contains("--allow-remote") && e.contains("arm the motors"), "{e}");
    }

    #[test]
    fn a_malformed_address_or_port_is_named() {
        for bad in ["localhost", "127.0.0.1:99999", "1.2.3:x", ""] {
            let e = parse_addr(bad, false).unwrap_err().to_string();
            assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
        }
    }
}
