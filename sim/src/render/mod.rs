//! The simulated camera: an offscreen wgpu renderer of the egg's shell with its groove and the
//! drill, and ground-truth labels from the same camera (completion per pixel, drill mask).
//!
//! Runs headless: on this CPU-only machine through Mesa's software rasteriser (wgpu's GL
//! backend over EGL, llvmpipe), on a GPU machine with the same code. `WGPU_BACKEND` selects a
//! backend; the adapter chosen is reported by [`Renderer::adapter`].
//!
//! Geometry lives in the drilling frame (metres, f32 is plenty over a 24 mm view). The groove is
//! not meshed: each shell fragment looks up the completion of the band column under it in a
//! texture with one texel per column, so the label equals the simulator's ground truth.
//!
//! The rooms: the device, pipeline and targets ([`gpu`]), the shell and drill meshes
//! ([`mesh`]), and the sensor's noise and blur ([`sensor`]); here, the renderer that joins
//! them for one trial's scene.

mod gpu;
mod mesh;
mod sensor;

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use rand::{Rng, RngExt};
use trepan_core::camera::{CameraModel, Frame};
use trepan_core::perception::{PixelBox, Target, bbox_of_nonzero, target};

use crate::band::{Band, ChangedColumns};
use gpu::{COLOR_FORMAT, DEPTH_FORMAT, Gpu, LABEL_FORMAT, RenderTarget, Uniforms, texture_2d};
pub use mesh::DrillShape;
use mesh::{Vertex, drill_mesh, shell_grid, suture_map};
pub use sensor::{PixelNoise, box_blur};

/// The environment variable that makes a missing graphics adapter a failure, not a skip, in
/// tests and benches that render. CI sets it: it installs Mesa's software renderer, so an
/// adapter must be there.
pub const REQUIRE_ADAPTER_ENV: &str = "TREPAN_REQUIRE_ADAPTER";

/// Whether [`REQUIRE_ADAPTER_ENV`] is set (to anything but `0` or nothing).
pub fn adapter_required() -> bool {
    std::env::var_os(REQUIRE_ADAPTER_ENV).is_some_and(|v| !v.is_empty() && v != "0")
}

/// For tests and benches that render: the value, or `None` (the reason printed) where the
/// machine has no graphics adapter at all and none is required.
///
/// # Panics
/// On any other rendering error, and on a missing adapter where one is required
/// ([`adapter_required`]).
pub fn or_skip_without_adapter<T>(result: Result<T, RenderError>) -> Option<T> {
    match result {
        Ok(value) => Some(value),
        Err(RenderError::NoAdapter(e)) if !adapter_required() => {
            println!("skipped: no graphics adapter ({e})");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No wgpu adapter at all (no GPU and no software driver).
    #[error(
        "no graphics adapter: {0} (install Mesa's EGL/llvmpipe or lavapipe, see scripts/setup.sh)"
    )]
    NoAdapter(String),
    /// The adapter could not give a device.
    #[error("graphics device: {0}")]
    Device(String),
    /// Reading the image back failed.
    #[error("reading the frame back: {0}")]
    Readback(String),
    /// The platform has no camera to render with.
    #[error("no camera attached to this platform")]
    NoCamera,
    /// The drill's pose could not be found (the arm's kinematics refused the joints).
    #[error("the drill's pose: {0}")]
    Pose(String),
}

/// The randomisable look of a trial's specimen and light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// The hard layer's colour (shell, bone), linear RGB in [0, 1].
    pub shell_rgb: [f32; 3],
    /// The colour of its dust where cut.
    pub powder_rgb: [f32; 3],
    /// The colour of what shows through it as it thins (membrane, dura over brain).
    pub under_rgb: [f32; 3],
    /// A suture's colour, where the specimen has them (a skull's).
    pub suture_rgb: [f32; 3],
    /// Relative amplitude of the shell's speckle.
    pub speckle: f32,
    /// Unit direction toward the light, drilling frame.
    pub light: Vector3<f64>,
    /// Seed of the speckle pattern.
    pub seed: u32,
}

impl Look {
    /// An egg's powder-white dust.
    const EGG_POWDER: [f32; 3] = [0.97, 0.96, 0.94];
    /// The egg's membrane, darker and redder than the shell.
    const EGG_MEMBRANE: [f32; 3] = [0.40, 0.30, 0.32];

    /// A white egg under a light from above and to the side.
    pub fn nominal() -> Self {
        Self {
            shell_rgb: [0.90, 0.86, 0.78],
            powder_rgb: Self::EGG_POWDER,
            under_rgb: Self::EGG_MEMBRANE,
            // An egg has no sutures: never drawn.
            suture_rgb: [0.90, 0.86, 0.78],
            speckle: 0.12,
            light: Vector3::new(0.3, 0.2, 1.0).normalize(),
            seed: 1,
        }
    }

    /// A post-mortem mouse skull (docs/specimens.md, "Look"): ivory bone, semi-transparent, so
    /// the dura over the brain shows through pink as it thins; few speckles (the bone's pores);
    /// the sutures darker, greyish pink lines (fibrous tissue over the dura, no bone's
    /// scattering).
    pub fn mouse_skull() -> Self {
        Self {
            shell_rgb: [0.86, 0.80, 0.72],
            powder_rgb: [0.95, 0.93, 0.90],
            under_rgb: [0.66, 0.40, 0.40],
            suture_rgb: [0.62, 0.50, 0.48],
            speckle: 0.06,
            ..Self::nominal()
        }
    }

    /// A random skull: the bone from ivory to a greyer, pinker tone (blood left in it), the
    /// dura from pink to dark red, the speckle, the light's direction.
    pub fn random_skull(rng: &mut impl Rng) -> Self {
        let bone: f32 = rng.random_range(0.0..1.0);
        let shell_rgb = lerp_rgb([0.88, 0.82, 0.74], [0.78, 0.70, 0.68], bone);
        let blood: f32 = rng.random_range(0.0..1.0);
        let under_rgb = lerp_rgb([0.72, 0.46, 0.46], [0.50, 0.24, 0.26], blood);
        let light = random_light(rng);
        let speckle = rng.random_range(0.03..0.10);
        let seed = rng.random();
        let seam: f32 = rng.random_range(0.0..1.0);
        Self {
            shell_rgb,
            under_rgb,
            suture_rgb: lerp_rgb([0.70, 0.58, 0.54], [0.50, 0.36, 0.36], seam),
            speckle,
            light,
            seed,
            ..Self::mouse_skull()
        }
    }

    /// A random look: shell from white to light brown, speckle, light direction.
    pub fn random(rng: &mut impl Rng) -> Self {
        let brown: f32 = rng.random_range(0.0..1.0);
        let shell_rgb = lerp_rgb([0.92, 0.89, 0.82], [0.80, 0.62, 0.45], brown);
        let light = random_light(rng);
        Self {
            shell_rgb,
            powder_rgb: Self::EGG_POWDER,
            under_rgb: Self::EGG_MEMBRANE,
            suture_rgb: shell_rgb,
            speckle: rng.random_range(0.05..0.25),
            light,
            seed: rng.random(),
        }
    }
}

/// The colour a fraction `t` of the way from `a` to `b`.
fn lerp_rgb(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

/// A light from any azimuth, 45–85° above the drilling plane.
fn random_light(rng: &mut impl Rng) -> Vector3<f64> {
    let azimuth: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let elevation: f64 = rng.random_range(45f64.to_radians()..85f64.to_radians());
    Vector3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    )
}

fn rgba([r, g, b]: [f32; 3]) -> [f32; 4] {
    [r, g, b, 1.0]
}

/// Ground truth from the camera: per pixel, rows from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Completion of the shell seen at each pixel, 0 where uncut or under the drill.
    pub completion: Vec<f32>,
    /// 1 where the drill is seen.
    pub drill: Vec<u8>,
    /// Which part of the drill: 1 burr, 2 neck, shank or handpiece; 0 shell.
    pub part: Vec<u8>,
}

impl Labels {
    /// The box around the pixels of non-zero completion.
    pub fn bbox(&self) -> Option<PixelBox> {
        bbox_of_nonzero(&self.completion, self.width)
    }

    /// The training target (docs/design.md, "Annotation pipeline"): the drill mask and the completion cropped by the box
    /// and resized to `size`×`size`.
    pub fn training_target(&self, size: u32) -> Option<Target> {
        let drill: Vec<f32> = self.drill.iter().map(|&d| d as f32).collect();
        target(&drill, &self.completion, self.width, size)
    }
}

/// One rendered frame with its labels.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The image, as a camera frame.
    pub frame: Frame,
    /// Ground truth from the same camera.
    pub labels: Labels,
}

/// The offscreen renderer for one trial's scene.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    shell_vertices: wgpu::Buffer,
    shell_indices: wgpu::Buffer,
    shell_index_count: u32,
    drill_vertices: wgpu::Buffer,
    drill_indices: wgpu::Buffer,
    drill_index_count: u32,
    drill_mesh: Vec<Vertex>,
    completion_texture: wgpu::Texture,
    completion_side: u32,
    completion_cpu: Vec<f32>,
    /// The band and generation the completion texture shows, once it shows one.
    synced: Option<(u64, u64)>,
    /// The grid's rectangle changed since the texture was last written: (i, j, width, height).
    dirty: Option<[u32; 4]>,
    color: RenderTarget,
    labels: RenderTarget,
    depth: wgpu::TextureView,
    camera: CameraModel,
    look: Look,
    adapter: String,
    state: [f32; 4],
    /// The suture map's origin, texel and side (as `state` for the completion).
    seams: [f32; 4],
}

impl Renderer {
    /// A renderer for `camera` (pose in the drilling frame) over the shell surface
    /// `surface(x, y) -> (z, normal)` and the columns of `band`, with the hard layer a suture
    /// where `sutures(x, y)` holds (`None`: nowhere, as on an egg).
    pub fn new(
        camera: CameraModel,
        surface: impl Fn(f64, f64) -> Option<(f64, Vector3<f64>)>,
        sutures: Option<&dyn Fn(f64, f64) -> bool>,
        band: &Band,
        drill: DrillShape,
        look: Look,
    ) -> Result<Self, RenderError> {
        let Gpu {
            device,
            queue,
            adapter: adapter_name,
        } = Gpu::open()?;
        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        let (pipeline, bind_layout) = gpu::scene_pipeline(&device);
        let (shell, shell_index) = shell_grid(&camera, surface);
        use wgpu::util::DeviceExt;
        let shell_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("shell vertices"),
            contents: bytemuck::cast_slice(&shell),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let shell_indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("shell indices"),
            contents: bytemuck::cast_slice(&shell_index),
            usage: wgpu::BufferUsages::INDEX,
        });

        let (drill_mesh, drill_index) = drill_mesh(&drill);
        let drill_vertices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("drill vertices"),
            size: (drill_mesh.len() * size_of::<Vertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let drill_indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("drill indices"),
            contents: bytemuck::cast_slice(&drill_index),
            usage: wgpu::BufferUsages::INDEX,
        });

        // One texel per band column: the band's grid square.
        let (origin, texel, side) = band.grid_square();
        let completion_texture = texture_2d(
            &device,
            "completion",
            (side, side),
            wgpu::TextureFormat::R32Float,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        );
        let (seam_map, seam_origin, seam_texel, seam_side) = match sutures {
            Some(f) => suture_map(&camera, f),
            None => (vec![0.0], [0.0; 2], 1.0, 1),
        };
        let suture_texture = device.create_texture_with_data(
            &queue,
            &wgpu::TextureDescriptor {
                label: Some("sutures"),
                size: wgpu::Extent3d {
                    width: seam_side,
                    height: seam_side,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&seam_map),
        );
        let suture_view = suture_texture.create_view(&wgpu::TextureViewDescriptor::default());
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let completion_view =
            completion_texture.create_view(&wgpu::TextureViewDescriptor::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &bind_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&completion_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&suture_view),
                },
            ],
        });
        let depth = texture_2d(
            &device,
            "depth",
            (w, h),
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Self {
            color: RenderTarget::new(&device, COLOR_FORMAT, 4, w, h),
            labels: RenderTarget::new(&device, LABEL_FORMAT, 8, w, h),
            device,
            queue,
            pipeline,
            bind_group,
            uniforms,
            shell_vertices,
            shell_indices,
            shell_index_count: shell_index.len() as u32,
            drill_vertices,
            drill_indices,
            drill_index_count: drill_index.len() as u32,
            drill_mesh,
            completion_texture,
            completion_side: side,
            completion_cpu: vec![0.0; (side * side) as usize],
            synced: None,
            dirty: None,
            depth,
            camera,
            look,
            adapter: adapter_name,
            state: [origin as f32, origin as f32, texel as f32, side as f32],
            seams: [
                seam_origin[0] as f32,
                seam_origin[1] as f32,
                seam_texel as f32,
                seam_side as f32,
            ],
        })
    }

    /// Brings the copy of the band's completion up to date with `changes` (taken from the band
    /// since its last ones), so that the next render writes only what changed. Changes that do
    /// not follow on from what the copy shows are ignored: the next render then copies the
    /// whole grid, as it does for a band it has not seen.
    pub fn sync_completion(&mut self, band: &Band, changes: &ChangedColumns) {
        if self.synced != Some((changes.band, changes.since)) || changes.band != band.id() {
            return;
        }
        if let Some(rect) = band.write_completion(&changes.columns, &mut self.completion_cpu) {
            self.dirty = Some(match self.dirty {
                None => rect,
                Some(d) => union(d, rect),
            });
        }
        self.synced = Some((changes.band, changes.until));
    }

    /// The adapter in use: name, backend, device type.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Renders the scene: the band's current completion and the drill with its tip frame at
    /// `tip` (drilling frame; the drill extends along the frame's −z), with its labels.
    pub fn render(
        &mut self,
        band: &Band,
        tip: &Isometry3<f64>,
        time_s: f64,
    ) -> Result<Rendered, RenderError> {
        let (color, labels) = self.draw(band, tip, true)?;
        let (w, h) = (self.camera.intrinsics.width, self.camera.intrinsics.height);
        let n = (w * h) as usize;
        let mut completion = Vec::with_capacity(n);
        let mut drill = Vec::with_capacity(n);
        let mut part = Vec::with_capacity(n);
        for px in labels.chunks_exact(8) {
            let words: [u32; 2] = bytemuck::pod_read_unaligned(px);
            completion.push(f32::from_bits(words[0]));
            drill.push((words[1] & 0xff) as u8);
            part.push((words[1] >> 8) as u8);
        }
        Ok(Rendered {
            frame: self.frame(&color, time_s),
            labels: Labels {
                width: w,
                height: h,
                completion,
                drill,
                part,
            },
        })
    }

    /// The same image as [`render`](Self::render) without the labels, which are then neither
    /// copied nor read back (what an estimator that reads images needs, at a third of the
    /// readback).
    pub fn render_image(
        &mut self,
        band: &Band,
        tip: &Isometry3<f64>,
        time_s: f64,
    ) -> Result<Frame, RenderError> {
        let (color, _) = self.draw(band, tip, false)?;
        Ok(self.frame(&color, time_s))
    }

    fn frame(&self, color: &[u8], time_s: f64) -> Frame {
        let (w, h) = (self.camera.intrinsics.width, self.camera.intrinsics.height);
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for px in color.chunks_exact(4) {
            rgb.extend_from_slice(&px[..3]);
        }
        Frame {
            width: w,
            height: h,
            rgb,
            time_s,
            camera: self.camera,
        }
    }

    /// Draws the scene and reads back the colour target and, when asked, the label target
    /// (empty otherwise).
    fn draw(
        &mut self,
        band: &Band,
        tip: &Isometry3<f64>,
        with_labels: bool,
    ) -> Result<(Vec<u8>, Vec<u8>), RenderError> {
        let (w, h) = (self.camera.intrinsics.width, self.camera.intrinsics.height);
        let side = self.completion_side;
        let now = (band.id(), band.generation());
        // The whole grid unless the copy was kept current ([`Self::sync_completion`]): the
        // texture then takes only the rectangle that changed, the same texels either way.
        let rect = if self.synced == Some(now) {
            self.dirty.take()
        } else {
            band.completion_grid(&mut self.completion_cpu);
            self.synced = Some(now);
            self.dirty = None;
            Some([0, 0, side, side])
        };
        if let Some([i, j, width, height]) = rect {
            self.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &self.completion_texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: i, y: j, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                bytemuck::cast_slice(&self.completion_cpu),
                wgpu::TexelCopyBufferLayout {
                    offset: (u64::from(j) * u64::from(side) + u64::from(i)) * 4,
                    bytes_per_row: Some(side * 4),
                    rows_per_image: Some(height),
                },
                wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
            );
        }
        let posed: Vec<Vertex> = self
            .drill_mesh
            .iter()
            .map(|v| {
                let p = tip.transform_point(&Point3::from(Vector3::from(v.pos.map(f64::from))));
                let n = tip.rotation * Vector3::from(v.normal.map(f64::from));
                Vertex {
                    pos: [p.x as f32, p.y as f32, p.z as f32],
                    normal: [n.x as f32, n.y as f32, n.z as f32],
                    material: v.material,
                }
            })
            .collect();
        self.queue
            .write_buffer(&self.drill_vertices, 0, bytemuck::cast_slice(&posed));
        let l = self.look.light;
        let uniforms = Uniforms {
            view_proj: view_projection(&self.camera),
            state: self.state,
            shell: [
                self.look.shell_rgb[0],
                self.look.shell_rgb[1],
                self.look.shell_rgb[2],
                self.look.speckle,
            ],
            light: [l.x as f32, l.y as f32, l.z as f32, self.look.seed as f32],
            powder: rgba(self.look.powder_rgb),
            under: rgba(self.look.under_rgb),
            seams: self.seams,
            suture: rgba(self.look.suture_rgb),
        };
        self.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&uniforms));

        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            let clear = |c| wgpu::Operations {
                load: wgpu::LoadOp::Clear(c),
                store: wgpu::StoreOp::Store,
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &self.color.view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: clear(wgpu::Color {
                            r: 0.05,
                            g: 0.05,
                            b: 0.06,
                            a: 1.0,
                        }),
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &self.labels.view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: clear(wgpu::Color::TRANSPARENT),
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, self.shell_vertices.slice(..));
            pass.set_index_buffer(self.shell_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.shell_index_count, 0, 0..1);
            pass.set_vertex_buffer(0, self.drill_vertices.slice(..));
            pass.set_index_buffer(self.drill_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.drill_index_count, 0, 0..1);
        }
        self.color.copy(&mut encoder, w, h);
        if with_labels {
            self.labels.copy(&mut encoder, w, h);
        }
        self.queue.submit([encoder.finish()]);
        let targets: &[&RenderTarget] = if with_labels {
            &[&self.color, &self.labels]
        } else {
            &[&self.color]
        };
        let mut images = gpu::read_back(&self.device, targets, w, h)?.into_iter();
        let color = images.next().expect("the colour target is read back");
        Ok((color, images.next().unwrap_or_default()))
    }
}

/// Clip coordinates of drilling-frame points for a pinhole camera (wgpu: x right, y up, z in
/// [0, 1]; pixel row 0 at the top), column-major for WGSL.
fn view_projection(camera: &CameraModel) -> [[f32; 4]; 4] {
    let k = &camera.intrinsics;
    let (w, h) = (k.width as f64, k.height as f64);
    let (near, far) = (0.01, 2.0);
    #[rustfmt::skip]
    let projection = Matrix4::new(
        2.0 * k.fx / w, 0.0, 2.0 * k.cx / w - 1.0, 0.0,
        0.0, -2.0 * k.fy / h, 1.0 - 2.0 * k.cy / h, 0.0,
        0.0, 0.0, far / (far - near), -far * near / (far - near),
        0.0, 0.0, 1.0, 0.0,
    );
    let m = projection * camera.pose.inverse().to_homogeneous();
    let mut out = [[0.0f32; 4]; 4];
    for (c, column) in out.iter_mut().enumerate() {
        for (r, value) in column.iter_mut().enumerate() {
            *value = m[(r, c)] as f32;
        }
    }
    out
}

/// The smallest rectangle (i, j, width, height) holding both.
fn union(a: [u32; 4], b: [u32; 4]) -> [u32; 4] {
    let (i, j) = (a[0].min(b[0]), a[1].min(b[1]));
    let (i1, j1) = (
        (a[0] + a[2]).max(b[0] + b[2]),
        (a[1] + a[3]).max(b[1] + b[3]),
    );
    [i, j, i1 - i, j1 - j]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skulls_look_shows_red_through_the_bone_and_an_eggs_is_as_before() {
        use rand::SeedableRng;
        // The egg's dust and membrane are the shader's former constants: egg frames unchanged.
        assert_eq!(Look::nominal().powder_rgb, [0.97, 0.96, 0.94]);
        assert_eq!(Look::nominal().under_rgb, [0.40, 0.30, 0.32]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let egg = Look::random(&mut rng);
        assert_eq!(egg.under_rgb, Look::nominal().under_rgb);
        for seed in 0..50 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let skull = Look::random_skull(&mut rng);
            let again = Look::random_skull(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            assert_eq!(skull, again);
            // What shows through is redder than the bone, and darker.
            let red = |c: [f32; 3]| c[0] / c[1];
            assert!(
                red(skull.under_rgb) > red(skull.shell_rgb) + 0.2,
                "{skull:?}"
            );
            assert!(skull.under_rgb.iter().sum::<f32>() < skull.shell_rgb.iter().sum::<f32>());
            assert!((skull.light.norm() - 1.0).abs() < 1e-12 && skull.light.z > 0.0);
        }
    }
    use crate::band::{BandParams, MembraneLaw};
    use crate::egg::{Egg, EggParams};
    use std::f64::consts::TAU;

    struct Scene {
        egg: Egg,
        band: Band,
        camera: CameraModel,
    }

    fn scene() -> Scene {
        let mut egg = Egg::new(EggParams::nominal());
        let top = egg.surface(8e-3, 0.0).unwrap().0;
        egg.lift(-top);
        let band = Band::new(
            BandParams {
                voxel_m: 20e-6,
                inner_radius_m: 7.4e-3,
                outer_radius_m: 8.6e-3,
                removal_m2_per_n: 1.0,
                suture_removal_m2_per_n: 1.0,
                contact_stiffness_n_per_m3: 5e10,
                membrane: MembraneLaw::of(&crate::settings::SimConfig::default()),
            },
            |x, y| egg.column(x, y),
        )
        .unwrap();
        // 23.7 mm across: pixel centres do not line up with column edges (at 24 mm they would,
        // every pixel spanning exactly four columns).
        let camera = CameraModel::looking_down(Vector3::zeros(), 0.15, 0.0237, 300, 300);
        Scene { egg, band, camera }
    }

    /// A renderer, or `None` (with the reason printed) where no adapter exists at all and
    /// none is required ([`REQUIRE_ADAPTER_ENV`]).
    fn renderer(s: &Scene) -> Option<Renderer> {
        let r = or_skip_without_adapter(Renderer::new(
            s.camera,
            |x, y| s.egg.surface(x, y),
            None,
            &s.band,
            DrillShape::cvr038(0.25e-3),
            Look::nominal(),
        ))?;
        println!("adapter: {}", r.adapter());
        Some(r)
    }

    /// Cuts a dimple with the burr's bottom `depth` below the surface at (x, y).
    fn cut(s: &mut Scene, x: f64, y: f64, depth: f64) {
        let z = s.egg.surface(x, y).unwrap().0;
        s.band
            .apply_burr(Vector3::new(x, y, z + 0.25e-3 - depth), 0.25e-3, 1.0, 1.0);
    }

    /// The tip frame of a drill leaning 30° (handpiece toward −y) with its burr at `p`.
    fn tip_at(p: Vector3<f64>) -> Isometry3<f64> {
        let axis = Vector3::new(0.0, 30f64.to_radians().sin(), -30f64.to_radians().cos());
        // The tip frame's z points out of the burr, along the drill axis.
        let rotation = nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap();
        Isometry3::from_parts(p.into(), rotation)
    }

    fn centroid(
        labels: &Labels,
        near: [f64; 2],
        radius: f64,
        keep: impl Fn(usize) -> bool,
    ) -> Option<[f64; 2]> {
        let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
        for k in 0..labels.completion.len() {
            let (u, v) = (
                (k as u32 % labels.width) as f64 + 0.5,
                (k as u32 / labels.width) as f64 + 0.5,
            );
            if (u - near[0]).hypot(v - near[1]) <= radius && keep(k) {
                su += u;
                sv += v;
                n += 1.0;
            }
        }
        (n > 0.0).then(|| [su / n, sv / n])
    }

    #[test]
    fn a_completion_kept_current_renders_as_a_whole_copy_does() {
        let mut s = scene();
        let (Some(mut kept), Some(mut fresh)) = (renderer(&s), renderer(&s)) else {
            return;
        };
        let tip = tip_at(Vector3::new(8e-3, 0.0, 1e-3));
        // A groove cut in steps, the kept renderer synced between them as a trial does.
        let first = s.band.take_changed();
        kept.sync_completion(&s.band, &first);
        kept.render(&s.band, &tip, 0.0).unwrap();
        let mut changes = ChangedColumns::default();
        for k in 0..12 {
            let a = 0.05 * k as f64;
            cut(&mut s, 8e-3 * a.cos(), 8e-3 * a.sin(), 0.1e-3);
            changes = s.band.take_changed();
            kept.sync_completion(&s.band, &changes);
            if k % 4 == 3 {
                kept.render_image(&s.band, &tip, 0.0).unwrap();
            }
        }
        assert!(!changes.columns.is_empty(), "the last cut changed columns");
        let a = kept.render(&s.band, &tip, 0.0).unwrap();
        let b = fresh.render(&s.band, &tip, 0.0).unwrap();
        assert_eq!(a.frame.rgb, b.frame.rgb);
        assert_eq!(a.labels.completion, b.labels.completion);
        // Changes that do not follow on from what a copy shows are not applied: the next
        // render copies the whole grid.
        cut(&mut s, 0.0, 8e-3, 0.1e-3);
        let skipped = s.band.take_changed();
        cut(&mut s, 0.0, -8e-3, 0.1e-3);
        let after = s.band.take_changed();
        kept.sync_completion(&s.band, &after);
        assert!(!skipped.columns.is_empty());
        let a = kept.render(&s.band, &tip, 0.0).unwrap();
        let b = fresh.render(&s.band, &tip, 0.0).unwrap();
        assert_eq!(a.labels.completion, b.labels.completion);
    }

    #[test]
    fn sutures_are_drawn_where_the_specimen_has_them_and_change_no_label() {
        let s = scene();
        // A 0.6 mm seam along the y axis, drawn deep blue to tell it from any shell.
        let look = Look {
            suture_rgb: [0.1, 0.1, 0.9],
            ..Look::mouse_skull()
        };
        let seam = |x: f64, _y: f64| x.abs() < 0.3e-3;
        let open = |sutures: Option<&dyn Fn(f64, f64) -> bool>| {
            or_skip_without_adapter(Renderer::new(
                s.camera,
                |x, y| s.egg.surface(x, y),
                sutures,
                &s.band,
                DrillShape::cvr038(0.25e-3),
                look,
            ))
        };
        let (Some(mut plain), Some(mut seamed)) = (open(None), open(Some(&seam))) else {
            return;
        };
        let burr = Vector3::new(-7.5e-3, -2.7e-3, 1e-3);
        let a = plain.render(&s.band, &tip_at(burr), 0.0).unwrap();
        let b = seamed.render(&s.band, &tip_at(burr), 0.0).unwrap();
        assert_eq!(a.labels, b.labels, "a suture is bone to the labels");
        let rgb = |r: &Rendered, x: f64, y: f64| {
            let p = Vector3::new(x, y, s.egg.surface(x, y).unwrap().0);
            let q = s.camera.project(&p).unwrap();
            let k = 3 * (q[1] as usize * 300 + q[0] as usize);
            [0, 1, 2].map(|c| r.frame.rgb[k + c] as i32)
        };
        for y in [-4e-3, 2e-3, 5e-3] {
            let (on, off) = (rgb(&b, 0.0, y), rgb(&a, 0.0, y));
            assert!(on[2] > on[0] + 60, "on the seam, blue: {on:?}");
            assert!(off[0] > off[2], "without it, the bone: {off:?}");
            // 1 mm aside, both the same bone.
            assert_eq!(rgb(&b, 1e-3, y), rgb(&a, 1e-3, y));
        }
    }

    #[test]
    fn known_points_land_where_the_camera_model_puts_them() {
        let mut s = scene();
        let spots: Vec<Vector3<f64>> = (0..8)
            .map(|k| {
                let a = TAU * k as f64 / 8.0 + 0.3;
                let (x, y) = (8e-3 * a.cos(), 8e-3 * a.sin());
                Vector3::new(x, y, s.egg.surface(x, y).unwrap().0)
            })
            .collect();
        for p in &spots {
            cut(&mut s, p.x, p.y, 0.15e-3);
        }
        let Some(mut r) = renderer(&s) else { return };
        // The burr hovering 0.5 mm above the circle at 200°, where no spot is.
        let a = 200f64.to_radians();
        let (x, y) = (8e-3 * a.cos(), 8e-3 * a.sin());
        let burr = Vector3::new(x, y, s.egg.surface(x, y).unwrap().0 + 0.75e-3);
        let out = r.render(&s.band, &tip_at(burr), 0.0).unwrap();
        let mut seen = 0;
        for p in &spots {
            let predicted = s.camera.project(p).unwrap();
            let pixel = predicted[1] as usize * 300 + predicted[0] as usize;
            if out.labels.drill[pixel] == 1 {
                // Hidden behind the drill's handpiece: the label says so.
                assert_eq!(out.labels.completion[pixel], 0.0);
                continue;
            }
            seen += 1;
            let found = centroid(&out.labels, predicted, 15.0, |k| {
                out.labels.completion[k] > 0.0
            })
            .expect("a spot not under the drill is seen");
            let miss = (found[0] - predicted[0]).hypot(found[1] - predicted[1]);
            assert!(
                miss <= 1.0,
                "spot at {predicted:?} seen at {found:?} ({miss:.2} px)"
            );
        }
        assert!(seen >= 5, "only {seen} spots outside the drill's shadow");
        let predicted = s.camera.project(&burr).unwrap();
        let found = centroid(&out.labels, predicted, 12.0, |k| out.labels.part[k] == 1)
            .expect("burr visible");
        let miss = (found[0] - predicted[0]).hypot(found[1] - predicted[1]);
        assert!(
            miss <= 1.0,
            "burr at {predicted:?} seen at {found:?} ({miss:.2} px)"
        );
        assert!(out.labels.bbox().is_some());
        let target = out.labels.training_target(128).unwrap();
        assert_eq!(target.drill.len(), 128 * 128);
        assert!(target.completion.iter().any(|&c| c > 0.0));
    }

    /// Where the ray through pixel (u, v) meets the shell's outer surface.
    fn surface_point(s: &Scene, u: f64, v: f64) -> Vector3<f64> {
        let k = &s.camera.intrinsics;
        let c = s.camera.pose.translation.vector;
        let d = s.camera.pose.rotation * Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let mut z = 0.0;
        let mut p = c;
        for _ in 0..8 {
            p = c + d * ((z - c.z) / d.z);
            z = s.egg.surface(p.x, p.y).unwrap().0;
        }
        p
    }

    /// `count` dimples around the circle, `first` deep and each 12 µm deeper than the last,
    /// rendered with the drill out of view; `None` without an adapter.
    fn dimples(count: usize, first: f64) -> Option<(Scene, Rendered)> {
        let mut s = scene();
        for k in 0..count {
            let a = TAU * k as f64 / count as f64;
            cut(
                &mut s,
                8e-3 * a.cos(),
                8e-3 * a.sin(),
                first + 0.012e-3 * k as f64,
            );
        }
        let mut r = renderer(&s)?;
        let out = r
            .render(&s.band, &tip_at(Vector3::new(0.1, 0.1, 0.0)), 0.0)
            .unwrap();
        Some((s, out))
    }

    #[test]
    fn completion_labels_equal_the_ground_truth() {
        let Some((s, out)) = dimples(24, 0.05e-3) else {
            return;
        };
        let (w, h) = (out.labels.width as usize, out.labels.height as usize);
        let (mut checked, mut cut_pixels) = (0, 0);
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let k = y * w + x;
                if out.labels.drill[k] != 0 {
                    continue;
                }
                let p = surface_point(&s, x as f64 + 0.5, y as f64 + 0.5);
                let Some(truth) = s.band.completion_at(p.x, p.y) else {
                    assert_eq!(out.labels.completion[k], 0.0, "outside the band");
                    continue;
                };
                // Pixels straddling two columns may show either; compare where the column
                // under the pixel centre is at least 2 µm from its edges.
                let (edge, d, _) = s.band.grid_square();
                let fx = ((p.x - edge) / d).fract();
                let fy = ((p.y - edge) / d).fract();
                if !(0.1..0.9).contains(&fx) || !(0.1..0.9).contains(&fy) {
                    continue;
                }
                checked += 1;
                cut_pixels += (truth > 0.0) as usize;
                assert!(
                    (out.labels.completion[k] as f64 - truth).abs() < 1e-6,
                    "pixel ({x}, {y}): label {} vs truth {truth}",
                    out.labels.completion[k]
                );
            }
        }
        let labelled = out.labels.completion.iter().filter(|&&c| c > 0.0).count();
        assert!(
            checked > 500 && cut_pixels > 50,
            "{checked} checked, {cut_pixels} cut, {labelled} labelled cut"
        );
    }

    #[test]
    fn groove_darkens_monotonically_with_completion() {
        let Some((_, out)) = dimples(36, 0.02e-3) else {
            return;
        };
        // Mean luminance of the pixels in each completion decile.
        let mut sums = [(0.0f64, 0usize); 10];
        for (k, &c) in out.labels.completion.iter().enumerate() {
            if c > 0.0 && out.labels.drill[k] == 0 {
                let px = &out.frame.rgb[3 * k..3 * k + 3];
                let luminance =
                    0.2126 * px[0] as f64 + 0.7152 * px[1] as f64 + 0.0722 * px[2] as f64;
                let bin = ((c * 10.0) as usize).min(9);
                sums[bin].0 += luminance;
                sums[bin].1 += 1;
            }
        }
        let means: Vec<f64> = sums
            .iter()
            .filter(|s| s.1 >= 5)
            .map(|s| s.0 / s.1 as f64)
            .collect();
        println!("mean luminance by completion decile: {means:.1?}");
        assert!(means.len() >= 6, "{sums:?}");
        assert!(means.windows(2).all(|w| w[1] < w[0]), "{means:?}");
    }
}
