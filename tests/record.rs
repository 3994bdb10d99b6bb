//! `trepan trial --save`: with the `rerun` feature, the .rrd file opens with rerun's own
//! decoder, holds the entities `src/record.rs` lists and the layout it sends, and recording
//! changes nothing in the trial; without it, `--save` and `--spawn` are refused, naming the
//! feature, before anything runs or is written.

#[cfg(feature = "rerun")]
mod with_rerun;

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_a_recording_is_refused_naming_it() {
    use crate::{stderr, trepan};
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("out").join("t.rrd");
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-egg-oracle.toml"
    );
    for (flag, named) in [
        (
            vec!["--save", rrd.to_str().unwrap()],
            format!("--save {}", rrd.display()),
        ),
        (vec!["--spawn"], "--spawn".to_string()),
    ] {
        let mut args = vec!["trial", scenario, "--seed", "1"];
        args.extend_from_slice(&flag);
        let out = trepan(&args);
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        let err = stderr(&out);
        assert!(err.contains(&named), "{err}");
        assert!(err.contains("the `rerun` feature"), "{err}");
        assert!(
            out.stdout.is_empty(),
            "nothing ran: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    assert!(!dir.path().join("out").exists(), "nothing was written");
}
