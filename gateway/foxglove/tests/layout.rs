//! The shipped layout (`docs/foxglove/canjoint-layout.json`) plots fields the channels carry: each
//! plot path names a topic of the live view and a property of that topic's JSON Schema, the
//! recording's. A renamed column breaks this test, not the user's layout silently.

use canjoint_gateway::record::{TIMING_TOPIC, cycle_schema, cycle_topic, timing_schema};
use serde_json::Value;

#[test]
fn every_plotted_path_is_a_field_of_its_channels_schema() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/foxglove/canjoint-layout.json"
    );
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let schema = |bytes: Vec<u8>| serde_json::from_slice::<Value>(&bytes).unwrap();
    let topics = [
        (cycle_topic(1), schema(cycle_schema())),
        (TIMING_TOPIC.to_owned(), schema(timing_schema())),
    ];
    let mut plotted = Vec::new();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        for series in panel["paths"].as_array().into_iter().flatten() {
            let value = series["value"].as_str().unwrap();
            let (topic, field) = value.rsplit_once('.').unwrap();
            let (_, schema) = topics
                .iter()
                .find(|(t, _)| t == topic)
                .unwrap_or_else(|| panic!("{id}: {topic} is no channel"));
            assert!(
                schema["properties"].get(field).is_some(),
                "{id}: {field} is no field of {topic}"
            );
            plotted.push(value.to_owned());
        }
    }
    // What the layout is for: q against q_d, q̇, τ_m, the friction estimate against the sim's
    // truth, and the loop's timing.
    let cycle = cycle_topic(1);
    for wanted in [
        format!("{cycle}.q_rad"),
        format!("{cycle}.q_ref_rad"),
        format!("{cycle}.qd_rad_s"),
        format!("{cycle}.tau_m_nm"),
        format!("{cycle}.friction_est_nm"),
        format!("{cycle}.friction_true_nm"),
        format!("{TIMING_TOPIC}.latency_s"),
    ] {
        assert!(
            plotted.contains(&wanted),
            "{wanted} is not plotted: {plotted:?}"
        );
    }
}
