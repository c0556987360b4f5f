//! The service binary refuses bad input with exit code 2 and names the file, before
//! it touches any shared memory. (It also makes `cargo test` build the binary, which
//! the launcher tests start.)

#[test]
fn bad_config_and_arguments_exit_2() {
    kestrel_runtime::service::testing::assert_rejects_bad_input(env!("CARGO_BIN_EXE_kestrel-position"));
}
