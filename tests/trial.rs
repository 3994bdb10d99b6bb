//! Whole simulated trials: the paper's success, its two failure modes, the tilt effect, and
//! determinism.

use serde_json::Value;
use trepan::scenario::Scenario;
use trepan_core::force_window::PassWindow;
use trepan_core::outcome::{Cause, Outcome, RuptureKind, TrialReport};
use trepan_core::session::{
    Agreement, CompletionEstimator, Estimate, EstimatorError, ForceEstimate, ForceEstimator,
    Observation, Observer, OracleEstimator, TickRecord,
};
use trepan_sim::egg::EggParams;
use trepan_sim::trial::Trial;

use crate::{root, stderr, stdout, trepan};

fn paper() -> Scenario {
    Scenario::load(root().join("scenarios/paper-egg.toml")).unwrap()
}

/// The nominal egg: the distributions' centres, untilted, centred, uniform thickness.
fn nominal_egg(tilt_deg: f64) -> EggParams {
    EggParams {
        tilt_y_rad: tilt_deg.to_radians(),
        ..EggParams::nominal()
    }
}

fn run(
    scenario: &Scenario,
    egg: EggParams,
    estimator: &mut dyn CompletionEstimator,
) -> TrialReport {
    let trial = Trial::with_egg(&scenario.sim_scenario(), 1, egg).unwrap();
    trial.run("test", estimator, Vec::new()).0
}

/// The paper's misprediction: finished points read as only partly done.
struct BiasedLow(OracleEstimator, f64);

impl CompletionEstimator for BiasedLow {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let truth = self.0.estimate(observation)?.completion;
        Ok(Estimate::new(truth.iter().map(|c| c * self.1).collect()))
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.0.see_truth(true_completion);
    }
}

#[test]
fn untilted_nominal_egg_succeeds_with_the_oracle() {
    let scenario = paper();
    let report = run(&scenario, nominal_egg(0.0), &mut OracleEstimator::new());
    assert_eq!(report.outcome, Outcome::Success, "{}", report.detail);
    assert!(report.cause.is_none());
    // The nominal membrane is 85 µm thick.
    let tolerance = scenario.sim.membrane_penetration_limit * 85.0;
    assert!(
        report.max_membrane_penetration_um <= tolerance,
        "{} µm",
        report.max_membrane_penetration_um
    );
    // The paper's range: minutes.
    assert!(
        (60.0..3600.0).contains(&report.drilling_time_s),
        "{}",
        report.drilling_time_s
    );
    assert!(report.max_residual_shell_um <= scenario.sim.residual_shell_um);
    assert!(
        report.max_tracking_error_um < 20.0,
        "{}",
        report.max_tracking_error_um
    );
}

#[test]
fn fifty_times_faster_descent_ruptures_the_membrane() {
    let mut scenario = paper();
    scenario.planner.v0_um_per_s *= 50.0;
    let report = run(&scenario, nominal_egg(0.0), &mut OracleEstimator::new());
    assert_eq!(report.outcome, Outcome::Failure);
    assert_eq!(
        report.cause,
        Some(Cause::MembraneRuptured),
        "{}",
        report.detail
    );
    let rupture = report.rupture.expect("where and when");
    assert!(
        (rupture.x_m.hypot(rupture.y_m) - 8e-3).abs() < 0.6e-3,
        "on the circle: {rupture:?}"
    );
    assert!(
        report.detail.contains("penetration") && report.detail.contains('°'),
        "{}",
        report.detail
    );
}

#[test]
fn an_oracle_biased_low_over_drills_and_ruptures_the_membrane() {
    let scenario = paper();
    let report = run(
        &scenario,
        nominal_egg(0.0),
        &mut BiasedLow(OracleEstimator::new(), 0.8),
    );
    assert_eq!(
        report.cause,
        Some(Cause::MembraneRuptured),
        "{}",
        report.detail
    );
    // Lowered on at points already through, the burr presses the membrane (the arm gives
    // way more than the membrane does) until it tears or wears through.
    let rupture = report.rupture.expect("where and when");
    assert!(
        report.max_membrane_penetration_um > scenario.sim.contact_gap_um,
        "{} µm",
        report.max_membrane_penetration_um
    );
    // The exact completion drills the same egg without touching the membrane.
    let exact = run(&scenario, nominal_egg(0.0), &mut OracleEstimator::new());
    assert_eq!(exact.outcome, Outcome::Success, "{}", exact.detail);
    assert!(exact.max_membrane_penetration_um < 1.0);
    assert!(rupture.time_s > 60.0, "{rupture:?}");
}

#[test]
fn a_tilted_egg_takes_longer_and_wears_its_finished_side() {
    // Tilted about the clamp's pivot, the nominal egg's heights along the circle spread
    // (0, 0.9, 1.9 mm): the high side is finished first and rubbed while the low side is cut.
    let scenario = paper();
    let reports: Vec<TrialReport> = [0.0, 4.0, 8.0]
        .iter()
        .map(|&tilt| run(&scenario, nominal_egg(tilt), &mut OracleEstimator::new()))
        .collect();
    for (tilt, r) in [0, 4, 8].iter().zip(&reports) {
        let force = r.force.expect("the force summary");
        println!(
            "tilt {tilt}°: spread {:.2} mm, {:.1} s, wear {:.1} µm, {:?} {:?}: {}",
            r.height_spread_mm().unwrap(),
            r.drilling_time_s,
            force.max_membrane_wear_um,
            r.outcome,
            r.cause,
            r.detail
        );
    }
    let wear = |r: &TrialReport| r.force.unwrap().max_membrane_wear_um;
    let spread = |r: &TrialReport| r.height_spread_mm().unwrap();
    assert!(spread(&reports[0]) < 1e-3);
    assert!(spread(&reports[1]) > 0.5 && spread(&reports[2]) > 1.5);
    assert_eq!(
        reports[0].outcome,
        Outcome::Success,
        "{}",
        reports[0].detail
    );
    assert_eq!(
        reports[1].outcome,
        Outcome::Success,
        "{}",
        reports[1].detail
    );
    assert!(
        wear(&reports[0]) < 1.0,
        "level: the burr never waits on a finished point"
    );
    assert!(wear(&reports[0]) < wear(&reports[1]) && wear(&reports[1]) < wear(&reports[2]));
    assert!(reports[0].drilling_time_s < reports[1].drilling_time_s);
    assert!(reports[1].drilling_time_s < reports[2].drilling_time_s);
    // At 8° the finished side wears through: the paper's tilt failure.
    let rupture = reports[2].rupture.expect("ruptured at 8°");
    assert_eq!(rupture.kind, RuptureKind::Rubbing, "{}", reports[2].detail);
    assert!(rupture.wear_m.unwrap() >= scenario.sim.membrane_wear_limit * 85e-6 * 0.99);
}

/// The JSON of `trepan trial`, without the wall time.
fn trial_json(seed: &str, threads: &str) -> Value {
    let scenario = root().join("scenarios/paper-egg.toml");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trepan"))
        .args([
            "trial",
            scenario.to_str().unwrap(),
            "--perception",
            "oracle",
            "--seed",
            seed,
            "--json",
        ])
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut value: Value = serde_json::from_slice(&out.stdout).unwrap();
    let wall = value.as_object_mut().unwrap().remove("wall_time_s");
    assert!(wall.is_some_and(|w| w.as_f64().unwrap() > 0.0));
    value
}

#[test]
fn same_seed_gives_bit_identical_trials() {
    let first = trial_json("3", "1");
    assert_eq!(first, trial_json("3", "1"));
    assert_eq!(first, trial_json("3", "2"));
    assert_ne!(first["egg"], trial_json("4", "1")["egg"]);
    for key in [
        "outcome",
        "cause",
        "drilling_time_s",
        "max_membrane_penetration_um",
        "egg",
    ] {
        assert!(first.get(key).is_some(), "{key}");
    }
}

/// Counts the ticks it sees and the largest completion they carry.
#[derive(Default)]
struct Counting {
    ticks: u64,
    last_tick: Option<u64>,
    max_completion: f64,
}

impl Observer for Counting {
    fn on_tick(&mut self, record: &TickRecord<'_>) {
        self.ticks += 1;
        self.last_tick = Some(record.tick);
        self.max_completion = record
            .completion
            .iter()
            .fold(self.max_completion, |m, &c| m.max(c));
    }
}

#[test]
fn observers_and_decorators_leave_the_trial_as_it_is() {
    let scenario = paper();
    let plain = {
        let mut r = Trial::new(&scenario.sim_scenario(), 5)
            .unwrap()
            .run("oracle", &mut OracleEstimator::new(), Vec::new())
            .0;
        r.wall_time_s = 0.0;
        r
    };
    let mut counting = Counting::default();
    let mut measured = Agreement::new(Agreement::new(OracleEstimator::new()));
    let (mut watched, _) = Trial::new(&scenario.sim_scenario(), 5)
        .unwrap()
        .run_watching("oracle", &mut measured, vec![&mut counting], |_| {});
    watched.wall_time_s = 0.0;
    assert_eq!(watched, plain);
    // The observer saw every tick, in order, the last one just before the stop rule held.
    let ticks = (plain.drilling_time_s * scenario.planner.control_hz).round() as u64;
    assert_eq!(counting.ticks, ticks);
    assert_eq!(counting.last_tick, Some(ticks - 1));
    assert!(counting.max_completion >= scenario.method.rules().unwrap().stop.unwrap().completion());
    // The oracle agrees with the truth exactly.
    assert_eq!(measured.mean_abs_error().map(|e| e.0), Some(0.0));
}

#[test]
fn trial_cli_names_bad_input() {
    // Every error prints its cause once: the message, then each cause after ": ".
    let once = |text: &str, cause: &str| {
        assert_eq!(
            text.matches(cause).count(),
            1,
            "{cause:?} not once in: {text}"
        );
    };
    let out = trepan(&["trial", "/no/such/scenario.toml", "--perception", "oracle"]);
    assert!(!out.status.success());
    assert_eq!(
        stderr(&out).trim(),
        "error: /no/such/scenario.toml: cannot read scenario: No such file or directory (os error 2)"
    );
    let out = trepan(&["check", "/no/such/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    once(&stderr(&out), "No such file or directory");
    let paper = root().join("scenarios/paper-egg.toml");
    let out = trepan(&[
        "trial",
        paper.to_str().unwrap(),
        "--perception",
        "network",
        "--model",
        "/no/such/model",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("/no/such/model/model.json"),
        "{}",
        stderr(&out)
    );
    once(&stderr(&out), "No such file or directory");
    let out = trepan(&[
        "trial",
        paper.to_str().unwrap(),
        "--perception",
        "oracle",
        "--seed",
        "2",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).starts_with("trial 2 (oracle): "),
        "{}",
        stdout(&out)
    );
}

/// Counts the windows it reads and says every point is half done, surely.
struct CountingForce(std::sync::Arc<std::sync::Mutex<Vec<usize>>>);

impl ForceEstimator for CountingForce {
    fn estimate(&mut self, window: &PassWindow) -> Result<ForceEstimate, EstimatorError> {
        self.0.lock().unwrap().push(window.point);
        Ok(ForceEstimate {
            completion: 0.5,
            std: 1e-3,
        })
    }
}

#[test]
fn a_trepan_trial_gives_each_pass_to_the_force_estimator_and_the_oracle_outweighs_it() {
    let scenario = Scenario::load(root().join("scenarios/paper-egg-trepan.toml")).unwrap();
    let plain = run(&scenario, nominal_egg(2.0), &mut OracleEstimator::new());
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let trial = Trial::with_egg(&scenario.sim_scenario(), 1, nominal_egg(2.0))
        .unwrap()
        .with_force_estimator(Box::new(CountingForce(seen.clone())));
    let with_force = trial.run("test", &mut OracleEstimator::new(), Vec::new()).0;
    // The oracle states no uncertainty: the force model's reading is never weighed in.
    assert_eq!(with_force.outcome, plain.outcome, "{}", with_force.detail);
    assert_eq!(with_force.drilling_time_s, plain.drilling_time_s);
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), with_force.pass_windows.len());
    // Every point passed several times once the surface is known, each window labelled.
    let laps = with_force.drilling_time_s / 25.0;
    assert!(
        seen.len() as f64 > 15.0 * laps,
        "{} windows in {laps:.1} laps",
        seen.len()
    );
    for p in 0..30 {
        assert!(seen.contains(&p), "point {p} never read");
    }
    // The oracle holds a point once its truth reaches the hold completion (a believed
    // breakthrough aside), and a trial ends when every point is held.
    let held = with_force.held.expect("the trepan method holds points");
    assert_eq!(held.points, 30, "{held:?}: {}", with_force.detail);
    let force = with_force.force.expect("the force summary");
    if force.breakthroughs_detected == 0 {
        assert!(
            held.min_true_completion >= scenario.method.rules().unwrap().hold.unwrap().completion,
            "{held:?}"
        );
    }
    assert!(held.mean_true_completion <= 1.0, "{held:?}");
    for w in &with_force.pass_windows {
        let truth = w.truth.expect("the simulator labels its windows");
        assert!((0.0..=1.0).contains(&truth));
        assert_eq!(w.window.features.len(), trepan_core::force_window::BINS);
        assert!(w.window.features.iter().flatten().all(|v| v.is_finite()));
    }
}
