//! The mouse skull end to end: a trial of `scenarios/mouse-skull.toml` on the skull it draws,
//! its report, and `trepan skull-map`.

use trepan::scenario::Scenario;
use trepan_core::outcome::Outcome;
use trepan_core::session::OracleEstimator;
use trepan_sim::skull::Skull;
use trepan_sim::specimen::{Specimen, SpecimenParams};
use trepan_sim::trial::{Trial, trial_seed};

use crate::{root, stderr, stdout, trepan};

fn mouse_skull() -> Scenario {
    Scenario::load(root().join("scenarios/mouse-skull.toml")).unwrap()
}

#[test]
fn a_skull_trial_drills_the_skull_it_draws_and_reports_it() {
    let scenario = mouse_skull();
    // Trial 0 of the validate seed: a skull on which the oracle's window reaches the dura (on
    // most the hold leaves the last bone and the burr never touches it).
    let trial = Trial::new(&scenario.sim_scenario(), trial_seed(202604, 0)).unwrap();
    let SpecimenParams::Skull(p) = *trial.specimen() else {
        panic!("a mouse_skull scenario draws a skull");
    };
    let (report, platform) = trial.run("oracle", &mut OracleEstimator::new(), Vec::new());
    assert!(report.egg.is_none());
    let s = report.skull.expect("a skull trial reports its skull");
    assert!((s.centre_ml_mm - (p.window_ml_m + p.offset_ml_m) * 1e3).abs() < 1e-9);
    assert!((s.dura_thickness_um - p.dura_thickness_m * 1e6).abs() < 1e-9);
    // The skull as placed under the circle: its spread along the circle is the report's.
    let skull = Skull::new(p);
    let radius = scenario.planner.radius_mm * 1e-3;
    let (lo, hi) = skull.heights_along_circle(radius, 720).unwrap();
    assert!((s.height_spread_mm - (hi - lo) * 1e3).abs() < 1e-9);
    // 2.5 mm lateral the dome leans 15-20° (docs/specimens.md), the roll and pitch aside.
    assert!((12.0..23.0).contains(&s.surface_tilt_deg), "{s:?}");
    // The oracle drills this skull's window through: the burr cut the bone, reached the dura
    // and pressed it (a penetration above zero) without breaking it.
    assert_eq!(report.outcome, Outcome::Success, "{}", report.detail);
    assert_eq!(
        (report.cause, report.rupture.is_none()),
        (None, true),
        "{}",
        report.detail
    );
    assert!(report.removed_volume_mm3 > 0.1, "{}", report.detail);
    assert!(
        report.max_membrane_penetration_um > 0.0,
        "the burr reached the dura: {}",
        report.max_membrane_penetration_um
    );
    assert!(
        report.max_membrane_penetration_um < s.dura_thickness_um,
        "but did not pass through it: {} µm of {} µm",
        report.max_membrane_penetration_um,
        s.dura_thickness_um
    );
    assert!(platform.band().removed_voxels().0 > 0);
    // The JSON names the specimen: a skull, no egg.
    let json = serde_json::to_value(&report).unwrap();
    assert!(json.get("egg").is_none(), "{json}");
    assert!(json["skull"]["bone_thickness_um"].as_f64().unwrap() > 100.0);
}

#[test]
fn the_skull_map_draws_a_skull_and_refuses_an_egg() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map.png");
    let skull = root().join("scenarios/mouse-skull.toml");
    let run = trepan(&[
        "skull-map",
        skull.to_str().unwrap(),
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stdout(&run).contains("bone"), "{}", stdout(&run));
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let egg = root().join("scenarios/paper-egg.toml");
    let refused = trepan(&[
        "skull-map",
        egg.to_str().unwrap(),
        "--out",
        dir.path().join("egg.png").to_str().unwrap(),
    ]);
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("specimen.kind"),
        "{}",
        stderr(&refused)
    );
    assert!(!dir.path().join("egg.png").exists(), "nothing half-written");
}
