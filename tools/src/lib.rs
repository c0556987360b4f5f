//! The `kestrel` tools as a library: the simulator, the metrics and the run summary,
//! shared by the CLI, the integration tests and the benchmarks.

pub mod arm;
pub mod budget;
pub mod sim;
pub mod summary;
pub mod bench;
pub mod introspect;
pub mod jitter;
pub mod launcher;
pub mod report;
pub mod plot;
pub mod replay;
pub mod junit;
pub mod ground;
pub mod hils;
pub mod mti_emulator;
pub mod sweep;
pub mod tune;
pub mod compare;
pub mod soak;
pub mod stalled_client;

/// A tool's failure, with the exit code it means: the one place a `kestrel`
/// subcommand's outcome becomes its exit code (docs/design.md §4.2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CliError {
    /// Bad input (an unknown topic, a bad argument, a config error): exit 2.
    Input(String),
    /// The tool could not do its job (nothing running, an IPC failure, a run that
    /// failed): exit 1.
    Failed(String),
    /// The command ran and its own report says why it did not pass (a bound broken,
    /// arming refused, a failed check): exit with this code, nothing more to say.
    Verdict(u8),
}

impl CliError {
    pub fn exit_code(&self) -> std::process::ExitCode {
        std::process::ExitCode::from(match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Verdict(code) => *code,
        })
    }

    /// What to print on stderr after `error: `, if anything.
    pub fn message(&self) -> Option<&str> {
        match self {
            CliError::Input(m) | CliError::Failed(m) => Some(m),
            CliError::Verdict(_) => None,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Input(m) | CliError::Failed(m) => f.write_str(m),
            CliError::Verdict(code) => write!(f, "exit {code}"),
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

/// What `kestrel doctor` checks for a scenario: the CPUs its real-time services are
/// pinned to ("auto" resolved by the runtime's own rule) and their highest priority.
pub fn doctor_inputs(cfg: &kestrel_common::Config, serial: Option<std::path::PathBuf>) -> kestrel_doctor::DoctorInputs {
    use kestrel_common::samples::ServiceKind;
    let mut rt_cpus: Vec<usize> = Vec::new();
    let mut max_rt_priority = 0;
    for k in ServiceKind::ALL {
        if let Some(p) = cfg.sched.of(k).priority {
            max_rt_priority = max_rt_priority.max(p);
            if let Some(c) = kestrel_runtime::service::cpu_of(k, cfg) {
                if !rt_cpus.contains(&c) {
                    rt_cpus.push(c);
                }
            }
        }
    }
    rt_cpus.sort_unstable();
    if max_rt_priority == 0 {
        max_rt_priority = kestrel_doctor::DEFAULT_MAX_RT_PRIORITY;
    }
    kestrel_doctor::DoctorInputs { rt_cpus, serial_device: serial, max_rt_priority }
}
