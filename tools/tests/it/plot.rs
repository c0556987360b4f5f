//! `kestrel_tools::plot`: the paper's figures drawn from a real log of the five-process
//! topology, checked as decodable, correctly sized, non-blank PNG files.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// (width, height, RGB pixels) of a PNG file.
fn decode_rgb(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let mut dec = png::Decoder::new(std::fs::File::open(path).unwrap());
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let px = match info.color_type {
        png::ColorType::Rgb => buf[..info.buffer_size()].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        png::ColorType::Rgba => buf[..info.buffer_size()].chunks_exact(4).map(|c| [c[0], c[1], c[2]]).collect(),
        png::ColorType::Grayscale => buf[..info.buffer_size()].iter().map(|&g| [g, g, g]).collect(),
        other => panic!("{}: unexpected colour type {other:?}", path.display()),
    };
    (info.width, info.height, px)
}

#[test]
fn draws_every_figure_from_a_topology_log() {
    let _flights = crate::support::shared();
    let root = crate::support::root();
    let scratch = crate::support::Scratch::new("plot");
    let dir = scratch.0.clone();
    let log = dir.join("p.mcap");

    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(root.join("config/case1.toml"))
        .args(["--duration", "35", "--instance", &format!("plot{}", std::process::id()), "--log"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "kestrel up failed ({:?}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    // out_dir does not exist yet: plot creates it.
    let figs = dir.join("figs/nested");
    let written = kestrel_tools::plot::plot(&log, &figs).unwrap();
    let want: Vec<PathBuf> = kestrel_tools::plot::FIGURES.iter().map(|f| figs.join(f)).collect();
    assert_eq!(written, want);

    for path in &want {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(bytes[..8], PNG_SIGNATURE, "{}: not a PNG", path.display());
        let (w, h, px) = decode_rgb(path);
        assert_eq!((w, h), (kestrel_tools::plot::WIDTH, kestrel_tools::plot::HEIGHT), "{}", path.display());
        assert_eq!(px.len(), (w * h) as usize);
        // White background, with real content drawn on it.
        assert_eq!(px[0], [255, 255, 255], "{}: background", path.display());
        let inked = px.iter().filter(|p| **p != [255, 255, 255]).count();
        assert!(inked * 100 > px.len(), "{}: only {inked} of {} pixels drawn", path.display(), px.len());
        let colours: HashSet<[u8; 3]> = px.iter().copied().collect();
        assert!(colours.len() >= 3, "{}: {} colours", path.display(), colours.len());
        // The actual trajectory's blue is there in every figure.
        assert!(px.iter().any(|p| p == &[31, 119, 180]), "{}: no data line", path.display());
    }

    // A missing log is an error naming the file.
    let missing = dir.join("nope.mcap");
    let err = kestrel_tools::plot::plot(&missing, &figs).unwrap_err().to_string();
    assert!(err.contains("nope.mcap"), "{err}");
}
