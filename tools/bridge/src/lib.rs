//! The ground links: a running topology's topics served live over the Foxglove
//! WebSocket protocol (`foxglove.websocket.v1`, the Foxglove SDK's server), with the
//! log's channels, schemas and CDR bytes, so the layout that opens a log opens a
//! live flight; the 3D view of [`kestrel_scene`]; and the paper's two virtual
//! clients, FlightGear (its native FDM packet over UDP) and Google Earth (KML).
//!
//! Outside the real-time set: normal priority, off the real-time CPUs. It reads the
//! topics on its own thread, whatever its clients do; a client's queue is bounded
//! and drops its oldest messages when the client falls behind, so no client can
//! slow the flight.

pub mod addr;
pub mod clients;
pub mod fgfdm;
pub mod geodetic;
pub mod kml;
pub mod link;
pub mod mavlink;

pub use addr::{parse_addr, parse_peer, AddrError, Peer, DEFAULT_ADDR, DEFAULT_FLIGHTGEAR_ADDR, DEFAULT_MAVLINK_ADDR};
pub use clients::GroundLinks;
pub use link::{run, BridgeOptions, BridgeReport};
