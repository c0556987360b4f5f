//! The MCAP flight recorder: one channel per topic, `ros2msg` schemas named
//! `kestrel_msgs/msg/<Type>`, `cdr` messages (the `#[repr(C)]` bytes behind a CDR
//! header, no per-field serialisation), log_time = receive time, publish_time = the
//! sample's pub_mono_ns, sequence = seq; zstd chunks, one at least every second.
//! And the reader the tools use, which also reads a file whose writer was killed.

use kestrel_common::samples::{from_cdr, to_cdr, LogSample};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

pub struct McapRecorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<&'static str, u16>,
    schemas: HashMap<&'static str, u16>,
    buf: Vec<u8>,
    messages: u64,
}

#[derive(Debug)]
pub struct LogError(pub String);

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl McapRecorder {
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let file = File::create(path).map_err(|e| LogError(format!("{}: {e}", path.display())))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("kestrel ", env!("CARGO_PKG_VERSION")))
            // Chunks are closed by `flush` every second and at 1 MiB, whichever first.
            .chunk_size(Some(1 << 20))
            .create(BufWriter::new(file))
            .map_err(|e| LogError(format!("{}: {e}", path.display())))?;
        Ok(Self { writer, channels: HashMap::new(), schemas: HashMap::new(), buf: Vec::with_capacity(512), messages: 0 })
    }

    /// Declare `topic` with `T`'s schema (idempotent).
    pub fn channel<T: LogSample>(&mut self, topic: &'static str) -> Result<u16, LogError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema = match self.schemas.get(T::SCHEMA_NAME) {
            Some(&s) => s,
            None => {
                let s = self
                    .writer
                    .add_schema(T::SCHEMA_NAME, "ros2msg", T::schema().as_bytes())
                    .map_err(|e| LogError(format!("schema {}: {e}", T::SCHEMA_NAME)))?;
                self.schemas.insert(T::SCHEMA_NAME, s);
                s
            }
        };
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .map_err(|e| LogError(format!("channel {topic}: {e}")))?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    pub fn record<T: LogSample>(&mut self, channel: u16, s: &T, receive_ns: u64) -> Result<(), LogError> {
        to_cdr(s, &mut self.buf);
        let h = s.header();
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    // MCAP's sequence is 32 bits; a 500 Hz run wraps it after 99 days.
                    sequence: h.seq as u32,
                    log_time: receive_ns,
                    publish_time: h.pub_mono_ns,
                },
                &self.buf,
            )
            .map_err(|e| LogError(format!("write: {e}")))?;
        self.messages += 1;
        Ok(())
    }

    pub fn metadata(&mut self, name: &str, kv: BTreeMap<String, String>) -> Result<(), LogError> {
        self.writer
            .write_metadata(&mcap::records::Metadata { name: name.into(), metadata: kv })
            .map_err(|e| LogError(format!("metadata: {e}")))
    }

    /// Close the current chunk and hand it to the OS: what is written survives a
    /// SIGKILL of the logger.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.writer.flush().map_err(|e| LogError(format!("flush: {e}")))
    }

    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Write the summary and footer.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.writer.finish().map_err(|e| LogError(format!("finish: {e}")))?;
        Ok(())
    }
}

/// One message of a log, still encoded.
pub struct LoggedMessage<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub data: &'a [u8],
}

/// Every message of a log, in file order; a file whose writer was killed (no
/// summary, no footer, a torn last chunk) is read up to its last whole chunk.
/// Returns the number of messages read and whether the file ended cleanly.
pub fn read_log(bytes: &[u8], mut f: impl FnMut(&LoggedMessage)) -> Result<(u64, bool), LogError> {
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let stream = mcap::MessageStream::new_with_options(bytes, opts).map_err(|e| LogError(format!("not an MCAP file: {e}")))?;
    let mut n = 0;
    for m in stream {
        match m {
            Ok(m) => {
                let schema_name = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
                f(&LoggedMessage {
                    topic: &m.channel.topic,
                    schema_name,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    sequence: m.sequence,
                    data: &m.data,
                });
                n += 1;
            }
            // A torn tail: everything before it was read.
            Err(_) => return Ok((n, false)),
        }
    }
    Ok((n, bytes.ends_with(mcap::MAGIC)))
}

/// Decode a logged message as `T`, checking its schema name.
pub fn decode<T: LogSample>(m: &LoggedMessage) -> Option<T> {
    if m.schema_name != T::SCHEMA_NAME {
        return None;
    }
    from_cdr::<T>(m.data)
}

/// The metadata records of a log, by name (a torn tail is ignored).
pub fn read_metadata(bytes: &[u8]) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let reader = mcap::read::LinearReader::new_with_options(bytes, opts).map_err(|e| LogError(format!("not an MCAP file: {e}")))?;
    let mut out = BTreeMap::new();
    for r in reader {
        match r {
            Ok(mcap::records::Record::Metadata(m)) => {
                out.insert(m.name, m.metadata);
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    Ok(out)
}
