#!/usr/bin/env python3
"""Independent checks of Kestrel's virtual clients, FlightGear and Google Earth.

None of Kestrel's code: the FlightGear packet is decoded with `struct` from the
published layout of FGNetFDM version 24 (FlightGear's src/Network/net_fdm.hxx); the
KML is validated by lxml against the OGC KML 2.2 and Google gx schemas that fastkml
ships, and parsed by fastkml; the log is read by the mcap reader with
mcap-ros2-support's CDR decoder; local positions become WGS-84 with pymap3d.

  ground_check.py fg-recv PACKETS     bind UDP on 127.0.0.1:0, print the port, keep
                                      every datagram until none came for 1 s (or
                                      60 s passed), write them to PACKETS
  ground_check.py fg PACKETS LOG LAT LON ALT K_F
                                      decode each packet, find its tick in LOG by
                                      position, check every field we fill
  ground_check.py fg-wait HOST PORT   wait (up to 5 min) for FlightGear's property
                                      server to answer
  ground_check.py fg-props LOG HOST PORT LAT LON ALT SHOTDIR [SHOT]
                                      read real FlightGear's position back through its
                                      property server while a replay of LOG flies: each
                                      reading on the flown path (within 1 m; FlightGear
                                      reports its aircraft's reference point) with the
                                      nearest tick's attitude (within 1 deg), the
                                      aircraft seen to fly and move; with SHOT,
                                      a screenshot of it (FlightGear writes to SHOTDIR)
  ground_check.py mav-gcs OUT [--arm]
                                      pymavlink as the ground station: listen on
                                      127.0.0.1:0 (the port printed), keep every
                                      message until none came for 1.5 s; with --arm,
                                      once the vehicle has been heard for 1.5 s, send a
                                      malformed datagram and then COMMAND_LONG
                                      ARM_DISARM(1); write what came to OUT
  ground_check.py mav-check OUT LOG LAT LON ALT
                                      every telemetry message in OUT against LOG
  ground_check.py kml KML LOG LAT LON ALT RATE
                                      validate, parse, check the track point per
                                      sample at RATE, coordinates and angles against
                                      LOG, and the placemarks

Prints one JSON object on stdout.
"""
import json
import math
import pathlib
import socket
import struct
import sys
import time

# FGNetFDM v24: version, padding; longitude, latitude, altitude (f64); agl, phi,
# theta, psi, alpha, beta, phidot, thetadot, psidot, vcas, climb_rate, v_north,
# v_east, v_down, v_body_u/v/w, A_X/Y/Z_pilot, stall_warning, slip_deg (22 f32);
# num_engines, eng_state[4], rpm/fuel_flow/fuel_px/egt/cht/mp_osi/tit/oil_temp/oil_px
# [4] each; num_tanks, fuel_quantity[4]; num_wheels, wow[3], gear_pos/steer/compression
# [3] each; cur_time, warp, visibility; 10 control surfaces.
FG_FORMAT = ">II3d22fI4I36fI4fI3I9fIif10f"
FG_SIZE = 408
FT = 0.3048
KT = 1852.0 / 3600.0


def truth_and_actuator(log):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    truth, actuator = {}, {}
    with open(log, "rb") as f:
        for _s, channel, _m, d in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["plant/truth", "ctrl/actuator"]
        ):
            (truth if channel.topic == "plant/truth" else actuator)[d.header.seq] = d
    return truth, actuator


def rot_nwu(eta):
    """The body's attitude in the world frame, both as Kestrel states them: world
    north-west-up, body forward-left-up, R = Rz(psi) Ry(theta) Rx(phi)."""
    phi, theta, psi = eta
    cr, sr, cp, sp, cy, sy = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def ned_euler(eta):
    """Roll, pitch, heading of the forward-right-down body in north-east-down, derived
    from the rotation matrix (T R T with T = diag(1, -1, -1) on both sides), not from
    angle identities."""
    r = rot_nwu(eta)
    t = [1, -1, -1]
    m = [[t[i] * r[i][j] * t[j] for j in range(3)] for i in range(3)]
    return math.atan2(m[2][1], m[2][2]), -math.asin(max(-1.0, min(1.0, m[2][0]))), math.atan2(m[1][0], m[0][0]) % (2 * math.pi)


def body_frd_velocity(t):
    """The world velocity in the body's axes, forward-right-down."""
    r = rot_nwu(t.eta_rad)
    v = t.vel_m_s
    flu = [sum(r[i][j] * v[i] for i in range(3)) for j in range(3)]  # R^T v
    return flu[0], -flu[1], -flu[2]


def geodetic(t, lat0, lon0, h0):
    import pymap3d

    x, y, z = t.pos_m
    return pymap3d.ned2geodetic(x, -y, -z, lat0, lon0, h0)  # degrees, degrees, m


def fg_recv(out):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # A lockstep flight sends its packets within a fraction of a second: room for all.
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    s.bind(("127.0.0.1", 0))
    print(s.getsockname()[1], flush=True)
    s.settimeout(0.2)
    packets, start, last = [], time.monotonic(), None
    while time.monotonic() - start < 60 and (last is None or time.monotonic() - last < 1.0):
        try:
            packets.append(s.recv(4096))
            last = time.monotonic()
        except socket.timeout:
            pass
    pathlib.Path(out).write_text(json.dumps([p.hex() for p in packets]))


def close(a, b, rel=2e-6, abs_=2e-5):
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def fg_fields_match(f, t, k_f):
    """Every field Kestrel fills, against the truth sample, in FlightGear's units."""
    roll, pitch, heading = ned_euler(t.eta_rad)
    dphi, dtheta, dpsi = t.eta_rate_rad_s
    u, v, w = body_frd_velocity(t)
    vx, vy, vz = t.vel_m_s
    running = (t.status & (1 << 7)) == 0
    rpm = [math.sqrt(max(x, 0.0) / k_f) * 60 / (2 * math.pi) if running else 0.0 for x in t.motor_force_n]
    # f: the unpacked packet, fields in FG_FORMAT's order.
    want = {
        "agl": (f[5], t.pos_m[2]),
        "phi": (f[6], roll),
        "theta": (f[7], pitch),
        "phidot": (f[11], dphi),
        "thetadot": (f[12], -dtheta),
        "psidot": (f[13], -dpsi),
        "vcas": (f[14], math.sqrt(vx * vx + vy * vy + vz * vz) / KT),
        "climb_rate": (f[15], vz / FT),
        "v_north": (f[16], vx / FT),
        "v_east": (f[17], -vy / FT),
        "v_down": (f[18], -vz / FT),
        "v_body_u": (f[19], u / FT),
        "v_body_v": (f[20], v / FT),
        "v_body_w": (f[21], w / FT),
    }
    bad = [k for k, (got, exp) in want.items() if not close(got, exp)]
    # The heading, modulo a turn.
    if abs((f[8] - heading + math.pi) % (2 * math.pi) - math.pi) > 2e-5:
        bad.append("psi")
    if f[0] != 24:
        bad.append("version")
    if f[27] != 4 or list(f[28:32]) != [2 if running else 0] * 4:
        bad.append("engines")
    if not all(close(a, b, abs_=0.05) for a, b in zip(f[32:36], rpm)):
        bad.append("rpm")
    return bad


def fg_check(packets_file, log, lat0, lon0, h0, k_f):
    import pymap3d

    truth, _ = truth_and_actuator(log)
    ticks = sorted(truth)
    local = {k: (truth[k].pos_m[0], -truth[k].pos_m[1], -truth[k].pos_m[2]) for k in ticks}
    packets = [bytes.fromhex(h) for h in json.loads(pathlib.Path(packets_file).read_text())]
    sizes = sorted({len(p) for p in packets})
    matched, mismatched, seqs, times = 0, [], [], []
    for i, p in enumerate(packets):
        if len(p) != FG_SIZE:
            continue
        f = struct.unpack(FG_FORMAT, p)
        lon, lat, alt = math.degrees(f[2]), math.degrees(f[3]), f[4]
        # The packet's position back to the local frame, by pymap3d.
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, h0)
        near = [k for k in ticks if abs(local[k][0] - n) < 1e-5 and abs(local[k][1] - e) < 1e-5 and abs(local[k][2] - d) < 1e-5]
        fits = [k for k in near if not fg_fields_match(f, truth[k], k_f)]
        if fits:
            matched += 1
            seqs.append(fits[0])
            times.append(f[86])  # cur_time
        elif len(mismatched) < 5:
            why = fg_fields_match(f, truth[near[0]], k_f) if near else ["position"]
            mismatched.append({"packet": i, "ned": [n, e, d], "near_ticks": near[:5], "fields": why})
    steps = [b - a for a, b in zip(seqs, seqs[1:])]
    print(json.dumps({
        "packets": len(packets), "sizes": sizes, "matched": matched, "mismatched": mismatched,
        "first_seq": seqs[0] if seqs else None, "last_seq": seqs[-1] if seqs else None,
        "seq_steps": sorted(set(steps)), "cur_time": [min(times), max(times)] if times else None,
        "log_ticks": len(ticks),
    }))


def props_get(host, port, paths):
    """FlightGear's property server (its `--props` telnet protocol): `get PATH`."""
    # Software rendering under Xvfb runs at a few frames a second, and the server
    # answers once a frame: patience.
    with socket.create_connection((host, port), timeout=90) as s:
        s.sendall("".join(f"get {p}\r\n" for p in paths).encode())
        data, deadline = b"", time.monotonic() + 90
        while data.count(b"/> ") < len(paths) and time.monotonic() < deadline:
            data += s.recv(4096)
    values = {}
    for line in data.decode().replace("/> ", "\n").splitlines():
        if " = '" in line:
            k, v = line.split(" = '", 1)
            values[k.strip()] = v.split("'", 1)[0]
    return values


def fg_wait(host, port):
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            if "/sim/time/elapsed-sec" in props_get(host, port, ["/sim/time/elapsed-sec"]):
                return
        except OSError:
            pass
        time.sleep(2)
    sys.exit("FlightGear's property server never answered")


def fg_props(log, host, port, lat0, lon0, h0, shot_dir, shot):
    import pymap3d

    truth, _ = truth_and_actuator(log)
    samples = list(truth.values())
    path = [(t.pos_m[0], -t.pos_m[1], -t.pos_m[2]) for t in samples]
    readings = []
    props = ["/position/latitude-deg", "/position/longitude-deg", "/position/altitude-ft",
             "/orientation/roll-deg", "/orientation/pitch-deg", "/orientation/heading-deg"]
    for _ in range(5):
        time.sleep(3)
        v = {k: float(x) for k, x in props_get(host, port, props).items()}
        lat, lon, alt = v[props[0]], v[props[1]], v[props[2]] * FT
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, h0)
        i = min(range(len(path)), key=lambda j: math.dist((n, e, d), path[j]))
        # The attitude of the nearest tick, in FlightGear's degrees.
        roll, pitch, heading = (math.degrees(a) for a in ned_euler(samples[i].eta_rad))
        readings.append({"lat": lat, "lon": lon, "alt_m": alt, "ned": [n, e, d], "off_path_m": math.dist((n, e, d), path[i]),
                         "attitude_deg": [v[props[3]], v[props[4]], v[props[5]]], "nearest_tick_attitude_deg": [roll, pitch, heading]})
    if shot:
        before = set(pathlib.Path(shot_dir).glob("*.png"))
        with socket.create_connection((host, port), timeout=30) as s:
            s.sendall(b"set /sim/current-view/view-number 1\r\n")
            time.sleep(3)
            s.sendall(b"run screen-capture\r\n")
            time.sleep(10)
        new = sorted(set(pathlib.Path(shot_dir).glob("*.png")) - before)
        if new:
            pathlib.Path(shot).write_bytes(new[-1].read_bytes())
    # FlightGear's /position is its aircraft's reference point, which for the UFO lies
    # 0.63 m from the FDM's (measured: a packet held at a point reads back 0.23 m south
    # and 0.59 m east of it, the altitude exact), so a reading is on the path within 1 m
    # horizontally and 5 cm vertically.
    def on_path(r):
        n, e, d = r["ned"]
        return any(math.hypot(n - p[0], e - p[1]) < 1.0 and abs(d - p[2]) < 0.05 for p in path)
    flying = [r for r in readings if r["ned"][2] < -0.5]  # above the ground: the flight reached it
    spread = max((math.dist(a["ned"], b["ned"]) for a in readings for b in readings), default=0.0)
    # The attitude FlightGear shows is the nearest tick's (within 1°: the nearest tick
    # by position is a few ticks off, for the reference point's offset).
    def attitude_ok(r):
        (a, b, c), (x, y, z) = r["attitude_deg"], r["nearest_tick_attitude_deg"]
        return abs(a - x) < 1.0 and abs(b - y) < 1.0 and abs((c - z + 180.0) % 360.0 - 180.0) < 1.0
    ok = len(flying) >= 2 and spread > 1.0 and all(on_path(r) and attitude_ok(r) for r in readings)
    print(json.dumps({"ok": ok, "readings": readings}))
    sys.exit(0 if ok else 1)


def mav_gcs(out, arm):
    import os
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    m = mavutil.mavlink_connection("udpin:127.0.0.1:0", dialect="common")
    # A lockstep flight sends its telemetry within a fraction of a second.
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    print(m.port.getsockname()[1], flush=True)
    got, acks, texts = {}, [], []
    first = last = None
    sent_arm = False
    start = time.monotonic()
    while time.monotonic() - start < 60:
        msg = m.recv_match(blocking=True, timeout=0.2)
        now = time.monotonic()
        if msg is None:
            if last is not None and now - last > 1.5:
                break
            continue
        first = first or now
        last = now
        d = msg.to_dict()
        got.setdefault(d["mavpackettype"], []).append(d)
        if d["mavpackettype"] == "COMMAND_ACK":
            acks.append(d)
        if d["mavpackettype"] == "STATUSTEXT":
            texts.append(d["text"])
        if arm and not sent_arm and now - first > 1.5:
            vehicle = m.last_address or next(iter(m.clients))
            m.port.sendto(b"\xfd\x09not a mavlink frame at all", vehicle)
            m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            sent_arm = True
    pathlib.Path(out).write_text(json.dumps({"messages": got, "acks": acks, "statustexts": texts}))


def mav_check(out, log, lat0, lon0, h0):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    truth, actuator = truth_and_actuator(log)
    imu = {}
    with open(log, "rb") as f:
        for _s, _c, _m, d in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["imu/sample"]):
            imu[d.header.seq] = d
    got = json.loads(pathlib.Path(out).read_text())["messages"]
    bad, checked = [], {}

    def body_rates(eta, rate):
        # The body's angular velocity from the rotation itself: skew(w) = R^T dR/dt,
        # dR/dt by a central difference along eta_dot; forward-left-up, then
        # forward-right-down.
        h = 1e-6
        a = rot_nwu([e + h * r for e, r in zip(eta, rate)])
        b = rot_nwu([e - h * r for e, r in zip(eta, rate)])
        r0 = rot_nwu(eta)
        dr = [[(a[i][j] - b[i][j]) / (2 * h) for j in range(3)] for i in range(3)]
        w = [[sum(r0[k][i] * dr[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        return w[2][1], -w[0][2], -w[1][0]

    def quat_of_matrix(m):
        w = math.sqrt(max(0.0, 1 + m[0][0] + m[1][1] + m[2][2])) / 2
        return w, (m[2][1] - m[1][2]) / (4 * w), (m[0][2] - m[2][0]) / (4 * w), (m[1][0] - m[0][1]) / (4 * w)

    def check(kind, seq, pairs, tol):
        checked[kind] = checked.get(kind, 0) + 1
        wrong = [(k, a, b) for k, a, b in pairs if not math.isclose(a, b, rel_tol=0 if kind.endswith("latlon") else 1e-5, abs_tol=tol)]
        if wrong and len(bad) < 8:
            bad.append({"kind": kind, "seq": seq, "wrong": wrong})

    for d in got.get("LOCAL_POSITION_NED", []):
        t = truth[d["time_boot_ms"] // 2]
        x, y, z = t.pos_m
        vx, vy, vz = t.vel_m_s
        check("LOCAL_POSITION_NED", t.header.seq, [("x", d["x"], x), ("y", d["y"], -y), ("z", d["z"], -z),
              ("vx", d["vx"], vx), ("vy", d["vy"], -vy), ("vz", d["vz"], -vz)], 1e-5)
    for d in got.get("GLOBAL_POSITION_INT", []):
        t = truth[d["time_boot_ms"] // 2]
        lat, lon, alt = geodetic(t, lat0, lon0, h0)
        _, _, heading = ned_euler(t.eta_rad)
        # degE7: within two of the last digit.
        check("GLOBAL_POSITION_INT.latlon", t.header.seq, [("lat", d["lat"], lat * 1e7), ("lon", d["lon"], lon * 1e7)], 2.0)
        check("GLOBAL_POSITION_INT", t.header.seq, [
              ("alt", d["alt"] / 1000, alt), ("relative_alt", d["relative_alt"] / 1000, t.pos_m[2]),
              ("vx", d["vx"] / 100, t.vel_m_s[0]), ("vy", d["vy"] / 100, -t.vel_m_s[1]), ("vz", d["vz"] / 100, -t.vel_m_s[2])], 1.5e-2)
        hd = (d["hdg"] / 100 - math.degrees(heading) + 180) % 360 - 180
        check("GLOBAL_POSITION_INT.hdg", t.header.seq, [("hdg", hd, 0.0)], 0.02)
    for d in got.get("ATTITUDE", []):
        t = truth[d["time_boot_ms"] // 2]
        roll, pitch, heading = ned_euler(t.eta_rad)
        p, q, r = body_rates(t.eta_rad, t.eta_rate_rad_s)
        dy = (d["yaw"] - heading + math.pi) % (2 * math.pi) - math.pi
        check("ATTITUDE", t.header.seq, [("roll", d["roll"], roll), ("pitch", d["pitch"], pitch), ("yaw", dy, 0.0),
              ("rollspeed", d["rollspeed"], p), ("pitchspeed", d["pitchspeed"], q), ("yawspeed", d["yawspeed"], r)], 1e-5)
    for d in got.get("ATTITUDE_QUATERNION", []):
        t = truth[d["time_boot_ms"] // 2]
        r_nwu = rot_nwu(t.eta_rad)
        tt = [1, -1, -1]
        q = quat_of_matrix([[tt[i] * r_nwu[i][j] * tt[j] for j in range(3)] for i in range(3)])
        sign = 1 if q[0] * d["q1"] >= 0 else -1
        check("ATTITUDE_QUATERNION", t.header.seq, [(k, d[k], sign * v) for k, v in zip(["q1", "q2", "q3", "q4"], q)], 1e-5)
    for d in got.get("HIGHRES_IMU", []):
        s = imu[d["time_usec"] // 2000]
        p, q, r = body_rates(s.eta_rad, s.eta_rate_rad_s)
        check("HIGHRES_IMU", s.header.seq, [("xgyro", d["xgyro"], p), ("ygyro", d["ygyro"], q), ("zgyro", d["zgyro"], r)], 1e-5)
    for d in got.get("SERVO_OUTPUT_RAW", []):
        c = actuator[d["time_usec"] // 2000]
        armed = not (c.status & (1 << 7))
        # The motor curve: pulse linear in rotor speed from 1000 us (stopped) to 2000 us
        # (the speed of f_max = 8 N), speed from f = k_f w^2.
        want = [round(1000 + 1000 * math.sqrt(min(max(f, 0.0), 8.0) / 8.0)) if armed else 1000 for f in c.motor_force_n]
        check("SERVO_OUTPUT_RAW", c.header.seq, [(f"servo{i + 1}_raw", d[f"servo{i + 1}_raw"], w) for i, w in enumerate(want)], 1.0)
    hb = got.get("HEARTBEAT", [])
    print(json.dumps({
        "counts": {k: len(v) for k, v in got.items()}, "checked": checked, "mismatched": bad,
        "heartbeat_types": sorted({h["type"] for h in hb}), "sys_status": len(got.get("SYS_STATUS", [])),
    }))


def kml_check(kml_file, log, lat0, lon0, h0, rate):
    import fastkml
    import lxml.etree as et

    schema_dir = pathlib.Path(fastkml.__file__).parent / "schema"
    schema = et.XMLSchema(et.parse(str(schema_dir / "kml22gx.xsd")))
    valid = schema.validate(et.parse(kml_file))
    errors = [str(e) for e in list(schema.error_log)[:3]]
    k = fastkml.KML.parse(kml_file)
    doc = k.features[0]
    marks = {}
    track, reference = None, None
    for pm in doc.features:
        g = pm.kml_geometry
        if isinstance(g, fastkml.gx.Track):
            track = g
        elif type(g).__name__ == "LineString":
            reference = g
        else:
            marks.setdefault(pm.name, []).append(pm)
    truth, actuator = truth_and_actuator(log)
    dt = 0.002
    every = round(1.0 / rate / dt)
    expected = [s for s in sorted(truth) if s % every == 0]
    items = track.track_items
    epoch = items[0].when.dt
    bad = []
    for it in items:
        seq = round((it.when.dt - epoch).total_seconds() / dt) + expected[0]
        t = truth.get(seq)
        if t is None:
            bad.append({"seq": seq, "why": "no such tick"})
            continue
        lat, lon, alt = geodetic(t, lat0, lon0, h0)
        roll, pitch, heading = (math.degrees(a) for a in ned_euler(t.eta_rad))
        c, a = it.coord, it.angle
        dh = (a.heading - heading + 180.0) % 360.0 - 180.0
        ok = (abs(c.x - lon) < 2e-8 and abs(c.y - lat) < 2e-8 and abs(c.z - alt) < 2e-3
              and abs(dh) < 2e-3 and abs(a.tilt - pitch) < 2e-3 and abs(a.roll - roll) < 2e-3)
        if not ok and len(bad) < 5:
            bad.append({"seq": seq, "kml": [c.x, c.y, c.z, a.heading, a.tilt, a.roll], "log": [lon, lat, alt, heading, pitch, roll]})
    seqs = [round((it.when.dt - epoch).total_seconds() / dt) + expected[0] for it in items]
    # Failsafe entries: the actuator's FAILSAFE bit (1 << 3) rising, at those ticks.
    rising, was = [], False
    for s in sorted(actuator):
        now = bool(actuator[s].status & (1 << 3))
        if now and not was:
            rising.append(s)
        was = now
    first = geodetic(truth[expected[0]], lat0, lon0, h0)
    last = geodetic(truth[max(truth)], lat0, lon0, h0)
    def at(pm, g):
        p = pm.geometry
        return abs(p.x - g[1]) < 2e-8 and abs(p.y - g[0]) < 2e-8 and abs(p.z - g[2]) < 2e-3
    # Each failsafe placemark where the vehicle was at its entry's tick.
    failsafe_at_entry = [
        at(marks[f"failsafe {i + 1}"][0], geodetic(truth[seq], lat0, lon0, h0)) if f"failsafe {i + 1}" in marks else False
        for i, seq in enumerate(rising)
    ]
    # The log's start on the wall clock, which dates the track of a log's document.
    from mcap.reader import make_reader
    with open(log, "rb") as f:
        run = {m.name: m.metadata for m in make_reader(f).iter_metadata()}.get("kestrel.run", {})
    started = run.get("started_unix_ns")
    first_when_ns = round(epoch.timestamp() * 1000) * 1_000_000
    print(json.dumps({
        "valid": valid, "schema_errors": errors,
        "altitude_mode": str(track.altitude_mode), "points": len(items), "expected_points": len(expected),
        "seqs_as_expected": seqs == expected, "mismatched": bad,
        "reference_points": len(reference.geometry.coords) if reference is not None else 0,
        "marks": {n: len(v) for n, v in marks.items()},
        "start_at_first_point": at(marks["start"][0], first) if "start" in marks else False,
        "end_at_last_sample": at(marks["end"][0], last) if "end" in marks else False,
        "failsafe_entries_in_log": len(rising),
        "failsafe_at_entry": failsafe_at_entry,
        "first_when_is_log_start": started is not None and abs(first_when_ns - int(started)) <= 1_000_000,
    }))


if __name__ == "__main__":
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == "fg-recv":
        fg_recv(args[0])
    elif cmd == "fg":
        fg_check(args[0], args[1], float(args[2]), float(args[3]), float(args[4]), float(args[5]))
    elif cmd == "fg-wait":
        fg_wait(args[0], int(args[1]))
    elif cmd == "fg-props":
        fg_props(args[0], args[1], int(args[2]), float(args[3]), float(args[4]), float(args[5]), args[6], args[7] if len(args) > 7 else "")
    elif cmd == "mav-gcs":
        mav_gcs(args[0], "--arm" in args[1:])
    elif cmd == "mav-check":
        mav_check(args[0], args[1], float(args[2]), float(args[3]), float(args[4]))
    elif cmd == "kml":
        kml_check(args[0], args[1], float(args[2]), float(args[3]), float(args[4]), float(args[5]))
    else:
        sys.exit(f"unknown command {cmd}")
