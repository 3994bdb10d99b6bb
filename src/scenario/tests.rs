//! The scenario format's tests: parsing, every check, locations, the shipped files.

use super::*;
use trepan_core::method::MethodRules;
use trepan_core::scenario::PerceptionKind;
use trepan_hw::settings::TransportKind;
use trepan_sim::settings::SpecimenKind;

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(text, Path::new("t.toml"), Path::new("/base"))
}

fn edited(from: &str, to: &str) -> String {
    assert!(
        DEFAULT_SCENARIO_TOML.contains(from),
        "{from:?} not in default"
    );
    DEFAULT_SCENARIO_TOML.replacen(from, to, 1)
}

fn problem(text: &str) -> FieldProblem {
    problem_of(parse(text))
}

fn problem_of(parsed: Result<Scenario, ScenarioError>) -> FieldProblem {
    match parsed {
        Err(ScenarioError::Invalid { problems, .. }) => problems[0].clone(),
        other => panic!("expected invalid fields, got {other:?}"),
    }
}

#[test]
fn default_scenario_is_the_papers_experiment() {
    let s = Scenario::default_with_base(Path::new("/base/scenarios"));
    assert_eq!(s.backend, Backend::Sim);
    assert_eq!(s.planner.v0_um_per_s, 6.0);
    assert_eq!(s.planner.radius_mm, 8.0);
    assert_eq!(s.planner.control_hz, 30.0);
    let method = s.method.rules().unwrap();
    assert_eq!(method, MethodRules::paper());
    let stop = method.stop.unwrap();
    assert_eq!((stop.point_fraction(), stop.completion()), (0.8, 0.85));
    assert_eq!(s.trials.count, 20);
    assert_eq!(s.perception.kind, PerceptionKind::Network);
    let params = s.planner.params(method).unwrap();
    assert!((params.period_s - 1.0 / 30.0).abs() < 1e-15);
    assert!((params.radius_m - 8e-3).abs() < 1e-15);
    assert!((params.v0_m_per_s - 6e-6).abs() < 1e-18);
}

#[test]
fn relative_paths_resolve_against_the_scenario_directory() {
    let s = Scenario::default_with_base(Path::new("/base/scenarios"));
    let model = s.perception.model.unwrap();
    assert!(model.starts_with("/base/scenarios"), "{model:?}");
    let abs = edited("model = \"../assets/", "model = \"/abs/");
    let s = parse(&abs).unwrap();
    assert!(s.perception.model.unwrap().starts_with("/abs"));
}

#[test]
fn unknown_field_names_its_path_and_line() {
    let p = problem(&edited("radius_mm =", "radius_cm ="));
    assert!(p.field.starts_with("planner"), "{p:?}");
    assert!(p.message.contains("radius_cm"), "{p:?}");
    let line = DEFAULT_SCENARIO_TOML
        .lines()
        .position(|l| l.starts_with("radius_mm"))
        .unwrap()
        + 1;
    assert_eq!(p.location.map(|l| l.line), Some(line), "{p:?}");
}

#[test]
fn missing_field_is_named() {
    let text: String = DEFAULT_SCENARIO_TOML
        .lines()
        .filter(|l| !l.starts_with("v0_um_per_s"))
        .map(|l| format!("{l}\n"))
        .collect();
    let p = problem(&text);
    assert_eq!(p.field, "planner.v0_um_per_s", "{p:?}");
}

#[test]
fn wrong_type_is_named() {
    let p = problem(&edited("n_points = 30", "n_points = \"thirty\""));
    assert_eq!(p.field, "planner.n_points", "{p:?}");
    assert!(p.location.is_some());
}

#[test]
fn validation_reports_every_problem_with_its_location() {
    let text = edited("radius_mm = 8.0", "radius_mm = -8.0").replacen(
        "preset = \"paper\"",
        "preset = \"paper\"\n[method.stop]\ncompletion = 1.5",
        1,
    );
    let err = parse(&text).unwrap_err();
    let fields: Vec<&str> = err.problems().iter().map(|p| p.field.as_str()).collect();
    assert_eq!(fields, ["planner.radius_mm", "method.stop.completion"]);
    assert!(err.problems().iter().all(|p| p.location.is_some()));
    let shown = err.to_string();
    assert!(shown.contains("t.toml:"), "{shown}");
    assert!(shown.contains("must be > 0, got -8"), "{shown}");
}

#[test]
fn distributions_are_checked() {
    // The tilt's line without its bounds (whatever the calibrated spread is).
    let tilt = DEFAULT_SCENARIO_TOML
        .lines()
        .find(|l| l.starts_with("tilt_x_deg = "))
        .unwrap();
    let unbounded = format!("{} }}", &tilt[..tilt.find(", min").unwrap()]);
    let p = problem(&edited(tilt, &unbounded));
    assert_eq!(p.field, "egg.tilt_x_deg.min", "{p:?}");
    let p = problem(&edited(
        "dist = \"normal\", mean = 57.0, std = 1.5",
        "dist = \"normal\", mean = 57.0, std = -1.5",
    ));
    assert!(p.field.ends_with(".std"), "{p:?}");
    let p = problem(&edited(
        "dist = \"uniform\", min = 0.07, max = 0.1",
        "dist = \"uniform\", min = 0.1, max = 0.07",
    ));
    assert_eq!(p.field, "egg.membrane_thickness_mm.max", "{p:?}");
    let p = problem(&edited(
        "dist = \"uniform\", min = 0.07",
        "dist = \"triangular\", min = 0.07",
    ));
    assert!(p.field.starts_with("egg.membrane_thickness_mm"), "{p:?}");
    assert!(p.message.contains("triangular"), "{p:?}");
}

#[test]
fn the_clamp_and_the_force_sensor_are_checked() {
    let p = problem(&edited("sample_hz = 240.0", "sample_hz = 100.0"));
    assert_eq!(p.field, "sim.force_sensor.sample_hz", "{p:?}");
    assert!(p.message.contains("240"), "{p:?}");
    let p = problem(&edited("clamp_height_mm = 15.0", "clamp_height_mm = 30.0"));
    assert_eq!(p.field, "egg.clamp_height_mm", "{p:?}");
    let p = problem(&edited("shell_poisson = 0.345", "shell_poisson = 0.5"));
    assert_eq!(p.field, "sim.shell_poisson", "{p:?}");
    let p = problem(&edited("contact_gap_um = 10.0", "contact_gap_um = -1.0"));
    assert_eq!(p.field, "sim.contact_gap_um", "{p:?}");
}

#[test]
fn relations_between_fields_are_checked() {
    let p = problem(&edited("radius_mm = 8.0", "radius_mm = 30.0"));
    assert_eq!(p.field, "planner.radius_mm", "{p:?}");
    let p = problem(&edited("perception_hz = 5.0", "perception_hz = 60.0"));
    assert_eq!(p.field, "perception.perception_hz", "{p:?}");
    let text: String = DEFAULT_SCENARIO_TOML
        .lines()
        .filter(|l| !l.starts_with("model"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(problem(&text).field, "perception.model");
}

#[test]
fn controller_gains_are_checked_against_the_control_period() {
    let p = problem(&edited(
        "position_gain_per_s = 10.0",
        "position_gain_per_s = 45.0",
    ));
    assert_eq!(p.field, "controller.position_gain_per_s", "{p:?}");
    assert!(p.location.is_some());
    let text: String = DEFAULT_SCENARIO_TOML
        .lines()
        .take_while(|l| !l.starts_with("[controller]"))
        .chain(
            DEFAULT_SCENARIO_TOML
                .lines()
                .skip_while(|l| !l.starts_with("[perception]")),
        )
        .map(|l| format!("{l}\n"))
        .collect();
    let s = parse(&text).unwrap();
    assert_eq!(s.controller, ControllerConfig::default());
}

#[test]
fn syntax_errors_have_a_location() {
    match parse("[planner\nn_points = 3") {
        Err(ScenarioError::Syntax { location, .. }) => assert_eq!(location.unwrap().line, 1),
        other => panic!("{other:?}"),
    }
}

const REAL: &str = include_str!("../../scenarios/real-cobotta.toml");
/// The shipped scenarios' folder, which `real-cobotta.toml`'s `extends` is relative to.
const SCENARIOS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios");

/// Scenario text read as if it were `scenarios/real-cobotta.toml`.
fn parse_real(text: &str) -> Result<Scenario, ScenarioError> {
    let dir = Path::new(SCENARIOS);
    Scenario::from_toml_str(text, &dir.join("real-cobotta.toml"), dir)
}

fn real_problem(from: &str, to: &str) -> FieldProblem {
    assert!(REAL.contains(from), "{from:?} not in real-cobotta.toml");
    problem_of(parse_real(&REAL.replacen(from, to, 1)))
}

/// The real scenario with `extra` (TOML tables) appended.
fn real_with(extra: &str) -> String {
    format!("{REAL}\n{extra}")
}

#[test]
fn real_backend_is_validated() {
    let s = parse_real(REAL).unwrap();
    let real = s.backend.real().unwrap();
    assert_eq!(real.address.to_string(), "127.0.0.1");
    assert_eq!(real.protocol, TransportKind::Udp);
    // The replay folder resolves against the scenario's directory; [egg] defaults.
    match &real.camera {
        RealCameraConfig::Folder { path, .. } => assert!(path.starts_with(SCENARIOS)),
        other => panic!("{other:?}"),
    }
    assert_eq!(s.egg, Scenario::default_with_base(Path::new("")).egg);
    for (from, to, field) in [
        ("cycle_ms = 8.0", "cycle_ms = 10.0", "backend.real.cycle_ms"),
        ("retries = 3", "retries = 9", "backend.real.retries"),
        (
            "controller_watchdog_ms = 400",
            "controller_watchdog_ms = 50",
            "backend.real.controller_watchdog_ms",
        ),
        (
            "command_deadline_ms = 100.0",
            "command_deadline_ms = 2.0",
            "backend.real.command_deadline_ms",
        ),
        (
            "ext_speed_percent = 20.0",
            "ext_speed_percent = 150.0",
            "backend.real.ext_speed_percent",
        ),
        (
            "depth_limit_mm = 2.0",
            "depth_limit_mm = -1.0",
            "backend.real.depth_limit_mm",
        ),
        (
            "clearance_mm = 10.0",
            "clearance_mm = 0.05",
            "backend.real.clearance_mm",
        ),
        ("fps = 1.5", "fps = 0.0", "backend.real.camera.fps"),
        (
            "estimate_staleness_ms = 1500.0",
            "estimate_staleness_ms = 100.0",
            "backend.real.estimate_staleness_ms",
        ),
    ] {
        let p = real_problem(from, to);
        assert_eq!(p.field, field, "{p:?}");
        assert!(p.location.is_some(), "{p:?}");
    }
    let p = real_problem("address = \"127.0.0.1\"", "address = \"cobotta\"");
    assert!(p.field.contains("address"), "{p:?}");
    let p = real_problem("kind = \"folder\"", "kind = \"webcam\"");
    assert!(p.field.starts_with("backend.real.camera"), "{p:?}");
    let p = problem(&edited("kind = \"sim\"", "kind = \"real\""));
    assert_eq!(p.field, "backend.real", "{p:?}");
}

#[test]
fn empty_document_is_missing_its_sections() {
    let p = problem("");
    assert_eq!(p.field, "backend", "{p:?}");
}

#[test]
fn round_trips_through_serialization() {
    // Every section, the real backend's tagged table included (paths are absolute by then,
    // so they come back as they went).
    for s in [
        Scenario::default_with_base(Path::new("/base")),
        parse_real(REAL).unwrap(),
    ] {
        let text = toml::to_string(&s).unwrap();
        assert_eq!(parse(&text).unwrap(), s, "{text}");
    }
}

#[test]
fn the_backend_table_matches_its_kind() {
    // A simulator with a [backend.real] table is refused: it would be ignored.
    let p = real_problem("kind = \"real\"", "kind = \"sim\"");
    assert_eq!(p.field, "backend", "{p:?}");
    assert!(p.message.contains("kind = \"sim\""), "{p:?}");
    assert!(p.location.is_some(), "{p:?}");
    let s = parse_real(REAL).unwrap();
    assert_eq!(s.backend.name(), "real");
    assert_eq!(
        s.max_time_s(),
        s.backend.real().unwrap().max_time_min * 60.0
    );
}

/// The problem with the reference scenario given `lines` after its `[method]` preset.
fn method_problem(lines: &str) -> FieldProblem {
    problem(&edited(
        "preset = \"paper\"",
        &format!("preset = \"paper\"\n{lines}"),
    ))
}

#[test]
fn a_method_is_read_and_one_that_reads_force_needs_a_sensor() {
    let s = Scenario::from_toml_str(
        &edited("preset = \"paper\"", "preset = \"trepan\""),
        Path::new("x.toml"),
        Path::new("."),
    )
    .unwrap();
    assert_eq!(s.method.rules().unwrap(), MethodRules::trepan());
    let p = problem(&edited("preset = \"paper\"", "preset = \"stereo\""));
    assert_eq!(p.field, "method.preset", "{p:?}");
    assert!(p.message.contains("\"trepan\""), "{p:?}");
    // The old place of the method is refused, not ignored.
    let p = problem(&edited(
        "tool_tilt_deg = 55.0",
        "tool_tilt_deg = 55.0\nmethod = \"trepan\"",
    ));
    assert_eq!(p.field, "planner.method", "{p:?}");
    assert!(p.message.contains("unknown field `method`"), "{p:?}");
    // A knob of a rule the paper's composition does not have is named, at its line.
    let p = method_problem("[method.feed_limit]\nthrust_limit_mn = 150.0");
    assert_eq!(p.field, "method.feed_limit.thrust_limit_mn", "{p:?}");
    assert!(p.message.contains("no feed_limit rule"), "{p:?}");
    assert!(p.location.is_some(), "{p:?}");
    let trepan = |lines: &str| {
        problem(&edited(
            "preset = \"paper\"",
            &format!("preset = \"trepan\"\n{lines}"),
        ))
    };
    for (lines, field) in [
        ("[method.hold]\ncompletion = 1.5", "method.hold.completion"),
        (
            "[method.feed_limit]\nthrust_limit_mn = 0.0",
            "method.feed_limit.thrust_limit_mn",
        ),
        (
            "[method.hold]\ncompliance_um_per_mn = -1.0",
            "method.hold.compliance_um_per_mn",
        ),
        (
            "[method.feed_limit.finish]\nfrom_completion = 1.5\nthrust_limit_mn = 40.0",
            "method.feed_limit.finish.from_completion",
        ),
        (
            "[method.feed_limit.finish]\nfrom_completion = 0.7\nthrust_limit_mn = -40.0",
            "method.feed_limit.finish.thrust_limit_mn",
        ),
        ("[method.stop]\ncompletion = 0.9", "method.stop.completion"),
    ] {
        let p = trepan(lines);
        assert_eq!(p.field, field, "{lines}: {p:?}");
        assert!(p.location.is_some(), "{lines}: {p:?}");
    }
    for bad in ["1", "101"] {
        let p = trepan(&format!("[method.reading]\nmedian_of = {bad}"));
        assert_eq!(p.field, "method.reading.median_of", "{p:?}");
        assert!(p.message.contains(bad), "{p:?}");
    }
    let p = problem(&edited(
        "perception_hz = 5.0",
        "perception_hz = 5.0\nforce_model = \"force-net\"",
    ));
    assert_eq!(p.field, "perception.force_model", "{p:?}");
    assert!(p.message.contains("weigh_force_model"), "{p:?}");
    // The real backend runs a method that reads force only with its sensor configured.
    let journal = "[method]\npreset = \"journal\"\n";
    let p = problem_of(parse_real(&real_with(journal)));
    assert_eq!(p.field, "backend.real.force_sensor", "{p:?}");
    assert!(p.message.contains("force sensor"), "{p:?}");
    let sensor = "[backend.real.force_sensor]\naddress = \"127.0.0.1\"\ncounts_per_n = 1e6\ncounts_per_n_m = 1e6\n";
    let with_sensor = real_with(&format!("{journal}\n{sensor}"));
    let s = parse_real(&with_sensor).unwrap();
    let fs = s.backend.real().unwrap().force_sensor.as_ref().unwrap();
    assert_eq!((fs.port, fs.max_lost), (49152, 10));
    let zero = with_sensor.replace("counts_per_n = 1e6", "counts_per_n = 0.0");
    let p = problem_of(parse_real(&zero));
    assert_eq!(p.field, "backend.real.force_sensor.counts_per_n", "{p:?}");
}

#[test]
fn a_reading_latency_is_the_simulators_and_not_negative() {
    let s = parse(&edited(
        "perception_hz = 5.0",
        "perception_hz = 5.0\nlatency_ms = 300.0",
    ))
    .unwrap();
    assert_eq!(s.perception.latency_ms, 300.0);
    assert_eq!(
        parse(DEFAULT_SCENARIO_TOML).unwrap().perception.latency_ms,
        0.0
    );
    let p = problem(&edited(
        "perception_hz = 5.0",
        "perception_hz = 5.0\nlatency_ms = -1.0",
    ));
    assert_eq!(p.field, "perception.latency_ms", "{p:?}");
    let p = problem_of(parse_real(&real_with("[perception]\nlatency_ms = 300.0\n")));
    assert_eq!(p.field, "perception.latency_ms", "{p:?}");
    assert!(p.message.contains("real backend"), "{p:?}");
}

/// The default scenario drilling a mouse skull through a 3 mm window, with `extra` appended.
fn skull_scenario(extra: &str) -> String {
    format!(
        "{}\n[specimen]\nkind = \"mouse_skull\"\n{extra}",
        edited("radius_mm = 8.0", "radius_mm = 1.5")
    )
}

#[test]
fn the_specimen_is_an_egg_unless_the_scenario_names_a_skull() {
    let egg = parse(DEFAULT_SCENARIO_TOML).unwrap();
    assert_eq!(egg.specimen.kind, SpecimenKind::Egg);
    assert_eq!(egg.skull, None);
    // Left out of a written egg scenario, so that its settings read as before.
    let written = toml::to_string(&egg).unwrap();
    assert!(!written.contains("specimen") && !written.contains("[skull]"));
    let skull = parse(&skull_scenario("")).unwrap();
    assert_eq!(skull.specimen.kind, SpecimenKind::MouseSkull);
    assert_eq!(skull.skull_config(), SkullConfig::default());
    // A partial [skull] keeps the defaults of the fields it leaves out.
    let partial = parse(&skull_scenario("[skull]\nwindow_ap_mm = -1.5\n")).unwrap();
    let s = partial.skull_config();
    assert_eq!(s.window_ap_mm, -1.5);
    assert_eq!(s.window_ml_mm, SkullConfig::default().window_ml_mm);
}

#[test]
fn the_skull_section_is_checked_field_by_field() {
    let text = format!("{DEFAULT_SCENARIO_TOML}\n[skull]\nwindow_ml_mm = 2.5\n");
    let p = problem(&text);
    assert_eq!(p.field, "skull", "{p:?}");
    assert!(p.message.contains("mouse_skull"), "{p:?}");
    let p = problem(&format!(
        "{}\n[specimen]\nkind = \"mouse_skull\"\n",
        DEFAULT_SCENARIO_TOML
    ));
    // The paper's 8 mm circle does not fit on a mouse's dorsal skull.
    assert_eq!(p.field, "skull.window_ml_mm", "{p:?}");
    let p = problem(&skull_scenario("[skull]\nwindow_ml_mm = 1.5\n"));
    assert_eq!(p.field, "skull.window_ml_mm", "{p:?}");
    assert!(p.message.contains("sagittal sinus"), "{p:?}");
    let p = problem(&skull_scenario(
        "[skull]\nsuture_width_um = { dist = \"uniform\", min = 0.0, max = 80.0 }\n",
    ));
    assert!(p.field.starts_with("skull.suture_width_um"), "{p:?}");
    let p = problem(&skull_scenario(
        "[skull]\nparietal_thickness_um = { dist = \"uniform\", min = 50.0, max = 300.0 }\n",
    ));
    assert_eq!(p.field, "skull.parietal_thickness_um", "{p:?}");
    let p = problem(&skull_scenario("[skull]\nbone_poisson = 0.5\n"));
    assert_eq!(p.field, "skull.bone_poisson", "{p:?}");
    let p = problem(&skull_scenario("[skull]\nbone_removal_vs_shell = 0.0\n"));
    assert_eq!(p.field, "skull.bone_removal_vs_shell", "{p:?}");
    let p = problem(&skull_scenario("[skull]\ndura_wear_um_per_mpa_m = -1.0\n"));
    assert_eq!(p.field, "skull.dura_wear_um_per_mpa_m", "{p:?}");
    let p = problem(&skull_scenario("[skull]\ndura_penetration_limit = 0.0\n"));
    assert_eq!(p.field, "skull.dura_penetration_limit", "{p:?}");
    let p = problem(&skull_scenario("[skull]\nmax_thickness_um = 80.0\n"));
    assert_eq!(p.field, "skull.max_thickness_um", "{p:?}");
    let p = problem(&skull_scenario("[skull]\nbregma_lambda = 4.0\n"));
    assert!(p.field.starts_with("skull"), "{p:?}");
    assert!(p.message.contains("bregma_lambda"), "{p:?}");
    let err = parse(&format!(
        "{DEFAULT_SCENARIO_TOML}\n[specimen]\nkind = \"rat_skull\"\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("specimen.kind") && err.contains("rat_skull"),
        "{err}"
    );
}
