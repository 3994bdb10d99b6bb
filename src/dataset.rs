//! `trepan dataset`: frames of simulated oracle trials over random eggs and looks, with the
//! network's targets and the drilling area's box. Format: docs/dataset.md.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

use anyhow::{Context, ensure};
use image::{ImageBuffer, Luma, RgbImage};
use trepan::scenario::Scenario;
use trepan_core::method::StopRule;
use trepan_core::perception::Target;
use trepan_core::session::OracleEstimator;
use trepan_net::provenance::DataRange;
use trepan_sim::render::Rendered;
use trepan_sim::trial::{Trial, dataset_trial_seed, trial_seed};

use crate::cli::DatasetArgs;
use crate::files::write_atomically;

/// The completion every point reaches in a trial run to full completion: the paper's descent
/// slows as (1 − c), so a point approaches 1 without reaching it in a finite time.
const FULL_COMPLETION: f64 = 0.98;

/// Side of the training targets (docs/design.md, "Annotation pipeline").
pub const TARGET_SIZE: u32 = 128;

struct Collected {
    images: Vec<serde_json::Value>,
    annotations: Vec<serde_json::Value>,
    wanted: usize,
    error: Option<String>,
}

fn grey16(path: &Path, map: &[f32], size: u32) -> anyhow::Result<()> {
    let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(
        size,
        size,
        map.iter()
            .map(|v| (v.clamp(0.0, 1.0) * 65535.0).round() as u16)
            .collect(),
    )
    .context("target size")?;
    write_atomically(path, |tmp| Ok(img.save(tmp)?))
}

/// Writes frame `id` (`images/`) and, when something is cut, its two targets (`targets/`) and
/// its COCO box into `annotations`; returns the image's `target` entry (null without one).
/// Shared by the simulated set and `trepan dataset import`, so both read alike.
pub fn write_example(
    dir: &Path,
    id: usize,
    rgb: &RgbImage,
    target: Option<&Target>,
    annotations: &mut Vec<serde_json::Value>,
) -> anyhow::Result<serde_json::Value> {
    let file = format!("images/{id:06}.png");
    write_atomically(&dir.join(&file), |tmp| Ok(rgb.save(tmp)?))?;
    let Some(t) = target else {
        return Ok(serde_json::Value::Null);
    };
    let drill = format!("targets/{id:06}_drill.png");
    let completion = format!("targets/{id:06}_completion.png");
    grey16(&dir.join(&drill), &t.drill, t.size)?;
    grey16(&dir.join(&completion), &t.completion, t.size)?;
    let [x, y, w, h] = t.bbox.coco();
    annotations.push(serde_json::json!({
        "id": annotations.len() + 1,
        "image_id": id,
        "category_id": 1,
        "bbox": [x, y, w, h],
        "area": w * h,
        "iscrowd": 0,
    }));
    Ok(serde_json::json!({ "drill": drill, "completion": completion, "size": t.size }))
}

/// The dataset's only COCO category.
pub fn categories() -> serde_json::Value {
    serde_json::json!([{"id": 1, "name": "drilling_area"}])
}

/// The trial a frame comes from.
#[derive(Clone, Copy)]
struct Source {
    trial: u64,
    seed: u64,
    /// Run to full completion (`--full-completion-every`).
    full: bool,
}

fn write_sample(
    dir: &Path,
    id: usize,
    from: Source,
    r: &Rendered,
    points: &[f64],
    c: &mut Collected,
) -> anyhow::Result<()> {
    let rgb = RgbImage::from_raw(r.frame.width, r.frame.height, r.frame.rgb.clone())
        .context("frame size")?;
    let target: Option<Target> = r.labels.training_target(TARGET_SIZE);
    let target = write_example(dir, id, &rgb, target.as_ref(), &mut c.annotations)?;
    c.images.push(serde_json::json!({
        "id": id,
        "file_name": format!("images/{id:06}.png"),
        "width": r.frame.width,
        "height": r.frame.height,
        "trepan": {
            "trial": from.trial,
            "trial_seed": from.seed,
            "full_completion": from.full,
            "time_s": r.frame.time_s,
            "point_completion": points,
            "target": target,
        },
    }));
    Ok(())
}

pub fn run(args: &DatasetArgs) -> anyhow::Result<()> {
    ensure!(
        args.every.is_finite() && args.every > 0.0,
        "--every must be > 0 seconds"
    );
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(seed) = args.seed {
        scenario.trials.seed = seed;
    }
    crate::trial::require_sim(&scenario, "trepan dataset")?;
    // A trial run to full completion: the method's stop rule moved to every point nearly done.
    let full_completion = {
        let mut rules = scenario.method.rules()?;
        rules.stop = Some(StopRule::new(1.0, FULL_COMPLETION)?);
        rules
    };
    for sub in ["images", "targets"] {
        let d = args.out.join(sub);
        std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let collected = Rc::new(RefCell::new(Collected {
        images: Vec::new(),
        annotations: Vec::new(),
        wanted: args.frames as usize,
        error: None,
    }));
    let mut trial_index = args.first_trial;
    let mut adapter = String::new();
    while collected.borrow().images.len() < args.frames as usize {
        let seed = if args.as_batch {
            trial_seed(scenario.trials.seed, trial_index)
        } else {
            dataset_trial_seed(scenario.trials.seed, trial_index)
        };
        let full = args.full_completion_every > 0
            && (trial_index - args.first_trial).is_multiple_of(args.full_completion_every);
        let mut trial = Trial::new(&scenario.sim_scenario(), seed)
            .and_then(|t| {
                if full {
                    t.with_method(full_completion)
                } else {
                    Ok(t)
                }
            })
            .with_context(|| format!("cannot set up trial {trial_index}"))?;
        trial.attach_camera().context("cannot start the camera")?;
        if adapter.is_empty() {
            adapter = trial
                .platform()
                .camera()
                .map(|c| c.adapter().to_owned())
                .unwrap_or_default();
            eprintln!("camera: rendering with {adapter}");
        }
        let sink = collected.clone();
        let dir = args.out.clone();
        let k = trial_index;
        trial.platform_mut().record_every(
            args.every,
            Box::new(move |rendered, points| {
                let mut c = sink.borrow_mut();
                if c.images.len() >= c.wanted || c.error.is_some() {
                    return Ok(());
                }
                let id = c.images.len();
                let from = Source {
                    trial: k,
                    seed,
                    full,
                };
                if let Err(e) = write_sample(&dir, id, from, &rendered, points, &mut c) {
                    c.error = Some(format!("{e:#}"));
                }
                Ok(())
            }),
        );
        trial.run("oracle", &mut OracleEstimator::new(), Vec::new());
        if let Some(e) = collected.borrow_mut().error.take() {
            anyhow::bail!("writing the dataset: {e}");
        }
        trial_index += 1;
    }
    let c = collected.borrow();
    let coco = serde_json::json!({
        "info": {
            "description": "trepan synthetic drilling frames with exact labels",
            "scenario": args.scenario.display().to_string(),
            "scenario_seed": scenario.trials.seed,
            "trials": [args.first_trial, trial_index],
            "streams": if args.as_batch { "batch" } else { "dataset" },
            "full_completion_every": args.full_completion_every,
            "renderer": adapter,
        },
        "images": c.images,
        "annotations": c.annotations,
        "categories": categories(),
    });
    let path = args.out.join("annotations.json");
    write_atomically(&path, |tmp| {
        Ok(std::fs::write(tmp, serde_json::to_vec_pretty(&coco)?)?)
    })?;
    println!(
        "{} frames ({} with a drilling area) from trials {}..{} in {}",
        c.images.len(),
        c.annotations.len(),
        args.first_trial,
        trial_index,
        args.out.display()
    );
    Ok(())
}

/// The scenario, seed and trials a dataset's frames came from, from its `annotations.json`
/// (`trepan dataset` writes them under `info`); `None` for a dataset without them.
pub fn dataset_range(dir: &Path) -> anyhow::Result<Option<DataRange>> {
    let path = dir.join("annotations.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let coco: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let info = &coco["info"];
    let trials = info["trials"].as_array().and_then(|t| match t.as_slice() {
        [a, b] => Some([a.as_u64()?, b.as_u64()?]),
        _ => None,
    });
    Ok(
        match (
            info["scenario"].as_str(),
            info["scenario_seed"].as_u64(),
            trials,
        ) {
            (Some(scenario), Some(seed), Some(trials)) => Some(DataRange {
                scenario: scenario.to_string(),
                seed,
                trials,
            }),
            _ => None,
        },
    )
}
