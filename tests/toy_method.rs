//! A method no preset names, written here and nowhere else: the composition of rules is the
//! whole of what a new method needs (docs/design.md, "Adding a method").

use trepan::scenario::Scenario;
use trepan_core::method::{Hold, MethodRules};
use trepan_core::session::OracleEstimator;
use trepan_sim::egg::EggParams;
use trepan_sim::trial::Trial;

use crate::root;

/// The toy: the paper's descent, with every point held at four fifths done and lifted 20 µm,
/// and drilling over when all are held. It reads no force.
fn hold_at_four_fifths() -> MethodRules {
    MethodRules {
        name: "hold-at-four-fifths",
        stop: None,
        hold: Some(Hold {
            completion: 0.8,
            lift_m: 20e-6,
            compliance_m_per_n: None,
            once_force_settles: false,
        }),
        ..MethodRules::paper()
    }
}

#[test]
fn a_toy_method_from_this_file_alone_drills_a_trial_by_its_rules() {
    let scenario = Scenario::load(root().join("scenarios/paper-egg.toml")).unwrap();
    let toy = hold_at_four_fifths();
    assert!(!toy.needs_force() && toy.can_end());
    let trial = Trial::with_egg(&scenario.sim_scenario(), 1, EggParams::nominal())
        .unwrap()
        .with_method(toy)
        .unwrap();
    let report = trial
        .run("oracle", &mut OracleEstimator::new(), Vec::new())
        .0;
    // Its hold ended the trial, not the time limit: every point held, each once its truth
    // had reached the hold completion (the oracle reads the truth; without force there is no
    // breakthrough to hold a point earlier).
    let held = report
        .held
        .expect("a method with a hold reports its held points");
    assert_eq!(held.points, 30, "{held:?}: {}", report.detail);
    assert!(held.min_true_completion >= 0.8, "{held:?}");
    assert!(
        report.drilling_time_s < scenario.sim.max_time_min * 60.0,
        "{}",
        report.detail
    );
    // It reads no force: no breakthrough detector ran.
    let force = report.force.expect("the simulator reports its sensor");
    assert_eq!(force.breakthroughs_detected, 0);
}
