//! `trepan trial --save FILE.rrd` / `--spawn`: one trial logged to rerun on one timeline of sim
//! time (`sim_time`).
//!
//! Entities (world = the arm's base frame, z up):
//! - `world/arm/<link>`: each link's pose; `…/visual_<k>`: its URDF geometry, logged once.
//! - `world/camera`: the camera's pose with its pinhole; `world/camera/image`: the frame.
//! - `world/drill_path`: the burr centre's path so far.
//! - `world/drilling`: the drilling frame; under it `spline` (the planned path), `removed`
//!   (the band's removed voxels) and `rupture` (where the membrane broke).
//! - `perception/completion`, `perception/drill_mask`: the network's crops (a heatmap and the
//!   mask); `perception/progress_bar`: the bar of completion around the circle, as an image.
//! - `points/completion` and `points/z_um`: c_i and z_i, one series per point (in order i).
//! - `force/sensor_mn` and `force/torque_n_mm`: the force/torque sensor's samples (x, y, z of
//!   the sensor frame, the drill axis along z), every sample the platform gave.
//! - `events`: the outcome and other text events.
//!
//! The recording carries its layout ([`layout`]), so the viewer opens on it: the camera image
//! beside the network's completion heatmap and drill mask, the 3D world with the arm and the
//! groove, the points' completion and depth, and the events.

use anyhow::Context;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rerun::RecordingStream;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, TextLogView,
    TimeSeriesView, Vertical,
};
use trepan_core::kinematics::SerialChain;
use trepan_core::outcome::TrialReport;
use trepan_core::session::{
    CompletionEstimator, Estimate, EstimatorError, Inspection, Observation, Observer, TickRecord,
};
use trepan_core::spline::{ClosedSpline, SplineKind};
use trepan_net::estimator::BAR_BINS;
use trepan_sim::platform::SimPlatform;

use crate::trial_log::{Sink, TrialLog};

/// The timeline everything is logged on.
const TIMELINE: &str = "sim_time";

/// A rerun recording of one trial.
pub struct Recording {
    rec: RecordingStream,
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn transform(pose: &Isometry3<f64>) -> rerun::Transform3D {
    let q = pose.rotation.quaternion();
    rerun::Transform3D::from_translation_rotation(
        f32x3(&pose.translation.vector),
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    )
}

/// A "hot" colour map: black, red, yellow, white over [0, 1].
fn hot(v: f64) -> [u8; 3] {
    let v = v.clamp(0.0, 1.0) * 3.0;
    let c = |x: f64| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(v), c(v - 1.0), c(v - 2.0)]
}

/// How an image is compressed in the recording.
#[derive(Clone, Copy)]
enum Codec {
    /// Camera frames (noisy: PNG would barely shrink them).
    Jpeg,
    /// Maps and bars (flat regions: lossless and small).
    Png,
}

/// An RGB image compressed for the recording.
fn encoded(
    rgb: &[u8],
    width: u32,
    height: u32,
    codec: Codec,
) -> anyhow::Result<rerun::EncodedImage> {
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    let kind = image::ExtendedColorType::Rgb8;
    let media = match codec {
        Codec::Jpeg => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 75)
                .write_image(rgb, width, height, kind)?;
            rerun::components::MediaType::jpeg()
        }
        Codec::Png => {
            image::codecs::png::PngEncoder::new(&mut bytes)
                .write_image(rgb, width, height, kind)?;
            rerun::components::MediaType::png()
        }
    };
    Ok(rerun::EncodedImage::new(bytes).with_media_type(media))
}

/// The viewer's layout for a trial: on the left what the camera and the network see (the
/// image over the completion heatmap, the drill mask and the progress bar), on the right the
/// 3D world over the points' plots and the events.
pub fn layout() -> Blueprint {
    let camera = Vertical::new([
        ContainerLike::from(Spatial2DView::new("camera").with_origin("/world/camera/image")),
        Horizontal::new([
            ContainerLike::from(
                Spatial2DView::new("completion (network)").with_origin("/perception/completion"),
            ),
            Spatial2DView::new("drill mask (network)")
                .with_origin("/perception/drill_mask")
                .into(),
        ])
        .into(),
        Spatial2DView::new("progress bar")
            .with_origin("/perception/progress_bar")
            .into(),
    ])
    .with_row_shares([3.0, 2.0, 0.6]);
    let world = Vertical::new([
        ContainerLike::from(
            Spatial3DView::new("world")
                .with_origin("/world")
                .with_contents(["$origin/**"]),
        ),
        Horizontal::new([
            ContainerLike::from(
                TimeSeriesView::new("completion c_i").with_origin("/points/completion"),
            ),
            TimeSeriesView::new("depth z_i (µm)")
                .with_origin("/points/z_um")
                .into(),
            TimeSeriesView::new("force sensor (mN)")
                .with_origin("/force/sensor_mn")
                .into(),
        ])
        .into(),
        TextLogView::new("events").with_origin("/events").into(),
    ])
    .with_row_shares([3.0, 2.0, 0.8]);
    Blueprint::new(Horizontal::new([camera.into(), world.into()]).with_column_shares([2.0, 3.0]))
        .with_auto_views(false)
}

impl Recording {
    /// Opens the sink; the recording starts with its [`layout`].
    pub fn open(sink: Sink<'_>) -> anyhow::Result<Self> {
        let builder = rerun::RecordingStreamBuilder::new("trepan")
            .send_properties(false)
            .with_blueprint(layout());
        let rec = match sink {
            Sink::File(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("cannot create {}", dir.display()))?;
                }
                builder
                    .save(path)
                    .with_context(|| format!("cannot write the recording {}", path.display()))?
            }
            Sink::Spawn => builder.spawn().context(
                "cannot start the rerun viewer (install it with `pip install rerun-sdk==0.36.3` or `cargo install rerun-cli@0.36.3 --locked`, or use --save FILE.rrd)",
            )?,
        };
        Ok(Self { rec })
    }
}

impl TrialLog for Recording {
    /// What stays for the whole trial: the axes, the arm's geometry from its URDF, the
    /// drilling frame and its circle.
    fn log_setup(
        &self,
        urdf: &str,
        drilling_frame: &Isometry3<f64>,
        radius_m: f64,
    ) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let robot = urdf_rs::read_from_string(urdf).context("the arm's URDF")?;
        for link in &robot.links {
            for (k, visual) in link.visual.iter().enumerate() {
                let path = format!("world/arm/{}/visual_{k}", link.name);
                let o = &visual.origin;
                let pose = Isometry3::from_parts(
                    Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
                    UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
                );
                rec.log_static(path.as_str(), &transform(&pose))?;
                let grey = rerun::Color::from_rgb(200, 200, 205);
                match &visual.geometry {
                    urdf_rs::Geometry::Cylinder { radius, length } => rec.log_static(
                        path.as_str(),
                        &rerun::Cylinders3D::from_lengths_and_radii(
                            [*length as f32],
                            [*radius as f32],
                        )
                        .with_colors([grey]),
                    )?,
                    urdf_rs::Geometry::Sphere { radius } => rec.log_static(
                        path.as_str(),
                        &rerun::Ellipsoids3D::from_radii([*radius as f32])
                            .with_colors([rerun::Color::from_rgb(220, 180, 60)]),
                    )?,
                    urdf_rs::Geometry::Box { size } => rec.log_static(
                        path.as_str(),
                        &rerun::Boxes3D::from_sizes([[
                            size[0] as f32,
                            size[1] as f32,
                            size[2] as f32,
                        ]])
                        .with_colors([grey]),
                    )?,
                    // Meshes and capsules are not in trepan's URDF.
                    _ => {}
                }
            }
        }
        // The base link is the world frame.
        rec.log_static("world/arm/base_link", &transform(&Isometry3::identity()))?;
        rec.log_static("world/drilling", &transform(drilling_frame))?;
        let circle: Vec<[f32; 3]> = (0..=360)
            .map(|k| {
                let a = (k as f64).to_radians();
                [
                    (radius_m * a.cos()) as f32,
                    (radius_m * a.sin()) as f32,
                    0.0,
                ]
            })
            .collect();
        rec.log_static(
            "world/drilling/circle",
            &rerun::LineStrips3D::new([circle])
                .with_radii([2e-5f32])
                .with_colors([rerun::Color::from_rgb(80, 160, 255)]),
        )?;
        Ok(())
    }

    /// The band's removed voxels (every `stride`-th, to keep the file small), drilling frame.
    fn log_band(&self, platform: &SimPlatform, stride: usize) -> anyhow::Result<()> {
        self.rec
            .set_duration_secs(TIMELINE, trepan_core::session::Platform::time_s(platform));
        let centres = platform.band().removed_voxel_centres();
        let points: Vec<[f32; 3]> = centres
            .iter()
            .step_by(stride.max(1))
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        self.rec.log(
            "world/drilling/removed",
            &rerun::Points3D::new(points)
                .with_radii([1e-5f32])
                .with_colors([rerun::Color::from_rgb(240, 220, 170)]),
        )?;
        Ok(())
    }

    /// The outcome as an event at the end of the trial, and where the membrane broke.
    fn log_outcome(&self, report: &TrialReport) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_duration_secs(TIMELINE, report.drilling_time_s);
        let (level, text) = match report.cause {
            None => (
                rerun::TextLogLevel::INFO,
                format!("success: {}", report.detail),
            ),
            Some(cause) => (
                rerun::TextLogLevel::ERROR,
                format!("{}: {}", cause.name(), report.detail),
            ),
        };
        rec.log("events", &rerun::TextLog::new(text).with_level(level))?;
        if let Some(r) = &report.rupture {
            rec.log(
                "world/drilling/rupture",
                &rerun::Points3D::new([[r.x_m as f32, r.y_m as f32, 0.0]])
                    .with_radii([2e-4f32])
                    .with_colors([rerun::Color::from_rgb(255, 0, 0)]),
            )?;
        }
        Ok(())
    }

    /// Waits until everything is written.
    fn close(self: Box<Self>) -> anyhow::Result<()> {
        self.rec
            .flush_blocking()
            .context("cannot finish the recording")?;
        Ok(())
    }

    /// An observer of the loop that logs into this recording: the circle of `radius_m`, the
    /// planner's spline of `kind`, the arm of `chain`.
    fn observer(
        &self,
        radius_m: f64,
        kind: SplineKind,
        chain: SerialChain,
    ) -> Box<dyn Observer + '_> {
        Box::new(TickLogger {
            rec: &self.rec,
            chain,
            radius_m,
            kind,
            path: Vec::new(),
        })
    }

    /// Wraps `inner` so that every estimate also logs its camera frame and what the
    /// estimator saw ([`CompletionEstimator::inspection`]); the estimates pass unchanged.
    fn estimator<'a>(
        &'a self,
        inner: Box<dyn CompletionEstimator + 'a>,
    ) -> Box<dyn CompletionEstimator + 'a> {
        Box::new(RecordedEstimator {
            rec: &self.rec,
            inner,
        })
    }
}

/// Logs the tick records: scalars per point, the arm, the planned spline, the drill's path.
struct TickLogger<'a> {
    rec: &'a RecordingStream,
    chain: SerialChain,
    radius_m: f64,
    kind: SplineKind,
    path: Vec<[f32; 3]>,
}

/// Ticks between logs of the slower-changing things (at 30 Hz: 10 Hz and 1 Hz).
const ARM_EVERY: u64 = 3;
const PATH_EVERY: u64 = 30;

impl TickLogger<'_> {
    fn log(&mut self, r: &TickRecord<'_>) -> anyhow::Result<()> {
        let rec = self.rec;
        rec.set_duration_secs(TIMELINE, r.time_s);
        let tip = self.chain.forward(r.joint_positions)?;
        self.path.push(f32x3(&tip.translation.vector));
        if !r.tick.is_multiple_of(ARM_EVERY) {
            return Ok(());
        }
        // One entity per quantity with a series per point: 60 entities would make a chunk
        // each per flush and multiply the file.
        rec.log(
            "points/completion",
            &rerun::Scalars::new(r.completion.iter().copied()),
        )?;
        rec.log(
            "points/z_um",
            &rerun::Scalars::new(r.depths.iter().map(|z| z * 1e6)),
        )?;
        for (link, pose) in self.chain.link_poses(r.joint_positions)? {
            rec.log(format!("world/arm/{link}"), &transform(&pose))?;
        }
        if r.tick.is_multiple_of(PATH_EVERY) {
            let spline = ClosedSpline::new(self.kind, r.depths)?;
            let planned: Vec<[f32; 3]> = (0..=720)
                .map(|k| {
                    let a = (k as f64 * 0.5).to_radians();
                    let p = Point3::new(
                        self.radius_m * a.cos(),
                        self.radius_m * a.sin(),
                        spline.eval(a),
                    );
                    [p.x as f32, p.y as f32, p.z as f32]
                })
                .collect();
            rec.log(
                "world/drilling/spline",
                &rerun::LineStrips3D::new([planned])
                    .with_radii([1e-5f32])
                    .with_colors([rerun::Color::from_rgb(40, 200, 80)]),
            )?;
            rec.log(
                "world/drill_path",
                &rerun::LineStrips3D::new([self.path.clone()])
                    .with_radii([5e-6f32])
                    .with_colors([rerun::Color::from_rgb(255, 120, 40)]),
            )?;
        }
        Ok(())
    }
}

impl Observer for TickLogger<'_> {
    fn on_tick(&mut self, record: &TickRecord<'_>) {
        // A recording that cannot be written must not change the trial: report once, go on.
        if let Err(e) = self.log(record) {
            static WARNED: std::sync::Once = std::sync::Once::new();
            WARNED.call_once(|| eprintln!("warning: recording: {e:#}"));
        }
    }
}

/// An estimator that also logs the camera frame, what its inner estimator saw (crops and
/// progress bar) and the bar of its estimate.
struct RecordedEstimator<'a, E> {
    rec: &'a RecordingStream,
    inner: E,
}

impl<E: CompletionEstimator> RecordedEstimator<'_, E> {
    fn log(&self, observation: &Observation, c: &[f64]) -> anyhow::Result<()> {
        let rec = self.rec;
        rec.set_duration_secs(TIMELINE, observation.time_s);
        if let Some(frame) = &observation.frame {
            let k = &frame.camera.intrinsics;
            rec.log("world/camera", &transform(&frame.camera.pose))?;
            // Column-major K.
            let pinhole = rerun::Pinhole::new([
                [k.fx as f32, 0.0, 0.0],
                [0.0, k.fy as f32, 0.0],
                [k.cx as f32, k.cy as f32, 1.0],
            ])
            .with_resolution([frame.width as f32, frame.height as f32])
            .with_image_plane_distance(0.02f32);
            rec.log("world/camera/image", &pinhole)?;
            // JPEG: raw frames would make a three-minute trial a quarter of a gigabyte.
            rec.log(
                "world/camera/image",
                &encoded(&frame.rgb, frame.width, frame.height, Codec::Jpeg)?,
            )?;
        }
        for sample in &observation.force {
            rec.set_duration_secs(TIMELINE, sample.time_s);
            let w = &sample.wrench;
            rec.log(
                "force/sensor_mn",
                &rerun::Scalars::new(w.force_n.iter().map(|f| f * 1e3)),
            )?;
            rec.log(
                "force/torque_n_mm",
                &rerun::Scalars::new(w.torque_n_m.iter().map(|t| t * 1e3)),
            )?;
        }
        rec.set_duration_secs(TIMELINE, observation.time_s);
        let bar = match self.inner.inspection() {
            Some(seen) => {
                log_crops(rec, seen)?;
                seen.bar.clone()
            }
            // The oracle, or a network that found no box: the bar of c_i itself.
            None => bins_from_points(c),
        };
        const ROWS: usize = 12;
        let row: Vec<u8> = bar.iter().flat_map(|&v| hot(v)).collect();
        let image: Vec<u8> = (0..ROWS).flat_map(|_| row.iter().copied()).collect();
        rec.log(
            "perception/progress_bar",
            &encoded(&image, bar.len() as u32, ROWS as u32, Codec::Png)?,
        )?;
        Ok(())
    }
}

impl<E: CompletionEstimator> CompletionEstimator for RecordedEstimator<'_, E> {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let c = self.inner.estimate(observation)?;
        if let Err(e) = self.log(observation, &c.completion) {
            static WARNED: std::sync::Once = std::sync::Once::new();
            WARNED.call_once(|| eprintln!("warning: recording: {e:#}"));
        }
        Ok(c)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.inner.see_truth(true_completion);
    }

    fn inspection(&self) -> Option<&Inspection> {
        self.inner.inspection()
    }
}

/// The network's completion crop as a heatmap and its drill mask.
fn log_crops(rec: &RecordingStream, seen: &Inspection) -> anyhow::Result<()> {
    let side = seen.side as u32;
    let heat: Vec<u8> = seen
        .completion
        .iter()
        .flat_map(|&v| hot(v.into()))
        .collect();
    rec.log(
        "perception/completion",
        &encoded(&heat, side, side, Codec::Png)?,
    )?;
    let mask: Vec<u8> = seen
        .drill
        .iter()
        .flat_map(|&v| [(v.clamp(0.0, 1.0) * 255.0) as u8; 3])
        .collect();
    rec.log(
        "perception/drill_mask",
        &encoded(&mask, side, side, Codec::Png)?,
    )?;
    Ok(())
}

/// c_i spread over the bar's bins (each bin shows its nearest point), so that the bar image
/// keeps one size whoever made it.
fn bins_from_points(c: &[f64]) -> Vec<f64> {
    let n = c.len().max(1);
    (0..BAR_BINS)
        .map(|b| {
            let i = (b as f64 / BAR_BINS as f64 * n as f64).round() as usize % n;
            c.get(i).copied().unwrap_or(0.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{bins_from_points, hot};

    #[test]
    fn points_spread_to_their_nearest_bins() {
        let bar = bins_from_points(&[0.0, 1.0, 0.5, 0.25]);
        assert_eq!(bar.len(), 360);
        assert_eq!(bar[0], 0.0);
        assert_eq!(bar[90], 1.0);
        assert_eq!(bar[180], 0.5);
        assert_eq!(bar[300], 0.25);
        assert_eq!(bar[359], 0.0); // nearest to point 0 again
    }

    #[test]
    fn hot_runs_from_black_to_white_through_red_and_yellow() {
        assert_eq!(hot(0.0), [0, 0, 0]);
        assert_eq!(hot(1.0 / 3.0), [255, 0, 0]);
        assert_eq!(hot(2.0 / 3.0), [255, 255, 0]);
        assert_eq!(hot(1.0), [255, 255, 255]);
        assert_eq!(hot(7.0), [255, 255, 255]);
    }
}
