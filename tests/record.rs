//! `trepan trial --save`: the .rrd file opens with rerun's own decoder and holds the entities
//! docs/recording.md lists.

use std::collections::BTreeSet;

use re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use crate::{root, stderr, trepan_with_camera};

/// Entity paths in an .rrd file, read with rerun's decoder.
fn entities(path: &std::path::Path) -> BTreeSet<String> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut paths = BTreeSet::new();
    for message in DecoderApp::decode_lazy(file) {
        if let LogMsg::ArrowMsg(_, arrow) = message.unwrap() {
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            paths.insert(chunk.entity_path().to_string());
        }
    }
    paths
}

#[test]
fn a_recorded_network_trial_holds_every_entity() {
    let dir = tempfile::tempdir().unwrap();
    // The paper scenario cut to 12 s of drilling, with the shipped network.
    let model = root().join("assets/models/completion-net-frame");
    let text = std::fs::read_to_string(root().join("scenarios/paper-egg.toml"))
        .unwrap()
        .replace("max_time_min = 60.0", "max_time_min = 0.2")
        .replace(
            "model = \"../assets/models/completion-net-frame\"",
            &format!("model = {:?}", model.to_str().unwrap()),
        );
    let scenario = dir.path().join("short.toml");
    std::fs::write(&scenario, text).unwrap();
    let rrd = dir.path().join("trial.rrd");
    let Some(out) = trepan_with_camera(&[
        "trial",
        scenario.to_str().unwrap(),
        "--seed",
        "1",
        "--save",
        rrd.to_str().unwrap(),
    ]) else {
        return;
    };
    assert!(out.status.success(), "{}", stderr(&out));
    let found = entities(&rrd);
    let mut wanted = vec![
        "/world",
        "/world/camera",
        "/world/camera/image",
        "/world/drill_path",
        "/world/drilling",
        "/world/drilling/circle",
        "/world/drilling/spline",
        "/world/drilling/removed",
        "/perception/completion",
        "/perception/drill_mask",
        "/perception/progress_bar",
        "/points/completion",
        "/points/z_um",
        "/events",
    ]
    .into_iter()
    .map(String::from)
    .collect::<Vec<_>>();
    // Every link of the arm: its pose and its geometry from the URDF.
    for link in trepan_core::kinematics::SerialChain::cvr038().links() {
        wanted.push(format!("/world/arm/{link}"));
    }
    wanted.push("/world/arm/J1/visual_0".into());
    let missing: Vec<&String> = wanted.iter().filter(|w| !found.contains(*w)).collect();
    assert!(missing.is_empty(), "missing {missing:?} in {found:?}");
}
