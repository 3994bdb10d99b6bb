//! `trepan train`, `trepan eval` and the network estimator in `trepan trial`.

use std::path::Path;

use trepan::scenario::Scenario;
use trepan_core::session::{CompletionEstimator, Estimate, EstimatorError, Observation};
use trepan_net::estimator::NetworkEstimator;
use trepan_sim::egg::EggParams;
use trepan_sim::render::or_skip_without_adapter;
use trepan_sim::streams::Streams;
use trepan_sim::trial::Trial;

use crate::{LEVEL_AND_CENTRED, extending, root, stderr, stdout, trepan, trepan_with_camera};

/// The shipped model.
fn shipped() -> std::path::PathBuf {
    root().join("assets/models/completion-net-frame")
}

/// `trepan dataset` of the paper scenario into `dir/data` with `args`; `None` where there is no
/// graphics adapter (and none is required).
fn dataset(dir: &Path, args: &[&str]) -> Option<std::path::PathBuf> {
    dataset_of("paper-egg.toml", dir, args)
}

/// As [`dataset`], of `scenarios/NAME`.
fn dataset_of(name: &str, dir: &Path, args: &[&str]) -> Option<std::path::PathBuf> {
    let data = dir.join("data");
    let scenario = root().join("scenarios").join(name);
    let mut all = vec![
        "dataset",
        scenario.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let made = trepan_with_camera(&all)?;
    assert!(made.status.success(), "{}", stderr(&made));
    Some(data)
}

/// `trepan eval` of `model` on `data` with `extra` options; the test fails naming why if it
/// fails.
fn eval(model: &Path, data: &Path, extra: &str) -> String {
    let out = trepan(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        extra,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    stdout(&out)
}

/// `trepan eval --json` of `model` on `data`: its figures.
fn eval_json(model: &Path, data: &Path) -> serde_json::Value {
    serde_json::from_str(eval(model, data, "--json").trim()).unwrap()
}

#[test]
fn train_checkpoints_resumes_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let Some(data) = dataset(dir.path(), &["--frames", "6", "--every", "30"]) else {
        return;
    };
    let model = dir.path().join("model");
    // A small network trained into `out`; the width comes from `extra`.
    let train_into = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--input-px",
            "64",
            "--decoder-channels",
            "4",
            "--batch-size",
            "4",
        ];
        args.extend_from_slice(extra);
        trepan(&args)
    };
    let train = |extra: &[&str]| train_into(&model, &[&["--width", "2"], extra].concat());
    let state = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("state.json")).unwrap()).unwrap()
    };
    // A negative loss weight is refused before anything is written.
    let bad = train(&["--epochs", "1", "--relative-completion-weight=-1"]);
    assert!(!bad.status.success());
    assert!(
        stderr(&bad).contains("relative_completion_weight must be a finite number"),
        "{}",
        stderr(&bad)
    );
    assert!(!model.join("state.json").exists());
    let first = train(&["--epochs", "1"]);
    assert!(first.status.success(), "{}", stderr(&first));
    assert_eq!(state(&model)["epochs_done"], 1);
    for file in ["model.json", "model.bpk", "train.json", "optimizer.bin"] {
        assert!(model.join(file).exists(), "{file}");
    }
    // Its data record names the dataset's scenario, seed and trials.
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("annotations.json")).unwrap()).unwrap();
    let record = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("data.json")).unwrap()).unwrap()
    };
    assert_eq!(record(&model)["train"][0]["trials"], info["info"]["trials"]);
    assert_eq!(
        record(&model)["train"][0]["seed"],
        info["info"]["scenario_seed"]
    );
    // A second run into the same directory must not overwrite it by accident.
    let again = train(&["--epochs", "2"]);
    assert!(!again.status.success());
    assert!(
        stderr(&again).contains("holds a training run"),
        "{}",
        stderr(&again)
    );
    assert_eq!(state(&model)["epochs_done"], 1);
    // Resuming goes on from epoch 1 and keeps the history; the loss may change on the way
    // (here the relative completion term is switched on) and is recorded. A run saved before
    // that knob existed (no such field in its train.json) still resumes.
    let train_json = model.join("train.json");
    let mut saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&train_json).unwrap()).unwrap();
    saved
        .as_object_mut()
        .unwrap()
        .remove("relative_completion_weight")
        .expect("train.json records the relative completion weight");
    std::fs::write(&train_json, saved.to_string()).unwrap();
    let resumed = train(&[
        "--epochs",
        "2",
        "--resume",
        "--relative-completion-weight",
        "1",
    ]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    let s = state(&model);
    assert_eq!(s["epochs_done"], 2);
    assert_eq!(s["history"].as_array().unwrap().len(), 2);
    assert_eq!(s["history"][1]["epoch"], 1);
    assert!(
        s["history"][1]["loss"]["completion"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&train_json).unwrap()).unwrap();
    assert_eq!(config["relative_completion_weight"], 1.0);
    // Another model shape cannot resume this run.
    let other = train(&["--epochs", "3", "--resume", "--width", "4"]);
    assert!(!other.status.success());

    // A new run can start from the trained weights, adding the refinement; a start of
    // another shape is refused before anything is written.
    let refined = dir.path().join("refined");
    let init = ["--epochs", "1", "--init-from", model.to_str().unwrap()];
    let from = |out: &Path, extra: &[&str]| train_into(out, &[&init[..], extra].concat());
    let wrong = from(&refined, &["--width", "4", "--refine-channels", "2"]);
    assert!(!wrong.status.success());
    assert!(
        stderr(&wrong).contains("model.json") && stderr(&wrong).contains("the model to start from"),
        "{}",
        stderr(&wrong)
    );
    assert!(!refined.join("state.json").exists());
    let started = from(&refined, &["--width", "2", "--refine-channels", "2"]);
    assert!(started.status.success(), "{}", stderr(&started));
    // Fine-tuned on the same frames: the parent's record, the range once.
    assert_eq!(record(&refined), record(&model));
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(refined.join("model.json")).unwrap()).unwrap();
    assert_eq!(config["refine_channels"], 2);
    eval_json(&refined, &data);
    // An evaluation that chooses the model records its frames as the model's selection data,
    // once however often it is run.
    assert_eq!(record(&refined)["select"], serde_json::json!([]));
    for _ in 0..2 {
        eval(&refined, &data, "--record-selection");
    }
    assert_eq!(
        record(&refined)["select"],
        serde_json::json!([record(&refined)["train"][0]])
    );
    // The refined run's refinement can go on reading the frame itself under the box.
    let framed = dir.path().join("framed");
    let moved = train_into(
        &framed,
        &[
            "--epochs",
            "1",
            "--init-from",
            refined.to_str().unwrap(),
            "--width",
            "2",
            "--refine-channels",
            "2",
            "--refine-detail",
            "2",
        ],
    );
    assert!(moved.status.success(), "{}", stderr(&moved));
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(framed.join("model.json")).unwrap()).unwrap();
    assert_eq!(config["refine_detail"], 2);
    let figures = |m: &Path| -> (f64, f64) {
        let v = eval_json(m, &data);
        assert!(v["fps"].as_f64().unwrap() > 0.0, "{v}");
        (
            v["map50"].as_f64().unwrap(),
            v["mape_percent"].as_f64().unwrap(),
        )
    };
    // Trained for an epoch or three on six frames, the tiny networks have learnt next to
    // nothing: the shipped model reads the same frames far better, both the box and the
    // completion.
    let (shipped_map, shipped_mape) = figures(&shipped());
    for tiny in [&model, &framed] {
        let (map50, mape) = figures(tiny);
        assert!(
            shipped_map > map50 && shipped_mape < mape,
            "shipped {shipped_map:.1} / {shipped_mape:.1} %, {} {map50:.1} / {mape:.1} %",
            tiny.display()
        );
    }
    assert!(shipped_map >= 50.0, "{shipped_map}");
}

/// The shipped model's figures on a small fixed set (24 frames, one every 30 s, of the paper
/// scenario's dataset trials 100000 on of the validate seed: three eggs, so that the floor's
/// bins are not one egg's; rendered here): pinned, so that a change to the model, the crop, the
/// metrics or the renderer that moves them is seen.
#[test]
fn the_shipped_model_keeps_its_figures_on_a_fixed_set() {
    let dir = tempfile::tempdir().unwrap();
    let set = [
        "--frames",
        "24",
        "--every",
        "30",
        "--first-trial",
        "100000",
        "--seed",
        "202604",
    ];
    let Some(data) = dataset(dir.path(), &set) else {
        return;
    };
    let m = eval_json(&shipped(), &data);
    let (map50, mape) = (
        m["map50"].as_f64().unwrap(),
        m["mape_percent"].as_f64().unwrap(),
    );
    println!("shipped model on the fixed set: mAP@0.5 {map50:.2}, MAPE {mape:.2} %");
    assert!(
        (map50 - PINNED_MAP50).abs() <= 2.0,
        "mAP@0.5 {map50:.2}, pinned {PINNED_MAP50}"
    );
    assert!(
        (mape - PINNED_MAPE).abs() <= 1.0,
        "MAPE {mape:.2} %, pinned {PINNED_MAPE} %"
    );
    // The calibration curve: ten bins of the reading holding every groove pixel, its error a
    // mean gap, and the floor read low (readings of 0.8–0.9 stand for more; docs/network.md).
    let bins = m["reliability"].as_array().unwrap();
    assert_eq!(bins.len(), 10, "{m}");
    let counted: u64 = bins.iter().map(|b| b["count"].as_u64().unwrap()).sum();
    assert!(counted > 10_000, "{counted} groove pixels");
    let ece = m["calibration_error"].as_f64().unwrap();
    assert!(ece > 0.0 && ece < 0.1, "{ece}");
    let high = &bins[8];
    let gap = high["mean_truth"].as_f64().unwrap() - high["mean_reading"].as_f64().unwrap();
    assert!(gap > 0.02, "readings 0.8–0.9: {high}");
}

#[test]
fn the_skull_network_reads_skulls_the_egg_network_cannot() {
    // Frames of skulls no model saw (trials 200000.., off the skull sets' ranges).
    let dir = tempfile::tempdir().unwrap();
    let Some(data) = dataset_of(
        "mouse-skull.toml",
        dir.path(),
        &["--frames", "16", "--every", "6", "--first-trial", "200000"],
    ) else {
        return;
    };
    let figures = |model: &Path| -> (f64, f64) {
        let m = eval_json(model, &data);
        (
            m["map50"].as_f64().unwrap(),
            m["mape_percent"].as_f64().unwrap(),
        )
    };
    let (egg_map, egg_mape) = figures(&shipped());
    let (skull_map, skull_mape) = figures(&root().join("assets/models/completion-net-skull"));
    println!(
        "egg network {egg_map:.1} / {egg_mape:.1} %, skull network {skull_map:.1} / {skull_mape:.1} %"
    );
    // On the held-out test set: the egg network 26.5 / 31.3 %, the skull network 96.7 / 15.5 %
    // (assets/models/completion-net-skull/README.md); 16 frames leave room, not the order.
    assert!(
        skull_map >= egg_map + 20.0,
        "mAP {skull_map} against {egg_map}"
    );
    assert!(
        skull_mape + 5.0 <= egg_mape,
        "MAPE {skull_mape} against {egg_mape}"
    );
    assert!(skull_mape < 25.0, "{skull_mape}");
}

/// The shipped model on the fixed set of [`the_shipped_model_keeps_its_figures_on_a_fixed_set`]
/// (the tolerances there are the spread of a software renderer between Mesa versions, and of
/// a few frames' boxes at the IoU threshold). Re-pinned when the eggs came to be placed in the
/// tilting clamp and the membrane stopped being cut (83.75 / 14.16 % before), and when each
/// trial's draws got streams of their own and the set its own seed and three eggs (87.41 /
/// 14.10 % before): both times the set's frames changed, not the model.
const PINNED_MAP50: f64 = 91.05;
const PINNED_MAPE: f64 = 13.83;

#[test]
fn corrupt_truncated_and_mismatched_weights_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("net");
    std::fs::create_dir(&model).unwrap();
    std::fs::copy(shipped().join("model.json"), model.join("model.json")).unwrap();
    let good = std::fs::read(shipped().join("model.bpk")).unwrap();
    let scenario = root().join("scenarios/paper-egg.toml");
    let weights = model.join("model.bpk");
    let mut mismatched: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shipped().join("model.json")).unwrap()).unwrap();
    mismatched["width"] = serde_json::json!(mismatched["width"].as_u64().unwrap() * 2);
    for (case, bytes) in [
        ("truncated", good[..good.len() / 3].to_vec()),
        ("corrupt", vec![0xA5u8; 2048]),
        ("empty", Vec::new()),
    ] {
        std::fs::write(&weights, &bytes).unwrap();
        let out = trepan(&[
            "trial",
            scenario.to_str().unwrap(),
            "--perception",
            "network",
            "--model",
            model.to_str().unwrap(),
        ]);
        assert!(!out.status.success(), "{case}");
        let e = stderr(&out);
        assert!(
            e.contains("model.bpk") && e.contains("unusable weights"),
            "{case}: {e}"
        );
        assert!(!e.contains("panicked"), "{case}: {e}");
    }
    std::fs::write(&weights, &good).unwrap();
    std::fs::write(model.join("model.json"), mismatched.to_string()).unwrap();
    let out = trepan(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(
        e.contains("model.bpk") && e.contains("unusable weights"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
}

/// The first 30 s of a network-driven trial, through the command line, with the burr starting
/// on the shell's highest point (`start_height_mm = 0`; at the paper's 0.1 mm it first touches
/// after about 40 s): the camera renders, the network reads every frame (5 Hz), and once the
/// groove shows it finds the drilling area.
#[test]
fn network_trial_reads_frames() {
    let dir = tempfile::tempdir().unwrap();
    let delta = format!(
        "[sim]\nmax_time_min = 0.5\n\n[planner]\nstart_height_mm = 0.0\n\n{LEVEL_AND_CENTRED}"
    );
    let scenario = extending(dir.path(), "short.toml", "paper-egg.toml", &delta);
    let Some(out) = trepan_with_camera(&[
        "trial",
        scenario.to_str().unwrap(),
        "--perception",
        "network",
        "--model",
        shipped().to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(report["estimator"], "network");
    assert_eq!(report["cause"], "timeout");
    // 30 s at the scenario's 5 Hz.
    let network = &report["network"];
    let frames = network["frames"].as_u64().unwrap();
    assert!((149..=151).contains(&frames), "{report}");
    let without = network["frames_without_area"].as_u64().unwrap();
    assert!(without <= MAX_FRAMES_BEFORE_THE_CUT_SHOWS, "{report}");
    // Measured 0.013 (the groove is shallow yet, the truth small).
    assert!(
        network["mean_abs_error"].as_f64().unwrap() < 0.03,
        "{report}"
    );
}

/// Frames of seed 0's first 30 s in which the shipped network finds no drilling area: those
/// before the groove shows. Measured 48 (the first 10 s); a network that finds nothing has 151.
const MAX_FRAMES_BEFORE_THE_CUT_SHOWS: u64 = 60;

/// Keeps what the estimator it wraps said at each observation beside the truth.
struct Watched<E> {
    inner: E,
    /// The platform's truth for the next estimate.
    truth: Option<Vec<f64>>,
    seen: Vec<Seen>,
}

/// One observation: the truth at the points, the estimate, and whether it came from a box
/// the network trusted.
struct Seen {
    truth: Vec<f64>,
    estimate: Vec<f64>,
    read: bool,
}

impl<E: CompletionEstimator> CompletionEstimator for Watched<E> {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let c = self.inner.estimate(observation)?;
        self.seen.push(Seen {
            truth: self.truth.take().expect("the simulator's truth"),
            estimate: c.completion.clone(),
            read: self.inner.inspection().is_some_and(|i| i.accepted),
        });
        Ok(c)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.truth = Some(true_completion.to_vec());
        self.inner.see_truth(true_completion);
    }
}

/// The shipped network over the first 40 s of the paper trial of seed 1 (the burr starting on
/// the shell), frame by frame: where the truth shows a cut, the network finds the area and
/// reads the points close to the truth.
#[test]
fn the_network_reads_the_cut_where_there_is_one() {
    let mut scenario = Scenario::load(root().join("scenarios/paper-egg.toml")).unwrap();
    scenario.sim.max_time_min = 40.0 / 60.0;
    scenario.planner.start_height_mm = 0.0;
    // The egg of seed 1, upright and centred: the groove shows all round (on a tilted egg the
    // first arcs are found less often: docs/network.md).
    let sim = scenario.sim_scenario();
    let mut egg = EggParams::draw(&scenario.egg, &Streams::of(&sim, 1));
    (
        egg.tilt_x_rad,
        egg.tilt_y_rad,
        egg.offset_x_m,
        egg.offset_y_m,
    ) = (0.0, 0.0, 0.0, 0.0);
    let mut trial = Trial::with_egg(&sim, 1, egg).unwrap();
    if or_skip_without_adapter(trial.attach_camera()).is_none() {
        return;
    }
    trial.platform_mut().observe_frames(true);
    let net = NetworkEstimator::open(&shipped(), 8e-3, 30).unwrap();
    let mut watched = Watched {
        inner: net,
        truth: None,
        seen: Vec::new(),
    };
    let report = trial.run("network", &mut watched, Vec::new()).0;
    assert_eq!(
        report.cause,
        Some(trepan_core::outcome::Cause::Timeout),
        "{}",
        report.detail
    );
    let cut: Vec<&Seen> = watched
        .seen
        .iter()
        .filter(|s| s.truth.iter().copied().fold(0.0, f64::max) >= 0.2)
        .collect();
    let read: Vec<&&Seen> = cut.iter().filter(|s| s.read).collect();
    let values: usize = read.iter().map(|s| s.truth.len()).sum();
    let error = read
        .iter()
        .flat_map(|s| s.estimate.iter().zip(&s.truth))
        .map(|(c, t)| (c - t).abs())
        .sum::<f64>()
        / values.max(1) as f64;
    println!(
        "{} observations, {} with a cut, {} of them read; mean |c − truth| there {error:.4}",
        watched.seen.len(),
        cut.len(),
        read.len()
    );
    // Measured: 137 observations with a cut, 124 read (91 %), mean error 0.066 there.
    assert!(
        cut.len() >= 120,
        "only {} observations with a cut",
        cut.len()
    );
    assert!(
        read.len() * 100 >= cut.len() * 85,
        "the area was found in {} of {} observations with a cut",
        read.len(),
        cut.len()
    );
    assert!(
        error < 0.08,
        "mean |c − truth| {error:.4} where there is a cut"
    );
}

/// The whole paper trial of seed 1 with the network against the oracle on the same egg
/// (minutes; `scripts/long-tests.sh`). The oracle drills it; the network ends it too, by the
/// stop rule or by over-drilling where it under-reads (the paper's second failure kind), never
/// by the time limit or an error, in about the oracle's time, with its per-point reading
/// close to the truth.
#[test]
#[ignore = "two whole trials, one with the network: minutes; scripts/long-tests.sh runs it"]
fn network_drives_a_whole_trial_close_to_the_oracle() {
    let run = |perception: &str| -> serde_json::Value {
        let out = trepan(&[
            "trial",
            root().join("scenarios/paper-egg.toml").to_str().unwrap(),
            "--seed",
            "1",
            "--perception",
            perception,
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str(stdout(&out).trim()).unwrap()
    };
    let oracle = run("oracle");
    let network = run("network");
    assert_eq!(network["egg"], oracle["egg"], "the same egg");
    assert_eq!(oracle["outcome"], "success", "{oracle}");
    match network["cause"].as_str() {
        None => {}
        Some("membrane_ruptured") => assert_eq!(network["rupture"]["kind"], "penetration"),
        Some(other) => panic!("the network's trial ended by {other}: {network}"),
    }
    let (t_net, t_oracle) = (
        network["drilling_time_s"].as_f64().unwrap(),
        oracle["drilling_time_s"].as_f64().unwrap(),
    );
    assert!(
        (t_net / t_oracle - 1.0).abs() <= 0.2,
        "network {t_net:.1} s against the oracle's {t_oracle:.1} s"
    );
    let error = network["network"]["mean_abs_error"].as_f64().unwrap();
    assert!(error <= 0.1, "{network}");
}

#[test]
fn the_hard_egg_network_under_reads_a_finished_groove_less_than_the_egg_network() {
    // Frames of hard eggs neither model saw (trials 800000.., off the hard sets' ranges).
    let dir = tempfile::tempdir().unwrap();
    let Some(data) = dataset_of(
        "hard-egg-trepan.toml",
        dir.path(),
        &["--frames", "16", "--every", "20", "--first-trial", "800000"],
    ) else {
        return;
    };
    // The share-weighted mean signed error over the groove's pixels whose truth is ≥ 0.8.
    let finished_error = |model: &Path| -> f64 {
        let m = eval_json(model, &data);
        let (mut sum, mut share) = (0.0, 0.0);
        for band in m["by_level"].as_array().unwrap() {
            if band["from"].as_f64().unwrap() >= 0.8 - 1e-9 {
                let s = band["share"].as_f64().unwrap();
                sum += s * band["mean_signed_error"].as_f64().unwrap();
                share += s;
            }
        }
        assert!(share > 0.05, "{m}");
        sum / share
    };
    let egg = finished_error(&shipped());
    let hard = finished_error(&root().join("assets/models/completion-net-hard"));
    println!("truth ≥ 0.8: egg network {egg:+.3}, hard-egg network {hard:+.3}");
    // On the held-out hard test set: 0.8–0.9 −0.044 → −0.016, 0.9–1.0 −0.079 → −0.056
    // (assets/models/completion-net-hard/README.md): a third or more of the under-read gone.
    assert!(
        egg < 0.0,
        "the egg network under-reads a finished groove: {egg}"
    );
    assert!(hard > egg + 0.01, "hard {hard} against egg {egg}");
}

/// `trepan train-force` draws its training and test trials from the seed it is given (a force
/// model to ship learns from the train seed), and from the scenario's own seed otherwise; its
/// metrics say which.
#[test]
fn train_force_draws_its_trials_from_the_seed_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let s = extending(
        dir.path(),
        "s.toml",
        "paper-egg-trepan.toml",
        "[sim]\nmax_time_min = 1.0\n\n[planner]\nstart_height_mm = 0.0\n",
    );
    for (extra, seed) in [(Some("202601"), 202601), (None, 202604)] {
        let out = dir.path().join(format!("force-{seed}"));
        let mut args = vec![
            "train-force",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--trials",
            "1",
            "--test-trials",
            "1",
            "--epochs",
            "1",
            "--jobs",
            "1",
        ];
        if let Some(e) = extra {
            args.extend(["--trials-seed", e]);
        }
        let run = trepan(&args);
        assert!(run.status.success(), "{}", stderr(&run));
        let metrics: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
        assert_eq!(metrics["scenario_seed"], seed, "{metrics}");
    }
}
