//! `trepan kinematics`: link poses as JSON.

use crate::{stderr, stdout, trepan};

fn pose(args: &[&str]) -> serde_json::Value {
    let out = trepan(args);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("JSON")
}

fn position(v: &serde_json::Value) -> Vec<f64> {
    v["position_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn flange_at_the_check_values() {
    // The flange check values of docs/hardware.md, "The arm".
    let zero = pose(&["kinematics", "--q", "0,0,0,0,0,0", "--link", "J6"]);
    assert_eq!(zero["link"], "J6");
    for (got, want) in position(&zero).iter().zip([-0.0120, -0.0445, 0.5645]) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    let bent = pose(&["kinematics", "--q", "0,0,90,0,90,0", "--link", "J6"]);
    for (got, want) in position(&bent).iter().zip([0.1775, -0.0445, 0.3150]) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    // Flange z axis points down: third column of the rotation is (0, 0, -1).
    let r = bent["rotation"].as_array().unwrap();
    assert!((r[2][2].as_f64().unwrap() + 1.0).abs() < 1e-9);
}

#[test]
fn drill_tip_is_the_default_link() {
    let tip = pose(&["kinematics", "--q", "0,30,100,0,50,0"]);
    assert_eq!(tip["link"], "drill_tip");
    let flange = pose(&["kinematics", "--q", "0,30,100,0,50,0", "--link", "J6"]);
    let (t, f) = (position(&tip), position(&flange));
    assert!(
        (f[2] - t[2] - 0.115).abs() < 1e-9,
        "the tool hangs 115 mm below the flange"
    );
}

#[test]
fn bad_arguments_are_named() {
    for (args, needle) in [
        (&["kinematics", "--q", "0,0,0"][..], "--q has 3 values"),
        (&["kinematics", "--q", "0,0,0,0,0,0", "--link", "J9"], "J9"),
        (&["kinematics", "--q", "0,0,0,0,0,x"], "invalid"),
        (
            &[
                "kinematics",
                "--q",
                "0,0,0,0,0,0",
                "--urdf",
                "/no/such.urdf",
            ],
            "/no/such.urdf",
        ),
    ] {
        let out = trepan(args);
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
}
