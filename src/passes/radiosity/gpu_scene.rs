//! GPU side shared by the radiosity and particle passes: the scene as the shaders trace it
//! ([`GiScene`]), the pipelines ([`RadiosityPass`]) and buffer helpers.
//!
//! The shaders trace the DAG themselves (glsl/radiosity/common.glsl, a copy of the ray
//! caster's traversal for the encoded layout without level of detail), because the DAG ray
//! caster's buffers are private to its pass; every buffer is reached by device address.

use crate::dag::Dag;
use crate::dag::encode::{EncodeOptions, encode};
use crate::gpu::{Buffer, ComputePipeline, GpuContext, GpuError, GpuResult, MemoryLocation, PushBlock, shaders, vk};

use super::RadiosityError;
use crate::passes::dag_raycast::AttrDesc;

/// `RtDag` of glsl/radiosity/common.glsl.
#[repr(C)]
#[derive(Clone, Copy, Default, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct DagRef {
    pub header: u64,
    pub words: u64,
    pub levels: u32,
    pub flags: u32,
    pub color: AttrDesc,
    pub normal: AttrDesc,
}
const _: () = assert!(std::mem::size_of::<DagRef>() == 120);

/// A DAG uploaded for the radiosity shaders: an encoded geometry and color and normal
/// arrays (plain, or palette-compressed beyond the device's largest allocation).
pub struct GiScene {
    header: Buffer,
    words: Buffer,
    colors: Buffer,
    normals: Buffer,
    pub(crate) dag: DagRef,
    pub levels: u32,
    pub bytes: u64,
}

/// The deepest scene the shaders' traversal stacks hold.
pub const MAX_LEVELS: u32 = 17;

impl GiScene {
    /// Encodes `dag` with `options` (e.g. [`EncodeOptions::all`]) and uploads it.
    pub fn upload(ctx: &GpuContext, dag: &Dag, options: EncodeOptions) -> GpuResult<Self> {
        if dag.levels == 0 || dag.levels > MAX_LEVELS {
            return Err(RadiosityError::TooDeep(dag.levels).into());
        }
        if dag.voxel_count() == 0 {
            return Err(RadiosityError::EmptyScene.into());
        }
        let e = encode(dag, options).map_err(|e| GpuError::Invalid(e.to_string()))?;
        if e.words.len() as u64 >= u32::MAX as u64 || dag.svo_node_count() > u32::MAX as u64 {
            return Err(RadiosityError::TooMany {
                what: "DAG words or attributes",
                count: (e.words.len() as u64).max(dag.svo_node_count()),
                max: u32::MAX as u64,
            }
            .into());
        }
        let up = |name: &str, w: &[u32]| {
            ctx.buffer_from(
                name,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                if w.is_empty() { &[0] } else { w },
            )
        };
        let header = crate::passes::dag_raycast::upload_dag_header(ctx, "gi dag header", &e.header)?;
        let words = crate::passes::dag_raycast::upload_dag_words(ctx, "gi dag words", &e.words)?;
        // Attributes as plain arrays, or palette-compressed (which the shaders read alike)
        // where a plain array exceeds the device's largest allocation.
        let max = ctx.info().max_memory_allocation_size;
        let attr = |name: &str, values: &[u32]| -> GpuResult<(Buffer, AttrDesc)> {
            if max != 0 && 4 * values.len() as u64 > max {
                let a = crate::passes::dag_raycast::upload_attr(
                    ctx,
                    name,
                    values,
                    crate::passes::dag_raycast::AttrLayout::Palette,
                    None,
                )?;
                return Ok((a.buf, a.desc));
            }
            let b = up(name, values)?;
            let d = AttrDesc {
                addr: b.device_address()?,
                len: values.len() as u64,
                ..Default::default()
            };
            Ok((b, d))
        };
        let (colors, color) = attr("gi dag colors", &dag.attributes.colors)?;
        let (normals, normal) = attr("gi dag normals", &dag.attributes.normals)?;
        let dag_ref = DagRef {
            header: header.device_address()?,
            words: words.device_address()?,
            levels: dag.levels,
            flags: options.bits(),
            color,
            normal,
        };
        let bytes = header.size + words.size + colors.size + normals.size;
        Ok(Self {
            header,
            words,
            colors,
            normals,
            dag: dag_ref,
            levels: dag.levels,
            bytes,
        })
    }
}

impl GiScene {
    /// The buffers the shaders read through [`GiScene::dag`]'s addresses.
    pub(crate) fn buffers(&self) -> [&Buffer; 4] {
        [&self.header, &self.words, &self.colors, &self.normals]
    }
}

/// The compute pipelines of the radiosity and particle passes: each reads its params from
/// one storage buffer (binding 0) and everything else by device address.
pub struct RadiosityPass {
    pub(crate) vpl: ComputePipeline,
    pub(crate) vpl_scan: ComputePipeline,
    pub(crate) gbuffer: ComputePipeline,
    pub(crate) groups: ComputePipeline,
    pub(crate) gather: ComputePipeline,
    pub(crate) bilateral: ComputePipeline,
    pub(crate) particles: ComputePipeline,
}

/// Push constants of every kernel (a mode word and spares).
pub(crate) type Push = [u32; 4];

impl RadiosityPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let k = |spirv: &[u32]| ComputePipeline::over_storage_buffers(ctx, spirv, 1, PushBlock::of::<Push>());
        Ok(Self {
            vpl: k(shaders::RADIOSITY_VPL_COMP)?,
            vpl_scan: k(shaders::RADIOSITY_VPL_SCAN_COMP)?,
            gbuffer: k(shaders::RADIOSITY_GBUFFER_COMP)?,
            groups: k(shaders::RADIOSITY_GROUPS_COMP)?,
            gather: k(shaders::RADIOSITY_GATHER_COMP)?,
            bilateral: k(shaders::RADIOSITY_BILATERAL_COMP)?,
            particles: k(shaders::RADIOSITY_PARTICLES_COMP)?,
        })
    }
}

/// A device-local storage buffer of at least `bytes` (≥ 16) bytes, reached by address.
pub(crate) fn device_buffer(ctx: &GpuContext, name: &str, bytes: u64) -> GpuResult<Buffer> {
    Buffer::new(
        ctx,
        name,
        bytes.max(16),
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
    )
}

/// A params buffer (binding 0) holding one `T`.
pub(crate) fn params<T: bytemuck::Pod>(ctx: &GpuContext, name: &str, p: &T) -> GpuResult<Buffer> {
    ctx.buffer_from(name, vk::BufferUsageFlags::STORAGE_BUFFER, std::slice::from_ref(p))
}

/// The device address of a storage buffer (an error for a buffer without one, never 0).
pub(crate) fn addr(b: &Buffer) -> GpuResult<u64> {
    b.device_address()
}

pub(crate) fn v4(v: glam::Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}
