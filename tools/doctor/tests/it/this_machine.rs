//! The real probe on the machine running the tests: only the report's shape is
//! asserted (what a machine has is not the test's business); the table is printed.

use kestrel_doctor::{doctor, exit_code, render_table, DoctorInputs, Status, CHECK_IDS};
use std::path::Path;

#[test]
fn the_real_probe_reports_every_check() {
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online").unwrap_or_default();
    // The runtime's "auto" rule on a machine with ≥ 2 CPUs leaves CPU 0 to the OS.
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rt_cpus = vec![if n >= 2 { 1 } else { 0 }];
    let serial_device = ["/dev/ttyUSB0", "/dev/ttyS0"].iter().map(Path::new).find(|p| p.exists()).map(Into::into);
    let inputs = DoctorInputs { rt_cpus, serial_device, ..Default::default() };
    let results = doctor(&inputs);
    println!("online CPUs: {}; inputs: {inputs:?}\n{}", online.trim(), render_table(&results));
    assert_eq!(results.iter().map(|r| r.id).collect::<Vec<_>>(), CHECK_IDS);
    for r in &results {
        assert!(!r.found.trim().is_empty(), "{r:?}");
        assert_eq!(r.fix.is_some(), r.status != Status::Pass, "{r:?}");
    }
    let code = exit_code(&results);
    assert_eq!(code == 0, results.iter().all(|r| r.status == Status::Pass));
}
