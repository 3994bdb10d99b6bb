//! The recording as rerun reads it back (needs the `rerun` feature).

use std::collections::BTreeSet;

use re_log_encoding::DecoderApp;
use rerun::StoreKind;
use rerun::log::{Chunk, LogMsg};

use crate::{extending, stderr, stdout, trepan, trepan_with_camera};

/// What an .rrd file holds, read with rerun's decoder.
#[derive(Default)]
struct Contents {
    /// Entity paths of the recording.
    entities: BTreeSet<String>,
    /// Entity paths of its blueprint (the layout).
    blueprint: BTreeSet<String>,
    /// Blueprint activations: (make active, make default).
    activations: Vec<(bool, bool)>,
}

fn contents(path: &std::path::Path) -> Contents {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut c = Contents::default();
    for message in DecoderApp::decode_lazy(file) {
        match message.unwrap() {
            LogMsg::ArrowMsg(store, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
                let path = chunk.entity_path().to_string();
                match store.kind() {
                    StoreKind::Blueprint => c.blueprint.insert(path),
                    StoreKind::Recording => c.entities.insert(path),
                };
            }
            LogMsg::BlueprintActivationCommand(a) => {
                c.activations.push((a.make_active, a.make_default))
            }
            _ => {}
        }
    }
    c
}

#[test]
fn a_recorded_network_trial_holds_every_entity() {
    let dir = tempfile::tempdir().unwrap();
    // The paper scenario cut to 12 s of drilling, with the shipped network.
    let scenario = extending(
        dir.path(),
        "short.toml",
        "paper-egg.toml",
        "[sim]\nmax_time_min = 0.2\n",
    );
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
    let c = contents(&rrd);
    let found = c.entities;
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
        "/force/sensor_mn",
        "/force/torque_n_mm",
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
    // The layout: a viewport, its five containers and nine views (the force sensor the
    // ninth), activated and the default.
    assert!(c.blueprint.contains("/viewport"), "{:?}", c.blueprint);
    let views = c
        .blueprint
        .iter()
        .filter(|p| p.starts_with("/view/") && p.matches('/').count() == 2)
        .count();
    assert_eq!(views, 9, "{:?}", c.blueprint);
    let containers = c
        .blueprint
        .iter()
        .filter(|p| p.starts_with("/container/"))
        .count();
    assert_eq!(containers, 5, "{:?}", c.blueprint);
    assert_eq!(c.activations, [(true, true)]);
}

/// A trial recorded for rerun is the same trial as one not recorded (the recording's
/// estimator and observer only read): the same JSON, wall time aside.
#[test]
fn recording_a_trial_changes_nothing_in_it() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = extending(
        dir.path(),
        "short.toml",
        "paper-egg-oracle.toml",
        "[sim]\nmax_time_min = 0.25\n",
    );
    let json = |extra: &[&str]| -> Option<serde_json::Value> {
        let mut args = vec!["trial", scenario.to_str().unwrap(), "--seed", "2", "--json"];
        args.extend_from_slice(extra);
        let out = if extra.is_empty() {
            trepan(&args)
        } else {
            trepan_with_camera(&args)?
        };
        assert!(out.status.success(), "{}", stderr(&out));
        let mut v: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        Some(v)
    };
    let rrd = dir.path().join("t.rrd");
    let Some(recorded) = json(&["--save", rrd.to_str().unwrap()]) else {
        return;
    };
    assert_eq!(recorded, json(&[]).unwrap());
    assert!(std::fs::metadata(&rrd).unwrap().len() > 10_000);
}
