//! FlightGear's native FDM packet, `FGNetFDM` version 24 (FlightGear's
//! `src/Network/net_fdm.hxx`): 408 bytes, every field in network byte order, what
//! `fgfs --fdm=null --native-fdm=socket,in,RATE,,PORT,udp` reads to place and orient
//! the aircraft. Pure: the packet from a state, into a caller's buffer.

use crate::geodetic::NedState;

pub const FG_NET_FDM_VERSION: u32 = 24;
/// The struct's size: 2 u32, 3 f64, 22 f32, the engines (1 + 4 u32, 9 × 4 f32),
/// tanks (1 u32, 4 f32), wheels (1 + 3 u32, 3 × 3 f32), time (u32, i32, f32) and 10
/// control surfaces (f32).
pub const FG_NET_FDM_SIZE: usize = 408;
const FG_MAX_ENGINES: usize = 4;

const M_TO_FT: f64 = 1.0 / 0.3048;
const M_S_TO_KT: f64 = 3600.0 / 1852.0;

/// What Kestrel tells FlightGear: everything else in the packet is zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FdmFrame {
    pub state: NedState,
    /// Rotor speed, rev/min, per rotor (0 when the motors are stopped).
    pub rotor_rpm: [f64; 4],
    /// The rotors turn (armed).
    pub running: bool,
    /// The wall clock, Unix seconds.
    pub unix_time_s: u32,
}

/// Writes big-endian fields in order.
struct Be<'a> {
    buf: &'a mut [u8; FG_NET_FDM_SIZE],
    at: usize,
}

impl Be<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }
    fn u32(&mut self, x: u32) {
        self.put(&x.to_be_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.put(&x.to_be_bytes());
    }
    fn f32(&mut self, x: f64) {
        self.put(&(x as f32).to_be_bytes());
    }
    fn zeros(&mut self, n: usize) {
        self.buf[self.at..self.at + n].fill(0);
        self.at += n;
    }
}

/// The NED velocity in the FRD body axes: v_body = Rᵀ v_ned, R = Rz(ψ) Ry(θ) Rx(φ)
/// the body's attitude in NED.
pub fn body_velocity(s: &NedState) -> [f64; 3] {
    let (sr, cr) = s.roll_rad.sin_cos();
    let (sp, cp) = s.pitch_rad.sin_cos();
    let (sy, cy) = s.heading_rad.sin_cos();
    let [vn, ve, vd] = s.vel_ned_m_s;
    // The rows of Rᵀ are R's columns: body x, y, z in NED.
    let x = [cp * cy, cp * sy, -sp];
    let y = [sr * sp * cy - cr * sy, sr * sp * sy + cr * cy, sr * cp];
    let z = [cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp];
    let dot = |a: [f64; 3]| a[0] * vn + a[1] * ve + a[2] * vd;
    [dot(x), dot(y), dot(z)]
}

/// `frame` as FGNetFDM v24 into `out` (every byte written).
pub fn encode(frame: &FdmFrame, out: &mut [u8; FG_NET_FDM_SIZE]) {
    let s = &frame.state;
    let [vn, ve, vd] = s.vel_ned_m_s;
    let mut w = Be { buf: out, at: 0 };
    w.u32(FG_NET_FDM_VERSION);
    w.u32(0); // padding
    // Positions.
    w.f64(s.position.lon_rad);
    w.f64(s.position.lat_rad);
    w.f64(s.position.alt_m);
    w.f32(s.agl_m);
    w.f32(s.roll_rad);
    w.f32(s.pitch_rad);
    w.f32(s.heading_rad);
    w.f32(0.0); // alpha: no airflow model
    w.f32(0.0); // beta
    // Velocities.
    for r in s.euler_rate_rad_s {
        w.f32(r);
    }
    // No wind in the plant: airspeed is ground speed.
    w.f32((vn * vn + ve * ve + vd * vd).sqrt() * M_S_TO_KT); // vcas, kt
    w.f32(-vd * M_TO_FT); // climb_rate, ft/s
    for v in [vn, ve, vd] {
        w.f32(v * M_TO_FT);
    }
    // v_body_u/v/w: the velocity in the body's forward-right-down axes (no wind:
    // relative to the air as to the ground).
    for v in body_velocity(s) {
        w.f32(v * M_TO_FT);
    }
    w.zeros(3 * 4); // A_{X,Y,Z}_pilot
    w.zeros(2 * 4); // stall_warning, slip_deg
    // Engines: the four rotors. eng_state 2 is FlightGear's "running".
    w.u32(FG_MAX_ENGINES as u32);
    for _ in 0..FG_MAX_ENGINES {
        w.u32(if frame.running { 2 } else { 0 });
    }
    for rpm in frame.rotor_rpm {
        w.f32(rpm);
    }
    w.zeros(8 * FG_MAX_ENGINES * 4); // fuel_flow … oil_px
    w.zeros(4 + 4 * 4); // num_tanks, fuel_quantity
    w.zeros(4 + 3 * 4 + 3 * 3 * 4); // num_wheels, wow, gear_*
    w.u32(frame.unix_time_s);
    w.u32(0); // warp
    w.f32(20_000.0); // visibility, m
    w.zeros(10 * 4); // control surfaces
    debug_assert_eq!(w.at, FG_NET_FDM_SIZE);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodetic::Geodetic;

    fn frame() -> FdmFrame {
        FdmFrame {
            state: NedState {
                position: Geodetic { lat_rad: 0.6565, lon_rad: -2.1359, alt_m: 6.5 },
                agl_m: 2.5,
                roll_rad: 0.1,
                pitch_rad: -0.2,
                heading_rad: 3.0,
                euler_rate_rad_s: [0.01, 0.02, 0.03],
                vel_ned_m_s: [1.0, -2.0, -0.5],
            },
            rotor_rpm: [5000.0, 5100.0, 5200.0, 5300.0],
            running: true,
            unix_time_s: 1_800_000_000,
        }
    }

    fn f32_at(b: &[u8], at: usize) -> f32 {
        f32::from_be_bytes(b[at..at + 4].try_into().unwrap())
    }

    #[test]
    fn a_vehicle_heading_east_sees_the_north_wind_of_its_motion_on_its_left() {
        let mut s = frame().state;
        (s.roll_rad, s.pitch_rad, s.heading_rad) = (0.0, 0.0, std::f64::consts::FRAC_PI_2);
        s.vel_ned_m_s = [1.0, 0.0, 0.0];
        let [u, v, w] = body_velocity(&s);
        assert!(u.abs() < 1e-12 && (v + 1.0).abs() < 1e-12 && w.abs() < 1e-12, "north is the body's left: {u} {v} {w}");
        // Nose up 90°: climbing is forward.
        (s.pitch_rad, s.heading_rad) = (std::f64::consts::FRAC_PI_2, 0.0);
        s.vel_ned_m_s = [0.0, 0.0, -2.0];
        let [u, _, w] = body_velocity(&s);
        assert!((u - 2.0).abs() < 1e-12 && w.abs() < 1e-12, "{u} {w}");
    }

    #[test]
    fn the_fields_sit_where_net_fdm_hxx_puts_them() {
        let mut b = [0xAAu8; FG_NET_FDM_SIZE];
        encode(&frame(), &mut b);
        assert_eq!(u32::from_be_bytes(b[0..4].try_into().unwrap()), 24);
        assert_eq!(f64::from_be_bytes(b[8..16].try_into().unwrap()), -2.1359, "longitude first");
        assert_eq!(f64::from_be_bytes(b[16..24].try_into().unwrap()), 0.6565);
        assert_eq!(f64::from_be_bytes(b[24..32].try_into().unwrap()), 6.5);
        assert_eq!(f32_at(&b, 32), 2.5, "agl");
        assert_eq!(f32_at(&b, 44), 3.0, "psi");
        // climb_rate (after agl, 5 angles, 3 rates, vcas): 0.5 m/s up in ft/s.
        assert!((f32_at(&b, 32 + 10 * 4) - 1.640_42).abs() < 1e-4);
        // num_engines after 22 floats from agl.
        assert_eq!(u32::from_be_bytes(b[120..124].try_into().unwrap()), 4);
        assert_eq!(u32::from_be_bytes(b[124..128].try_into().unwrap()), 2, "running");
        assert_eq!(f32_at(&b, 140), 5000.0, "rpm[0]");
        // cur_time after the engines (4 + 16 + 144), tanks (20) and wheels (52).
        assert_eq!(u32::from_be_bytes(b[356..360].try_into().unwrap()), 1_800_000_000);
        assert_eq!(f32_at(&b, 364), 20_000.0, "visibility");
        assert!(b[368..].iter().all(|&x| x == 0), "the control surfaces are zero");
        assert!(b.windows(4).all(|w| w != [0xAA; 4]), "every byte written");
    }
}
