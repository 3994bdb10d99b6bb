//! `trepan train`, `trepan eval` and the network estimator in `trepan trial`.

use std::path::Path;

use crate::{root, stderr, stdout, trepan, trepan_with_camera};

/// The shipped model.
fn shipped() -> std::path::PathBuf {
    root().join("assets/models/completion-net-frame")
}

#[test]
fn train_checkpoints_resumes_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let scenario = root().join("scenarios/paper-egg.toml");
    let Some(made) = trepan_with_camera(&[
        "dataset",
        scenario.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
        "--frames",
        "6",
        "--every",
        "30",
    ]) else {
        return;
    };
    assert!(made.status.success(), "{}", stderr(&made));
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
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(refined.join("model.json")).unwrap()).unwrap();
    assert_eq!(config["refine_channels"], 2);
    let eval_json = |m: &Path| {
        let out = trepan(&[
            "eval",
            "--model",
            m.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        out
    };
    eval_json(&refined);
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
    let m: serde_json::Value = serde_json::from_str(stdout(&eval_json(&framed)).trim()).unwrap();
    assert!((0.0..=100.0).contains(&m["map50"].as_f64().unwrap()), "{m}");

    let eval = eval_json(&model);
    let m: serde_json::Value = serde_json::from_str(stdout(&eval).trim()).unwrap();
    let map50 = m["map50"].as_f64().unwrap();
    assert!((0.0..=100.0).contains(&map50), "{m}");
    assert!(m["fps"].as_f64().unwrap() > 0.0, "{m}");
    assert!(m.get("mape_percent").is_some(), "{m}");
}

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

/// A few seconds of a network-driven trial: the camera renders, the network reads every frame.
#[test]
fn network_trial_reads_frames() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/paper-egg.toml"))
        .unwrap()
        .replace("max_time_min = 60.0", "max_time_min = 0.05");
    assert!(text.contains("max_time_min = 0.05"));
    let scenario = dir.path().join("short.toml");
    std::fs::write(&scenario, text).unwrap();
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
    // 3 s at the scenario's 5 Hz.
    let frames = report["network"]["frames"].as_u64().unwrap();
    assert!((14..=16).contains(&frames), "{report}");
    assert!(
        report["network"]["mean_abs_error"].as_f64().unwrap() < 0.15,
        "{report}"
    );
}

/// The whole paper trial with the network (minutes): `cargo test --release -- --ignored network_drives`.
#[test]
#[ignore = "a whole network trial takes minutes; run with --ignored"]
fn network_drives_a_whole_trial_close_to_the_oracle() {
    let out = trepan(&[
        "trial",
        root().join("scenarios/paper-egg.toml").to_str().unwrap(),
        "--seed",
        "1",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(report["estimator"], "network");
    let error = report["network"]["mean_abs_error"].as_f64().unwrap();
    assert!(error <= 0.15, "{report}");
}
