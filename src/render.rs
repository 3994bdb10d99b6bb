//! `trepan render`: an oracle trial filmed by the simulated camera, frames and labels to PNG.
//!
//! Per frame `k`: `frame_k.png` (RGB), `completion_k.png` (16-bit grey, completion × 65535),
//! `drill_k.png` (8-bit mask), and one line of `labels.jsonl` with the time, the box of non-zero
//! completion (x0, y0, x1, y1; exclusive ends; COCO's [x, y, w, h] as `bbox_coco`) and the
//! camera model (intrinsics, pose in the arm's base frame).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use trepan::scenario::Scenario;
use trepan_core::session::OracleEstimator;
use trepan_sim::render::Rendered;
use trepan_sim::trial::Trial;

use crate::cli::RenderArgs;
use crate::files::write_atomically;

fn save_png(path: &Path, save: impl FnOnce(&Path) -> image::ImageResult<()>) -> anyhow::Result<()> {
    write_atomically(path, |tmp| Ok(save(tmp)?))
}

/// Writes one rendered frame and its labels into `dir` as number `k`.
pub fn write_frame(
    dir: &Path,
    k: usize,
    r: &Rendered,
    points: &[f64],
    labels: &mut impl Write,
) -> anyhow::Result<()> {
    let (w, h) = (r.frame.width, r.frame.height);
    let rgb = RgbImage::from_raw(w, h, r.frame.rgb.clone()).context("frame size")?;
    save_png(&dir.join(format!("frame_{k:04}.png")), |p| rgb.save(p))?;
    let completion: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(
        w,
        h,
        r.labels
            .completion
            .iter()
            .map(|c| (c.clamp(0.0, 1.0) * 65535.0).round() as u16)
            .collect(),
    )
    .context("label size")?;
    save_png(&dir.join(format!("completion_{k:04}.png")), |p| {
        completion.save(p)
    })?;
    let drill = GrayImage::from_raw(w, h, r.labels.drill.iter().map(|&d| d * 255).collect())
        .context("mask size")?;
    save_png(&dir.join(format!("drill_{k:04}.png")), |p| drill.save(p))?;
    let k_ = &r.frame.camera.intrinsics;
    let pose = r.frame.camera.pose.to_homogeneous();
    let bbox = r.labels.bbox();
    let line = serde_json::json!({
        "index": k,
        "time_s": r.frame.time_s,
        "bbox": bbox.map(|b| [b.x0, b.y0, b.x1, b.y1]),
        "bbox_coco": bbox.map(|b| b.coco()),
        "mean_pixel_completion": mean(&r.labels),
        "point_completion": points,
        "mean_point_completion": points.iter().sum::<f64>() / points.len().max(1) as f64,
        "camera": {
            "width": k_.width, "height": k_.height, "fx": k_.fx, "fy": k_.fy, "cx": k_.cx, "cy": k_.cy,
            "pose_camera_to_base": (0..4).map(|i| (0..4).map(|j| pose[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        },
    });
    writeln!(labels, "{line}")?;
    labels.flush()?;
    Ok(())
}

/// Mean completion over the pixels that show any.
fn mean(labels: &trepan_sim::render::Labels) -> f64 {
    let cut: Vec<f64> = labels
        .completion
        .iter()
        .filter(|&&c| c > 0.0)
        .map(|&c| c as f64)
        .collect();
    if cut.is_empty() {
        0.0
    } else {
        cut.iter().sum::<f64>() / cut.len() as f64
    }
}

pub fn run(args: &RenderArgs) -> anyhow::Result<()> {
    ensure!(
        args.every.is_finite() && args.every > 0.0,
        "--every must be > 0 seconds"
    );
    let scenario = Scenario::load(&args.scenario)?;
    crate::trial::require_sim(&scenario, "trepan render")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut trial = Trial::new(&scenario.sim_scenario(), args.seed)
        .with_context(|| format!("cannot set up trial {}", args.seed))?;
    trial.attach_camera().context("cannot start the camera")?;
    let adapter = trial
        .platform()
        .camera()
        .map(|c| c.adapter().to_owned())
        .unwrap_or_default();
    eprintln!("camera: rendering with {adapter}");
    let dir: PathBuf = args.out.clone();
    let labels_path = dir.join("labels.jsonl");
    let labels = std::io::BufWriter::new(
        std::fs::File::create(&labels_path)
            .with_context(|| format!("cannot write {}", labels_path.display()))?,
    );
    // Shared by the periodic sink and the final frame.
    let written = std::rc::Rc::new(std::cell::RefCell::new((0usize, labels)));
    let sink = written.clone();
    let frames_dir = dir.clone();
    trial.platform_mut().record_every(
        args.every,
        Box::new(move |rendered, points| {
            let (k, labels) = &mut *sink.borrow_mut();
            write_frame(&frames_dir, *k, &rendered, points, labels)
                .map_err(|e| format!("{e:#}"))?;
            *k += 1;
            Ok(())
        }),
    );
    let (report, mut platform) = trial.run("oracle", &mut OracleEstimator::new(), Vec::new());
    // One more frame as the trial ended: the finished groove, not the last multiple of --every.
    let rendered = platform.render().context("cannot render the final frame")?;
    let points = platform.true_completion();
    {
        let (k, labels) = &mut *written.borrow_mut();
        write_frame(&dir, *k, &rendered, &points, labels)?;
        labels.flush()?;
    }
    drop(platform);
    println!(
        "trial {} (oracle): {:?} after {:.1} s; frames in {}",
        report.seed,
        report.outcome,
        report.drilling_time_s,
        args.out.display()
    );
    if report.cause == Some(trepan_core::outcome::Cause::Error) {
        bail!("the trial failed: {}", report.detail);
    }
    Ok(())
}
