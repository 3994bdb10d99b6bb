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

use std::sync::mpsc;

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use rand::{Rng, RngExt};
use trepan_core::camera::{CameraModel, Frame};
use trepan_core::perception::{PixelBox, Target, bbox_of_nonzero, target};

use crate::band::Band;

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
}

/// The randomisable look of a trial's egg and light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// Shell colour, linear RGB in [0, 1].
    pub shell_rgb: [f32; 3],
    /// Relative amplitude of the shell's speckle.
    pub speckle: f32,
    /// Unit direction toward the light, drilling frame.
    pub light: Vector3<f64>,
    /// Seed of the speckle pattern.
    pub seed: u32,
}

impl Look {
    /// A white egg under a light from above and to the side.
    pub fn nominal() -> Self {
        Self {
            shell_rgb: [0.90, 0.86, 0.78],
            speckle: 0.12,
            light: Vector3::new(0.3, 0.2, 1.0).normalize(),
            seed: 1,
        }
    }

    /// A random look: shell from white to light brown, speckle, light direction.
    pub fn random(rng: &mut impl Rng) -> Self {
        let brown: f32 = rng.random_range(0.0..1.0);
        let white = [0.92f32, 0.89, 0.82];
        let tan = [0.80f32, 0.62, 0.45];
        let shell_rgb = [0, 1, 2].map(|k| white[k] + (tan[k] - white[k]) * brown);
        let azimuth: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let elevation: f64 = rng.random_range(45f64.to_radians()..85f64.to_radians());
        Self {
            shell_rgb,
            speckle: rng.random_range(0.05..0.25),
            light: Vector3::new(
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            ),
            seed: rng.random(),
        }
    }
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

    /// The training target of DESIGN §3: the drill mask and the completion cropped by the box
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

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    pos: [f32; 3],
    normal: [f32; 3],
    material: f32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    state: [f32; 4],
    shell: [f32; 4],
    light: [f32; 4],
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
// Float targets are not renderable on Mesa's desktop GL without an extension override; the
// completion travels as its f32 bits in an unsigned integer target instead.
const LABEL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Uint;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Dimensions of the drill as drawn, metres, along the tip frame's −z from the burr centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrillShape {
    /// Burr radius.
    pub burr_radius_m: f64,
    /// Radius and length of the neck behind the burr.
    pub neck: (f64, f64),
    /// Radius and length of the shank.
    pub shank: (f64, f64),
    /// Radius and length of the handpiece.
    pub handpiece: (f64, f64),
}

impl DrillShape {
    /// The drill of `assets/cvr038.urdf`: 0.5 mm burr on a thin neck, 1.2 mm shank, 21 mm
    /// handpiece; 115 mm from the burr centre to the flange.
    pub fn cvr038(burr_radius_m: f64) -> Self {
        Self {
            burr_radius_m,
            neck: (0.1e-3, 3e-3),
            shank: (0.6e-3, 17e-3),
            handpiece: (10.5e-3, 95e-3),
        }
    }
}

/// A single-level 2D texture.
fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// A color or label target with its padded readback buffer.
struct RenderTarget {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    bytes_per_pixel: u32,
    padded_row: u32,
}

impl RenderTarget {
    fn new(
        device: &wgpu::Device,
        format: wgpu::TextureFormat,
        bytes_per_pixel: u32,
        w: u32,
        h: u32,
    ) -> Self {
        let texture = texture_2d(
            device,
            "target",
            (w, h),
            format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (w * bytes_per_pixel).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * h) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Self {
            texture,
            view,
            readback,
            bytes_per_pixel,
            padded_row,
        }
    }

    fn copy(&self, encoder: &mut wgpu::CommandEncoder, w: u32, h: u32) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }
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
    color: RenderTarget,
    labels: RenderTarget,
    depth: wgpu::TextureView,
    camera: CameraModel,
    look: Look,
    adapter: String,
    state: [f32; 4],
}

impl Renderer {
    /// A renderer for `camera` (pose in the drilling frame) over the shell surface
    /// `surface(x, y) -> (z, normal)` and the columns of `band`.
    pub fn new(
        camera: CameraModel,
        surface: impl Fn(f64, f64) -> Option<(f64, Vector3<f64>)>,
        band: &Band,
        drill: DrillShape,
        look: Look,
    ) -> Result<Self, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("trepan camera"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;

        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("render.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("render.wgsl").into()),
        });
        let layout_entries = [
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(size_of::<Uniforms>() as u64),
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
        ];
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &layout_entries,
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("scene"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[
                    Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                    Some(wgpu::ColorTargetState {
                        format: LABEL_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                ],
            }),
            multiview_mask: None,
            cache: None,
        });

        // The shell: a grid over what the camera sees of the drilling plane, 0.25 mm apart.
        let view_half = 0.5 * w.max(h) as f64 / camera.intrinsics.fx.min(camera.intrinsics.fy)
            * camera.pose.translation.vector.z.abs()
            * 1.1;
        let centre = camera.pose.translation.vector;
        let cells = ((2.0 * view_half / 0.25e-3).ceil() as u32).clamp(8, 400);
        let mut shell = Vec::with_capacity(((cells + 1) * (cells + 1)) as usize);
        for j in 0..=cells {
            for i in 0..=cells {
                let x = centre.x - view_half + 2.0 * view_half * i as f64 / cells as f64;
                let y = centre.y - view_half + 2.0 * view_half * j as f64 / cells as f64;
                let (z, n) = surface(x, y).unwrap_or((-0.05, Vector3::z()));
                shell.push(Vertex {
                    pos: [x as f32, y as f32, z as f32],
                    normal: [n.x as f32, n.y as f32, n.z as f32],
                    material: 0.0,
                });
            }
        }
        let mut shell_index = Vec::with_capacity((cells * cells * 6) as usize);
        for j in 0..cells {
            for i in 0..cells {
                let a = j * (cells + 1) + i;
                let (b, c, d) = (a + 1, a + cells + 1, a + cells + 2);
                shell_index.extend_from_slice(&[a, b, d, a, d, c]);
            }
        }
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
            depth,
            camera,
            look,
            adapter: adapter_name,
            state: [origin as f32, origin as f32, texel as f32, side as f32],
        })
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
        band.completion_grid(&mut self.completion_cpu);
        let side = self.completion_side;
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.completion_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(&self.completion_cpu),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(side * 4),
                rows_per_image: Some(side),
            },
            wgpu::Extent3d {
                width: side,
                height: side,
                depth_or_array_layers: 1,
            },
        );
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
        self.read_back(w, h, with_labels)
    }

    fn read_back(
        &self,
        w: u32,
        h: u32,
        with_labels: bool,
    ) -> Result<(Vec<u8>, Vec<u8>), RenderError> {
        let targets: &[&RenderTarget] = if with_labels {
            &[&self.color, &self.labels]
        } else {
            &[&self.color]
        };
        let (tx, rx) = mpsc::channel();
        for (k, target) in targets.iter().enumerate() {
            let tx = tx.clone();
            target
                .readback
                .map_async(wgpu::MapMode::Read, .., move |r| {
                    let _ = tx.send((k, r));
                });
        }
        drop(tx);
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        for (_, r) in rx.iter() {
            r.map_err(|e| RenderError::Readback(e.to_string()))?;
        }
        let mut out = [Vec::new(), Vec::new()];
        for (target, out) in targets.iter().zip(&mut out) {
            let row = (w * target.bytes_per_pixel) as usize;
            out.reserve(row * h as usize);
            {
                let mapped = target
                    .readback
                    .get_mapped_range(..)
                    .map_err(|e| RenderError::Readback(e.to_string()))?;
                for y in 0..h as usize {
                    let start = y * target.padded_row as usize;
                    out.extend_from_slice(&mapped[start..start + row]);
                }
            }
            target.readback.unmap();
        }
        let [color, labels] = out;
        Ok((color, labels))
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

/// The drill in its tip frame: burr (sphere at the origin, part 1), then along −z the neck,
/// shank and handpiece (cylinders, part 2).
fn drill_mesh(d: &DrillShape) -> (Vec<Vertex>, Vec<u32>) {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let (rings, segments) = (10u32, 16u32);
    for i in 0..=rings {
        let theta = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = std::f64::consts::TAU * j as f64 / segments as f64;
            let n = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            let p = n * d.burr_radius_m;
            vertices.push(Vertex {
                pos: [p.x as f32, p.y as f32, p.z as f32],
                normal: [n.x as f32, n.y as f32, n.z as f32],
                material: 1.0,
            });
        }
    }
    for i in 0..rings {
        for j in 0..segments {
            let a = i * segments + j;
            let b = i * segments + (j + 1) % segments;
            indices.extend_from_slice(&[a, b, a + segments, b, b + segments, a + segments]);
        }
    }
    let mut z = 0.0;
    for (radius, length) in [d.neck, d.shank, d.handpiece] {
        let base = vertices.len() as u32;
        for end in [z, z - length] {
            for j in 0..segments {
                let phi = std::f64::consts::TAU * j as f64 / segments as f64;
                let n = Vector3::new(phi.cos(), phi.sin(), 0.0);
                vertices.push(Vertex {
                    pos: [(radius * n.x) as f32, (radius * n.y) as f32, end as f32],
                    normal: [n.x as f32, n.y as f32, 0.0],
                    material: 2.0,
                });
            }
        }
        for j in 0..segments {
            let (a, b) = (base + j, base + (j + 1) % segments);
            indices.extend_from_slice(&[a, b, a + segments, b, b + segments, a + segments]);
        }
        z -= length;
    }
    (vertices, indices)
}

/// Blurs an RGB image with a box of radius `r` pixels (separable, edges clamped): defocus.
pub fn box_blur(rgb: &mut [u8], width: u32, height: u32, r: u32) {
    if r == 0 {
        return;
    }
    let (w, h, r) = (width as usize, height as usize, r as i64);
    let mut tmp = vec![0u8; rgb.len()];
    let pass = |src: &[u8], dst: &mut [u8], horizontal: bool| {
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let mut sum = 0u32;
                    for d in -r..=r {
                        let (sx, sy) = if horizontal {
                            ((x as i64 + d).clamp(0, w as i64 - 1) as usize, y)
                        } else {
                            (x, (y as i64 + d).clamp(0, h as i64 - 1) as usize)
                        };
                        sum += src[3 * (sy * w + sx) + c] as u32;
                    }
                    dst[3 * (y * w + x) + c] = (sum as f64 / (2 * r + 1) as f64).round() as u8;
                }
            }
        }
    };
    pass(rgb, &mut tmp, true);
    pass(&tmp, rgb, false);
}

/// Adds zero-mean noise of standard deviation `std` (fraction of full scale) to an RGB image.
///
/// The noise is the sum of four uniform bytes of one random word per value (Irwin–Hall, close
/// to Gaussian and several times cheaper than a normal draw, which counts at 60 frames a
/// second).
pub fn add_noise(rgb: &mut [u8], std: f64, rng: &mut impl Rng) {
    if std <= 0.0 {
        return;
    }
    // Four uniforms on 0..=255 sum to mean 510 with variance 4 · (256² − 1) / 12.
    let scale = std * 255.0 / (4.0 * (256.0f64 * 256.0 - 1.0) / 12.0).sqrt();
    for v in rgb {
        let word: u32 = rng.random();
        let sum = (word & 0xff) + ((word >> 8) & 0xff) + ((word >> 16) & 0xff) + (word >> 24);
        *v = (*v as f64 + (sum as f64 - 510.0) * scale)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::band::BandParams;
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
                removal_rate_per_s: 1e9,
                contact_stiffness_n_per_m3: 5e10,
            },
            |x, y| egg.column(x, y),
        )
        .unwrap();
        // 23.7 mm across: pixel centres do not line up with column edges (at 24 mm they would,
        // every pixel spanning exactly four columns).
        let camera = CameraModel::looking_down(Vector3::zeros(), 0.15, 0.0237, 300, 300);
        Scene { egg, band, camera }
    }

    /// A renderer, or `None` (with the reason printed) where no adapter exists at all.
    fn renderer(s: &Scene) -> Option<Renderer> {
        match Renderer::new(
            s.camera,
            |x, y| s.egg.surface(x, y),
            &s.band,
            DrillShape::cvr038(0.25e-3),
            Look::nominal(),
        ) {
            Ok(r) => {
                println!("adapter: {}", r.adapter());
                Some(r)
            }
            Err(RenderError::NoAdapter(e)) => {
                println!("skipped: no graphics adapter at all ({e})");
                None
            }
            Err(e) => panic!("{e}"),
        }
    }

    /// Cuts a dimple with the burr's bottom `depth` below the surface at (x, y).
    fn cut(s: &mut Scene, x: f64, y: f64, depth: f64) {
        let z = s.egg.surface(x, y).unwrap().0;
        s.band
            .apply_burr(Vector3::new(x, y, z + 0.25e-3 - depth), 0.25e-3, 1.0);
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

#[cfg(test)]
mod image_tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_has_the_asked_spread_and_no_bias() {
        let mut img = vec![128u8; 300_000];
        add_noise(
            &mut img,
            0.02,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        );
        let n = img.len() as f64;
        let mean = img.iter().map(|&v| v as f64).sum::<f64>() / n;
        let sd = (img.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 128.0).abs() < 0.05, "{mean}");
        assert!((sd - 0.02 * 255.0).abs() < 0.15, "{sd}");
    }

    #[test]
    fn box_blur_spreads_a_point_and_keeps_flat_regions() {
        let (w, h) = (9u32, 9u32);
        let mut img = vec![0u8; (w * h * 3) as usize];
        let centre = 3 * (4 * w + 4) as usize;
        img[centre] = 255;
        box_blur(&mut img, w, h, 1);
        // 255 spread over a 3×3 box.
        assert_eq!(img[centre], 28);
        assert_eq!(img[3 * (3 * w + 3) as usize], 28);
        assert_eq!(img[3 * (2 * w + 2) as usize], 0);
        let mut flat = vec![77u8; (w * h * 3) as usize];
        box_blur(&mut flat, w, h, 2);
        assert!(flat.iter().all(|&v| v == 77));
    }
}
