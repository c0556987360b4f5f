//! The service binary refuses bad input with exit code 2 and names the file, before
//! it touches any shared memory. (It also makes `cargo test` build the binary, which
//! the launcher tests start.)

use std::process::Command;

#[test]
fn missing_config_exits_2_naming_the_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel-logger"))
        .args(["--config", "/nonexistent/k.toml", "--instance", "badinput"])
        .output()
        .expect("the service binary runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/k.toml"), "{err}");
}

#[test]
fn unknown_argument_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel-logger")).arg("--bogus").output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
}
