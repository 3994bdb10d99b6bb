//! Cameras of the real platform: an image folder replayed at a frame rate, and V4L2 capture
//! (feature `v4l2`). Both stamp frames with the time since their first capture and the
//! camera model they were set up with, its intrinsics scaled to the frame's size.

use std::path::{Path, PathBuf};
use std::time::Instant;

use trepan_core::camera::{Camera, CameraError, CameraModel, Frame};

/// The model for a frame of `width`×`height`: focal lengths and principal point scaled from
/// the model's own size (a camera configured at 300² and delivering 600² sees the same view).
fn model_for(model: &CameraModel, width: u32, height: u32) -> CameraModel {
    let k = &model.intrinsics;
    let (sx, sy) = (
        width as f64 / k.width as f64,
        height as f64 / k.height as f64,
    );
    let mut m = *model;
    m.intrinsics.width = width;
    m.intrinsics.height = height;
    m.intrinsics.fx *= sx;
    m.intrinsics.cx *= sx;
    m.intrinsics.fy *= sy;
    m.intrinsics.cy *= sy;
    m
}

/// Replays the PNG and JPEG files of a folder in name order, `fps` frames per second of time
/// since the first capture, holding the last one once the folder is done.
pub struct FolderCamera {
    frames: Vec<PathBuf>,
    fps: f64,
    model: CameraModel,
    started: Option<Instant>,
    current: Option<(usize, Frame)>,
}

impl FolderCamera {
    /// Lists the folder's frames; an empty or unreadable folder is an error naming it.
    pub fn open(dir: &Path, fps: f64, model: CameraModel) -> Result<Self, CameraError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(CameraError::Unavailable(format!(
                "frame rate must be > 0, got {fps}"
            )));
        }
        let entries = std::fs::read_dir(dir).map_err(|e| {
            CameraError::Unavailable(format!("cannot read image folder {}: {e}", dir.display()))
        })?;
        let mut frames: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                })
            })
            .collect();
        frames.sort();
        if frames.is_empty() {
            return Err(CameraError::Unavailable(format!(
                "no PNG or JPEG frames in {}",
                dir.display()
            )));
        }
        Ok(Self {
            frames,
            fps,
            model,
            started: None,
            current: None,
        })
    }

    /// Frames in the folder.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the folder has no frames (never true once opened).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Seconds until the last frame shows.
    pub fn duration_s(&self) -> f64 {
        (self.frames.len() - 1) as f64 / self.fps
    }
}

impl Camera for FolderCamera {
    fn capture(&mut self) -> Result<Frame, CameraError> {
        let started = *self.started.get_or_insert_with(Instant::now);
        let time_s = started.elapsed().as_secs_f64();
        let index = ((time_s * self.fps) as usize).min(self.frames.len() - 1);
        if self.current.as_ref().is_none_or(|(i, _)| *i != index) {
            let path = &self.frames[index];
            let image = image::open(path)
                .map_err(|e| CameraError::Capture(format!("{}: {e}", path.display())))?
                .to_rgb8();
            let (width, height) = image.dimensions();
            let frame = Frame {
                width,
                height,
                rgb: image.into_raw(),
                time_s,
                camera: model_for(&self.model, width, height),
            };
            self.current = Some((index, frame));
        }
        let (_, frame) = self.current.as_ref().expect("just filled");
        Ok(Frame {
            time_s,
            ..frame.clone()
        })
    }
}

/// YUYV (YUV 4:2:2, two pixels in four bytes) to RGB, BT.601 limited range.
pub fn yuyv_to_rgb(yuyv: &[u8], width: u32, height: u32) -> Option<Vec<u8>> {
    let pixels = width as usize * height as usize;
    if yuyv.len() < pixels * 2 || !width.is_multiple_of(2) {
        return None;
    }
    let mut rgb = Vec::with_capacity(pixels * 3);
    let clamp = |x: f32| x.round().clamp(0.0, 255.0) as u8;
    for quad in yuyv[..pixels * 2].chunks_exact(4) {
        let (u, v) = (quad[1] as f32 - 128.0, quad[3] as f32 - 128.0);
        for y in [quad[0], quad[2]] {
            let c = 1.164 * (y as f32 - 16.0);
            rgb.extend([
                clamp(c + 1.596 * v),
                clamp(c - 0.392 * u - 0.813 * v),
                clamp(c + 2.017 * u),
            ]);
        }
    }
    Some(rgb)
}

#[cfg(feature = "v4l2")]
pub use v4l2::V4l2Camera;

#[cfg(feature = "v4l2")]
mod v4l2 {
    use std::path::Path;
    use std::time::{Duration, Instant};

    use trepan_core::camera::{Camera, CameraError, CameraModel, Frame};
    use v4l::io::traits::CaptureStream;
    use v4l::video::Capture;

    use super::{model_for, yuyv_to_rgb};

    /// A V4L2 capture device (`/dev/videoN`, a UVC HDMI grabber say), YUYV or MJPEG.
    pub struct V4l2Camera {
        // The stream holds the device's handle; the device is kept for its lifetime.
        stream: v4l::io::mmap::Stream<'static>,
        _device: v4l::Device,
        width: u32,
        height: u32,
        mjpeg: bool,
        model: CameraModel,
        started: Instant,
    }

    impl V4l2Camera {
        /// Opens `device`, asks for `width`×`height` in `fourcc` ("YUYV" or "MJPG") and starts
        /// streaming with four mapped buffers.
        pub fn open(
            device: &Path,
            width: u32,
            height: u32,
            fourcc: &str,
            model: CameraModel,
        ) -> Result<Self, CameraError> {
            let name = device.display();
            let code: [u8; 4] = fourcc
                .as_bytes()
                .try_into()
                .ok()
                .filter(|c| c == b"YUYV" || c == b"MJPG")
                .ok_or_else(|| {
                    CameraError::Unavailable(format!(
                        "pixel format {fourcc:?}: trepan reads YUYV or MJPG"
                    ))
                })?;
            let dev = v4l::Device::with_path(device)
                .map_err(|e| CameraError::Unavailable(format!("{name}: {e}")))?;
            let wanted = v4l::Format::new(width, height, v4l::FourCC::new(&code));
            let got = dev
                .set_format(&wanted)
                .map_err(|e| CameraError::Unavailable(format!("{name}: set format: {e}")))?;
            if got.fourcc != wanted.fourcc {
                return Err(CameraError::Unavailable(format!(
                    "{name}: the device does not deliver {fourcc} (offers {})",
                    got.fourcc
                )));
            }
            let mut stream =
                v4l::io::mmap::Stream::with_buffers(&dev, v4l::buffer::Type::VideoCapture, 4)
                    .map_err(|e| CameraError::Unavailable(format!("{name}: stream: {e}")))?;
            stream.set_timeout(Duration::from_secs(2));
            Ok(Self {
                stream,
                _device: dev,
                width: got.width,
                height: got.height,
                mjpeg: &code == b"MJPG",
                model,
                started: Instant::now(),
            })
        }
    }

    impl Camera for V4l2Camera {
        fn capture(&mut self) -> Result<Frame, CameraError> {
            let (bytes, _) = self
                .stream
                .next()
                .map_err(|e| CameraError::Capture(e.to_string()))?;
            let time_s = self.started.elapsed().as_secs_f64();
            let (rgb, width, height) = if self.mjpeg {
                let image = image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
                    .map_err(|e| CameraError::Capture(format!("MJPEG frame: {e}")))?
                    .to_rgb8();
                let (w, h) = image.dimensions();
                (image.into_raw(), w, h)
            } else {
                let rgb = yuyv_to_rgb(bytes, self.width, self.height).ok_or_else(|| {
                    CameraError::Capture(format!(
                        "YUYV frame of {} bytes is short for {}x{}",
                        bytes.len(),
                        self.width,
                        self.height
                    ))
                })?;
                (rgb, self.width, self.height)
            };
            Ok(Frame {
                width,
                height,
                rgb,
                time_s,
                camera: model_for(&self.model, width, height),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn model() -> CameraModel {
        CameraModel::looking_down(Vector3::zeros(), 0.15, 0.024, 300, 300)
    }

    #[test]
    fn folder_replays_in_name_order_and_holds_the_last() {
        let dir = std::env::temp_dir().join(format!("trepan-folder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, value) in [("b.png", 20u8), ("a.png", 10), ("c.jpg", 200)] {
            let img = image::RgbImage::from_pixel(600, 600, image::Rgb([value; 3]));
            img.save(dir.join(name)).unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "not a frame").unwrap();
        // 1000 frames per second: three frames are done after 2 ms.
        let mut cam = FolderCamera::open(&dir, 1000.0, model()).unwrap();
        assert_eq!(cam.len(), 3);
        let first = cam.capture().unwrap();
        assert_eq!(first.rgb[0], 10);
        // Intrinsics follow the frame size.
        assert_eq!(first.camera.intrinsics.width, 600);
        assert!((first.camera.intrinsics.cx - 300.0).abs() < 1e-9);
        std::thread::sleep(std::time::Duration::from_millis(20));
        let last = cam.capture().unwrap();
        assert!(last.rgb[0] > 190, "{}", last.rgb[0]);
        assert!(last.time_s > first.time_s);

        std::fs::write(dir.join("d.png"), b"not a png").unwrap();
        let mut fast = FolderCamera::open(&dir, 1e6, model()).unwrap();
        fast.capture().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(1));
        match fast.capture() {
            Err(e) => assert!(e.to_string().contains("d.png"), "{e}"),
            Ok(_) => panic!("a broken PNG decoded"),
        }
        std::fs::remove_dir_all(&dir).unwrap();

        let empty = std::env::temp_dir().join(format!("trepan-empty-{}", std::process::id()));
        std::fs::create_dir_all(&empty).unwrap();
        let err = FolderCamera::open(&empty, 10.0, model())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("no PNG or JPEG"), "{err}");
        std::fs::remove_dir_all(&empty).unwrap();
        let err = FolderCamera::open(Path::new("/nonexistent/frames"), 10.0, model())
            .err()
            .unwrap();
        assert!(
            matches!(&err, CameraError::Unavailable(m) if m.contains("/nonexistent/frames")),
            "{err}"
        );
    }

    #[test]
    fn yuyv_grey_and_colour() {
        // Black and white pixels, no chroma.
        let rgb = yuyv_to_rgb(&[16, 128, 235, 128], 2, 1).unwrap();
        assert_eq!(rgb, vec![0, 0, 0, 255, 255, 255]);
        // Strong V is red.
        let rgb = yuyv_to_rgb(&[81, 90, 81, 240], 2, 1).unwrap();
        assert!(rgb[0] > 200 && rgb[1] < 40 && rgb[2] < 40, "{rgb:?}");
        assert!(yuyv_to_rgb(&[0; 3], 2, 1).is_none());
    }
}
