//! A Foxglove WebSocket client that subscribes to every channel and then reads
//! nothing: the worst a ground station can do to the link. `kestrel bench` flies
//! realtime with one connected, beside a flight without.

use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

pub struct StalledClient {
    stop: Arc<AtomicBool>,
    handle: std::thread::JoinHandle<Result<usize, StalledClientError>>,
}

/// Why the stalled client could not subscribe.
#[derive(Debug)]
pub enum StalledClientError {
    /// The link did not accept a connection within 20 s.
    Connect { addr: SocketAddr, source: std::io::Error },
    /// The WebSocket request for the address could not be made.
    Request(tungstenite::Error),
    /// The WebSocket handshake failed.
    Handshake(tungstenite::HandshakeError<tungstenite::ClientHandshake<TcpStream>>),
    /// The connection failed before any channel was advertised.
    NoAdvertisement(tungstenite::Error),
    /// The subscribe message could not be encoded.
    EncodeSubscribe(serde_json::Error),
    /// The subscribe message could not be sent.
    SendSubscribe(tungstenite::Error),
    /// The client's thread panicked.
    Panicked,
}

impl std::fmt::Display for StalledClientError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Connect { addr, source } => write!(f, "the stalled client could not connect to {addr}: {source}"),
            Self::Request(e) => write!(f, "{e}"),
            Self::Handshake(e) => write!(f, "handshake: {e}"),
            Self::NoAdvertisement(e) => write!(f, "before any channel was advertised: {e}"),
            Self::EncodeSubscribe(e) => write!(f, "subscribe: {e}"),
            Self::SendSubscribe(e) => write!(f, "subscribe: {e}"),
            Self::Panicked => f.write_str("the stalled client panicked"),
        }
    }
}

impl std::error::Error for StalledClientError {}

/// Every way the client fails is a failure of the tool: exit 1.
impl From<StalledClientError> for crate::CliError {
    fn from(e: StalledClientError) -> Self {
        crate::CliError::Failed(e.to_string())
    }
}

impl StalledClient {
    /// Connects (retrying until the link listens, up to 20 s) on a thread of its own.
    pub fn start(addr: SocketAddr) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        Self { stop, handle: std::thread::spawn(move || run(addr, &s)) }
    }

    /// Disconnects; how many channels it had subscribed to.
    pub fn finish(self) -> Result<usize, StalledClientError> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().map_err(|_| StalledClientError::Panicked)?
    }
}

fn run(addr: SocketAddr, stop: &AtomicBool) -> Result<usize, StalledClientError> {
    let stream = connect(addr, stop)?;
    let _ = stream.set_read_timeout(Some(Duration::from_millis(500)));
    let mut req = format!("ws://{addr}/").into_client_request().map_err(StalledClientError::Request)?;
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().expect("a header value"));
    let (mut ws, _) = tungstenite::client::client(req, stream).map_err(StalledClientError::Handshake)?;
    let ids = advertised_channels(&mut ws)?;
    subscribe_all(&mut ws, &ids)?;
    // And now read nothing.
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(ids.len())
}

/// Connects, retrying for up to 20 s (unless told to stop), with a small receive
/// buffer: the kernel holds little, so the server's queue fills.
fn connect(addr: SocketAddr, stop: &AtomicBool) -> Result<TcpStream, StalledClientError> {
    let t = Instant::now();
    let stream = loop {
        match TcpStream::connect(addr) {
            Ok(s) => break s,
            Err(_) if t.elapsed() < Duration::from_secs(20) && !stop.load(Ordering::Relaxed) => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(source) => return Err(StalledClientError::Connect { addr, source }),
        }
    };
    let size: libc::c_int = 4096;
    // SAFETY: setsockopt on a socket we own, with a c_int of the size we pass.
    unsafe {
        use std::os::fd::AsRawFd;
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            &size as *const libc::c_int as *const libc::c_void,
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
    Ok(stream)
}

/// The advertised channels' ids (they may come in several messages), read for up
/// to 5 s.
fn advertised_channels(ws: &mut tungstenite::WebSocket<TcpStream>) -> Result<Vec<u64>, StalledClientError> {
    let mut ids = Vec::new();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(5) {
        match ws.read() {
            Ok(Message::Text(text)) => {
                // foxglove.websocket.v1's advertise message (other ops are skipped).
                #[derive(serde::Deserialize)]
                struct Advertised {
                    id: u64,
                }
                #[derive(serde::Deserialize)]
                struct ServerMessage {
                    op: String,
                    #[serde(default)]
                    channels: Vec<Advertised>,
                }
                if let Ok(m) = serde_json::from_str::<ServerMessage>(text.as_str()) {
                    if m.op == "advertise" {
                        ids.extend(m.channels.iter().map(|c| c.id));
                    }
                }
            }
            Ok(_) => {}
            Err(_) if !ids.is_empty() => break,
            // A read timeout: the advertisements may still come.
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => return Err(StalledClientError::NoAdvertisement(e)),
        }
    }
    Ok(ids)
}

/// Subscribes to every channel in `ids` (foxglove.websocket.v1's subscribe message).
fn subscribe_all(ws: &mut tungstenite::WebSocket<TcpStream>, ids: &[u64]) -> Result<(), StalledClientError> {
    #[derive(serde::Serialize)]
    struct Subscription {
        id: usize,
        #[serde(rename = "channelId")]
        channel_id: u64,
    }
    #[derive(serde::Serialize)]
    struct Subscribe {
        op: &'static str,
        subscriptions: Vec<Subscription>,
    }
    let msg = Subscribe {
        op: "subscribe",
        subscriptions: ids.iter().enumerate().map(|(i, id)| Subscription { id: i + 1, channel_id: *id }).collect(),
    };
    let text = serde_json::to_string(&msg).map_err(StalledClientError::EncodeSubscribe)?;
    ws.send(Message::Text(text.into())).map_err(StalledClientError::SendSubscribe)
}
