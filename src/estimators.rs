//! The network a command reads, built from a scenario in one place for both backends: the
//! model directory (`--model`, else `[perception] model`) and whether the method reads its
//! completions calibrated.

use std::path::Path;

use anyhow::Context;
use trepan::scenario::Scenario;
use trepan_net::estimator::NetworkEstimator;
use trepan_net::model_dir::ModelDir;

/// The network's model directory: `model`, or else the scenario's `[perception] model`.
pub fn model_dir<'a>(scenario: &'a Scenario, model: Option<&'a Path>) -> anyhow::Result<&'a Path> {
    model
        .or(scenario.perception.model.as_deref())
        .context("the scenario's [perception] names no model")
}

/// The network in `dir` for the scenario's circle, its readings raw.
pub fn open_raw_network(scenario: &Scenario, dir: &Path) -> anyhow::Result<NetworkEstimator> {
    let p = &scenario.planner;
    Ok(ModelDir::new(dir).network(p.radius_mm * 1e-3, p.n_points, false)?)
}

/// The network estimator for the scenario's circle and method, from `model` or else the
/// scenario's `[perception] model`: calibrated where the method's reading filter says so
/// (`[method.reading] calibrated`).
pub fn open_network(scenario: &Scenario, model: Option<&Path>) -> anyhow::Result<NetworkEstimator> {
    let dir = model_dir(scenario, model)?;
    let p = &scenario.planner;
    let calibrated = scenario.method.rules()?.reading.calibrated;
    Ok(ModelDir::new(dir).network(p.radius_mm * 1e-3, p.n_points, calibrated)?)
}
