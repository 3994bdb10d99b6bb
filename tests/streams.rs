//! The trials' random streams across the shipped scenarios: methods on the same specimens are
//! paired, other specimen distributions draw other specimens, and a dataset's trials are not a
//! batch's unless asked.

use trepan::scenario::Scenario;
use trepan_sim::specimen::SpecimenParams;
use trepan_sim::streams::Streams;
use trepan_sim::trial::{dataset_trial_seed, trial_seed};

use crate::{root, stderr, trepan_with_camera};

fn draw(scenario: &str, seed: u64) -> SpecimenParams {
    let scenario = Scenario::load(root().join("scenarios").join(scenario)).unwrap();
    let sim = scenario.sim_scenario();
    SpecimenParams::draw(&sim, &Streams::of(&sim, seed))
}

fn egg(scenario: &str, seed: u64) -> trepan_sim::egg::EggParams {
    match draw(scenario, seed) {
        SpecimenParams::Egg(e) => e,
        SpecimenParams::Skull(_) => panic!("{scenario} draws eggs"),
    }
}

#[test]
fn hard_eggs_are_other_eggs_than_paper_eggs_of_the_same_trial() {
    let mut offset_ratios = Vec::new();
    for k in 0..20 {
        let seed = trial_seed(2023, k);
        let (paper, hard) = (egg("paper-egg.toml", seed), egg("hard-egg.toml", seed));
        assert_ne!(paper.length_m, hard.length_m, "trial {k}: the same length");
        assert_ne!(
            paper.breadth_m, hard.breadth_m,
            "trial {k}: the same breadth"
        );
        assert_ne!(
            paper.asymmetry, hard.asymmetry,
            "trial {k}: the same asymmetry"
        );
        offset_ratios.push(hard.offset_x_m / paper.offset_x_m);
    }
    // Not the paper eggs placed further off: their offsets are not one multiple of the paper's
    // (the old single stream gave hard egg k 2.67 times paper egg k's offset).
    let spread = offset_ratios.iter().cloned().fold(f64::MIN, f64::max)
        - offset_ratios.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 1.0, "offset ratios {offset_ratios:?}");
}

#[test]
fn methods_on_the_same_specimens_draw_them_alike() {
    for k in 0..10 {
        let seed = trial_seed(2023, k);
        let paper = draw("paper-egg.toml", seed);
        for method in [
            "paper-egg-trepan.toml",
            "paper-egg-journal.toml",
            "paper-egg-oracle.toml",
        ] {
            assert_eq!(draw(method, seed), paper, "{method}, trial {k}");
        }
        let hard = draw("hard-egg.toml", seed);
        for method in ["hard-egg-trepan.toml", "hard-egg-journal.toml"] {
            assert_eq!(draw(method, seed), hard, "{method}, trial {k}");
        }
        let skull = draw("mouse-skull-paper.toml", seed);
        for method in ["mouse-skull.toml", "mouse-skull-journal.toml"] {
            assert_eq!(draw(method, seed), skull, "{method}, trial {k}");
        }
    }
}

/// Trial `k` of a dataset is another egg than trial `k` of a batch of the same scenario and
/// seed, unless `--as-batch` asks for the batch's.
#[test]
fn a_dataset_draws_other_specimens_than_a_batch_unless_asked() {
    let scenario = root().join("scenarios/paper-egg.toml");
    let dir = tempfile::tempdir().unwrap();
    let mut seeds = Vec::new();
    for (name, extra) in [("own", None), ("as-batch", Some("--as-batch"))] {
        let out = dir.path().join(name);
        let mut args = vec![
            "dataset",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--frames",
            "1",
            "--first-trial",
            "3",
        ];
        args.extend(extra);
        let Some(run) = trepan_with_camera(&args) else {
            return;
        };
        assert!(run.status.success(), "{}", stderr(&run));
        let coco: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("annotations.json")).unwrap()).unwrap();
        let streams = if extra.is_some() { "batch" } else { "dataset" };
        assert_eq!(coco["info"]["streams"], streams);
        let image = &coco["images"][0]["trepan"];
        assert_eq!(image["trial"], 3);
        seeds.push(image["trial_seed"].as_u64().unwrap());
    }
    assert_eq!(
        seeds,
        [dataset_trial_seed(202604, 3), trial_seed(202604, 3)]
    );
    let (own, batch) = (
        egg("paper-egg.toml", seeds[0]),
        egg("paper-egg.toml", seeds[1]),
    );
    assert_ne!(own.length_m, batch.length_m);
    assert_ne!(own.offset_x_m, batch.offset_x_m);
}
