//! Malformed scenarios and arguments, one table: each makes `kestrel up` exit 2 with
//! `file:line: field` where the problem has a line, before anything starts — no
//! process of the instance, nothing in /dev/shm, no output file.

use crate::support::{root, Scratch};

use std::process::Command;

/// A config edit: replace `from` (which must be in case1.toml) by `to`, or append.
enum Edit {
    Replace(&'static str, &'static str),
    Append(&'static str),
}

/// (what, edit, the field the error must name; None: the error has no field)
const CASES: &[(&str, Edit, Option<&str>)] = &[
    ("wrong type", Edit::Replace("radius_m = 10.0", "radius_m = \"ten\""), Some("reference.circle.radius_m")),
    ("unknown key", Edit::Replace("k_r = [6.0, 6.0, 4.0]", "k_r = [6.0, 6.0, 4.0]\nkr = 1.0"), Some("attitude.kr")),
    ("negative gain", Edit::Replace("k_r = [6.0, 6.0, 4.0]", "k_r = [6.0, -1.0, 4.0]"), Some("attitude.k_r[1]")),
    ("zero gamma", Edit::Replace("gamma = [2.0, 2.0, 8.0]", "gamma = [2.0, 0.0, 8.0]"), Some("position.gamma[1]")),
    ("short array", Edit::Replace("k_r = [6.0, 6.0, 4.0]", "k_r = [6.0, 6.0]"), Some("attitude.k_r")),
    ("bad controller", Edit::Replace("controller = \"rise_ii\"", "controller = \"lqr\""), Some("controller")),
    ("bad profile", Edit::Replace("profile = \"realistic\"", "profile = \"perfect\""), Some("plant.profile")),
    ("bad reference kind", Edit::Replace("kind = \"circle\"", "kind = \"spiral\""), Some("reference.kind")),
    ("another kind's table", Edit::Replace("kind = \"circle\"", "kind = \"step\""), Some("reference.circle")),
    ("a table twice", Edit::Append("\n[run]\n"), None),
    ("dt too small", Edit::Replace("dt_s = 0.002", "dt_s = 1e-9"), Some("run.dt_s")),
    ("duration beyond a week", Edit::Replace("duration_s = 140.0", "duration_s = 1e12"), Some("run.duration_s")),
    ("window past the end", Edit::Replace("window_start_s = 30.0", "window_start_s = 200.0"), Some("run.window_start_s")),
    ("negative duration", Edit::Replace("duration_s = 140.0", "duration_s = -1.0"), Some("run.duration_s")),
    ("nan mass", Edit::Replace("mass_kg = 1.0", "mass_kg = nan"), Some("vehicle.mass_kg")),
    ("infinite inertia", Edit::Replace("inertia_kg_m2 = [0.015, 0.015, 0.026]", "inertia_kg_m2 = [inf, 0.015, 0.026]"), Some("plant.inertia_kg_m2[0]")),
    ("priority 0", Edit::Append("\n[sched.plant]\npriority = 0\n"), Some("sched.plant.priority")),
    ("priority 100", Edit::Append("\n[sched.rig]\npriority = 100\n"), Some("sched.rig.priority")),
    ("cpu by name", Edit::Append("\n[sched.attitude]\ncpu = \"fast\"\npriority = 74\n"), Some("sched.attitude.cpu")),
    ("no such cpu with require_rt", Edit::Append("\n[sched]\nrequire_rt = true\n[sched.plant]\ncpu = 99\npriority = 80\n"), Some("sched.plant.cpu")),
    ("prefault too big", Edit::Append("\n[sched]\nprefault_stack_kib = 4096\n"), Some("sched.prefault_stack_kib")),
    ("failsafe wait 1", Edit::Append("\n[failsafe]\ninput_wait_frac = 1.0\n"), Some("failsafe.input_wait_frac")),
    ("failsafe descent past g", Edit::Append("\n[failsafe]\ndescent_accel_m_s2 = 20.0\n"), Some("failsafe.descent_accel_m_s2")),
    ("failsafe zero ticks", Edit::Append("\n[failsafe]\nactuator_hold_ticks = 0\n"), Some("failsafe.actuator_hold_ticks")),
    ("fault on an unknown topic", Edit::Append("\n[[fault]]\nat_s = 1.0\nduration_s = 1.0\nkind = \"nan\"\ntopic = \"plant/truth\"\n"), Some("fault[0].topic")),
    ("fault of an unknown kind", Edit::Append("\n[[fault]]\nat_s = 1.0\nduration_s = 1.0\nkind = \"melt\"\ntopic = \"imu/sample\"\n"), Some("fault[0].kind")),
    ("fault after the end", Edit::Append("\n[[fault]]\nat_s = 500.0\nduration_s = 1.0\nkind = \"nan\"\ntopic = \"imu/sample\"\n"), Some("fault[0].at_s")),
    ("bump on motor 5", Edit::Append("\n[[plant.bump]]\nmotor = 5\nstart_s = 1.0\nduration_s = 0.3\nforce_n = 2.0\n"), Some("plant.bump[0].motor")),
    ("not toml", Edit::Append("\nthis is = = not toml\n"), None),
    (
        "no [vehicle] table",
        Edit::Replace("[vehicle]                        # what the controllers know: m, g, the motors\nmass_kg = 1.0\ngravity_m_s2 = 9.8\nf_max_n = 8.0\nf_min_n = 0.0\nk_f = 9.0e-6                     # f = k_f ω²\n", ""),
        Some("vehicle"),
    ),
    ("a path that overflows", Edit::Replace("radius_m = 10.0", "radius_m = 1e308"), Some("reference.circle")),
    ("a path outside the box", Edit::Replace("radius_m = 10.0", "radius_m = 800.0"), Some("reference.circle")),
];

#[test]
fn malformed_configs_exit_2_naming_file_line_and_field_and_start_nothing() {
    assert!(CASES.len() >= 25, "keep at least 25 cases");
    let src = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let dir = Scratch::new("badinput");
    for (i, (what, edit, field)) in CASES.iter().enumerate() {
        let text = match edit {
            Edit::Replace(from, to) => {
                assert!(src.contains(from), "{what}: `{from}` is not in case1.toml");
                src.replacen(from, to, 1)
            }
            Edit::Append(tail) => format!("{src}{tail}"),
        };
        let cfg = dir.0.join(format!("bad{i}.toml"));
        std::fs::write(&cfg, &text).unwrap();
        let json = dir.0.join(format!("bad{i}.json"));
        let inst = format!("bad{i}x{}", std::process::id());
        let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
            .arg("up")
            .arg(&cfg)
            .args(["--instance", &inst, "--json"])
            .arg(&json)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(&format!("{}:", cfg.display())), "{what}: the file is named: {err}");
        if let Some(f) = field {
            assert!(err.contains(&format!("field `{f}`")), "{what}: want field `{f}` in: {err}");
            // ... at a line of the file (a table that is missing has none).
            let after = err.split(&format!("{}:", cfg.display())).nth(1).unwrap_or("");
            let has_line = after.split(':').next().is_some_and(|l| l.trim().parse::<usize>().is_ok());
            assert!(has_line || err.contains("missing table"), "{what}: no line in: {err}");
        }
        assert!(out.stdout.is_empty(), "{what}: nothing ran: {}", String::from_utf8_lossy(&out.stdout));
        assert!(!json.exists(), "{what}: no run JSON for a run that never started");
        assert!(kestrel_runtime::ipc::Bus::files_of(&inst).is_empty(), "{what}: nothing in /dev/shm");
    }
}

#[test]
fn malformed_arguments_exit_2_and_start_nothing() {
    let cfg = root().join("config/case1.toml");
    let cases: &[(&str, &[&str])] = &[
        ("duration inside the window", &["--duration", "10"]),
        ("duration past a week", &["--duration", "1e9"]),
        ("bad mode", &["--mode", "fast"]),
        ("instance with an underscore", &["--instance", "a_b"]),
        ("instance too long", &["--instance", "abcdefghijklmnopqrstuvwxyzabcdefghij"]),
        ("json in a missing directory", &["--json", "/nonexistent/dir/run.json"]),
        ("json in /proc", &["--json", "/proc/kestrel-run.json"]),
        ("log in a missing directory", &["--log", "/nonexistent/dir/run.mcap"]),
        ("unknown flag", &["--fast"]),
    ];
    for (what, args) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("up").arg(&cfg).args(*args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert!(out.stdout.is_empty(), "{what}: nothing ran");
    }
}
