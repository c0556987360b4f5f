//! Parsing, defaults and located errors, end to end through `Config::parse`.

use super::*;
use crate::samples::ServiceKind;

const MIN: &str = r#"
scenario = "t"
controller = "rise_ii"
[run]
duration_s = 10.0
window_start_s = 1.0
[vehicle]
[plant]
[position]
[attitude]
[reference]
kind = "hold"
"#;

fn err(src: &str) -> ConfigError {
    Config::parse(src, Path::new("t.toml")).expect_err("should fail")
}

#[test]
fn minimal_config_takes_design_defaults() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert_eq!(c.plant.inertia_kg_m2, [0.015, 0.015, 0.026]);
    assert_eq!(c.attitude.k_r, [6.0, 6.0, 4.0]);
    assert_eq!(c.position.gamma, [2.0, 2.0, 8.0]);
    assert_eq!(c.steps(), 5000);
    assert_eq!(c.dt_ns(), 2_000_000);
    let pd = c.pd_resolved();
    assert!((pd.k_p[0] - (0.8 * 0.75 + 0.5)).abs() < 1e-12);
    assert!((pd.k_d_eta[2] - 5.0).abs() < 1e-12);
}

#[test]
fn negative_gain_names_line_and_field() {
    let src = MIN.replace("[attitude]\n", "[attitude]\nk_r = [6.0, -1.0, 4.0]\n");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("attitude.k_r[1]"));
    let l = line_of(&src, "k_r = ");
    assert_eq!(e.line, Some(l));
    assert!(e.to_string().starts_with(&format!("t.toml:{l}: field `attitude.k_r[1]`")), "{e}");
}

#[test]
fn wrong_type_names_line_and_field() {
    let src = MIN.replace("duration_s = 10.0", "duration_s = \"ten\"");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("run.duration_s"), "{e}");
    assert_eq!(e.line, Some(5));
    // In the author's words, not Rust's.
    assert!(e.message.contains("expected a number") && !e.message.contains("f64"), "{e}");
}

#[test]
fn unknown_key_names_line_and_field() {
    let src = MIN.replace("[plant]\n", "[plant]\nmass_kgg = 1.0\n");
    let e = err(&src);
    assert_eq!(e.line, Some(line_of(&src, "mass_kgg")), "{e}");
    assert!(e.field.as_deref().unwrap().contains("mass_kgg"), "{e}");
    assert!(e.message.contains("unknown field"), "{e}");
}

#[test]
fn bad_enum_value_is_rejected() {
    let src = MIN.replace("\"hold\"", "\"spiral\"");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.kind"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "spiral")));
}

#[test]
fn missing_reference_table_is_rejected() {
    let src = MIN.replace("\"hold\"", "\"circle\"");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.circle"), "{e}");
}

#[test]
fn missing_required_field_is_named() {
    let src = MIN.replace("window_start_s = 1.0\n", "");
    let e = err(&src);
    assert!(e.field.as_deref().unwrap().ends_with("window_start_s"), "{e}");
}

const CIRCLE: &str = "[reference.circle]\nradius_m = 1.0\nperiod_s = 10.0\nstart_s = 0.0\nramp_s = 2.0\n";

fn line_of(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).expect("needle in source") + 1
}

#[test]
fn another_kinds_table_is_rejected_at_its_line() {
    let src = format!("{}{CIRCLE}[reference.step]\nto_m = [1.0, 2.0]\nstart_s = 1.0\nduration_s = 2.0\n",
        MIN.replace("\"hold\"", "\"circle\""));
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.step"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "[reference.step]")), "{e}");
}

#[test]
fn hold_point_with_another_kind_is_rejected_at_its_line() {
    let src = format!("{}hold_m = [1.0, 2.0]\n{CIRCLE}", MIN.replace("\"hold\"", "\"circle\""));
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.hold_m"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "hold_m")), "{e}");
}

#[test]
fn missing_reference_table_names_the_kind_line() {
    let src = MIN.replace("\"hold\"", "\"figure8\"");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.figure8"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "[reference]")), "{e}");
    assert!(e.message.contains("needs a [reference.figure8] table"), "{e}");
}

#[test]
fn each_kind_parses_into_its_own_path() {
    let c = Config::parse(&MIN.replace("kind = \"hold\"", "kind = \"hold\"\nstart_m = [1.0, 2.0]"), Path::new("t.toml")).unwrap();
    assert_eq!(c.reference.path, ReferencePath::Hold { hold_m: [1.0, 2.0] }, "hold_m defaults to start_m");
    let c = Config::parse(&format!("{}{CIRCLE}", MIN.replace("\"hold\"", "\"circle\"")), Path::new("t.toml")).unwrap();
    assert_eq!(c.reference.path, ReferencePath::Circle(CircleRef { radius_m: 1.0, period_s: 10.0, start_s: 0.0, ramp_s: 2.0 }));
    assert_eq!(c.reference.path.kind(), ReferenceKind::Circle);
}

#[test]
fn bad_value_inside_the_path_table_is_located() {
    let src = format!("{}{}", MIN.replace("\"hold\"", "\"circle\""), CIRCLE.replace("ramp_s = 2.0", "ramp_s = 0.0"));
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("reference.circle.ramp_s"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "ramp_s")), "{e}");
}

#[test]
fn sched_of_names_each_service_its_own_table() {
    let src = format!("{MIN}[sched.rig]\ncpu = 3\npriority = 50\n");
    let c = Config::parse(&src, Path::new("t.toml")).unwrap();
    assert_eq!(c.sched.of(ServiceKind::Rig), &ServiceSched { cpu: CpuSel::Index(3), priority: Some(50) });
    assert_eq!(c.sched.of(ServiceKind::Plant).priority, Some(80));
    assert_eq!(c.sched.of(ServiceKind::Logger).priority, None);
}

#[test]
fn bad_sched_priority_names_the_service() {
    let src = format!("{MIN}[sched.attitude]\npriority = 120\n");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("sched.attitude.priority"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "priority")), "{e}");
}

#[test]
fn the_idle_latency_request_is_auto_by_default_off_or_a_number_and_nothing_else() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    // "auto": 0 on bare metal, none under a hypervisor.
    assert_eq!(c.sched.cpu_dma_latency_us.held_us(), (!sched::virtualized()).then_some(0));
    let at = |v: &str| format!("{MIN}[sched]\ncpu_dma_latency_us = {v}\n");
    assert_eq!(Config::parse(&at("\"off\""), Path::new("t.toml")).unwrap().sched.cpu_dma_latency_us.held_us(), None);
    assert_eq!(Config::parse(&at("25"), Path::new("t.toml")).unwrap().sched.cpu_dma_latency_us.held_us(), Some(25));
    for bad in ["\"none\"", "3000000000"] {
        let src = at(bad);
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some("sched.cpu_dma_latency_us"), "{bad}: {e}");
        assert_eq!(e.line, Some(line_of(&src, "cpu_dma_latency_us")), "{bad}: {e}");
    }
}

#[test]
fn display_is_the_toml_spelling() {
    let spelled = |v: serde_json::Value| v.as_str().map(str::to_string);
    for m in [Mode::Lockstep, Mode::Realtime] {
        assert_eq!(spelled(serde_json::to_value(m).unwrap()), Some(m.to_string()));
    }
    for p in [Profile::Ideal, Profile::Realistic] {
        assert_eq!(spelled(serde_json::to_value(p).unwrap()), Some(p.to_string()));
    }
    for k in [ControllerKind::RiseIi, ControllerKind::Pd] {
        assert_eq!(spelled(serde_json::to_value(k).unwrap()), Some(k.to_string()));
    }
    for k in [ReferenceKind::Hold, ReferenceKind::Step, ReferenceKind::Circle, ReferenceKind::Figure8] {
        assert_eq!(spelled(serde_json::to_value(k).unwrap()).as_deref(), Some(k.as_str()));
    }
}

#[test]
fn a_missing_required_table_is_named() {
    for t in Config::REQUIRED_TABLES {
        let src = if t == "run" {
            MIN.replace("[run]\nduration_s = 10.0\nwindow_start_s = 1.0\n", "")
        } else if t == "reference" {
            MIN.replace("[reference]\nkind = \"hold\"\n", "")
        } else {
            MIN.replace(&format!("[{t}]\n"), "")
        };
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some(t), "{e}");
        // serde itself names `run` and `reference` ("missing field"), which have no defaults.
        assert!(e.message.starts_with("missing"), "{e}");
    }
    // The PD baseline needs its own gains table too.
    let e = err(&MIN.replace("\"rise_ii\"", "\"pd\""));
    assert_eq!(e.field.as_deref(), Some("pd"), "{e}");
}

/// MIN with an MTi rig in HILS, realtime.
fn hils(extra_rig: &str) -> String {
    MIN.replace("[plant]\n", "[plant]\nmode = \"hils\"\n")
        .replace("window_start_s = 1.0\n", "window_start_s = 1.0\nmode = \"realtime\"\n")
        + &format!("[rig]\nbackend = \"xsens\"\nport = \"/dev/ttyUSB0\"\n{extra_rig}")
}

#[test]
fn rig_defaults_leave_the_emulated_backend_and_plant() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert_eq!(c.rig.backend, RigBackend::Emulated);
    assert_eq!(c.plant.mode, PlantMode::Emulated);
    assert_eq!((c.rig.baud, c.rig.rate_hz, c.rig.stale_ticks), (921_600, 400, 1));
    assert_eq!(c.rig.mount_deg, [180.0, 0.0, 0.0]);
    let c = Config::parse(&hils(""), Path::new("t.toml")).unwrap();
    assert!(c.xsens());
    assert_eq!(c.rig.port.as_deref(), Some("/dev/ttyUSB0"));
}

#[test]
fn rig_fields_are_range_checked_and_named() {
    let e = err(&hils("baud = 1000000\n"));
    assert_eq!(e.field.as_deref(), Some("rig.baud"), "{e}");
    assert!(e.message.contains("921600"), "{e}");
    let e = err(&hils("rate_hz = 300\n"));
    assert_eq!(e.field.as_deref(), Some("rig.rate_hz"), "{e}");
    // 100 Hz is 5 ticks between samples: the newest is up to 4 ticks old.
    let e = err(&hils("rate_hz = 100\n"));
    assert_eq!(e.field.as_deref(), Some("rig.stale_ticks"), "{e}");
    assert!(Config::parse(&hils("rate_hz = 100\nstale_ticks = 4\n"), Path::new("t.toml")).is_ok());
    let e = err(&hils("mount_deg = [0.0, nan, 0.0]\n"));
    assert_eq!(e.field.as_deref(), Some("rig.mount_deg[1]"), "{e}");
    let e = err(&hils("config_timeout_ms = 0\n"));
    assert_eq!(e.field.as_deref(), Some("rig.config_timeout_ms"), "{e}");
    let e = err(&hils("").replace("port = \"/dev/ttyUSB0\"\n", ""));
    assert_eq!(e.field.as_deref(), Some("rig.backend"), "{e}");
    assert!(e.message.contains("rig.port"), "{e}");
}

#[test]
fn hils_needs_the_xsens_backend_and_realtime_and_xsens_needs_hils() {
    let e = err(&hils("").replace("backend = \"xsens\"\n", ""));
    assert_eq!(e.field.as_deref(), Some("plant.mode"), "{e}");
    let l = line_of(&hils(""), "mode = \"hils\"");
    assert_eq!(e.line, Some(l), "{e}");
    let e = err(&hils("").replace("mode = \"realtime\"\n", ""));
    assert_eq!(e.field.as_deref(), Some("run.mode"), "{e}");
    assert!(e.message.contains("cannot be lockstepped"), "{e}");
    let e = err(&hils("").replace("mode = \"hils\"\n", ""));
    assert_eq!(e.field.as_deref(), Some("rig.backend"), "{e}");
}

#[test]
fn ground_rates_default_to_every_sample_and_name_a_bad_topic_or_rate() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert_eq!((c.ground.rate_of("plant/truth"), c.ground.client_backlog), (0.0, 1024));
    let src = format!("{MIN}[ground]\nrate_hz = {{ \"plant/truth\" = 50.0, \"/tf\" = 20.0 }}\ndefault_rate_hz = 100.0\n");
    let c = Config::parse(&src, Path::new("t.toml")).unwrap();
    assert_eq!((c.ground.rate_of("plant/truth"), c.ground.rate_of("/tf"), c.ground.rate_of("ctrl/actuator")), (50.0, 20.0, 100.0));
    let src = format!("{MIN}[ground]\nrate_hz = {{ \"plant/truthh\" = 50.0 }}\n");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("ground.rate_hz.plant/truthh"));
    assert_eq!(e.line, Some(line_of(&src, "plant/truthh")), "{e}");
    assert!(e.message.contains("unknown topic") && e.message.contains("plant/truth,"), "{e}");
    // Served topics only: a status topic is not.
    let e = err(&format!("{MIN}[ground]\nrate_hz = {{ \"diag/status/plant\" = 5.0 }}\n"));
    assert_eq!(e.field.as_deref(), Some("ground.rate_hz.diag/status/plant"), "{e}");
    let src = format!("{MIN}[ground]\nrate_hz = {{ \"plant/truth\" = -1.0 }}\n");
    assert!(err(&src).message.contains("must be ≥ 0"));
}

#[test]
fn the_geodetic_origin_defaults_to_ksfo_and_a_bad_origin_or_flightgear_address_is_named() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert_eq!((c.ground.origin.lat_deg, c.ground.origin.lon_deg, c.ground.flightgear.as_deref()), (37.6189, -122.375, None));
    assert_eq!((c.ground.flightgear_rate_hz, c.ground.kml_rate_hz), (60.0, 10.0));
    let src = format!("{MIN}[ground]\norigin = {{ lat_deg = 48.1, lon_deg = 11.5, alt_m = 520.0 }}\nflightgear = \"127.0.0.1:5500\"\n");
    let c = Config::parse(&src, Path::new("t.toml")).unwrap();
    assert_eq!((c.ground.origin.alt_m, c.ground.flightgear.as_deref()), (520.0, Some("127.0.0.1:5500")));
    let src = format!("{MIN}[ground]\norigin = {{ lat_deg = 91.0, lon_deg = 11.5, alt_m = 520.0 }}\n");
    let e = err(&src);
    assert_eq!((e.field.as_deref(), e.line), (Some("ground.origin.lat_deg"), Some(line_of(&src, "origin"))), "{e}");
    let e = err(&format!("{MIN}[ground]\norigin = {{ lat_deg = 1.0, lon_deg = 2.0 }}\n"));
    assert!(e.to_string().contains("alt_m"), "{e}");
    let e = err(&format!("{MIN}[ground]\nflightgear = \"localhost\"\n"));
    assert_eq!(e.field.as_deref(), Some("ground.flightgear"), "{e}");
    let e = err(&format!("{MIN}[ground]\nkml_rate_hz = 0.0\n"));
    assert_eq!(e.field.as_deref(), Some("ground.kml_rate_hz"), "{e}");
}

#[test]
fn log_decimation_names_a_topic_that_is_not_logged_and_the_level_is_bounded() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert_eq!((c.log.zstd_level, c.log.keep_one_in("plant/truth")), (0, 1));
    let src = format!("{MIN}[log]\nzstd_level = 9\ndecimate = {{ \"diag/timing/rig\" = 10 }}\n");
    let c = Config::parse(&src, Path::new("t.toml")).unwrap();
    assert_eq!((c.log.zstd_level, c.log.keep_one_in("diag/timing/rig")), (9, 10));
    let src = format!("{MIN}[log]\ndecimate = {{ \"diag/status/plant\" = 10 }}\n");
    let e = err(&src);
    assert_eq!(e.field.as_deref(), Some("log.decimate.diag/status/plant"), "{e}");
    assert!(e.message.contains("not a logged topic"), "{e}");
    let e = err(&format!("{MIN}[log]\nzstd_level = 25\n"));
    assert_eq!(e.field.as_deref(), Some("log.zstd_level"));
}

#[test]
fn lockstep_yield_is_on_by_default_and_a_bool() {
    let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
    assert!(c.ipc.lockstep_yield);
    let c = Config::parse(&format!("{MIN}[ipc]\nlockstep_yield = false\n"), Path::new("t.toml")).unwrap();
    assert!(!c.ipc.lockstep_yield);
    let e = err(&format!("{MIN}[ipc]\nlockstep_yield = 200\n"));
    assert!(e.to_string().contains("lockstep_yield"), "{e}");
}

#[test]
fn wind_is_off_by_default_and_a_bad_wind_names_its_line_and_field() {
    assert_eq!(Config::parse(MIN, Path::new("t.toml")).unwrap().plant.wind, None);
    let windy = MIN.replace("[position]\n", "[plant.wind]\nmean_m_s = [3.0, 0.0, 0.0]\n[plant.wind.turbulence]\nintensity = \"moderate\"\n[position]\n");
    let c = Config::parse(&windy, Path::new("t.toml")).unwrap();
    assert_eq!(c.plant.wind.as_ref().unwrap().mean_m_s, [3.0, 0.0, 0.0]);
    // Both intensities at once: which one flies is not the reader's guess.
    let both = windy.replace("intensity = \"moderate\"\n", "intensity = \"moderate\"\nsigma_m_s = [1.0, 1.0, 0.5]\n");
    let e = err(&both);
    assert_eq!(e.field.as_deref(), Some("plant.wind.turbulence.intensity"), "{e}");
    assert_eq!(e.line, Some(line_of(&both, "intensity")), "{e}");
    let gust = windy.replace("[position]\n", "[[plant.wind.gust]]\nstart_s = 1.0\nduration_s = 0.0\npeak_m_s = [1.0, 0.0, 0.0]\n[position]\n");
    let e = err(&gust);
    assert_eq!(e.field.as_deref(), Some("plant.wind.gust[0].duration_s"), "{e}");
    assert_eq!(e.line, Some(line_of(&gust, "duration_s = 0.0")), "{e}");
}

#[test]
fn a_comparison_law_needs_its_gains_table_written_out() {
    for (kind, table) in [("px4_cascade", "px4"), ("geometric", "geometric")] {
        let src = MIN.replace("controller = \"rise_ii\"", &format!("controller = \"{kind}\""));
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some(table), "{e}");
        let c = Config::parse(&format!("{src}[{table}]\n"), Path::new("t.toml")).unwrap();
        assert_eq!(c.controller.as_str(), kind);
    }
    let bad = MIN.replace("controller = \"rise_ii\"", "controller = \"px4_cascade\"") + "[px4]\ntilt_max_deg = 95.0\n";
    let e = err(&bad);
    assert_eq!(e.field.as_deref(), Some("px4.tilt_max_deg"), "{e}");
    assert_eq!(e.line, Some(line_of(&bad, "tilt_max_deg")), "{e}");
}
