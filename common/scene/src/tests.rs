use super::*;
use foxglove::Decode;
use kestrel_common::rotor::MIX;
use kestrel_common::samples::Header;

fn case1() -> Config {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
    kestrel_common::config::Config::load(&root).unwrap()
}

fn truth(k: u64, dt_ns: u64) -> PlantTruth {
    let t = (k * dt_ns) as f64 * 1e-9;
    PlantTruth {
        header: Header { seq: k, stamp_ns: k * dt_ns, pub_mono_ns: 0 },
        pos_m: [t, 2.0 * t, 1.0],
        eta_rad: [0.01, -0.02, 0.3],
        ..Default::default()
    }
}

#[test]
fn quaternion_of_a_pure_yaw_and_a_pure_roll() {
    let q = quaternion_of(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((q.w - h).abs() < 1e-12 && (q.z - h).abs() < 1e-12 && q.x.abs() < 1e-12 && q.y.abs() < 1e-12);
    let q = quaternion_of(&[0.4, 0.0, 0.0]);
    assert!((q.w - 0.2f64.cos()).abs() < 1e-12 && (q.x - 0.2f64.sin()).abs() < 1e-12);
    let q = quaternion_of(&[0.3, -0.7, 2.0]);
    assert!((q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z - 1.0).abs() < 1e-12);
}

#[test]
fn rotors_sit_where_the_mixer_says_they_push() {
    // Roll torque about x is y·f, pitch torque about y is −x·f (z up): the signs of
    // rows τ1 and τ2 of eq. (2) for each rotor.
    for (i, [x, y]) in rotor_positions(0.225).into_iter().enumerate() {
        assert_eq!(y.signum(), MIX[1][i], "rotor {} roll sign", i + 1);
        assert_eq!((-x).signum(), MIX[2][i], "rotor {} pitch sign", i + 1);
        assert!(((x * x + y * y).sqrt() - 0.225).abs() < 1e-12);
    }
}

#[test]
fn rate_gate_passes_one_stamp_per_period_and_restarts_on_a_stamp_that_went_back() {
    let mut g = RateGate::new(50.0);
    let passed: Vec<u64> = (0..100).map(|k| k * 2_000_000).filter(|t| g.pass(*t)).collect();
    assert_eq!(passed.len(), 10);
    assert_eq!(passed[1], 20_000_000);
    assert!(g.pass(0), "a stamp that went back starts the gate again");
    let mut every = RateGate::new(0.0);
    assert!((0..5).all(|k| every.pass(k)));
}

#[test]
fn two_seconds_of_truth_give_the_transform_at_50_hz_and_a_scene_each_second() {
    let cfg = case1();
    let mut view = SceneView::new(&cfg, ViewRates::default());
    let dt = cfg.dt_ns();
    let (mut tfs, mut scenes) = (Vec::new(), Vec::new());
    for k in 0..1000 {
        view.offer(&truth(k, dt), |m, t| match m {
            ViewMessage::Tf(b) => tfs.push((t, FrameTransform::decode(b).unwrap())),
            ViewMessage::Scene(b) => scenes.push((t, SceneUpdate::decode(b).unwrap())),
        });
    }
    assert_eq!(tfs.len(), 100);
    let (t, tf) = &tfs[10];
    assert_eq!(*t, 200_000_000);
    assert_eq!((tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()), (WORLD_FRAME, BODY_FRAME));
    let tr = tf.translation.unwrap();
    assert_eq!((tr.x, tr.y, tr.z), (0.2, 0.4, 1.0));
    let q = tf.rotation.unwrap();
    let want = quaternion_of(&[0.01, -0.02, 0.3]);
    assert_eq!((q.w, q.x, q.y, q.z), (want.w, want.x, want.y, want.z));

    assert_eq!(scenes.len(), 2);
    let ids = |s: &SceneUpdate| s.entities.iter().map(|e| e.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&scenes[0].1), ["airframe", "flown_path", "reference_path"], "the first scene carries the reference");
    assert_eq!(ids(&scenes[1].1), ["airframe", "flown_path"]);
    let air = &scenes[0].1.entities[0];
    assert!(air.frame_locked && air.frame_id == BODY_FRAME);
    assert_eq!((air.cubes.len(), air.cylinders.len()), (5, 4), "a body, four arms, four rotors");
    // The flown path at 10 Hz: 11 points by t = 1 s, the last one the sample's position.
    let flown = &scenes[1].1.entities[1].lines[0].points;
    assert_eq!(flown.len(), 11);
    assert_eq!((flown[10].x, flown[10].y), (1.0, 2.0));
    // The reference: case 1's start point and its whole 140 s at 10 Hz.
    let reference = &scenes[0].1.entities[2].lines[0].points;
    assert_eq!(reference.len(), 1401);
    assert_eq!((reference[0].x, reference[0].y, reference[0].z), (0.0, 0.0, 0.0));
    assert!((reference[1400].z - 1.0).abs() < 1e-9, "z_d holds 1 m at the end");
}

#[test]
fn schemas_are_the_sdks_protobuf_descriptors() {
    let tf = tf_schema();
    assert_eq!((tf.name.as_str(), tf.encoding.as_str()), ("foxglove.FrameTransform", "protobuf"));
    assert!(!tf.data.is_empty());
    assert_eq!(scene_schema().name, "foxglove.SceneUpdate");
}

#[test]
fn a_long_flight_keeps_the_last_two_minutes_of_path_and_a_bounded_reference() {
    let mut cfg = case1();
    cfg.run.duration_s = 3600.0;
    let mut view = SceneView::new(&cfg, ViewRates { scene_hz: 1.0 / 140.0, ..ViewRates::default() });
    let dt = cfg.dt_ns();
    let mut last = None;
    // 150 s of truth at 500 Hz; the scenes of t = 0 and t = 140 s.
    for k in 0..75_000 {
        view.offer(&truth(k, dt), |m, _| {
            if let ViewMessage::Scene(b) = m {
                last = Some(SceneUpdate::decode(b).unwrap());
            }
        });
    }
    let s = last.unwrap();
    let flown = &s.entities[1].lines[0].points;
    assert_eq!(flown.len(), (FLOWN_PATH_S * 10.0) as usize + 2, "the last 120 s at 10 Hz");
    assert!((flown.last().unwrap().x - 140.0).abs() < 1e-9, "the newest point is the scene's");
    assert!((flown[0].x - (140.0 - 120.1)).abs() < 1e-9, "the oldest is 120 s back: {}", flown[0].x);
    // The reference (in the first scene) is sampled at most REFERENCE_POINTS times.
    let mut view = SceneView::new(&cfg, ViewRates::default());
    let mut first = None;
    view.offer(&truth(0, dt), |m, _| {
        if let ViewMessage::Scene(b) = m {
            first = Some(SceneUpdate::decode(b).unwrap());
        }
    });
    assert_eq!(first.unwrap().entities[2].lines[0].points.len(), REFERENCE_POINTS);
}

#[test]
fn the_pacer_keeps_the_average_rate_between_ticks() {
    let mut p = Pacer::new(60.0);
    let passed = (0..5000u64).filter(|k| p.pass(k * 2_000_000)).count();
    assert_eq!(passed, 600, "10 s of 500 Hz ticks at 60 Hz");
    let mut p = Pacer::new(60.0);
    assert!(p.pass(10_000_000_000) && !p.pass(10_002_000_000));
    assert!(p.pass(0), "a stamp that went back starts again");
    assert!(p.pass(60_000_000_000), "and one far ahead");
}

