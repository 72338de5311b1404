//! Off-screen depth rendering with wgpu: the camera's [`super::Backend::Gpu`].
//!
//! The world is rasterised rather than ray cast, but the image means the same as
//! [`super::cast_depth`]'s: for each pixel (row by row from the top left) the depth along the
//! optical axis of the first surface its ray meets, 0 where that surface is nearer than the
//! minimum range or none lies within the maximum.
//!
//! How:
//!
//! - **One device, made once.** [`GpuDepth::new`] opens the adapter, compiles the shader,
//!   makes the pipelines, the R32Float colour target, the depth-stencil buffer, the per-frame
//!   uniform buffer and the readback buffer. A frame writes 144 bytes of uniforms, draws,
//!   copies the image into the readback buffer and maps it.
//! - **A mesh of the solids, rebuilt only when they change.** Every solid becomes its side
//!   walls (one quad per outline edge; a circle as a regular polygon within 0.5 mm of it) and
//!   its two caps (ear-clipped; a cap that ear clipping cannot cut, such as a "keyhole"
//!   outline whose edges overlap, is left out: the caps of walls that tall are never what the
//!   camera sees first). Every drop-off becomes a pit: walls along its outline from its lower
//!   floor up to 0, and its bottom. A hash of every outline and height tells when the world
//!   changed (an obstacle dropped in while running).
//! - **Floor and ceiling as two quads made in the vertex shader**, centred under the camera and
//!   reaching past the farthest point any pixel can see, so they are as endless as the CPU's
//!   planes.
//! - **Holes in the floor by stencil.** Before anything else, each drop-off's outline at
//!   z = 0 is drawn as a triangle fan into the stencil buffer only, counting up on
//!   front-facing and down on back-facing triangles: the count a pixel ends with is the
//!   winding number, about the outlines, of the point where its ray meets the floor plane —
//!   not 0 exactly where the floor is missing, whatever the outline's shape (outlines are
//!   turned counter-clockwise first, so overlapping drop-offs add up rather than cancel). The
//!   floor is then drawn only where the stencil is 0, and the pit shows through the hole.
//!   (A fragment-shader point-in-polygon test does the same but made every frame six times
//!   slower on lavapipe.)
//! - **Precision.** Vertices are f32 relative to the centre of the world's bounds; the matrix
//!   from there into the optical frame (x right, y down, z forward) is composed in f64. The
//!   projection maps pixel centre (u + ½, v + ½) of the framebuffer to the optical ray
//!   ((u − cx)/fx, (v − cy)/fy, 1), as [`View::ray`] does. Visibility is a reverse-Z depth
//!   test (near clip 1 cm, far clip 1 % past the maximum range; 32-bit float depth where the
//!   adapter has it with stencil, else 24-bit); the value written is the optical z itself,
//!   interpolated perspective-correctly, which is exact on a planar triangle. Depths outside
//!   [near, far] become 0 on readback, as on the CPU.
//!
//! Nothing on the render path panics: a lost device, a failed mapping or a wgpu error makes a
//! frame of no depth and a warning in the log.

use std::collections::hash_map::DefaultHasher;
use std::f64::consts::PI;
use std::future::Future;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use std::time::{Duration, Instant};

use nalgebra::{Matrix4, Translation3};
use wgpu::util::DeviceExt;

use super::view::View;
use crate::geometry::{Outline, World, P2};

/// The near clip plane (m): anything nearer is cut away by the rasteriser. Well under any
/// minimum range, so what it cuts would be "no depth" anyway.
const NEAR_CLIP_M: f64 = 0.01;
/// The far clip plane, as a multiple of the maximum range, so a surface at the maximum range
/// itself is drawn.
const FAR_CLIP_FACTOR: f64 = 1.01;

/// A world of more solids and drop-offs than this (a building's floor plan: thousands of
/// walls) is meshed only within the camera's reach of where it stands, plus `REMESH_M`, and
/// meshed again once the camera has moved `REMESH_M` from there; what lies farther is past
/// the far plane from anywhere in that circle, so the depths are the same. Smaller worlds
/// (every built-in scenario) are meshed whole, once.
const CULL_ABOVE: usize = 256;
const REMESH_M: f64 = 8.0;
/// How far a circle's polygon may stray from the true circle (m).
const CIRCLE_TOLERANCE_M: f64 = 0.0005;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
/// The per-frame uniforms: two 4×4 matrices and the planes' vec4.
const FRAME_BYTES: usize = 144;
/// How long a frame may take on the device before it is given up as lost.
const FRAME_TIMEOUT: Duration = Duration::from_secs(10);

/// The shaders. `vs_mesh` draws the solids, the pits and the holes' fans from the vertex
/// buffer; `vs_plane` the floor (instance 0) and the ceiling (instance 1) with no vertex
/// buffer. Both pass on the depth along the optical axis.
const SHADER: &str = r#"
struct Frame {
    // Local (world minus the origin offset) → optical frame (x right, y down, z forward).
    optical_from_local: mat4x4<f32>,
    // Optical frame → clip space (reverse Z).
    clip_from_optical: mat4x4<f32>,
    // Camera x, y (local), half the side of the floor and ceiling quads, ceiling height.
    plane: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    // Depth along the optical axis (m).
    @location(0) depth: f32,
};

fn project(p: vec3<f32>) -> VsOut {
    let o = frame.optical_from_local * vec4<f32>(p, 1.0);
    var out: VsOut;
    out.clip = frame.clip_from_optical * o;
    out.depth = o.z;
    return out;
}

@vertex
fn vs_mesh(@location(0) p: vec3<f32>) -> VsOut {
    return project(p);
}

@vertex
fn vs_plane(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let xy = frame.plane.xy + corners[v] * frame.plane.z;
    return project(vec3<f32>(xy, select(frame.plane.w, 0.0, i == 0u)));
}

@fragment
fn fs_depth(in: VsOut) -> @location(0) f32 {
    return in.depth;
}
"#;

/// What went wrong on the device since it was last looked at, set from wgpu's callbacks.
#[derive(Default)]
struct Faults {
    lost: AtomicBool,
    error: AtomicBool,
}

/// The world as triangles on the device, and what it was built from.
struct Mesh {
    /// [`world_key`] of the world it was built from.
    key: u64,
    /// For a large world, where the camera was when the mesh was cut to its reach (see
    /// [`CULL_ABOVE`]); None: the whole world is in it.
    centre: Option<P2>,
    /// Subtracted from every world x, y (m).
    origin: P2,
    /// Triangle list of [f32; 3] local positions: first the holes' fans, then the solids and
    /// pits; `None` when there is nothing to draw.
    vertices: Option<wgpu::Buffer>,
    hole_vertices: u32,
    solid_vertices: u32,
}

/// The wgpu depth renderer: one device, one image size.
pub struct GpuDepth {
    adapter: String,
    device: wgpu::Device,
    queue: wgpu::Queue,
    width: u32,
    height: u32,
    /// Bytes per row in the readback buffer: width × 4 rounded up to wgpu's 256.
    padded_row: u32,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    frame: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    /// Marks the holes in the stencil buffer.
    hole_pipeline: wgpu::RenderPipeline,
    /// Solids and pits.
    mesh_pipeline: wgpu::RenderPipeline,
    /// The floor, where the stencil is 0.
    floor_pipeline: wgpu::RenderPipeline,
    ceiling_pipeline: wgpu::RenderPipeline,
    mesh: Option<Mesh>,
    faults: Arc<Faults>,
    /// A failing frame has been reported; quiet until one succeeds again.
    warned: bool,
}

impl GpuDepth {
    /// A renderer of `width × height` images on the first Vulkan adapter wgpu finds (a GPU, or
    /// a CPU one such as lavapipe); the `WGPU_BACKEND` environment variable may name others.
    /// Err(reason) when wgpu finds no adapter or device.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        Self::with_backends(width, height, wgpu::Backends::VULKAN.with_env())
    }

    /// Like [`GpuDepth::new`] but only on `backends` (none: always Err).
    pub fn with_backends(
        width: u32,
        height: u32,
        backends: wgpu::Backends,
    ) -> Result<Self, String> {
        if width == 0 || height == 0 {
            return Err(format!("cannot render a {width}×{height} image"));
        }
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .ok_or("no GPU adapter found (wgpu: the request did not finish)")?
        .map_err(|e| format!("no GPU adapter found (wgpu: {e})"))?;
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend);

        let limits = adapter.limits();
        if width.max(height) > limits.max_texture_dimension_2d {
            return Err(format!(
                "{name} cannot render {width}×{height} (textures up to {})",
                limits.max_texture_dimension_2d
            ));
        }
        // 32-bit float depth with the stencil where the adapter offers it.
        let (depth_format, required_features) = if adapter
            .features()
            .contains(wgpu::Features::DEPTH32FLOAT_STENCIL8)
        {
            (
                wgpu::TextureFormat::Depth32FloatStencil8,
                wgpu::Features::DEPTH32FLOAT_STENCIL8,
            )
        } else {
            (
                wgpu::TextureFormat::Depth24PlusStencil8,
                wgpu::Features::empty(),
            )
        };
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("conav depth"),
            required_features,
            required_limits: limits,
            ..Default::default()
        }))
        .ok_or_else(|| format!("no GPU device on {name} (wgpu: the request did not finish)"))?
        .map_err(|e| format!("no GPU device on {name} (wgpu: {e})"))?;

        // wgpu's default for an error outside a scope is to panic; here it spoils the frame.
        let faults = Arc::new(Faults::default());
        {
            let faults = faults.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                faults.error.store(true, Ordering::SeqCst);
                tracing::warn!("camera: wgpu error: {e}");
            }));
        }
        {
            let faults = faults.clone();
            device.set_device_lost_callback(move |reason, msg| {
                faults.lost.store(true, Ordering::SeqCst);
                tracing::warn!("camera: GPU device lost ({reason:?}): {msg}");
            });
        }

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("conav depth shader"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("conav depth bindings"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(FRAME_BYTES as u64),
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("conav depth layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 0,
                shader_location: 0,
            }],
        })];
        // The stencil buffer's use by each pipeline: ignored, counted or tested.
        let stencil_face = |compare, pass_op| wgpu::StencilFaceState {
            compare,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op,
        };
        let stencil = |front, back| wgpu::StencilState {
            front,
            back,
            read_mask: 0xff,
            write_mask: 0xff,
        };
        let keep = stencil_face(wgpu::CompareFunction::Always, wgpu::StencilOperation::Keep);
        let ignore = stencil(keep, keep);
        let winding = stencil(
            stencil_face(
                wgpu::CompareFunction::Always,
                wgpu::StencilOperation::IncrementWrap,
            ),
            stencil_face(
                wgpu::CompareFunction::Always,
                wgpu::StencilOperation::DecrementWrap,
            ),
        );
        let zero = stencil_face(wgpu::CompareFunction::Equal, wgpu::StencilOperation::Keep);
        let outside_holes = stencil(zero, zero);
        let pipeline =
            |label, vs, buffers: &[Option<wgpu::VertexBufferLayout>], stencil, draws: bool| {
                device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some(label),
                    layout: Some(&pipeline_layout),
                    vertex: wgpu::VertexState {
                        module: &shader,
                        entry_point: Some(vs),
                        compilation_options: Default::default(),
                        buffers,
                    },
                    // Outlines come in either winding: draw both faces.
                    primitive: wgpu::PrimitiveState {
                        topology: wgpu::PrimitiveTopology::TriangleList,
                        cull_mode: None,
                        ..Default::default()
                    },
                    // Reverse Z: 1 at the near plane, 0 at the far one; nearer wins. The holes'
                    // fans neither test nor write depth.
                    depth_stencil: Some(wgpu::DepthStencilState {
                        format: depth_format,
                        depth_write_enabled: Some(draws),
                        depth_compare: Some(if draws {
                            wgpu::CompareFunction::Greater
                        } else {
                            wgpu::CompareFunction::Always
                        }),
                        stencil,
                        bias: Default::default(),
                    }),
                    multisample: wgpu::MultisampleState::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: &shader,
                        entry_point: Some("fs_depth"),
                        compilation_options: Default::default(),
                        targets: &[Some(wgpu::ColorTargetState {
                            format: COLOR_FORMAT,
                            blend: None,
                            write_mask: if draws {
                                wgpu::ColorWrites::ALL
                            } else {
                                wgpu::ColorWrites::empty()
                            },
                        })],
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            };
        let hole_pipeline = pipeline(
            "conav depth holes",
            "vs_mesh",
            &vertex_layout,
            winding,
            false,
        );
        let mesh_pipeline = pipeline(
            "conav depth mesh",
            "vs_mesh",
            &vertex_layout,
            ignore.clone(),
            true,
        );
        let floor_pipeline = pipeline("conav depth floor", "vs_plane", &[], outside_holes, true);
        let ceiling_pipeline = pipeline("conav depth ceiling", "vs_plane", &[], ignore, true);

        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "conav depth image",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture(
            "conav depth buffer",
            depth_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (width * 4).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("conav depth readback"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("conav depth frame"),
            size: FRAME_BYTES as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("conav depth bindings"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame.as_entire_binding(),
            }],
        });
        if let Some(e) = block_on(scope.pop()).flatten() {
            return Err(format!(
                "wgpu could not set up depth rendering on {name}: {e}"
            ));
        }
        if faults.error.load(Ordering::SeqCst) || faults.lost.load(Ordering::SeqCst) {
            return Err(format!("wgpu could not set up depth rendering on {name}"));
        }
        Ok(Self {
            adapter: name,
            color_view: color.create_view(&Default::default()),
            depth_view: depth.create_view(&Default::default()),
            color,
            device,
            queue,
            width,
            height,
            padded_row,
            readback,
            frame,
            bind_group,
            hole_pipeline,
            mesh_pipeline,
            floor_pipeline,
            ceiling_pipeline,
            mesh: None,
            faults,
            warned: false,
        })
    }

    /// The adapter's name and type, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)".
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Renders `world` seen by `view` into `out` (cleared, then width × height depths in m
    /// along the optical axis, row by row from the top left; 0 = no depth), as
    /// [`super::cast_depth`] would. A frame the device fails is all 0, with a warning.
    pub fn render(&mut self, world: &World, view: &View, out: &mut Vec<f32>) {
        out.clear();
        let result = if (view.width, view.height) == (self.width, self.height) {
            self.draw(world, view, out)
        } else {
            Err(format!(
                "the view is {}×{} but the renderer was made for {}×{}",
                view.width, view.height, self.width, self.height
            ))
        };
        match result {
            Ok(()) => self.warned = false,
            Err(why) => {
                // Whatever failed may have spoilt the mesh too: rebuild it next time.
                self.mesh = None;
                if !self.warned {
                    tracing::warn!("camera: no depth from the GPU this frame: {why}");
                    self.warned = true;
                }
                out.clear();
                out.resize(view.width as usize * view.height as usize, 0.0);
            }
        }
    }

    /// One frame: uniforms, draw, copy, map, read.
    fn draw(&mut self, world: &World, view: &View, out: &mut Vec<f32>) -> Result<(), String> {
        if self.faults.lost.load(Ordering::SeqCst) {
            return Err("the GPU device was lost".into());
        }
        self.faults.error.store(false, Ordering::SeqCst);
        let key = world_key(world);
        let o = view.origin();
        let moved = |c: P2| (c[0] - o.x).hypot(c[1] - o.y) > REMESH_M;
        if (self.mesh.as_ref()).is_none_or(|m| m.key != key || m.centre.is_some_and(moved)) {
            self.mesh = Some(if world.solids.len() + world.drops.len() > CULL_ABOVE {
                // The longest ray to the far plane is a corner pixel's.
                let (w, h) = (view.width - 1, view.height - 1);
                let longest = [(0, 0), (w, 0), (0, h), (w, h)]
                    .iter()
                    .map(|&(u, v)| view.ray(u, v).norm())
                    .fold(1.0, f64::max);
                let reach = view.far_m * FAR_CLIP_FACTOR * longest + REMESH_M;
                let near = world.within([o.x, o.y], reach);
                Mesh {
                    centre: Some([o.x, o.y]),
                    ..self.build_mesh(&near, view, key)
                }
            } else {
                self.build_mesh(world, view, key)
            });
        }
        let Some(mesh) = &self.mesh else {
            return Err("no mesh".into());
        };
        self.queue
            .write_buffer(&self.frame, 0, &frame_uniforms(world, view, mesh.origin));

        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("conav depth frame"),
            });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("conav depth pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0),
                        store: wgpu::StoreOp::Discard,
                    }),
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_stencil_reference(0);
            if let Some(vertices) = &mesh.vertices {
                pass.set_vertex_buffer(0, vertices.slice(..));
                let (holes, all) = (mesh.hole_vertices, mesh.hole_vertices + mesh.solid_vertices);
                if holes > 0 {
                    pass.set_pipeline(&self.hole_pipeline);
                    pass.draw(0..holes, 0..1);
                }
                if all > holes {
                    pass.set_pipeline(&self.mesh_pipeline);
                    pass.draw(holes..all, 0..1);
                }
            }
            // Instance 0 is the floor, 1 the ceiling.
            if world.floor {
                pass.set_pipeline(&self.floor_pipeline);
                pass.draw(0..6, 0..1);
            }
            if world.ceiling_m.is_some() {
                pass.set_pipeline(&self.ceiling_pipeline);
                pass.draw(0..6, 1..2);
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);

        let mapped = Arc::new(Mutex::new(None));
        {
            let mapped = mapped.clone();
            self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
                if let Ok(mut m) = mapped.lock() {
                    *m = Some(r);
                }
            });
        }
        let polled = self.device.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(FRAME_TIMEOUT),
        });
        let state = mapped.lock().ok().and_then(|mut m| m.take());
        let fail = |this: &Self, why: String| {
            // Cancels a mapping still pending, so the next frame can map again.
            this.readback.unmap();
            Err(why)
        };
        if let Err(e) = polled {
            return fail(self, format!("waiting for the frame: {e}"));
        }
        match state {
            Some(Ok(())) => {}
            Some(Err(e)) => return fail(self, format!("mapping the image: {e}")),
            None => return fail(self, "the image was not mapped in time".into()),
        }
        if self.faults.error.load(Ordering::SeqCst) {
            return fail(self, "wgpu reported an error (see above)".into());
        }
        {
            let bytes = match self.readback.get_mapped_range(..) {
                Ok(b) => b,
                Err(e) => return fail(self, format!("reading the image: {e}")),
            };
            let (near, far) = (view.near_m as f32, view.far_m as f32);
            let row_bytes = self.width as usize * 4;
            out.reserve(self.width as usize * self.height as usize);
            for row in bytes.chunks_exact(self.padded_row as usize) {
                out.extend(row[..row_bytes].chunks_exact(4).map(|b| {
                    let d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    if d >= near && d <= far {
                        d
                    } else {
                        0.0
                    }
                }));
            }
        }
        self.readback.unmap();
        Ok(())
    }

    /// Uploads `world`'s triangles: the holes' fans, then the solids and pits.
    fn build_mesh(&self, world: &World, view: &View, key: u64) -> Mesh {
        let origin = world_origin(world).unwrap_or_else(|| {
            let o = view.origin();
            [o.x, o.y]
        });
        let geo = Geometry::of(world, origin);
        if geo.skipped_caps > 0 {
            tracing::debug!(
                "camera: {} cap(s) left out of the GPU mesh (outlines ear clipping cannot cut)",
                geo.skipped_caps
            );
        }
        let bytes: Vec<u8> = geo
            .holes
            .iter()
            .chain(&geo.triangles)
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let vertices = (!bytes.is_empty()).then(|| {
            self.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("conav depth mesh"),
                    contents: &bytes,
                    usage: wgpu::BufferUsages::VERTEX,
                })
        });
        Mesh {
            key,
            centre: None,
            origin,
            vertices,
            hole_vertices: geo.holes.len() as u32,
            solid_vertices: geo.triangles.len() as u32,
        }
    }
}

/// Runs a wgpu future to completion. On native wgpu they are ready at once (or after a
/// `device.poll`), so this only spins in case; None if it never finishes.
fn block_on<F: Future>(fut: F) -> Option<F::Output> {
    let mut fut = std::pin::pin!(fut);
    let mut cx = Context::from_waker(Waker::noop());
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
            return Some(v);
        }
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A hash of everything the mesh is made of: which solids and drop-offs, their outlines
/// and heights, and whether the floor (and so the drop-offs) is there.
fn world_key(world: &World) -> u64 {
    let mut h = DefaultHasher::new();
    world.floor.hash(&mut h);
    for list in [&world.solids, &world.drops] {
        list.len().hash(&mut h);
        for s in list {
            match &s.outline {
                Outline::Circle { center, radius } => {
                    0u8.hash(&mut h);
                    [center[0], center[1], *radius]
                        .map(f64::to_bits)
                        .hash(&mut h);
                }
                Outline::Polygon(pts) => {
                    1u8.hash(&mut h);
                    pts.len().hash(&mut h);
                    for p in pts {
                        p.map(f64::to_bits).hash(&mut h);
                    }
                }
            }
            [s.z_min, s.z_max].map(f64::to_bits).hash(&mut h);
        }
    }
    h.finish()
}

/// The centre of the bounds of every solid and drop-off, or None in an empty world.
fn world_origin(world: &World) -> Option<P2> {
    let (lo, hi) = world.solids.iter().chain(&world.drops).fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), s| {
            let (l, h) = s.outline.bounds();
            (
                [lo[0].min(l[0]), lo[1].min(l[1])],
                [hi[0].max(h[0]), hi[1].max(h[1])],
            )
        },
    );
    (lo[0].is_finite() && hi[0].is_finite() && lo[1].is_finite() && hi[1].is_finite())
        .then(|| [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])])
}

/// The bytes of `Frame` in the shader for `view` of `world`, its mesh made about `origin`.
fn frame_uniforms(world: &World, view: &View, origin: P2) -> Vec<u8> {
    let world_from_local = Translation3::new(origin[0], origin[1], 0.0);
    let optical_from_local =
        (view.world_from_optical.inverse() * world_from_local).to_homogeneous();
    let (w, h) = (f64::from(view.width), f64::from(view.height));
    let (n, f) = (NEAR_CLIP_M, view.far_m * FAR_CLIP_FACTOR);
    // x_fb = fx·x/z + cx + ½ and ndc_x = 2·x_fb/W − 1; y_fb likewise but ndc_y = 1 − 2·y_fb/H;
    // depth n·f/((f − n)·z) − n/(f − n): 1 at z = n, 0 at z = f.
    #[rustfmt::skip]
    let clip_from_optical = Matrix4::new(
        2.0 * view.fx / w, 0.0, 2.0 * (view.cx + 0.5) / w - 1.0, 0.0,
        0.0, -2.0 * view.fy / h, 1.0 - 2.0 * (view.cy + 0.5) / h, 0.0,
        0.0, 0.0, -n / (f - n), n * f / (f - n),
        0.0, 0.0, 1.0, 0.0,
    );
    // The floor and ceiling quads reach past the farthest point any pixel can see.
    let (right, bottom) = (view.width - 1, view.height - 1);
    let longest_ray = [(0, 0), (right, 0), (0, bottom), (right, bottom)]
        .into_iter()
        .map(|(u, v)| view.ray(u, v).norm())
        .fold(1.0, f64::max);
    let half = f * longest_ray * 1.05 + 1.0;
    let o = view.origin();
    let plane = [
        o.x - origin[0],
        o.y - origin[1],
        half,
        world.ceiling_m.unwrap_or(0.0),
    ];
    let mut bytes = Vec::with_capacity(FRAME_BYTES);
    // nalgebra stores matrices column by column, as WGSL does.
    for v in optical_from_local
        .iter()
        .chain(clip_from_optical.iter())
        .chain(&plane)
    {
        bytes.extend((*v as f32).to_le_bytes());
    }
    bytes
}

/// The world as the device draws it, relative to an origin.
#[derive(Debug, Default)]
struct Geometry {
    /// Triangle list (local x, y, z).
    triangles: Vec<[f32; 3]>,
    /// Fans of the drop-offs' outlines at z = 0, counter-clockwise (seen from above), for
    /// the stencil.
    holes: Vec<[f32; 3]>,
    /// Caps that ear clipping could not cut.
    skipped_caps: usize,
}

impl Geometry {
    fn of(world: &World, origin: P2) -> Self {
        let mut geo = Self::default();
        for s in &world.solids {
            if s.z_max > s.z_min {
                geo.prism(&s.outline, s.z_min, s.z_max, true, origin);
            }
        }
        // Without a floor there is nothing to fall through: the CPU ignores drop-offs then.
        if world.floor {
            for d in &world.drops {
                if d.z_min < 0.0 {
                    geo.prism(&d.outline, d.z_min, 0.0, false, origin);
                    geo.hole(&d.outline, origin);
                }
            }
        }
        geo
    }

    /// Walls of `outline` from `z0` to `z1`, its bottom at `z0` and, with `top`, its lid.
    fn prism(&mut self, outline: &Outline, z0: f64, z1: f64, top: bool, origin: P2) {
        let (ring, convex) = match outline {
            Outline::Circle { center, radius } => (circle_ring(*center, *radius), true),
            Outline::Polygon(pts) => (clean_ring(pts), false),
        };
        if ring.len() < 3 {
            return;
        }
        let at = |p: P2, z: f64| {
            [
                (p[0] - origin[0]) as f32,
                (p[1] - origin[1]) as f32,
                z as f32,
            ]
        };
        for (i, &a) in ring.iter().enumerate() {
            let b = ring[(i + 1) % ring.len()];
            let (a0, a1, b0, b1) = (at(a, z0), at(a, z1), at(b, z0), at(b, z1));
            self.triangles.extend([a0, b0, b1, a0, b1, a1]);
        }
        let cap = if convex {
            Some((1..ring.len() - 1).map(|i| [0, i, i + 1]).collect())
        } else {
            triangulate(&ring)
        };
        let Some(cap) = cap else {
            self.skipped_caps += 1 + usize::from(top);
            return;
        };
        let heights: &[f64] = if top { &[z0, z1] } else { &[z0] };
        for &z in heights {
            for t in &cap {
                self.triangles.extend(t.map(|i| at(ring[i], z)));
            }
        }
    }

    /// A triangle fan of `outline` at z = 0, turned counter-clockwise: its triangles' signed
    /// coverage adds up to the winding number about the outline.
    fn hole(&mut self, outline: &Outline, origin: P2) {
        let mut ring = match outline {
            Outline::Circle { center, radius } => circle_ring(*center, *radius),
            Outline::Polygon(pts) => clean_ring(pts),
        };
        if ring.len() < 3 {
            return;
        }
        let area2: f64 = (0..ring.len())
            .map(|i| cross3([0.0; 2], ring[i], ring[(i + 1) % ring.len()]))
            .sum();
        if area2 < 0.0 {
            ring.reverse();
        }
        let at = |p: P2| [(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32, 0.0];
        for i in 1..ring.len() - 1 {
            self.holes
                .extend([at(ring[0]), at(ring[i]), at(ring[i + 1])]);
        }
    }
}

/// How many sides a circle of `radius` needs to stay within [`CIRCLE_TOLERANCE_M`] of it
/// (48 to 512).
fn circle_segments(radius: f64) -> usize {
    let x = (1.0 - CIRCLE_TOLERANCE_M / radius.max(1e-9)).max(-1.0);
    let n = (PI / x.acos()).ceil();
    if n.is_finite() {
        (n as usize).clamp(48, 512)
    } else {
        512
    }
}

/// A circle as a regular polygon. Its vertices lie a little outside the circle, so that the
/// sides' error (inside at their middles, outside at the corners) is split evenly.
fn circle_ring(center: P2, radius: f64) -> Vec<P2> {
    let n = circle_segments(radius);
    let r = radius * 2.0 / (1.0 + (PI / n as f64).cos());
    (0..n)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n as f64;
            [center[0] + r * a.cos(), center[1] + r * a.sin()]
        })
        .collect()
}

/// The outline without repeated consecutive points (nor a closing copy of the first).
fn clean_ring(pts: &[P2]) -> Vec<P2> {
    let mut ring: Vec<P2> = Vec::with_capacity(pts.len());
    for &p in pts {
        if ring.last() != Some(&p) {
            ring.push(p);
        }
    }
    while ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    ring
}

fn cross3(a: P2, b: P2, c: P2) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Ear clipping of a simple polygon (either winding): triangles as indices into `ring`, or
/// None where no ear can be found (an outline that is not simple, or a "keyhole" whose edges
/// overlap). Only triangles that are certainly inside are made: a candidate ear is refused if
/// any other vertex lies in it or on its edges.
fn triangulate(ring: &[P2]) -> Option<Vec<[usize; 3]>> {
    let n = ring.len();
    if n < 3 {
        return None;
    }
    let area2: f64 = (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum();
    let (lo, hi) = ring
        .iter()
        .fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(l, h), p| {
            (
                [l[0].min(p[0]), l[1].min(p[1])],
                [h[0].max(p[0]), h[1].max(p[1])],
            )
        });
    let scale = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    // Twice-areas below this count as zero.
    let eps = 1e-12 * scale * scale;
    if area2.abs() <= eps {
        return None;
    }
    // Counter-clockwise from here on.
    let mut idx: Vec<usize> = (0..n).collect();
    if area2 < 0.0 {
        idx.reverse();
    }
    let mut tris = Vec::with_capacity(n - 2);
    let mut i = 0;
    let mut since_ear = 0;
    while idx.len() > 3 {
        let m = idx.len();
        let (ip, ic, inx) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
        let (a, b, c) = (ring[ip], ring[ic], ring[inx]);
        let turn = cross3(a, b, c);
        if turn.abs() <= eps {
            // Collinear (or a spike doubling back): dropping it changes no area.
            idx.remove(i);
            i %= idx.len();
            since_ear = 0;
            continue;
        }
        let blocked = turn < 0.0
            || idx.iter().any(|&k| {
                k != ip && k != ic && k != inx && {
                    let p = ring[k];
                    cross3(a, b, p) >= -eps && cross3(b, c, p) >= -eps && cross3(c, a, p) >= -eps
                }
            });
        if !blocked {
            tris.push([ip, ic, inx]);
            idx.remove(i);
            i %= idx.len();
            since_ear = 0;
            continue;
        }
        i = (i + 1) % m;
        since_ear += 1;
        if since_ear > m {
            return None;
        }
    }
    if idx.len() == 3 && cross3(ring[idx[0]], ring[idx[1]], ring[idx[2]]) > eps {
        tris.push([idx[0], idx[1], idx[2]]);
    }
    Some(tris)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{cast_depth, CameraModel, View};
    use crate::geometry::{Outline, Solid, World};
    use conav_protocol::{Mount, Pose2};

    /// GPU tests one at a time: they share two cores with everything else, and the timing
    /// means more alone.
    static GPU: Mutex<()> = Mutex::new(());

    const W: u32 = 672;
    const H: u32 = 376;

    /// The default camera, its depth at the image's full size (W × H).
    fn full_size() -> CameraModel {
        CameraModel {
            depth_binning: 1,
            ..CameraModel::default()
        }
    }

    fn gpu() -> Option<GpuDepth> {
        match GpuDepth::new(W, H) {
            Ok(g) => {
                println!("GPU depth on {}", g.adapter());
                Some(g)
            }
            Err(why) => {
                println!("skipping the GPU test: {why}");
                None
            }
        }
    }

    /// The default camera (35° down, on the right armrest) on a chair at the origin.
    fn pitched_view() -> View {
        View::of(&full_size(), Pose2::new(0.0, 0.0, 0.0))
    }

    /// A level camera 0.8 m above the origin looking along +x: optical z = world x.
    fn level_view() -> View {
        let model = CameraModel {
            mount: Mount {
                x: 0.0,
                y: 0.0,
                z: 0.8,
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            },
            ..full_size()
        };
        View::of(&model, Pose2::new(0.0, 0.0, 0.0))
    }

    fn the_box() -> Solid {
        Solid::new(
            0,
            Solid::rectangle([3.0, 0.0], 0.5, 2.0, 0.0),
            0.0,
            1.5,
            100,
        )
    }

    fn centre(depth: &[f32]) -> f32 {
        depth[(H / 2 * W + W / 2) as usize]
    }

    #[test]
    fn centre_pixel_matches_the_cpu_and_the_analytic_depth() {
        let _lock = GPU.lock();
        let Some(mut g) = gpu() else { return };
        let world = World {
            solids: vec![the_box()],
            floor: true,
            ceiling_m: None,
            drops: Vec::new(),
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());

        // Level: the centre pixel meets the box's near face, x = 2.75, square to the axis.
        let view = level_view();
        g.render(&world, &view, &mut a);
        cast_depth(&world, &view, &mut b);
        assert_eq!(a.len(), (W * H) as usize);
        let (gpu_d, cpu_d) = (centre(&a), centre(&b));
        println!("level centre: GPU {gpu_d} m, CPU {cpu_d} m, analytic 2.75 m");
        assert!((gpu_d - cpu_d).abs() < 1e-3);
        assert!((gpu_d - 2.75).abs() < 1e-3);
        assert!((cpu_d - 2.75).abs() < 1e-6);

        // Pitched 35° down: the centre pixel meets the floor, at z0 / −ray.z along the axis.
        let view = pitched_view();
        g.render(&world, &view, &mut a);
        cast_depth(&world, &view, &mut b);
        let ray = view.ray(W / 2, H / 2);
        let analytic = (view.origin().z / -ray.z) as f32;
        let (gpu_d, cpu_d) = (centre(&a), centre(&b));
        println!("pitched centre: GPU {gpu_d} m, CPU {cpu_d} m, analytic {analytic} m");
        assert!((gpu_d - cpu_d).abs() < 1e-3);
        assert!((gpu_d - analytic).abs() < 1e-3);
    }

    /// Floor, ceiling, a box, a cylinder, a low concave L, a far wall and a pit.
    fn scene() -> World {
        let l_shape = Outline::Polygon(vec![
            [1.0, 0.4],
            [1.8, 0.4],
            [1.8, 0.6],
            [1.2, 0.6],
            [1.2, 1.2],
            [1.0, 1.2],
        ]);
        // Concave, so the holes' fans overlap with both windings.
        let pit = Outline::Polygon(vec![
            [1.2, -0.9],
            [2.0, -1.0],
            [2.2, -0.5],
            [1.7, -0.1],
            [1.6, -0.5],
            [1.2, -0.3],
        ]);
        let manhole = Outline::Circle {
            center: [1.0, -1.3],
            radius: 0.25,
        };
        World {
            solids: vec![
                Solid::new(
                    0,
                    Solid::rectangle([3.0, 0.8], 0.6, 0.8, 0.3),
                    0.0,
                    1.2,
                    100,
                ),
                Solid::new(
                    1,
                    Outline::Circle {
                        center: [2.6, -1.6],
                        radius: 0.3,
                    },
                    0.0,
                    0.9,
                    100,
                ),
                Solid::new(2, l_shape, 0.0, 0.1, 100),
                Solid::new(
                    3,
                    Solid::rectangle([7.0, 0.0], 0.2, 30.0, 0.0),
                    0.0,
                    2.6,
                    100,
                ),
            ],
            floor: true,
            ceiling_m: Some(2.6),
            drops: vec![
                Solid::new(4, pit, -0.5, 0.0, 0),
                Solid::new(5, manhole, -0.3, 0.0, 0),
            ],
        }
    }

    /// Compares the images away from silhouettes; returns the share of those that agree.
    fn compare(name: &str, gpu: &[f32], cpu: &[f32]) -> f64 {
        let (w, h) = (W as usize, H as usize);
        let (mut edges, mut agree, mut worse, mut max_err) = (0, 0, 0, 0f32);
        let mut zero_mismatch = 0;
        for v in 0..h {
            for u in 0..w {
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for y in v.saturating_sub(1)..(v + 2).min(h) {
                    for x in u.saturating_sub(1)..(u + 2).min(w) {
                        lo = lo.min(cpu[y * w + x]);
                        hi = hi.max(cpu[y * w + x]);
                    }
                }
                if hi - lo > 0.05 {
                    edges += 1;
                    continue;
                }
                let i = v * w + u;
                let err = (gpu[i] - cpu[i]).abs();
                if (gpu[i] == 0.0) != (cpu[i] == 0.0) {
                    zero_mismatch += 1;
                }
                if err < 1e-3 {
                    agree += 1;
                } else {
                    worse += 1;
                }
                max_err = max_err.max(err);
            }
        }
        let compared = agree + worse;
        let share = agree as f64 / compared.max(1) as f64;
        let seen = cpu.iter().filter(|d| **d > 0.0).count();
        println!(
            "{name}: {} pixels ({seen} with depth on the CPU), {edges} at silhouettes; of the \
             other {compared}, {agree} agree within 1 mm ({:.3} %), {worse} do not, \
             {zero_mismatch} depth/no-depth mismatches, largest difference {max_err:.4} m",
            w * h,
            100.0 * share
        );
        share
    }

    #[test]
    fn whole_images_match_the_cpu_ray_cast() {
        let _lock = GPU.lock();
        let Some(mut g) = gpu() else { return };
        let world = scene();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        // Ahead and down, as mounted; level (floor and ceiling); and looking down into the
        // pits from beside them (their walls and bottoms).
        let mut steep = full_size();
        steep.mount.pitch = 60f32.to_radians();
        let views = [
            ("pitched", pitched_view(), 1000),
            ("level", level_view(), 0),
            (
                "into the pits",
                View::of(&steep, Pose2::new(0.9, -0.3, -0.2)),
                20_000,
            ),
        ];
        for (name, view, min_below_floor) in views {
            g.render(&world, &view, &mut a);
            cast_depth(&world, &view, &mut b);
            assert_eq!(a.len(), b.len());
            assert!(
                compare(name, &a, &b) >= 0.99,
                "{name}: too many pixels differ"
            );
            // How many pixels see below the floor: the pits are in view, not just the floor.
            let below = b
                .iter()
                .enumerate()
                .filter(|&(i, &d)| {
                    let (u, v) = ((i % W as usize) as u32, (i / W as usize) as u32);
                    d > 0.0 && view.origin().z + f64::from(d) * view.ray(u, v).z < -0.01
                })
                .count();
            println!("{name}: {below} pixels see into a pit");
            assert!(
                below >= min_below_floor,
                "{name}: {below} pixels in the pits"
            );
        }
    }

    #[test]
    fn the_mesh_follows_the_world() {
        let _lock = GPU.lock();
        let Some(mut g) = gpu() else { return };
        let view = level_view();
        let mut world = World {
            solids: Vec::new(),
            floor: true,
            ceiling_m: None,
            drops: Vec::new(),
        };
        let mut out = Vec::new();
        g.render(&world, &view, &mut out);
        // Just below the horizon: the floor, but beyond the maximum range.
        assert_eq!(centre(&out), 0.0);
        world.solids.push(the_box());
        g.render(&world, &view, &mut out);
        assert!((centre(&out) - 2.75).abs() < 1e-3, "{}", centre(&out));
        world.solids[0] = Solid::new(0, Solid::rectangle([5.0, 0.0], 0.5, 2.0, 0.0), 0.0, 1.5, 1);
        g.render(&world, &view, &mut out);
        assert!((centre(&out) - 4.75).abs() < 1e-3, "{}", centre(&out));
        world.solids.clear();
        g.render(&world, &view, &mut out);
        assert_eq!(centre(&out), 0.0);
    }

    #[test]
    fn no_backends_no_renderer() {
        let Err(why) = GpuDepth::with_backends(W, H, wgpu::Backends::empty()) else {
            panic!("a renderer with no backends");
        };
        println!("with no backends: {why}");
        assert!(why.starts_with("no GPU adapter found"), "{why}");
    }

    fn area(ring: &[P2], tris: &[[usize; 3]]) -> f64 {
        tris.iter()
            .map(|t| 0.5 * cross3(ring[t[0]], ring[t[1]], ring[t[2]]).abs())
            .sum()
    }

    #[test]
    fn ear_clipping() {
        let l = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        let tris = triangulate(&l).unwrap();
        assert_eq!(tris.len(), 4);
        assert!((area(&l, &tris) - 4.0).abs() < 1e-12);
        // Clockwise, with a collinear point.
        let mut sq = vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.5], [1.0, 0.0]];
        let tris = triangulate(&sq).unwrap();
        assert!((area(&sq, &tris) - 1.0).abs() < 1e-12);
        sq.reverse();
        assert!((area(&sq, &triangulate(&sq).unwrap()) - 1.0).abs() < 1e-12);
        // A keyhole room outline (a 4 m square with a 3 m square hole, joined by a slit):
        // either cut right or left out, never a triangle over the hole.
        let keyhole = vec![
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 4.0],
            [0.0, 4.0],
            [0.0, 0.0],
            [0.5, 0.5],
            [0.5, 3.5],
            [3.5, 3.5],
            [3.5, 0.5],
            [0.5, 0.5],
        ];
        let ring = clean_ring(&keyhole);
        if let Some(tris) = triangulate(&ring) {
            assert!((area(&ring, &tris) - 7.0).abs() < 1e-9);
        }
        assert!(triangulate(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]).is_none());
    }

    #[test]
    fn circles_stay_within_half_a_millimetre() {
        for r in [0.05, 0.3, 1.0] {
            let n = circle_segments(r);
            let ring = circle_ring([0.0, 0.0], r);
            let corner = (ring[0][0].hypot(ring[0][1]) - r).abs();
            let mid = [
                0.5 * (ring[0][0] + ring[1][0]),
                0.5 * (ring[0][1] + ring[1][1]),
            ];
            let side = (mid[0].hypot(mid[1]) - r).abs();
            assert!(
                corner < CIRCLE_TOLERANCE_M && side < CIRCLE_TOLERANCE_M,
                "{r}: {n}"
            );
        }
    }
}
