//! Linux sysfs PWM (`/sys/class/pwm/pwmchipN/pwmM/{period,duty_cycle,enable}`), one
//! channel per motor.

use crate::output::{ActuatorOutput, OutputError};
use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One PWM channel: `pwmchip<chip>/pwm<channel>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PwmChannel {
    /// The N of `pwmchipN`.
    pub chip: u32,
    /// The M of `pwmM` (the number written to `export`).
    pub channel: u32,
}

/// Which channel drives which motor: `motors[i]` drives motor i (f_{i+1} of
/// docs/design.md eq. (2)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelMap {
    /// The four channels, motor order.
    pub motors: [PwmChannel; 4],
}

impl ChannelMap {
    /// Four channels of one chip, motor order.
    pub fn on_chip(chip: u32, channels: [u32; 4]) -> ChannelMap {
        ChannelMap { motors: channels.map(|channel| PwmChannel { chip, channel }) }
    }
}

/// How to open a [`SysfsPwm`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SysfsPwmConfig {
    /// The PWM class directory (default `/sys/class/pwm`; a fake tree in tests).
    pub root: PathBuf,
    /// Channel of each motor.
    pub channels: ChannelMap,
    /// PWM period, ns (default 2 500 000 ns = 400 Hz, what most ESCs accept).
    pub period_ns: u32,
    /// The pulse written at open, by [`ActuatorOutput::safe`] and at shutdown, µs
    /// (the motor curve's `pulse_min_us`).
    pub safe_pulse_us: u16,
    /// How long to wait for a channel directory to appear after `export` (default
    /// 500 ms; udev may still be setting its permissions).
    pub export_timeout: Duration,
}

impl SysfsPwmConfig {
    /// The defaults for these channels and this safe pulse.
    pub fn new(channels: ChannelMap, safe_pulse_us: u16) -> SysfsPwmConfig {
        SysfsPwmConfig {
            root: PathBuf::from("/sys/class/pwm"),
            channels,
            period_ns: 2_500_000,
            safe_pulse_us,
            export_timeout: Duration::from_millis(500),
        }
    }
}

struct OpenChannel {
    /// `duty_cycle`, kept open: one pwrite per tick.
    duty: File,
    duty_path: PathBuf,
    enable_path: PathBuf,
}

/// Four motors on sysfs PWM channels.
///
/// [`SysfsPwm::open`] exports each channel if needed, sets its period, the safe pulse
/// and enables it. A tick is one `pwrite` at offset 0 of each open `duty_cycle` file,
/// formatted on the stack: no allocation, no open, no seek. On drop (or
/// [`SysfsPwm::shutdown`]) every channel gets the safe pulse, then `enable` = 0; an
/// ESC that sees no pulse stops its motor by its own signal-loss failsafe. Channels
/// stay exported.
pub struct SysfsPwm {
    channels: [OpenChannel; 4],
    period_ns: u32,
    safe_pulse_us: u16,
    shut_down: bool,
}

/// `v` and a newline in `buf`, as the kernel's kstrtou64 takes it (no padding: a
/// leading 0 would be octal).
fn format_line(mut v: u64, buf: &mut [u8; 21]) -> &[u8] {
    let mut digits = [0u8; 20];
    let mut n = 0;
    loop {
        digits[n] = b'0' + (v % 10) as u8;
        n += 1;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    for i in 0..n {
        buf[i] = digits[n - 1 - i];
    }
    buf[n] = b'\n';
    &buf[..=n]
}

fn io_err(path: &Path, action: String) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io { path: path.to_path_buf(), action, source }
}

/// One write of `bytes` at offset 0: a sysfs attribute takes its whole value in one
/// write. (In a fake tree a shorter value leaves the old tail after its newline; the
/// first line is what the kernel would have read.)
fn write_at_0(file: &File, path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let n = file.write_at(bytes, 0).map_err(|e| OutputError::Io {
        path: path.to_path_buf(),
        action: format!("write {} to", String::from_utf8_lossy(bytes).trim_end()),
        source: e,
    })?;
    if n != bytes.len() {
        return Err(OutputError::ShortWrite { path: path.to_path_buf(), written: n, len: bytes.len() });
    }
    Ok(())
}

fn open_w(path: &Path) -> Result<File, OutputError> {
    OpenOptions::new().write(true).open(path).map_err(io_err(path, "open for writing".into()))
}

fn write_value(path: &Path, v: u64) -> Result<(), OutputError> {
    let mut buf = [0u8; 21];
    write_at_0(&open_w(path)?, path, format_line(v, &mut buf))
}

fn duty_ns(pulse_us: u16) -> u64 {
    u64::from(pulse_us) * 1000
}

/// The supervisor's cut, for channels whose owner died without closing them (a
/// SIGKILL leaves the kernel repeating the last pulse): the safe pulse, then
/// `enable` = 0, on every channel of `cfg`; each is tried, the first error returned.
/// Opens each attribute by path; for the launcher, not for a loop.
pub fn force_safe(cfg: &SysfsPwmConfig) -> Result<(), OutputError> {
    let mut first = None;
    for c in &cfg.channels.motors {
        let dir = cfg.root.join(format!("pwmchip{}/pwm{}", c.chip, c.channel));
        for (attr, v) in [("duty_cycle", duty_ns(cfg.safe_pulse_us)), ("enable", 0)] {
            if let Err(e) = write_value(&dir.join(attr), v) {
                first.get_or_insert(e);
            }
        }
    }
    first.map_or(Ok(()), Err)
}

impl SysfsPwm {
    /// Opens the four channels: validates the configuration, exports every missing
    /// channel (and waits for it) before touching any, then per channel writes the
    /// period, `duty_cycle` = the safe pulse and `enable` = 1. If a step fails, every
    /// channel is put back to the safe pulse and disabled, best effort, and the error
    /// names the file.
    pub fn open(cfg: &SysfsPwmConfig) -> Result<SysfsPwm, OutputError> {
        if cfg.period_ns == 0 {
            return Err(OutputError::Config("PWM period must be > 0 ns".into()));
        }
        if duty_ns(cfg.safe_pulse_us) > u64::from(cfg.period_ns) {
            return Err(OutputError::PulseExceedsPeriod { pulse_us: cfg.safe_pulse_us, period_ns: cfg.period_ns });
        }
        let m = &cfg.channels.motors;
        for i in 0..4 {
            if let Some(j) = (i + 1..4).find(|&j| m[j] == m[i]) {
                return Err(OutputError::Config(format!(
                    "motors {i} and {j} are both on pwmchip{}/pwm{}",
                    m[i].chip, m[i].channel
                )));
            }
        }
        let dirs: Vec<PathBuf> = m.iter().map(|c| cfg.root.join(format!("pwmchip{}/pwm{}", c.chip, c.channel))).collect();
        for (c, dir) in m.iter().zip(&dirs) {
            ensure_exported(cfg, c, dir)?;
        }
        let mut open = Vec::with_capacity(4);
        for dir in &dirs {
            match configure(cfg, dir) {
                Ok(ch) => open.push(ch),
                Err(e) => {
                    for d in &dirs {
                        let _ = write_value(&d.join("duty_cycle"), duty_ns(cfg.safe_pulse_us));
                        let _ = write_value(&d.join("enable"), 0);
                    }
                    return Err(e);
                }
            }
        }
        let channels: [OpenChannel; 4] = match open.try_into() {
            Ok(c) => c,
            Err(_) => unreachable!("four directories give four channels"),
        };
        Ok(SysfsPwm { channels, period_ns: cfg.period_ns, safe_pulse_us: cfg.safe_pulse_us, shut_down: false })
    }

    /// The PWM period, ns.
    pub fn period_ns(&self) -> u32 {
        self.period_ns
    }

    /// The safe pulse on every channel, then `enable` = 0 on every channel; each
    /// channel is tried even if another fails, the first error is returned. Later
    /// [`ActuatorOutput`] calls fail. Drop calls it (and can only drop its error).
    pub fn shutdown(&mut self) -> Result<(), OutputError> {
        if self.shut_down {
            return Ok(());
        }
        self.shut_down = true;
        let mut first: Option<OutputError> = None;
        let mut buf = [0u8; 21];
        let safe = format_line(duty_ns(self.safe_pulse_us), &mut buf);
        for c in &self.channels {
            if let Err(e) = write_at_0(&c.duty, &c.duty_path, safe) {
                first.get_or_insert(e);
            }
        }
        for c in &self.channels {
            if let Err(e) = write_value(&c.enable_path, 0) {
                first.get_or_insert(e);
            }
        }
        first.map_or(Ok(()), Err)
    }

    fn write_duties(&mut self, pulses_us: &[u16; 4]) -> Result<(), OutputError> {
        if self.shut_down {
            return Err(OutputError::Config("the PWM output is shut down".into()));
        }
        // Check all before writing any, so a bad pulse never leaves a half-updated set.
        for &p in pulses_us {
            if duty_ns(p) > u64::from(self.period_ns) {
                return Err(OutputError::PulseExceedsPeriod { pulse_us: p, period_ns: self.period_ns });
            }
        }
        for (c, &p) in self.channels.iter().zip(pulses_us) {
            let mut buf = [0u8; 21];
            write_at_0(&c.duty, &c.duty_path, format_line(duty_ns(p), &mut buf))?;
        }
        Ok(())
    }
}

impl Drop for SysfsPwm {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

impl ActuatorOutput for SysfsPwm {
    fn apply(&mut self, pulses_us: &[u16; 4]) -> Result<(), OutputError> {
        self.write_duties(pulses_us)
    }

    fn safe(&mut self) -> Result<(), OutputError> {
        let p = self.safe_pulse_us;
        self.write_duties(&[p; 4])
    }

    fn safe_pulse_us(&self) -> u16 {
        self.safe_pulse_us
    }
}

fn ensure_exported(cfg: &SysfsPwmConfig, c: &PwmChannel, dir: &Path) -> Result<(), OutputError> {
    let chip = cfg.root.join(format!("pwmchip{}", c.chip));
    if !chip.is_dir() {
        return Err(OutputError::Config(format!(
            "no PWM chip {} (is the PWM driver or device-tree overlay loaded?)",
            chip.display()
        )));
    }
    if dir.is_dir() {
        return Ok(());
    }
    write_value(&chip.join("export"), u64::from(c.channel))?;
    let start = Instant::now();
    while !dir.is_dir() {
        if start.elapsed() >= cfg.export_timeout {
            return Err(OutputError::ChannelDidNotAppear { path: dir.to_path_buf(), waited: cfg.export_timeout });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

fn configure(cfg: &SysfsPwmConfig, dir: &Path) -> Result<OpenChannel, OutputError> {
    let period_path = dir.join("period");
    let duty_path = dir.join("duty_cycle");
    let enable_path = dir.join("enable");
    // An inversed channel would send period − pulse: refuse rather than guess.
    let polarity = dir.join("polarity");
    if let Ok(p) = std::fs::read_to_string(&polarity) {
        if p.trim() == "inversed" {
            return Err(OutputError::Config(format!("{} is `inversed`; ESCs need `normal`", polarity.display())));
        }
    }
    let duty = open_w(&duty_path)?;
    // The kernel refuses a period shorter than the duty cycle in force: clear a
    // longer one first (a fresh export has both at 0).
    let current = std::fs::read_to_string(&duty_path).ok().and_then(|s| s.lines().next()?.trim().parse::<u64>().ok());
    if current.unwrap_or(0) > u64::from(cfg.period_ns) {
        write_at_0(&duty, &duty_path, b"0\n")?;
    }
    write_value(&period_path, u64::from(cfg.period_ns))?;
    let mut buf = [0u8; 21];
    write_at_0(&duty, &duty_path, format_line(duty_ns(cfg.safe_pulse_us), &mut buf))?;
    write_value(&enable_path, 1)?;
    Ok(OpenChannel { duty, duty_path, enable_path })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_formatted_unpadded_with_a_newline() {
        let mut buf = [0u8; 21];
        assert_eq!(format_line(0, &mut buf), b"0\n");
        assert_eq!(format_line(1_553_000, &mut buf), b"1553000\n");
        assert_eq!(format_line(u64::MAX, &mut buf), b"18446744073709551615\n");
    }
}
