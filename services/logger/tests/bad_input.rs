//! The service binary refuses bad input with exit code 2 and names the file, before
//! it touches any shared memory. (It also makes `cargo test` build the binary, which
//! the launcher tests start.)

#[test]
fn bad_config_and_arguments_exit_2() {
    kestrel_runtime::service::testing::assert_rejects_bad_input(env!("CARGO_BIN_EXE_kestrel-logger"));
}

#[test]
fn an_orphan_at_birth_ends_at_once() {
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
    kestrel_runtime::service::testing::assert_ends_when_orphaned_at_birth(env!("CARGO_BIN_EXE_kestrel-logger"), &config);
}
