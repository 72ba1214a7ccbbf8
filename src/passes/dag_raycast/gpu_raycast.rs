//! GPU ray casting of an encoded DAG (`glsl/dag/raycast.comp`), checked against the CPU
//! reference ray caster ([`super::raycast`]). Every geometry encoding of [`crate::dag::encode`] and both
//! attribute layouts (plain, palette) are read directly by one shader; the buffers are
//! reached by device address, so arrays larger than one storage-buffer binding (128 MiB on
//! lavapipe) need no splitting.

use glam::Vec3;

use crate::camera::Camera;
use crate::dag::encode::{EncodeOptions, EncodedDag, encode};
use crate::dag::format::Compressed;
use crate::dag::palette::PaletteArray;
use crate::dag::{Dag, palette};
use crate::gpu::{
    Buffer, ComputePipeline, DescriptorSetLayout, Frame, GpuContext, GpuError, GpuResult, LoopGuard, MemoryLocation,
    PushBlock, Scope, Specialization, TexelView, Timing, shaders, vk,
};

/// One attribute array as the shaders see it (`VwAttr` in glsl/include/dag_attributes.glsl;
/// also the radiosity passes' plain arrays, mode 0).
#[repr(C)]
#[derive(Clone, Copy, Default, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct AttrDesc {
    pub addr: u64,
    /// Bits 0..7: 0 plain, 1 palette, 2 absent; bits 8..15: the bucket table's shift.
    pub mode: u32,
    pub c: u32,
    pub mat_off: u32,
    pub pal_off: u32,
    pub dir_off: u32,
    pub bits_off: u32,
    pub dir_count: u32,
    pub lut_off: u32,
    pub len: u64,
}
const _: () = assert!(std::mem::size_of::<AttrDesc>() == 48);

/// `Params` of glsl/dag/raycast.comp (a std140 uniform block; every member is aligned, so
/// its offsets are the natural ones).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    header_addr: u64,
    words_addr: u64,
    out_addr: u64,
    levels: u32,
    flags: u32,
    color: AttrDesc,
    normal: AttrDesc,
    reflect: AttrDesc,
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    light: [f32; 4],
    background: [f32; 4],
    width: u32,
    height: u32,
    tan_half: f32,
    aspect: f32,
    pixel_size: f32,
    lod_pixels: f32,
    shadows: u32,
    reflections: u32,
    gi_samples: u32,
    pad0: u32,
    /// The [`LoopGuard`] flag.
    guard: u64,
    /// `f32[3 * pixels]`: the color-bleeding sum carried between dispatches (0: one dispatch).
    gi_addr: u64,
    pad1: [u32; 2],
    /// [`GpuDag::level_table`], read by the trace as `VW_LEVEL(d)`.
    level: [[u32; 4]; LEVEL_TABLE],
}
const _: () = assert!(std::mem::size_of::<Params>() == 336 + 16 * LEVEL_TABLE);
const _: () = assert!(std::mem::offset_of!(Params, guard) == 312);
const _: () = assert!(std::mem::offset_of!(Params, level) == 336);
const _: () = assert!(std::mem::offset_of!(Params, color) == 32);
const _: () = assert!(std::mem::offset_of!(Params, eye) == 176);
const _: () = assert!(std::mem::offset_of!(Params, width) == 272);
const _: () = assert!(std::mem::offset_of!(Params, shadows) == 296);

/// The push constants of glsl/dag/raycast.comp: one dispatch's share of the color-bleeding
/// samples, `gi_first..gi_first + gi_count`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Chunk {
    gi_first: u32,
    gi_count: u32,
}
crate::push_constants!(Chunk { gi_first, gi_count });

/// Color-bleeding samples per dispatch on lavapipe, which ends every loop of a shader
/// invocation after 65,535 iterations in all, and a pixel's samples each trace one or two rays
/// of up to a few hundred steps. Other devices take all samples in one dispatch.
pub const LAVAPIPE_GI_CHUNK: u32 = 16;

/// Entries of the level table: levels 0..=L for L ≤ MAX_LEVELS.
pub const LEVEL_TABLE: usize = crate::voxel::MAX_LEVELS as usize + 1;

/// How attributes are laid out on the GPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttrLayout {
    Plain,
    Palette,
}

/// A DAG uploaded for ray casting: geometry in one encoding, attributes in one layout.
pub struct GpuDag {
    /// The words as an R32_UINT texel view, when they fit maxTexelBufferElements (the ray
    /// caster then reads them as texels). Declared first: views are destroyed before their
    /// buffers.
    texel: Option<TexelView>,
    header: Buffer,
    words: Buffer,
    color: GpuAttr,
    normal: GpuAttr,
    /// None when no voxel reflects.
    reflect: Option<GpuAttr>,
    pub levels: u32,
    pub options: EncodeOptions,
    /// Bytes on the GPU (geometry + attributes).
    pub bytes: u64,
    pub kind: GeometryKind,
    /// Per level d: (data base, field widths, entropy pointer table base, 0) of an encoded
    /// DAG; (level base, 0, 0, 0) of a node layout. A copy of the header's level records
    /// for the shaders' uniform block (glsl/include/dag_trace.glsl `VW_LEVEL`).
    pub level_table: [[u32; 4]; LEVEL_TABLE],
}

/// One attribute array on the GPU, with texel views when it fits them.
pub(crate) struct GpuAttr {
    view: Option<TexelView>,
    pub(crate) buf: Buffer,
    pub(crate) desc: AttrDesc,
}

/// An R32_UINT view of `buf`, or None beyond maxTexelBufferElements (the shader then reads
/// it through its buffer reference).
fn word_view(ctx: &GpuContext, buf: &Buffer) -> GpuResult<Option<TexelView>> {
    TexelView::if_fits(ctx, buf, vk::Format::R32_UINT, 4)
}

/// Which geometry layout a [`GpuDag`] holds (the shader's LAYOUT specialization constant).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeometryKind {
    /// An [`crate::dag::encode`] encoding with separate attribute arrays.
    Encoded = 0,
    /// The colored DAG baseline, attributes in the nodes.
    Cdag = 1,
    /// The plain SVO, attributes in the nodes.
    Svo = 2,
}

fn storage(ctx: &GpuContext, name: &str, words: &[u32]) -> GpuResult<Buffer> {
    ctx.buffer_from(name, vk::BufferUsageFlags::STORAGE_BUFFER, words)
}

/// Uploads the header of an encoded DAG followed by the shaders' packed level table: per level
/// d, at `HEADER_WORDS + LEVEL_WORDS · L + 2d`, the data base and the field widths in one
/// word (mask bytes | offset bytes << 4 | pointer mode << 8; glsl/include/dag_geometry.glsl).
pub fn upload_dag_header(ctx: &GpuContext, name: &str, header: &[u32]) -> GpuResult<Buffer> {
    use crate::dag::encode::{F_DATA_BASE, F_MASK_BYTES, F_OFFSET_BYTES, F_POINTER_MODE, HEADER_WORDS, LEVEL_WORDS};
    let levels = header.len().saturating_sub(HEADER_WORDS) / LEVEL_WORDS;
    let mut words = header.to_vec();
    for d in 0..levels {
        let r = &header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
        words.push(r[F_DATA_BASE]);
        words.push(r[F_MASK_BYTES] | r[F_OFFSET_BYTES] << 4 | r[F_POINTER_MODE] << 8);
    }
    storage(ctx, name, &words)
}

/// The level table of an encoded DAG's header (see [`GpuDag::level_table`]).
pub fn encoded_level_table(header: &[u32]) -> [[u32; 4]; LEVEL_TABLE] {
    use crate::dag::encode::{
        F_DATA_BASE, F_MASK_BYTES, F_OFFSET_BYTES, F_POINTER_MODE, F_TABLE_BASE, HEADER_WORDS, LEVEL_WORDS,
    };
    let levels = header.len().saturating_sub(HEADER_WORDS) / LEVEL_WORDS;
    let mut t = [[0; 4]; LEVEL_TABLE];
    for (d, e) in t.iter_mut().enumerate().take(levels) {
        let r = &header[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS];
        *e = [
            r[F_DATA_BASE],
            r[F_MASK_BYTES] | r[F_OFFSET_BYTES] << 4 | r[F_POINTER_MODE] << 8,
            r[F_TABLE_BASE],
            0,
        ];
    }
    t
}

/// Geometry words are storage buffers (buffer references) that may also be texel views.
const WORDS_USAGE: vk::BufferUsageFlags = vk::BufferUsageFlags::from_raw(
    vk::BufferUsageFlags::STORAGE_BUFFER.as_raw() | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER.as_raw(),
);

/// Zero words after an encoded DAG's words: a field read for one that ends in the last word
/// reaches at most two words past it (the second aligned pair); one more is spare.
pub const WORDS_PAD: usize = 3;

/// Uploads the words of an encoded DAG with [`WORDS_PAD`] zero words after them: the shaders
/// read every byte-aligned field as two words (texels) or one or two aligned word pairs
/// (glsl/include/dag_geometry.glsl `vw_le32`), and the last field may end in the last word.
pub fn upload_dag_words(ctx: &GpuContext, name: &str, words: &[u32]) -> GpuResult<Buffer> {
    let mut b = Buffer::new(
        ctx,
        name,
        4 * (words.len() + WORDS_PAD) as u64,
        WORDS_USAGE,
        MemoryLocation::GpuOnly,
    )?;
    ctx.upload(&mut b, 0, words)?;
    ctx.upload(&mut b, 4 * words.len() as u64, &[0u32; WORDS_PAD])?;
    Ok(b)
}

/// Uploads one attribute array; a palette layout uses `pre` (as loaded from a file) when
/// given, else compresses `values`.
pub(crate) fn upload_attr(
    ctx: &GpuContext,
    name: &str,
    values: &[u32],
    layout: AttrLayout,
    pre: Option<&PaletteArray>,
) -> GpuResult<GpuAttr> {
    let (buf, desc) = match layout {
        AttrLayout::Plain => {
            let b = ctx.buffer_from(name, WORDS_USAGE, values)?;
            let d = AttrDesc {
                addr: b.device_address()?,
                len: values.len() as u64,
                ..Default::default()
            };
            (b, d)
        }
        AttrLayout::Palette => {
            let owned;
            let p: &PaletteArray = match pre {
                Some(p) => p,
                None => {
                    owned = palette::compress(values).map_err(|e| GpuError::Invalid(e.to_string()))?;
                    &owned
                }
            };
            let mut words = p.materials.clone();
            let pal_off = words.len() as u32;
            words.extend_from_slice(&p.palettes);
            // The directory and the bucket table start at even words: the shader reads them
            // as aligned 8-byte pairs.
            let even = |w: &mut Vec<u32>| w.resize(w.len().next_multiple_of(2), 0);
            even(&mut words);
            let dir_off = words.len() as u32;
            p.directory.iter().for_each(|e| words.extend_from_slice(e));
            let bits_off = words.len() as u32;
            words.extend_from_slice(&p.bits);
            words.push(0); // a straddling read of the last field may touch one word more
            even(&mut words);
            let lut_off = words.len() as u32;
            let shift = bucket_table(p, &mut words);
            if words.len() as u64 >= u32::MAX as u64 {
                return Err(GpuError::Invalid(format!(
                    "{name}: {} words exceed the shader's 32-bit word indices",
                    words.len()
                )));
            }
            let b = ctx.buffer_from(name, WORDS_USAGE, &words)?;
            let d = AttrDesc {
                addr: b.device_address()?,
                mode: 1 | shift << 8,
                c: p.material_bits,
                mat_off: 0,
                pal_off,
                dir_off,
                bits_off,
                dir_count: p.directory.len() as u32,
                lut_off,
                len: p.len,
            };
            (b, d)
        }
    };
    let view = word_view(ctx, &buf)?;
    Ok(GpuAttr { buf, desc, view })
}

/// Appends to `words` the bucket table that narrows the shader's directory search: with
/// buckets of 2^b indices, b = ⌊log2(mean block length)⌋, let e_j be the block holding index
/// min(j · 2^b, Λ − 1); pair j = (e_j, e_(j+1)), for j = 0..⌈Λ / 2^b⌉. Returns b. Index i's
/// block lies between the two blocks of pair i >> b (one 8-byte read), so the search mostly
/// ends at once; the table adds about two words per block to the directory's four.
fn bucket_table(p: &PaletteArray, words: &mut Vec<u32>) -> u32 {
    use crate::dag::palette::DirEntry;
    let blocks = p.directory.len().max(1) as u64;
    let mean = (p.len / blocks).max(1);
    let shift = 63 - mean.leading_zeros();
    let buckets = p.len.div_ceil(1 << shift);
    let mut b = 0usize;
    let mut prev = None;
    for j in 0..=buckets {
        let x = (j << shift).min(p.len.saturating_sub(1));
        while b + 1 < p.directory.len() && DirEntry::start_of(&p.directory[b + 1]) <= x {
            b += 1;
        }
        if let Some(a) = prev {
            words.extend_from_slice(&[a, b as u32]);
        }
        prev = Some(b as u32);
    }
    shift
}

impl GpuDag {
    /// Whether the ray caster reads the geometry words and the attributes through texel views.
    pub fn reads_texels(&self) -> bool {
        self.texel.is_some() && self.color.view.is_some() && self.normal.view.is_some()
    }

    /// Drops the texel views: the ray caster then reads everything through buffer references,
    /// as it does for DAGs beyond maxTexelBufferElements (tests compare both paths).
    pub fn read_by_reference(&mut self) {
        self.texel = None;
        for a in [Some(&mut self.color), Some(&mut self.normal), self.reflect.as_mut()]
            .into_iter()
            .flatten()
        {
            a.view = None;
        }
    }

    /// The reflectance array's descriptor: kind 2 (reads 0) when no voxel reflects.
    fn reflect_desc(&self) -> AttrDesc {
        self.reflect.as_ref().map_or(
            AttrDesc {
                mode: 2,
                ..Default::default()
            },
            |r| r.desc,
        )
    }

    /// Encodes and uploads `dag`. Fails with a clear error before upload when the scene
    /// does not fit the device (word indices are 32-bit: 16 GiB per array).
    pub fn upload(ctx: &GpuContext, dag: &Dag, options: EncodeOptions, layout: AttrLayout) -> GpuResult<Self> {
        Self::upload_with(ctx, dag, options, layout, &Compressed::default())
    }

    /// [`GpuDag::upload`] that takes the compressed sections a file already held (`pre`,
    /// from [`crate::dag::format::from_bytes_compressed`]) instead of computing them again.
    pub fn upload_with(
        ctx: &GpuContext,
        dag: &Dag,
        options: EncodeOptions,
        layout: AttrLayout,
        pre: &Compressed,
    ) -> GpuResult<Self> {
        let owned;
        let e: &EncodedDag = match &pre.geometry {
            Some(g) if g.options == options => g,
            _ => {
                owned = encode(dag, options).map_err(|e| GpuError::Invalid(e.to_string()))?;
                &owned
            }
        };
        let lambda = dag.svo_node_count();
        if lambda > u32::MAX as u64 || e.words.len() as u64 >= u32::MAX as u64 {
            return Err(GpuError::Invalid(format!(
                "Λ = {lambda} or {} geometry words exceed the ray caster's 32-bit word indices",
                e.words.len()
            )));
        }
        let need = 4 * (e.header.len() + e.words.len()) as u64 + 8 * lambda;
        let heap = ctx.info().device_local_bytes;
        if layout == AttrLayout::Plain && heap != 0 && need > heap {
            return Err(GpuError::Invalid(format!(
                "the scene needs {need} bytes of device memory, {} has {heap}; use palette-compressed attributes",
                ctx.info().name
            )));
        }
        let max = ctx.info().max_memory_allocation_size;
        if layout == AttrLayout::Plain && max != 0 && (4 * lambda > max || 4 * e.words.len() as u64 > max) {
            return Err(GpuError::Invalid(format!(
                "the scene needs {need} bytes; one of its arrays exceeds maxMemoryAllocationSize ({max}) of {}",
                ctx.info().name
            )));
        }
        let header = upload_dag_header(ctx, "dag header", &e.header)?;
        let level_table = encoded_level_table(&e.header);
        let words = upload_dag_words(ctx, "dag words", &e.words)?;
        let texel = word_view(ctx, &words)?;
        let color = upload_attr(ctx, "dag colors", &dag.attributes.colors, layout, pre.colors.as_ref())?;
        let normal = upload_attr(
            ctx,
            "dag normals",
            &dag.attributes.normals,
            layout,
            pre.normals.as_ref(),
        )?;
        let reflect = if dag.attributes.reflectance.is_empty() {
            None
        } else {
            let words: Vec<u32> = dag.attributes.reflectance.iter().map(|&r| r as u32).collect();
            Some(upload_attr(
                ctx,
                "dag reflectance",
                &words,
                layout,
                pre.reflectance.as_ref(),
            )?)
        };
        let bytes =
            header.size + words.size + color.buf.size + normal.buf.size + reflect.as_ref().map_or(0, |r| r.buf.size);
        Ok(Self {
            header,
            words,
            color,
            normal,
            reflect,
            levels: dag.levels,
            options,
            bytes,
            kind: GeometryKind::Encoded,
            level_table,
            texel,
        })
    }

    /// Uploads the colored DAG of `dag` (the seed's baseline): built by walking the full SVO,
    /// refused beyond `max_svo_nodes`.
    pub fn upload_cdag(ctx: &GpuContext, dag: &Dag, max_svo_nodes: u64) -> GpuResult<Self> {
        let c = crate::dag::cdag::build(dag, max_svo_nodes).map_err(GpuError::Invalid)?;
        Self::upload_nodes(ctx, dag, &c.header, &c.words, GeometryKind::Cdag)
    }

    /// Uploads the plain SVO of `dag` (every node stored), refused beyond `max_svo_nodes`.
    pub fn upload_svo(ctx: &GpuContext, dag: &Dag, max_svo_nodes: u64) -> GpuResult<Self> {
        let s = crate::dag::svo_layout::build(dag, max_svo_nodes).map_err(GpuError::Invalid)?;
        Self::upload_nodes(ctx, dag, &s.header, &s.words, GeometryKind::Svo)
    }

    /// A layout with the attributes in its nodes.
    fn upload_nodes(ctx: &GpuContext, dag: &Dag, header: &[u32], words: &[u32], kind: GeometryKind) -> GpuResult<Self> {
        let need = 4 * (header.len() + words.len()) as u64;
        let heap = ctx.info().device_local_bytes;
        let max = ctx.info().max_memory_allocation_size;
        if (heap != 0 && need > heap) || (max != 0 && need > max) {
            return Err(GpuError::Invalid(format!(
                "the {kind:?} layout needs {need} bytes; {} allows {max} per allocation, {heap} in all",
                ctx.info().name
            )));
        }
        let mut level_table = [[0; 4]; LEVEL_TABLE];
        for (t, &b) in level_table.iter_mut().zip(header) {
            t[0] = b;
        }
        let header = storage(ctx, "node layout header", header)?;
        let words = ctx.buffer_from("node layout words", WORDS_USAGE, words)?;
        let texel = word_view(ctx, &words)?;
        let none = || -> GpuResult<GpuAttr> {
            Ok(GpuAttr {
                buf: storage(ctx, "no attribute", &[0])?,
                desc: AttrDesc {
                    mode: 2,
                    ..Default::default()
                },
                view: None,
            })
        };
        let bytes = header.size + words.size;
        Ok(Self {
            header,
            words,
            color: none()?,
            normal: none()?,
            reflect: None,
            levels: dag.levels,
            options: EncodeOptions::plain(),
            bytes,
            kind,
            level_table,
            texel,
        })
    }
}

/// Shading and level-of-detail options (the same as [`crate::dag::trace::TraceOptions`]).
pub use crate::dag::trace::TraceOptions;

/// A pixel's hit: grid coordinates at its level, the level, attribute index, distance.
pub type PixelHit = ([u32; 3], u32, u64, f32);

/// Per-pixel output of the GPU (row-major, j = 0 on top).
pub struct GpuImage {
    pub width: u32,
    pub height: u32,
    /// sRGB8 packed color per pixel.
    pub color: Vec<u32>,
    /// (x, y, z, level, index, t) per pixel; None for misses.
    pub hits: Vec<Option<PixelHit>>,
    pub timings: Vec<Timing>,
}

pub struct DagRaycastPass {
    layout: DescriptorSetLayout,
    /// Bound in place of a DAG's texel views when it has none (TEXEL = 0 never reads them;
    /// the view first: destroyed before its buffer).
    no_view: (TexelView, Buffer),
    /// One specialization per ([`GeometryKind`], encode option bits, texel views or not,
    /// attribute kinds) — LAYOUT, OPTIONS, TEXEL and ATTR_KINDS of the shader — made on first
    /// use: 32 encodings × JIT time would slow every start.
    pipelines: std::sync::Mutex<std::collections::HashMap<[u32; 4], std::sync::Arc<ComputePipeline>>>,
}

impl DagRaycastPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let layout = DescriptorSetLayout::new(
            ctx,
            // The parameters; then word views of the geometry, colors, normals and
            // reflectance (glsl/dag/raycast.comp).
            &std::iter::once((0, vk::DescriptorType::UNIFORM_BUFFER))
                .chain((1..5).map(|b| (b, vk::DescriptorType::UNIFORM_TEXEL_BUFFER)))
                .collect::<Vec<_>>(),
            vk::ShaderStageFlags::COMPUTE,
        )?;
        let none = ctx.buffer_from("no dag words", WORDS_USAGE, &[0u32])?;
        let view = TexelView::new(ctx, &none, vk::Format::R32_UINT, 4)?;

        Ok(Self {
            layout,
            no_view: (view, none),
            pipelines: Default::default(),
        })
    }

    /// The pipeline for `dag`'s layout and encoding.
    fn pipeline(&self, ctx: &GpuContext, dag: &GpuDag) -> GpuResult<std::sync::Arc<ComputePipeline>> {
        let options = if dag.kind == GeometryKind::Encoded {
            dag.options.bits()
        } else {
            0
        };
        let kinds = dag.color.desc.mode & 3 | (dag.normal.desc.mode & 3) << 2 | (dag.reflect_desc().mode & 3) << 4;
        let texel = dag.texel.is_some() as u32
            | (dag.color.view.is_some() as u32) << 1
            | (dag.normal.view.is_some() as u32) << 2
            | (dag.reflect.as_ref().is_some_and(|r| r.view.is_some()) as u32) << 3;
        let key = [dag.kind as u32, options, texel, kinds];
        let mut cache = self
            .pipelines
            .lock()
            .map_err(|_| GpuError::Invalid("pipeline cache poisoned".into()))?;
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let p = std::sync::Arc::new(ComputePipeline::new(
            ctx,
            shaders::DAG_RAYCAST_COMP,
            &[&self.layout],
            PushBlock::of::<Chunk>(),
            &Specialization(vec![(0, key[0]), (1, key[1]), (2, key[2]), (3, key[3])]),
        )?);
        cache.insert(key, p.clone());
        Ok(p)
    }

    /// Renders `dag` from `camera` (grid space). On lavapipe the color-bleeding samples
    /// are split over dispatches of [`LAVAPIPE_GI_CHUNK`]; the image is the same either way. A pixel
    /// that still runs past lavapipe's loop limit is an error ([`GpuError::LoopLimit`]).
    pub fn render(&self, ctx: &GpuContext, dag: &GpuDag, camera: &Camera, opts: &TraceOptions) -> GpuResult<GpuImage> {
        self.render_in_chunks(ctx, dag, camera, opts, gi_chunk(ctx, opts))
    }

    /// [`DagRaycastPass::render`] with at most `chunk` (≥ 1) color-bleeding samples per
    /// dispatch.
    pub fn render_in_chunks(
        &self,
        ctx: &GpuContext,
        dag: &GpuDag,
        camera: &Camera,
        opts: &TraceOptions,
        chunk: u32,
    ) -> GpuResult<GpuImage> {
        let mut frame = self.prepare_in_chunks(ctx, dag, camera, opts, chunk)?;
        let mut f = Frame::begin(ctx)?;
        frame.record(self, dag, &mut f)?;
        let done = f.submit()?;
        frame.read(ctx, done.timings)
    }

    /// A frame of `dag` from `camera`, ready to record into a command buffer (ours or a
    /// host engine's); chunked as [`DagRaycastPass::render`] chunks.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        dag: &GpuDag,
        camera: &Camera,
        opts: &TraceOptions,
    ) -> GpuResult<RaycastFrame> {
        self.prepare_in_chunks(ctx, dag, camera, opts, gi_chunk(ctx, opts))
    }

    fn prepare_in_chunks(
        &self,
        ctx: &GpuContext,
        dag: &GpuDag,
        camera: &Camera,
        opts: &TraceOptions,
        chunk: u32,
    ) -> GpuResult<RaycastFrame> {
        let chunk = chunk.max(1);
        let (w, h) = (camera.width, camera.height);
        let pixels = w as u64 * h as u64;
        let out = Buffer::new(
            ctx,
            "raycast output",
            pixels * 32,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        let guard = LoopGuard::new(ctx)?;
        let gi_sum = if opts.gi_samples > chunk {
            Some(Buffer::new(
                ctx,
                "raycast color-bleeding sums",
                pixels * 12,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )?)
        } else {
            None
        };
        let v4 = |v: Vec3, w: f32| [v.x, v.y, v.z, w];
        let params = Params {
            header_addr: dag.header.device_address()?,
            words_addr: dag.words.device_address()?,
            out_addr: out.device_address()?,
            levels: dag.levels,
            flags: dag.options.bits(),
            color: dag.color.desc,
            normal: dag.normal.desc,
            reflect: dag.reflect_desc(),
            eye: v4(camera.eye, 0.0),
            forward: v4(camera.forward, 0.0),
            right: v4(camera.right, 0.0),
            up: v4(camera.up, 0.0),
            light: v4(opts.light_dir, opts.ambient),
            background: v4(opts.background, 0.0),
            width: w,
            height: h,
            tan_half: (camera.fovy * 0.5).tan(),
            aspect: camera.aspect(),
            pixel_size: 2.0 * (camera.fovy * 0.5).tan() / h as f32,
            lod_pixels: opts.lod_pixels,
            shadows: opts.shadows as u32,
            reflections: opts.reflections as u32,
            gi_samples: opts.gi_samples,
            pad0: 0,
            guard: guard.address(),
            // 0 only when every sample fits one dispatch: the shader then never reads it.
            gi_addr: match &gi_sum {
                Some(b) => b.device_address()?,
                None => 0,
            },
            pad1: [0; 2],
            level: dag.level_table,
        };
        let params = ctx.buffer_from("raycast params", vk::BufferUsageFlags::UNIFORM_BUFFER, &[params])?;
        Ok(RaycastFrame {
            pipeline: self.pipeline(ctx, dag)?,
            params,
            gi_sum,
            out,
            guard,
            chunk,
            gi_samples: opts.gi_samples,
            width: w,
            height: h,
        })
    }
}

/// Color-bleeding samples per dispatch: [`LAVAPIPE_GI_CHUNK`] under lavapipe's loop limit,
/// else all of them.
fn gi_chunk(ctx: &GpuContext, opts: &TraceOptions) -> u32 {
    if ctx.info().has_loop_limit() {
        LAVAPIPE_GI_CHUNK
    } else {
        opts.gi_samples
    }
}

/// One prepared ray-casting frame: its parameters and output buffer. Record it into a
/// [`Frame`] once, execute that, then [`RaycastFrame::read`] the image.
pub struct RaycastFrame {
    pipeline: std::sync::Arc<ComputePipeline>,
    params: Buffer,
    gi_sum: Option<Buffer>,
    out: Buffer,
    guard: LoopGuard,
    chunk: u32,
    gi_samples: u32,
    width: u32,
    height: u32,
}

impl RaycastFrame {
    /// Records the frame's dispatches into `f` (of the pass and DAG it was prepared by),
    /// then hands the output over to transfer and host reads. A host engine that reads
    /// [`RaycastFrame::output`] in its own shaders adds its barrier after the frame (source:
    /// compute shader, storage write).
    pub fn record<'a>(&'a self, pass: &'a DagRaycastPass, dag: &'a GpuDag, f: &mut Frame<'a>) -> GpuResult<()> {
        let none = &pass.no_view.0;
        let views = [
            dag.texel.as_ref(),
            dag.color.view.as_ref(),
            dag.normal.view.as_ref(),
            dag.reflect.as_ref().and_then(|r| r.view.as_ref()),
        ]
        .map(|v| v.unwrap_or(none));
        let t = f.begin_span("dag raycast")?;
        // Each dispatch continues the previous one's color-bleeding sum (raycast.comp).
        for first in (0..self.gi_samples.max(1)).step_by(self.chunk as usize) {
            let share = Chunk {
                gi_first: first,
                gi_count: self.chunk.min(self.gi_samples - first),
            };
            let mut d = f
                .compute(&self.pipeline)
                .buffer(0, &self.params)
                .texel(1, views[0])
                .texel(2, views[1])
                .texel(3, views[2])
                .texel(4, views[3])
                .reads(&dag.header)
                .reads(&dag.words)
                .writes(&self.out)
                .writes(self.guard.buffer());
            for a in [&dag.color, &dag.normal].into_iter().chain(dag.reflect.as_ref()) {
                d = d.reads(&a.buf);
            }
            if let Some(g) = &self.gi_sum {
                d = d.writes(g);
            }
            d.push(&share)
                .dispatch_for((self.width as u64, self.height as u64), (8, 8))?;
        }
        f.end_span(t);
        let readable = Scope::new(
            vk::PipelineStageFlags2::from_raw(
                vk::PipelineStageFlags2::COPY.as_raw() | vk::PipelineStageFlags2::HOST.as_raw(),
            ),
            vk::AccessFlags2::from_raw(vk::AccessFlags2::TRANSFER_READ.as_raw() | vk::AccessFlags2::HOST_READ.as_raw()),
        );
        f.hand_over(&self.out, readable);
        Ok(())
    }

    /// The output buffer and its size in bytes: per pixel 8 u32 (packed sRGB8 color, x, y,
    /// z, level, index lo, index hi, t bits; level = u32::MAX for a miss).
    pub fn output(&self) -> (vk::Buffer, u64) {
        (self.out.raw, self.width as u64 * self.height as u64 * 32)
    }

    /// The output buffer, for a pass of the same frame that reads it (layout: [`Self::output`]).
    pub fn output_buffer(&self) -> &Buffer {
        &self.out
    }

    /// Once the recorded work has completed: an error if a pixel ran past lavapipe's loop
    /// limit (for frames whose output stays on the GPU; [`Self::read`] checks it too).
    pub fn check(&mut self, ctx: &GpuContext) -> GpuResult<()> {
        self.guard.check(ctx, "dag raycast")
    }

    /// The image, once the recorded work has completed (the loop guard checked), with the
    /// frame's `timings`.
    pub fn read(&mut self, ctx: &GpuContext, timings: Vec<Timing>) -> GpuResult<GpuImage> {
        self.guard.check(ctx, "dag raycast")?;
        let pixels = self.width as usize * self.height as usize;
        let raw: Vec<u32> = ctx.readback(&mut self.out, 0, pixels * 8)?;
        let mut color = Vec::with_capacity(pixels);
        let mut hits = Vec::with_capacity(pixels);
        for p in raw.chunks_exact(8) {
            color.push(p[0]);
            hits.push(if p[4] == u32::MAX {
                None
            } else {
                Some((
                    [p[1], p[2], p[3]],
                    p[4],
                    p[5] as u64 | (p[6] as u64) << 32,
                    f32::from_bits(p[7]),
                ))
            });
        }
        Ok(GpuImage {
            width: self.width,
            height: self.height,
            color,
            hits,
            timings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::bucket_table;
    use crate::dag::palette::{self, DirEntry};

    /// The shader's search (glsl/include/dag_attributes.glsl `vw_attr_get`) over the bucket
    /// table finds, for every index, the block the CPU's full binary search finds.
    #[test]
    fn bucket_table_narrows_to_the_right_block() {
        let mut x = 0x2545_f491_u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        // Runs of varied lengths and palettes: many short blocks and a few long ones.
        let mut values = Vec::new();
        while values.len() < 60_000 {
            let run = if next() % 8 == 0 { 2000 } else { 1 + next() % 40 } as usize;
            let colors = 1 + next() % 6;
            let base = (next() % 50) as u32 * 16;
            for _ in 0..run {
                values.push(base + (next() % colors) as u32);
            }
        }
        for len in [1usize, 7, 1000, values.len()] {
            let p = palette::compress(&values[..len]).unwrap();
            let mut lut = Vec::new();
            let shift = bucket_table(&p, &mut lut);
            assert_eq!(lut.len() as u64, 2 * p.len.div_ceil(1 << shift), "len {len}");
            for i in 0..p.len {
                let j = (i >> shift) as usize;
                let (mut lo, mut hi) = (lut[2 * j] as usize, lut[2 * j + 1] as usize + 1);
                while hi - lo > 1 {
                    let mid = (lo + hi) / 2;
                    if DirEntry::start_of(&p.directory[mid]) <= i {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let want = p.directory.partition_point(|e| DirEntry::start_of(e) <= i) - 1;
                assert_eq!(lo, want, "len {len}, index {i}");
            }
        }
    }
}
