//! Where the link listens. The protocol has no authentication: loopback unless the
//! user asks for more, explicitly.

use std::net::{SocketAddr, ToSocketAddrs};

/// Foxglove's default port, on loopback.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// `ADDR:PORT` (or `[v6]:PORT`) to one socket address. A non-loopback address is
/// refused unless `allow_remote`: anyone who reaches it sees the flight.
pub fn parse_addr(s: &str, allow_remote: bool) -> Result<SocketAddr, String> {
    let mut addrs = s
        .to_socket_addrs()
        .map_err(|e| format!("`{s}` is no ADDR:PORT ({e}); e.g. {DEFAULT_ADDR}"))?;
    let a = addrs.next().ok_or_else(|| format!("`{s}` resolves to no address"))?;
    if !a.ip().is_loopback() && !allow_remote {
        return Err(format!(
            "`{s}` is not a loopback address: the Foxglove WebSocket protocol has no authentication, so anyone who can reach {a} could watch the flight. Add --allow-remote to bind it anyway"
        ));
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
        let e = parse_addr("0.0.0.0:8765", false).unwrap_err();
        assert!(e.contains("--allow-remote") && e.contains("no authentication"), "{e}");
        assert!(parse_addr("0.0.0.0:8765", true).is_ok());
    }

    #[test]
    fn a_malformed_address_or_port_is_named() {
        for bad in ["localhost", "127.0.0.1:99999", "1.2.3:x", ""] {
            let e = parse_addr(bad, false).unwrap_err();
            assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
        }
    }
}
