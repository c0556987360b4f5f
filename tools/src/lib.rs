//! The `kestrel` tools as a library: the simulator, the metrics and the run summary,
//! shared by the CLI, the integration tests and the benchmarks.

pub mod sim;
pub mod summary;
pub mod bench;
pub mod introspect;
pub mod jitter;
pub mod launcher;
pub mod report;
pub mod plot;
pub mod hils;
pub mod mti_emulator;

/// A tool's failure, with the exit code it means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CliError {
    /// Bad input (an unknown topic, a bad argument): exit 2.
    Input(String),
    /// The tool could not do its job (nothing running, an IPC failure): exit 1.
    Failed(String),
}

impl CliError {
    pub fn exit_code(&self) -> std::process::ExitCode {
        std::process::ExitCode::from(match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
        })
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Input(m) | CliError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for CliError {}

impl From<kestrel_runtime::ipc::IpcError> for CliError {
    fn from(e: kestrel_runtime::ipc::IpcError) -> Self {
        match e {
            kestrel_runtime::ipc::IpcError::InvalidInstance(_) => CliError::Input(e.to_string()),
            _ => CliError::Failed(e.to_string()),
        }
    }
}
