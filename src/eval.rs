//! `trepan eval`: the trained network on a dataset — mAP at IoU 0.5, MAPE of the completion
//! map, frames per second (definitions: `trepan_net::eval`, docs/network.md).

use anyhow::Context;
use trepan_net::coco;
use trepan_net::data::Dataset;
use trepan_net::eval::evaluate;
use trepan_net::predict::Predictor;
use trepan_net::provenance::{ModelData, Role};

use crate::cli::EvalArgs;
use crate::dataset::dataset_range;

/// Frames timed one by one for the fps figure.
const FPS_FRAMES: usize = 50;

/// Runs the command.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let predictor = Predictor::open(&args.model)?;
    let c = predictor.config();
    let data = Dataset::load(
        &args.data,
        c.input_px,
        c.target_px,
        c.detail_px(),
        args.limit,
    )
    .with_context(|| format!("reading the dataset {}", args.data.display()))?;
    let m = evaluate(&predictor, &data, FPS_FRAMES);
    if args.record_selection {
        record_selection(args)?;
    }
    if let Some(path) = &args.detections {
        let results = coco::results(&m.detections);
        coco::write_results(path, &results)?;
        eprintln!("{} boxes written to {}", results.len(), path.display());
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "map50": m.map50,
                "mape_percent": m.mape_percent,
                "fps": m.fps,
                "by_level": m.by_level,
                "calibration_error": m.calibration_error,
                "reliability": m.reliability,
            })
        );
    } else {
        println!(
            "{} frames ({} with a drilling area), ResNet-{} width {} at {} px",
            m.frames, m.frames_with_area, c.depth, c.width, c.input_px
        );
        println!("mAP@0.5      {:.1}", m.map50);
        println!("MAPE         {:.2} %", m.mape_percent);
        println!("throughput   {:.1} frames/s (one at a time, CPU)", m.fps);
        println!("\ntrue completion   share   MAPE      mean signed error");
        for l in &m.by_level {
            println!(
                "{:.2}–{:.2}        {:5.1} %  {:6.1} %  {:+.3}",
                l.from,
                l.to,
                100.0 * l.share,
                l.mape_percent,
                l.mean_signed_error
            );
        }
        println!(
            "\ncalibration of the groove's pixels (true or read ≥ 5 %): expected calibration error {:.4}",
            m.calibration_error
        );
        println!("reading      pixels     mean reading  mean truth");
        for b in m.reliability.iter().filter(|b| b.count > 0) {
            println!(
                "{:.1}–{:.1}      {:>8}   {:.3}         {:.3}",
                b.low, b.high, b.count, b.mean_reading, b.mean_truth
            );
        }
    }
    Ok(())
}

/// Adds the dataset's trials to the model's data.json as the data it was chosen on.
fn record_selection(args: &EvalArgs) -> anyhow::Result<()> {
    let range = dataset_range(&args.data)?.with_context(|| {
        format!(
            "{} does not say which trials it holds: no selection to record",
            args.data.display()
        )
    })?;
    let mut record = ModelData::read(&args.model)?.unwrap_or_default();
    eprintln!("recorded in {}: selected on {range}", args.model.display());
    record.add(Role::Select, range);
    record.write(&args.model)?;
    Ok(())
}
