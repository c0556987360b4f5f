//! config/foxglove-layout.json only plots fields that the logged schemas have.

use kestrel_common::topology::{self, Sample, Topic, TopicVisitor};

/// The field list of a logged topic's schema, from the topology table.
fn fields_of(topic: &str) -> &'static str {
    struct Fields(Option<(&'static str, bool)>);
    impl TopicVisitor for Fields {
        fn visit<T: Sample>(&mut self, t: Topic<T>) {
            self.0 = Some((T::FIELDS, t.logged));
        }
    }
    let mut f = Fields(None);
    topology::visit_named(topic, &mut f);
    match f.0 {
        Some((fields, true)) => fields,
        _ => panic!("the layout names topic {topic}, which the logger does not record"),
    }
}

fn check_path(path: &str) {
    let (topic, rest) = path.split_once('.').unwrap_or((path, ""));
    let fields = fields_of(topic);
    if rest.is_empty() {
        return;
    }
    let name = rest.split('[').next().unwrap();
    let line = fields
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(name))
        .unwrap_or_else(|| panic!("{path}: {topic} has no field {name}"));
    if let Some(idx) = rest.split('[').nth(1) {
        let i: usize = idx.trim_end_matches(']').parse().unwrap();
        let ty = line.split_whitespace().next().unwrap();
        let n: usize = ty.split('[').nth(1).expect("indexing a scalar").trim_end_matches(']').parse().unwrap();
        assert!(i < n, "{path}: index {i} out of {n}");
    }
}

#[test]
fn every_plotted_path_exists_in_the_schemas() {
    let text = std::fs::read_to_string(kestrel_tests::repo_root().join("config/foxglove-layout.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut n = 0;
    for (id, panel) in v["configById"].as_object().unwrap() {
        if let Some(paths) = panel["paths"].as_array() {
            for p in paths {
                check_path(p["value"].as_str().unwrap());
                n += 1;
            }
        }
        if let Some(t) = panel["topicPath"].as_str() {
            check_path(t);
        }
        assert!(text.contains(&format!("\"{id}\"")));
    }
    assert!(n >= 20, "only {n} plotted paths");
}

#[test]
fn the_3d_panel_shows_the_logged_view_and_follows_the_body_frame() {
    let text = std::fs::read_to_string(kestrel_tests::repo_root().join("config/foxglove-layout.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let panel = &v["configById"]["3D!vehicle"];
    // The names the logger and the ground link give the view (kestrel-scene).
    assert_eq!(panel["followTf"], "body");
    assert_eq!(panel["topics"]["/scene"]["visible"], true);
    assert!(panel["transforms"]["frame:world"].is_object());
    assert!(text.contains("\"3D!vehicle\""), "the panel is placed in the layout");
    assert!(serde_json::to_string(&v["layout"]).unwrap().contains("3D!vehicle"));
}
