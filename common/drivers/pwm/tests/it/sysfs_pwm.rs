//! SysfsPwm and MotorDriver against a fake /sys/class/pwm in a private temp dir.
//! There is no kernel behind the fake files, so a test creates the `pwmM`
//! directories an export would have made, and a fake attribute shows the last
//! value written as its first line (see `attr`).

use kestrel_pwm::{
    ActuatorOutput, ArmState, ChannelMap, MotorCurve, MotorDriver, OutputError, Preflight, SysfsPwm, SysfsPwmConfig,
};
use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `<temp>/kestrel-pwm-<random>`, created with mode 0700 by a create that fails if
/// the name exists (mkdtemp's guarantee, from std alone), removed by exact path.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        for _ in 0..100 {
            // RandomState's keys come from the OS once per thread and change on every
            // new(), so each try hashes to another name.
            let mut h = RandomState::new().build_hasher();
            h.write_u32(std::process::id());
            let name = format!("kestrel-pwm-{:016x}", h.finish());
            let p = std::env::temp_dir().join(name);
            match std::fs::DirBuilder::new().mode(0o700).create(&p) {
                Ok(()) => return TempDir(p),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => panic!("create {}: {e}", p.display()),
            }
        }
        panic!("no free temp dir name in 100 tries");
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const PREFLIGHT_OK: Preflight = Preflight { imu_fresh: true, attitude_within_limits: true, all_services_running: true };

/// A fake pwmchip0 with an `export` file, and `pwmM` directories (as after export)
/// for the given channels, their attributes at the kernel's fresh-export values.
fn fake_chip(root: &Path, exported: &[u32]) {
    let chip = root.join("pwmchip0");
    std::fs::create_dir_all(&chip).unwrap();
    std::fs::write(chip.join("export"), "").unwrap();
    std::fs::write(chip.join("npwm"), "4\n").unwrap();
    for m in exported {
        let d = chip.join(format!("pwm{m}"));
        std::fs::create_dir_all(&d).unwrap();
        for (f, v) in [("period", "0\n"), ("duty_cycle", "0\n"), ("enable", "0\n"), ("polarity", "normal\n")] {
            std::fs::write(d.join(f), v).unwrap();
        }
    }
}

/// What the kernel would have read from the last write: the first line.
fn attr(root: &Path, rel: &str) -> String {
    let text = std::fs::read_to_string(root.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    text.lines().next().unwrap_or("").to_string()
}

fn config(root: &Path) -> SysfsPwmConfig {
    SysfsPwmConfig {
        root: root.to_path_buf(),
        export_timeout: Duration::from_millis(20),
        ..SysfsPwmConfig::new(ChannelMap::on_chip(0, [0, 1, 2, 3]), 1000)
    }
}

#[test]
fn open_sets_period_min_duty_and_enable_then_ticks_write_the_hover_duty() {
    let tmp = TempDir::new();
    fake_chip(&tmp.0, &[0, 1, 2, 3]);
    let pwm = SysfsPwm::open(&config(&tmp.0)).unwrap();
    for m in 0..4 {
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/period")), "2500000");
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/duty_cycle")), "1000000");
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/enable")), "1");
    }
    // Nothing exported that was already there.
    assert_eq!(std::fs::read_to_string(tmp.0.join("pwmchip0/export")).unwrap(), "");

    // k_f = 9.0e-6, f_max = 8 N, 1000–2000 µs. Hover f = 2.45 N:
    // ω = √(2.45 / 9e-6) = 521.749 rad/s, ω_max = √(8 / 9e-6) = 942.809 rad/s,
    // pulse = 1000 + 1000 · 0.553399 = 1553.4 → 1553 µs → duty 1 553 000 ns.
    let curve = MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap();
    let mut motors = MotorDriver::new(curve, pwm, 10).unwrap();
    motors.request_arm(&PREFLIGHT_OK).unwrap();
    assert_eq!(motors.on_command(&[2.45, 2.45, 2.0, 8.0]).unwrap(), [1553, 1553, 1500, 2000]);
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/duty_cycle"), "1553000");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm1/duty_cycle"), "1553000");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm2/duty_cycle"), "1500000");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm3/duty_cycle"), "2000000");

    // Disarm: the minimum at once, in the same call.
    motors.disarm().unwrap();
    for m in 0..4 {
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/duty_cycle")), "1000000");
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/enable")), "1");
    }

    // Drop: minimum duty, then disabled.
    motors.request_arm(&PREFLIGHT_OK).unwrap();
    motors.on_command(&[2.45; 4]).unwrap();
    drop(motors);
    for m in 0..4 {
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/duty_cycle")), "1000000");
        assert_eq!(attr(&tmp.0, &format!("pwmchip0/pwm{m}/enable")), "0");
    }
}

#[test]
fn a_missing_channel_is_exported_and_its_absence_afterwards_is_reported() {
    let tmp = TempDir::new();
    fake_chip(&tmp.0, &[0, 1, 3]);
    let err = SysfsPwm::open(&config(&tmp.0)).err().expect("no kernel creates pwm2");
    assert_eq!(attr(&tmp.0, "pwmchip0/export"), "2");
    let dir = tmp.0.join("pwmchip0/pwm2");
    assert!(matches!(&err, OutputError::ChannelDidNotAppear { path, .. } if *path == dir), "{err:?}");
    assert_eq!(
        err.to_string(),
        format!("PWM channel {} did not appear within 20 ms after export (no kernel driver behind the chip?)", dir.display())
    );
    // Every channel is exported before any is touched: the others were left alone.
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/enable"), "0");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/period"), "0");
}

#[test]
fn errors_name_the_file() {
    let tmp = TempDir::new();
    // No chip at all.
    let err = SysfsPwm::open(&config(&tmp.0)).err().unwrap();
    assert_eq!(
        err.to_string(),
        format!("no PWM chip {} (is the PWM driver or device-tree overlay loaded?)", tmp.0.join("pwmchip0").display())
    );
    // A channel without its enable attribute: the failing path is named, and the
    // channels already enabled are put back to the safe pulse and disabled.
    fake_chip(&tmp.0, &[0, 1, 2, 3]);
    std::fs::remove_file(tmp.0.join("pwmchip0/pwm3/enable")).unwrap();
    let err = SysfsPwm::open(&config(&tmp.0)).err().unwrap();
    let enable3 = tmp.0.join("pwmchip0/pwm3/enable");
    assert!(err.to_string().starts_with(&format!("open for writing {}:", enable3.display())), "{err}");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/enable"), "0");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/duty_cycle"), "1000000");
    // An inversed channel is refused.
    std::fs::write(&enable3, "0\n").unwrap();
    std::fs::write(tmp.0.join("pwmchip0/pwm1/polarity"), "inversed\n").unwrap();
    let err = SysfsPwm::open(&config(&tmp.0)).err().unwrap();
    assert!(err.to_string().ends_with("polarity is `inversed`; ESCs need `normal`"), "{err}");
}

#[test]
fn bad_configurations_and_pulses_are_refused_before_any_write() {
    let tmp = TempDir::new();
    fake_chip(&tmp.0, &[0, 1, 2, 3]);
    let twice = SysfsPwmConfig { channels: ChannelMap::on_chip(0, [0, 1, 1, 3]), ..config(&tmp.0) };
    assert_eq!(SysfsPwm::open(&twice).err().unwrap().to_string(), "motors 1 and 2 are both on pwmchip0/pwm1");
    let short = SysfsPwmConfig { period_ns: 900_000, ..config(&tmp.0) };
    assert!(matches!(SysfsPwm::open(&short), Err(OutputError::PulseExceedsPeriod { pulse_us: 1000, period_ns: 900_000 })));
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/period"), "0", "nothing written");

    let mut pwm = SysfsPwm::open(&config(&tmp.0)).unwrap();
    let err = pwm.apply(&[1500, 1500, 2600, 1500]).unwrap_err();
    assert_eq!(err.to_string(), "pulse 2600 µs is longer than the PWM period 2500000 ns");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm0/duty_cycle"), "1000000", "no channel updated");
    pwm.apply(&[1200, 1300, 1400, 1500]).unwrap();
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm3/duty_cycle"), "1500000");
    pwm.shutdown().unwrap();
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm3/enable"), "0");
    assert_eq!(pwm.apply(&[1000; 4]).unwrap_err().to_string(), "the PWM output is shut down");
}

#[test]
fn a_channel_left_with_a_longer_duty_gets_the_new_period_and_the_safe_duty() {
    // (open clears such a duty before writing the period, as the kernel refuses a
    // period below the duty in force; a fake file cannot show that order, only the end.)
    let tmp = TempDir::new();
    fake_chip(&tmp.0, &[0, 1, 2, 3]);
    // Left by an earlier user at a 20 ms period with a 3 ms pulse.
    std::fs::write(tmp.0.join("pwmchip0/pwm2/period"), "20000000\n").unwrap();
    std::fs::write(tmp.0.join("pwmchip0/pwm2/duty_cycle"), "3000000\n").unwrap();
    let _pwm = SysfsPwm::open(&config(&tmp.0)).unwrap();
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm2/period"), "2500000");
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm2/duty_cycle"), "1000000");
}

#[test]
fn the_sysfs_driver_holds_then_cuts_on_signal_loss() {
    let tmp = TempDir::new();
    fake_chip(&tmp.0, &[0, 1, 2, 3]);
    let curve = MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap();
    let mut motors = MotorDriver::new(curve, SysfsPwm::open(&config(&tmp.0)).unwrap(), 2).unwrap();
    motors.request_arm(&PREFLIGHT_OK).unwrap();
    motors.on_command(&[2.45; 4]).unwrap();
    for _ in 0..2 {
        motors.on_tick_without_command().unwrap();
        assert_eq!(attr(&tmp.0, "pwmchip0/pwm1/duty_cycle"), "1553000");
    }
    motors.on_tick_without_command().unwrap();
    assert_eq!(motors.state(), ArmState::SignalLost);
    assert_eq!(attr(&tmp.0, "pwmchip0/pwm1/duty_cycle"), "1000000");
}
