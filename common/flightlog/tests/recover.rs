//! `recover`: a log cut short (a killed logger, a full disk) becomes a complete,
//! indexed file that a seeking reader opens, with every message up to the cut.

use kestrel_common::samples::{ActuatorCommand, Header};
use kestrel_flightlog::{read_log, recover, McapRecorder};
use std::collections::BTreeMap;
use std::path::PathBuf;

struct Scratch(PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch() -> Scratch {
    use std::os::unix::ffi::OsStringExt;
    let mut t = std::env::temp_dir().join("kestrel-recover-XXXXXX").into_os_string().into_vec();
    t.push(0);
    // SAFETY: a NUL-terminated, writable template that mkdtemp fills in place.
    assert!(!unsafe { libc::mkdtemp(t.as_mut_ptr() as *mut libc::c_char) }.is_null());
    t.pop();
    Scratch(PathBuf::from(std::ffi::OsString::from_vec(t)))
}

#[test]
fn a_cut_log_is_rewritten_whole_and_indexed() {
    let dir = scratch();
    let full = dir.0.join("full.mcap");
    let mut rec = McapRecorder::create(&full).unwrap();
    let ch = rec.channel::<ActuatorCommand>("ctrl/actuator").unwrap();
    rec.metadata("kestrel.run", BTreeMap::from([("scenario".to_string(), "t".to_string())])).unwrap();
    for k in 0..20_000u64 {
        let a = ActuatorCommand { header: Header::at_tick(k, 2_000_000), thrust_n: k as f64, ..Default::default() };
        rec.record(ch, &a, k * 2_000_000).unwrap();
        if k % 500 == 499 {
            rec.flush().unwrap();
        }
    }
    rec.finish().unwrap();

    // Cut it in the middle of a chunk, as a SIGKILL or a full disk would.
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.0.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let (readable, clean) = read_log(&std::fs::read(&cut).unwrap(), |_| {}).unwrap();
    assert!(!clean && readable > 0 && readable < 20_000, "{readable}");
    // A seeking reader refuses it: there is no summary to seek to.
    assert!(mcap::Summary::read(&std::fs::read(&cut).unwrap()).map(|s| s.is_none()).unwrap_or(true));

    let out = dir.0.join("cut.recovered.mcap");
    let r = recover(&cut, &out).unwrap();
    assert_eq!(r.messages, readable);
    assert_eq!(r.metadata, 1);
    assert!(!r.input_complete);
    let fixed = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&fixed).unwrap().expect("a summary");
    assert_eq!(summary.stats.as_ref().map(|s| s.message_count), Some(readable));
    assert!(!summary.chunk_indexes.is_empty(), "indexed");
    let mut seqs = Vec::new();
    let (n, clean) = read_log(&fixed, |m| seqs.push(m.sequence)).unwrap();
    assert!(clean);
    assert_eq!(n, readable);
    assert_eq!(seqs, (0..readable as u32).collect::<Vec<_>>(), "every message, in order");
    // Nothing but the two logs and the recovered one in the directory.
    assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 3);
}

#[test]
fn a_failed_recover_leaves_no_file() {
    let dir = scratch();
    let junk = dir.0.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    let out = dir.0.join("out.mcap");
    assert!(recover(&junk, &out).is_err());
    assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 1, "no partial output");
}
