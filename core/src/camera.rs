//! The camera as the method sees it: a pinhole model (intrinsics and pose) and frames.
//!
//! Conventions (OpenCV's): the camera frame has x to the right of the image, y down it and z
//! along the optical axis, out of the lens. Pixel (u, v) counts from the top-left corner of the
//! image; the centre of the top-left pixel is (0.5, 0.5).

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Focal lengths and principal point, in pixels, and the image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
}

/// A pinhole camera: intrinsics and the camera's pose in the world (camera → world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Focal lengths, principal point, size.
    pub intrinsics: Intrinsics,
    /// Pose of the camera frame in the world frame.
    pub pose: Isometry3<f64>,
}

impl CameraModel {
    /// A camera `distance_m` straight above `target`, looking down, with image x along world
    /// +x and image y along world −y, seeing `view_m` of the plane through `target` across the
    /// image width.
    pub fn looking_down(
        target: Vector3<f64>,
        distance_m: f64,
        view_m: f64,
        width: u32,
        height: u32,
    ) -> Self {
        let eye = target + Vector3::new(0.0, 0.0, distance_m);
        Self::look_at(eye, target, -Vector3::y(), view_m, width, height)
            .expect("straight down is never along −y")
    }

    /// A camera at `eye` looking at `target`, image y pointing as close to `down` as the view
    /// allows, seeing `view_m` across the image width at the target's distance.
    pub fn look_at(
        eye: Vector3<f64>,
        target: Vector3<f64>,
        down: Vector3<f64>,
        view_m: f64,
        width: u32,
        height: u32,
    ) -> Option<Self> {
        let forward = (target - eye).try_normalize(1e-12)?;
        let right = down.cross(&forward).try_normalize(1e-9)?;
        let image_down = forward.cross(&right);
        let rotation = Rotation3::from_basis_unchecked(&[right, image_down, forward]);
        let f = width as f64 * (target - eye).norm() / view_m;
        Some(Self {
            intrinsics: Intrinsics {
                width,
                height,
                fx: f,
                fy: f,
                cx: 0.5 * width as f64,
                cy: 0.5 * height as f64,
            },
            pose: Isometry3::from_parts(
                Translation3::from(eye),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        })
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, world: &Vector3<f64>) -> Vector3<f64> {
        self.pose
            .inverse_transform_point(&Point3::from(*world))
            .coords
    }

    /// The pixel a world point lands on, `None` behind the camera.
    pub fn project(&self, world: &Vector3<f64>) -> Option<[f64; 2]> {
        let p = self.to_camera(world);
        if p.z <= 0.0 {
            return None;
        }
        let k = &self.intrinsics;
        Some([k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy])
    }
}

/// One image from a camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB, 8 bits per channel, rows from the top.
    pub rgb: Vec<u8>,
    /// When it was taken, seconds of platform time.
    pub time_s: f64,
    /// The camera that took it.
    pub camera: CameraModel,
}

/// Why a camera gave no frame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// No device or adapter to capture or render with.
    #[error("no camera: {0}")]
    Unavailable(String),
    /// Capture or rendering failed.
    #[error("capture failed: {0}")]
    Capture(String),
}

/// Something that produces frames.
///
/// # Implementation
/// `capture` returns the newest frame, stamped with the platform time it shows, and the
/// camera model it was taken with; it must not change the scene.
pub trait Camera {
    /// The newest frame.
    fn capture(&mut self) -> Result<Frame, CameraError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn looking_down_projects_the_target_to_the_centre() {
        let target = Vector3::new(0.2, -0.04, 0.06);
        let cam = CameraModel::looking_down(target, 0.15, 0.024, 300, 300);
        let [u, v] = cam.project(&target).unwrap();
        assert!((u - 150.0).abs() < 1e-9 && (v - 150.0).abs() < 1e-9);
        // 12 mm to +x lands at the right edge; +y goes up the image.
        let [u, _] = cam
            .project(&(target + Vector3::new(0.012, 0.0, 0.0)))
            .unwrap();
        assert!((u - 300.0).abs() < 1e-9, "{u}");
        let [_, v] = cam
            .project(&(target + Vector3::new(0.0, 0.006, 0.0)))
            .unwrap();
        assert!((v - 75.0).abs() < 1e-9, "{v}");
        assert!(
            cam.project(&(target + Vector3::new(0.0, 0.0, 0.2)))
                .is_none()
        );
        // The same camera through look_at.
        let same = CameraModel::look_at(
            target + Vector3::new(0.0, 0.0, 0.15),
            target,
            -Vector3::y(),
            0.024,
            300,
            300,
        )
        .unwrap();
        let p = target + Vector3::new(0.003, -0.002, 0.001);
        let (a, b) = (cam.project(&p).unwrap(), same.project(&p).unwrap());
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} {b:?}"
        );
    }

    #[test]
    fn an_oblique_camera_sees_its_target_at_the_centre() {
        let target = Vector3::new(0.0, 0.0, 0.0);
        let cam = CameraModel::look_at(
            Vector3::new(0.05, 0.0, 0.14),
            target,
            -Vector3::y(),
            0.024,
            320,
            240,
        )
        .unwrap();
        let [u, v] = cam.project(&target).unwrap();
        assert!((u - 160.0).abs() < 1e-9 && (v - 120.0).abs() < 1e-9);
        assert!(CameraModel::look_at(target, target, -Vector3::y(), 0.024, 320, 240).is_none());
    }
}
