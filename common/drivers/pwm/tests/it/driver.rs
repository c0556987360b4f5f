//! MotorDriver on the recording output: arming, disarm, signal loss, exact ticks.

use kestrel_pwm::{ArmState, MotorCurve, MotorDriver, Preflight, PreflightCheck, Recorded, RecordingOutput};

const OK: Preflight = Preflight { imu_fresh: true, attitude_within_limits: true, all_services_running: true };
const HOVER_N: [f64; 4] = [2.45; 4];
/// 2.45 N on the 9e-6 / 8 N / 1000–2000 µs curve (worked out in curve.rs).
const HOVER_US: [u16; 4] = [1553; 4];
const MIN: Recorded = Recorded { pulses_us: [1000; 4], via_safe: true };

fn driver(hold_ticks: u32) -> MotorDriver<RecordingOutput> {
    let curve = MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap();
    MotorDriver::new(curve, RecordingOutput::new(1000), hold_ticks).unwrap()
}

#[test]
fn disarmed_commands_write_the_minimum_pulse_on_every_motor() {
    let mut d = driver(5);
    assert_eq!(d.state(), ArmState::Disarmed);
    assert_eq!(d.on_command(&HOVER_N).unwrap(), [1000; 4]);
    assert_eq!(d.on_command(&[8.0; 4]).unwrap(), [1000; 4]);
    assert_eq!(d.on_tick_without_command().unwrap(), [1000; 4]);
    assert_eq!(d.output().writes, [MIN, MIN, MIN]);
}

#[test]
fn a_refused_arm_names_every_failed_check_and_keeps_the_motors_stopped() {
    let mut d = driver(5);
    let r = d.request_arm(&Preflight { imu_fresh: false, attitude_within_limits: true, all_services_running: false }).unwrap_err();
    assert_eq!(r.failed, [PreflightCheck::ImuFresh, PreflightCheck::AllServicesRunning]);
    assert_eq!(r.to_string(), "arming refused: IMU data not fresh, not every service running");
    assert_eq!(d.state(), ArmState::Disarmed);
    assert_eq!(d.on_command(&HOVER_N).unwrap(), [1000; 4]);
}

#[test]
fn armed_commands_pass_through_the_curve_and_disarm_cuts_in_the_same_call() {
    let mut d = driver(5);
    d.request_arm(&OK).unwrap();
    assert_eq!(d.on_command(&HOVER_N).unwrap(), HOVER_US);
    assert_eq!(d.on_command(&[0.0, 2.0, 8.0, f64::NAN]).unwrap(), [1000, 1500, 2000, 1000]);
    let before = d.output().writes.len();
    d.disarm().unwrap();
    assert_eq!(d.output().writes.len(), before + 1, "disarm writes once, at once");
    assert_eq!(*d.output().writes.last().unwrap(), MIN);
    assert_eq!(d.on_command(&HOVER_N).unwrap(), [1000; 4]);
}

#[test]
fn signal_loss_holds_exactly_n_ticks_then_cuts_and_latches() {
    const N: u32 = 4;
    let mut d = driver(N);
    d.request_arm(&OK).unwrap();
    assert_eq!(d.on_command(&HOVER_N).unwrap(), HOVER_US);
    for tick in 1..=N {
        assert_eq!(d.on_tick_without_command().unwrap(), HOVER_US, "tick {tick} without command holds");
        assert_eq!(d.state(), ArmState::Armed);
    }
    assert_eq!(d.on_tick_without_command().unwrap(), [1000; 4], "tick {} cuts", N + 1);
    assert_eq!(d.state(), ArmState::SignalLost);
    let w = &d.output().writes;
    assert_eq!(w.len(), 1 + N as usize + 1);
    assert!(w[..=N as usize].iter().all(|r| r.pulses_us == HOVER_US && !r.via_safe));
    assert_eq!(w[N as usize + 1], MIN);
    // A command that comes back does not restart the motors; a re-arm does.
    assert_eq!(d.on_command(&HOVER_N).unwrap(), [1000; 4]);
    d.request_arm(&OK).unwrap();
    assert_eq!(d.on_command(&HOVER_N).unwrap(), HOVER_US);
}

#[test]
fn a_command_resets_the_hold_count() {
    let mut d = driver(2);
    d.request_arm(&OK).unwrap();
    d.on_command(&HOVER_N).unwrap();
    for _ in 0..10 {
        // Two ticks without, then a command: never more than N in a row.
        assert_eq!(d.on_tick_without_command().unwrap(), HOVER_US);
        assert_eq!(d.on_tick_without_command().unwrap(), HOVER_US);
        assert_eq!(d.on_command(&HOVER_N).unwrap(), HOVER_US);
    }
    assert_eq!(d.state(), ArmState::Armed);
}

#[test]
fn hold_zero_cuts_on_the_first_missed_tick_and_arming_alone_starts_the_count() {
    let mut d = driver(0);
    d.request_arm(&OK).unwrap();
    d.on_command(&HOVER_N).unwrap();
    assert_eq!(d.on_tick_without_command().unwrap(), [1000; 4]);
    assert_eq!(d.state(), ArmState::SignalLost);

    // Armed but no command ever: the hold repeats the minimum, then the failsafe trips.
    let mut d = driver(1);
    d.request_arm(&OK).unwrap();
    assert_eq!(d.on_tick_without_command().unwrap(), [1000; 4]);
    assert_eq!(d.state(), ArmState::Armed);
    d.on_tick_without_command().unwrap();
    assert_eq!(d.state(), ArmState::SignalLost);
}

#[test]
fn the_output_must_stop_at_the_curves_minimum() {
    let curve = MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap();
    let e = MotorDriver::new(curve, RecordingOutput::new(900), 3).err().unwrap();
    assert_eq!(e.to_string(), "the output's safe pulse 900 µs is not the motor curve's minimum pulse 1000 µs");
    let bad = MotorCurve { k_f: -1.0, ..curve };
    assert_eq!(MotorDriver::new(bad, RecordingOutput::new(1000), 3).err().unwrap().to_string(), "motor curve: k_f must be finite and > 0");
}
