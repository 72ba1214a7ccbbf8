//! MegaViews on the GPU (`glsl/megaviews/`): the pair-queue traversal with indirect
//! dispatches driven by the queue counters, on-demand map allocation, mipmap splatting, the
//! push pass and fusion; and the two baselines, ManyLoDs and brute force, on the same maps.
//! Every buffer is reached by device address, so nothing is bound by the 128 MiB binding
//! limit; where they fit maxTexelBufferElements, the traversal and the fusion also read
//! through texel views, which CPU devices fetch as vector gathers. Each decision is the CPU
//! reference's op for op ([`super::exact`]), so on small problems the GPU maps and pair counts
//! equal [`super::megaviews`]'s exactly.
//!
//! Memory bound (seed §3.6): the two pair stacks and the render list have a fixed capacity.
//! The GPU schedules its own traversal (glsl/megaviews/args.comp): each step traverses a
//! chunk of the deepest level with pending pairs, no larger than the room its children need,
//! so nothing overflows and nothing is redone. When every level fits, each level is one
//! chunk (the seed's breadth-first ping-pong); a larger frame goes depth first in more
//! chunks. Pairs are independent and depth writes are min operations, so the maps and the
//! pair counts per level are identical either way — never a silent drop. The traversal, the
//! push and the fusion are one submission (which callers can extend:
//! [`MegaViewsGpu::record`]); only a frame that needs more chunks than were recorded runs
//! further submissions of chunks, and nothing but the counters is read back.

use std::time::Instant;

use crate::gpu::{
    Buffer, ComputePipeline, DescriptorSetLayout, Frame, GpuContext, GpuError, GpuResult, MemoryLocation, PushBlock,
    PushConstants, Specialization, TexelView, Timing, shaders, vk,
};

use super::gpu_view_tree::{
    CHECK_REPORT_BYTES, GpuMadeViews, GpuView, GpuViewNode, GpuViewTree, GpuViewTreeBuilder, ViewCount,
    ViewUploadError, check_report,
};
use super::map_pages::MapPages;
use super::paraboloid::map_texels;
use super::scene_tree::SceneTree;
use super::traverse::IterationCounts;
use super::view_tree::{View, ViewTree};

mod scene;
mod scene_dag;
mod views;
pub use scene::{GpuSceneTree, pack_boxes, pack_scene};
pub use scene_dag::{GpuSceneDag, PackedBounds, pack_bounds};

/// The scene hierarchy a traversal reads: the expanded SVO or the DAG itself.
pub enum GpuScene {
    Tree(Box<GpuSceneTree>),
    Dag(Box<GpuSceneDag>),
}

impl From<GpuSceneTree> for GpuScene {
    fn from(t: GpuSceneTree) -> Self {
        GpuScene::Tree(Box::new(t))
    }
}
impl From<GpuSceneDag> for GpuScene {
    fn from(d: GpuSceneDag) -> Self {
        GpuScene::Dag(Box::new(d))
    }
}

impl GpuScene {
    pub fn levels(&self) -> u32 {
        match self {
            GpuScene::Tree(t) => t.levels,
            GpuScene::Dag(d) => d.levels,
        }
    }
    /// Bytes of the scene component on the GPU (seed Fig. 3.14).
    pub fn bytes(&self) -> u64 {
        match self {
            GpuScene::Tree(t) => t.bytes,
            GpuScene::Dag(d) => d.geometry_bytes + d.bounds_bytes,
        }
    }
    pub fn is_dag(&self) -> bool {
        matches!(self, GpuScene::Dag(_))
    }
    /// Bytes of one queue entry: (scene node, view node) in 64 bits, or a DAG entry in 128.
    pub fn pair_bytes(&self) -> u64 {
        if self.is_dag() { 16 } else { 8 }
    }
    /// Queue memory per pair of capacity: two pair stacks and the 16-byte render list.
    pub fn bytes_per_pair(&self) -> u64 {
        2 * self.pair_bytes() + 16
    }
    /// Whether the traversal reads the scene through texel views.
    pub fn reads_texels(&self) -> bool {
        match self {
            GpuScene::Tree(t) => t.texels.is_some(),
            GpuScene::Dag(d) => d.texels.is_some(),
        }
    }
    /// Drops the texel views (tests compare both paths).
    pub fn read_by_reference(&mut self) {
        match self {
            GpuScene::Tree(t) => t.texels = None,
            GpuScene::Dag(d) => d.texels = None,
        }
    }
    /// The traversal's scene and box addresses (the DAG's words and bounds).
    fn addresses(&self) -> (u64, u64) {
        match self {
            GpuScene::Tree(t) => (addr(&t.nodes), addr(&t.boxes)),
            GpuScene::Dag(d) => (addr(&d.words), addr(&d.bounds)),
        }
    }
    fn texels(&self) -> Option<(&TexelView, &TexelView)> {
        match self {
            GpuScene::Tree(t) => t.texels.as_ref().map(|(a, b)| (a, b)),
            GpuScene::Dag(d) => d.texels.as_ref().map(|(a, b)| (a, b)),
        }
    }
    fn buffers(&self) -> Vec<&Buffer> {
        match self {
            GpuScene::Tree(t) => vec![&t.nodes, &t.boxes],
            GpuScene::Dag(d) => [&d.words, &d.bounds, &d.level_table]
                .into_iter()
                .chain(&d.leaves)
                .collect(),
        }
    }
    /// Brute force's leaves: (16-byte scene nodes, first leaf, leaf count).
    fn leaves(&self) -> GpuResult<(&Buffer, u32, u32)> {
        match self {
            GpuScene::Tree(t) => Ok((&t.nodes, t.first_leaf, t.leaf_count)),
            GpuScene::Dag(d) => d.leaves.as_ref().map(|b| (b, 0, d.leaf_count)).ok_or_else(|| {
                GpuError::Invalid("brute force over a DAG scene needs it uploaded with its leaves".into())
            }),
        }
    }
}
pub use views::GpuViews;

/// Iterations the counters have room for (`VW_MAX_ITERS` in glsl/include/megaviews.glsl).
pub const MAX_ITERS: u32 = 64;
/// Byte offsets in the counters (`VwCounters`): the pending pairs per level, then the
/// per-level statistics.
const LEVELS_OFFSET: u64 = 96;
const LEVELS_WORD: usize = LEVELS_OFFSET as usize / 4;
const STATS_OFFSET: u64 = LEVELS_OFFSET + 2 * MAX_ITERS as u64 * 4;
const STATS_WORD: usize = STATS_OFFSET as usize / 4;
/// Per level: pairs, multi-pixel, culled, subdivided, 64-bit each (glsl `VwCounters::stats`).
const STATS_PER_LEVEL: usize = 4;
const COUNTERS_BYTES: u64 = STATS_OFFSET + MAX_ITERS as u64 * STATS_PER_LEVEL as u64 * 8;
/// Words of `VwCounters` the host reads.
const STUCK_WORD: usize = 2;
const STEPS_WORD: usize = 1;
const MAP_COUNT_WORD: usize = 5;
const MAP_OVERFLOW_WORD: usize = 6;
/// `VwCounters::stuck` values (VW_STUCK_* in glsl/include/megaviews.glsl).
const STUCK_ROOM: u32 = 1;
const STUCK_DEPTH: u32 = 2;
const STUCK_SPILL: u32 = 3;
/// Steps a frame records past the levels its traversal can reach, for levels traversed in
/// chunks; a frame that needs still more runs them in further submissions. Steps past the end
/// traverse nothing, but each still costs four dispatches and four barriers, which on a GPU
/// (a few µs each) add up to tens of ms over thousands of steps, so the margin follows the
/// steps frames take. MegaViews (`hierarchy`): they grow about as √views (Sponza, spot VPLs,
/// the default queue: at L = 10, 60 at 4K views, 221 at 64K, 481–516 at 1M; at L = 11, 70,
/// 361 and 1,178), so 2·√views. ManyLoDs pairs every scene node with every view, and its steps
/// grow with the views (12,197 at 256K, L = 11): views / 64.
fn first_extra_steps(views: u32, hierarchy: bool) -> u32 {
    let margin = if hierarchy {
        2 * (views as f64).sqrt().ceil() as u32
    } else {
        views / 64
    };
    margin.clamp(16, 4096)
}
const GROUP: u32 = 64;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    MegaViews,
    ManyLods,
    BruteForce,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::MegaViews => "megaviews",
            Method::ManyLods => "manylods",
            Method::BruteForce => "brute",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuOptions {
    pub res: u32,
    pub pixel: f32,
    pub cull: bool,
    /// Pair queue memory (two pair stacks and the render list).
    pub max_queue_bytes: u64,
    /// Map memory (slots × all mip levels), in pages of at most the device's largest
    /// allocation.
    pub max_map_bytes: u64,
    /// A smaller map page than the device's largest allocation (0: that limit), e.g. to
    /// check paging on small problems.
    pub max_map_page_bytes: u64,
    /// Fusion rule of MegaViews (0: the seed's deepest value, 1: nearest corrected value).
    pub min_depth_fusion: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            res: 16,
            pixel: 1.0,
            cull: true,
            max_queue_bytes: 256 << 20,
            max_map_bytes: 8 << 30,
            max_map_page_bytes: 0,
            min_depth_fusion: false,
        }
    }
}

/// Memory per component (seed Fig. 3.14), bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    pub pair_queue: u64,
    /// Maps actually allocated (slots used × texels × 4).
    pub maps: u64,
    pub scene: u64,
    pub views: u64,
    /// The fused per-view maps.
    pub fused: u64,
}

/// What a frame produced; `fused` stays on the GPU (caller view order, 2·R² f32 per view).
pub struct GpuFrame {
    pub fused: Buffer,
    /// The node maps (slot × all mip levels, after the push) and the map index per view node.
    pub maps: MapPages,
    pub map_index: Buffer,
    pub maps_used: u32,
    /// Map pages the fusion read through texel views (fuse_texels.comp); 0: by address.
    pub fusion_texel_pages: u32,
    pub iterations: Vec<IterationCounts>,
    /// Traversal steps: one per level when every level fits the pair stacks, more when
    /// levels are traversed in chunks.
    pub steps: u32,
    /// The push and the fusion ran again after the recorded submission (the traversal
    /// needed more chunks than were recorded): work recorded after [`MegaViewsGpu::record`]
    /// that reads the fused maps read unfinished ones and must run again.
    pub rewritten: bool,
    /// (stage, ms) in order: GPU time, plus the host's wall time of any further chunks.
    pub stages: Vec<(String, f64)>,
    pub memory: MemoryReport,
    pub res: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ArgsPush {
    counters: u64,
    step: u64,
    /// The GPU's view count (0: `views` is the count).
    count: u64,
    /// The texel fusion's indirect arguments per page count (`Queues::fuse_args`).
    fuse_args: u64,
    mode: u32,
    /// Pairs per stack.
    capacity: u32,
    views: u32,
    /// Map slots per page.
    per_page: u32,
    /// Page counts the texel fusion is recorded for (0: it is not).
    texel_pages: u32,
    pad: u32,
}
crate::push_constants!(ArgsPush {
    counters,
    step,
    count,
    fuse_args,
    mode,
    capacity,
    views,
    per_page,
    texel_pages,
    pad
});

/// What glsl/megaviews/args.comp computes.
#[derive(Clone, Copy)]
enum ArgsMode {
    /// Schedules the next traversal chunk.
    Traverse,
    Splat,
    Push,
    Fuse,
    /// After the seeding: no seed pair when the GPU's view count is 0.
    NoRootWithoutViews,
}

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct TraversePush {
    scene: u64,
    boxes: u64,
    views: u64,
    /// Level 0's pairs.
    seeds: u64,
    /// Odd levels in stack 1, even levels above 0 in stack 0.
    stacks: [u64; 2],
    renders: u64,
    counters: u64,
    map_index: u64,
    /// The map pages' table (`VwPages`).
    maps: u64,
    mip_flags: u64,
    levels: u32,
    res: u32,
    pixel: f32,
    cull: u32,
    capacity: u32,
    map_capacity: u32,
    per_page: u32,
    /// The DAG scene's encoding (EncodeOptions::bits).
    dag_opts: u32,
}
crate::push_constants!(TraversePush {
    scene,
    boxes,
    views,
    seeds,
    stacks,
    renders,
    counters,
    map_index,
    maps,
    mip_flags,
    levels,
    res,
    pixel,
    cull,
    capacity,
    map_capacity,
    per_page,
    dag_opts
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SplatPush {
    renders: u64,
    counters: u64,
    map_index: u64,
    maps: u64,
    /// Per map slot: bit m once a texel of mip level m > 0 is written (`mip_flags`).
    mip_flags: u64,
    texels: u32,
    map_capacity: u32,
    per_page: u32,
    res: u32,
}
crate::push_constants!(SplatPush {
    renders,
    counters,
    map_index,
    maps,
    mip_flags,
    texels,
    map_capacity,
    per_page,
    res
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PushPush {
    counters: u64,
    maps: u64,
    /// Per map slot, bit m when its mip level m > 0 has anything to push; 0: every slot has
    /// every level.
    mip_flags: u64,
    res: u32,
    texels: u32,
    /// Map slots; with counters, at most their map_count (the claimed maps).
    slots: u32,
    per_page: u32,
}
crate::push_constants!(PushPush {
    counters,
    maps,
    mip_flags,
    res,
    texels,
    slots,
    per_page
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FusePush {
    nodes: u64,
    sorted: u64,
    order: u64,
    leaf_of: u64,
    map_index: u64,
    maps: u64,
    fused: u64,
    /// The GPU's view count (0: `views` is the count).
    count: u64,
    res: u32,
    texels: u32,
    views: u32,
    mode: u32,
    map_capacity: u32,
    per_page: u32,
}
crate::push_constants!(FusePush {
    nodes,
    sorted,
    order,
    leaf_of,
    map_index,
    maps,
    fused,
    count,
    res,
    texels,
    views,
    mode,
    map_capacity,
    per_page
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BrutePush {
    scene: u64,
    views: u64,
    maps: u64,
    levels: u32,
    res: u32,
    first_leaf: u32,
    leaf_count: u32,
    view_begin: u32,
    view_count: u32,
    texels: u32,
    per_page: u32,
}
crate::push_constants!(BrutePush {
    scene,
    views,
    maps,
    levels,
    res,
    first_leaf,
    leaf_count,
    view_begin,
    view_count,
    texels,
    per_page
});
/// The device's largest allocation (no limit when it reports none).
fn max_allocation(ctx: &GpuContext) -> u64 {
    match ctx.info().max_memory_allocation_size {
        0 => u64::MAX,
        m => m,
    }
}

/// The largest map page: the device's largest allocation, or less when the options say so.
fn map_page_bytes(ctx: &GpuContext, opts: &GpuOptions) -> u64 {
    match opts.max_map_page_bytes {
        0 => max_allocation(ctx),
        b => b.min(max_allocation(ctx)),
    }
}

/// The fused maps (2·R² f32 per view) are one allocation.
fn fused_buffer(ctx: &GpuContext, name: &str, level0: u64, views: u32) -> GpuResult<Buffer> {
    let bytes = 4 * level0 * views as u64;
    if bytes > max_allocation(ctx) {
        return Err(GpuError::Invalid(format!(
            "the fused maps of {views} views need {bytes} bytes, more than {}'s largest allocation ({}); use fewer views or a smaller --view-res",
            ctx.info().name,
            max_allocation(ctx)
        )));
    }
    storage(ctx, name, bytes)
}

/// `groups` workgroups as the fewest rows of at most 65535, as even as possible: a CPU
/// device (lavapipe) pays for every workgroup, also for those past the end that only return.
pub(crate) fn even_rows(groups: u64) -> (u32, u32) {
    let y = groups.div_ceil(65535).max(1);
    (groups.div_ceil(y) as u32, y as u32)
}

fn addr(b: &Buffer) -> u64 {
    b.address.expect("storage buffers have a device address")
}

fn storage(ctx: &GpuContext, name: &str, bytes: u64) -> GpuResult<Buffer> {
    Buffer::new(
        ctx,
        name,
        bytes.max(16),
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::INDIRECT_BUFFER,
        MemoryLocation::GpuOnly,
    )
}

/// The pipelines of the MegaViews passes.
pub struct MegaViewsGpu {
    args: ComputePipeline,
    /// The traversal reading scene nodes and boxes (TEXEL bit 0) and view nodes (bit 1) as
    /// texels or by address, over the expanded hierarchy and over the DAG scene (SCENE_DAG).
    traverse: [ComputePipeline; 4],
    traverse_dag: [ComputePipeline; 4],
    /// Bound as the DAG level table of an expanded scene.
    no_levels: Buffer,
    /// An R32UI stand-in for the fusion's unused map pages (declared before `no_texels`,
    /// whose buffer it views).
    no_words: TexelView,
    /// Bound when a scene has no texel views (views first: destroyed before their buffer).
    no_texels: (TexelView, TexelView, Buffer),
    splat: ComputePipeline,
    push: ComputePipeline,
    fuse: ComputePipeline,
    /// The fusion through texel views (fuse_texels.comp): its set (map index, view nodes, 8
    /// map pages) and its pipeline per page count, compiled on first use.
    fuse_texels_layout: DescriptorSetLayout,
    fuse_texels: [std::sync::OnceLock<ComputePipeline>; FUSE_TEXEL_PAGES],
    brute: ComputePipeline,
}

/// What every MegaViews dispatch of a frame may touch: conservatively, each writes every
/// buffer of the frame and reads the scene's and the views'.
struct Touch<'a> {
    writes: Vec<&'a Buffer>,
    reads: Vec<&'a Buffer>,
}

/// How a MegaViews dispatch is sized.
enum How<'a> {
    /// One thread per item, in even rows of workgroups (none for 0 items).
    Items(u64),
    Groups(u32, u32),
    /// Group counts at an offset of a buffer the GPU wrote.
    Indirect(&'a Buffer, u64),
}

/// Map pages the texel-view fusion reads at most (fuse_texels.comp's bindings); frames whose
/// claimed maps fill more use fuse.comp.
const FUSE_TEXEL_PAGES: usize = 8;

/// The map pages the fusion read as texels (args.comp, mode 3): those the `used` claimed
/// slots fill, when the texel fusion was recorded for that many; 0: it read by address.
fn texel_pages_read(recorded: usize, used: u32, per_page: u32) -> u32 {
    let pages = used.div_ceil(per_page.max(1)).max(1);
    if pages as usize <= recorded { pages } else { 0 }
}

/// The texel-view fusion's workgroup (one per view): one subgroup, within 8..=64 threads, as
/// each subgroup walks the view's path (the dispatch is still one workgroup per view).
fn fuse_texels_group(ctx: &GpuContext) -> u32 {
    ctx.info().subgroup_size.clamp(8, 64)
}

struct Queues {
    /// Level 0 (MegaViews: the root pair; ManyLoDs: the root with every view).
    seeds: Buffer,
    stacks: [Buffer; 2],
    renders: Buffer,
    counters: Buffer,
    /// The scheduled chunk (`VwStep`), which the traversal reads as a uniform block.
    step: Buffer,
    /// The texel fusion's indirect arguments, one per page count 1..=FUSE_TEXEL_PAGES: only
    /// the dispatch for the pages the claimed maps fill gets groups (args.comp, mode 3).
    fuse_args: Buffer,
}

/// A MegaViews or ManyLoDs frame between [`MegaViewsGpu::prepare`] and
/// [`MegaViewsGpu::finish`]: its buffers, the push constants of its passes and its GPU timer.
pub struct PendingFrame {
    q: Queues,
    /// Which of the scene's and the view nodes' texel views the traversal reads (its TEXEL
    /// bits; stand-ins are bound for the others).
    texels: u32,
    /// The page counts the texel-view fusion is recorded for (the frame's pages, at most 8),
    /// when its map index and view nodes fit texel views.
    fuse_texels: Option<usize>,
    /// The map index as texels (for the texel-view fusion).
    index_texels: Option<TexelView>,
    map_index: Buffer,
    mip_flags: Buffer,
    maps: MapPages,
    fused: Buffer,
    traverse: TraversePush,
    fuse: FusePush,
    seed_count: u32,
    /// The seeds when small enough to be written in the command buffer (else uploaded by
    /// `prepare`).
    inline_seeds: Vec<u32>,
    /// Levels a traversal can reach (the steps a frame records at first are more: see
    /// `first_extra_steps`).
    iterations_max: u32,
    /// The views are a hierarchy (MegaViews), not a flat list (ManyLoDs).
    hierarchy: bool,
    /// In a cell: the frame is recorded through a shared borrow (later work of the same
    /// frame reads its maps).
    recorded: std::cell::Cell<bool>,
    /// Its scene and views (their addresses), which every recording must be given.
    scene_nodes: u64,
    view_nodes: u64,
    memory: MemoryReport,
    max_map_bytes: u64,
}

impl PendingFrame {
    /// The fused maps the recorded fusion writes (caller view order, 2·R² f32 per view), for
    /// work recorded after it in the same command buffer.
    pub fn fused(&self) -> &Buffer {
        &self.fused
    }
}

impl MegaViewsGpu {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        // The traversal reserves queue slots with subgroup scans.
        let need =
            vk::SubgroupFeatureFlags::BASIC | vk::SubgroupFeatureFlags::ARITHMETIC | vk::SubgroupFeatureFlags::BALLOT;
        if !ctx.info().subgroup_compute_ops.contains(need) {
            return Err(GpuError::Invalid(format!(
                "{} lacks subgroup arithmetic/ballot in compute shaders, which the MegaViews traversal needs",
                ctx.info().name
            )));
        }
        let k =
            |spirv: &[u32], size: usize| ComputePipeline::new(ctx, spirv, &[], size as u32, &Specialization::default());
        let scene_layout = DescriptorSetLayout::new(
            ctx,
            &[
                (0, vk::DescriptorType::UNIFORM_TEXEL_BUFFER),
                (1, vk::DescriptorType::UNIFORM_TEXEL_BUFFER),
                (2, vk::DescriptorType::UNIFORM_TEXEL_BUFFER),
                (3, vk::DescriptorType::UNIFORM_BUFFER),
                (4, vk::DescriptorType::UNIFORM_BUFFER),
            ],
            vk::ShaderStageFlags::COMPUTE,
        )?;
        let traverse = |texel: u32, dag: bool| traverse_pipeline(ctx, &scene_layout, texel, dag);
        let traverse_dag = [
            traverse(0, true)?,
            traverse(1, true)?,
            traverse(2, true)?,
            traverse(3, true)?,
        ];
        let traverse = [
            traverse(0, false)?,
            traverse(1, false)?,
            traverse(2, false)?,
            traverse(3, false)?,
        ];
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        let none = ctx.buffer_from("megaviews no scene texels", usage, &[0u32; 4])?;
        let no_texels = (
            TexelView::new(ctx, &none, vk::Format::R32G32B32A32_UINT, 16)?,
            TexelView::new(ctx, &none, vk::Format::R32G32_UINT, 8)?,
        );
        let fuse_texels_layout = DescriptorSetLayout::new(
            ctx,
            &(0..2 + FUSE_TEXEL_PAGES as u32)
                .map(|b| (b, vk::DescriptorType::UNIFORM_TEXEL_BUFFER))
                .collect::<Vec<_>>(),
            vk::ShaderStageFlags::COMPUTE,
        )?;
        Ok(Self {
            no_words: TexelView::new(ctx, &none, vk::Format::R32_UINT, 4)?,
            fuse_texels_layout,
            fuse_texels: Default::default(),
            args: k(shaders::MEGAVIEWS_ARGS_COMP, std::mem::size_of::<ArgsPush>())?,
            traverse,
            traverse_dag,
            no_levels: Buffer::new(
                ctx,
                "megaviews no dag levels",
                16 * crate::passes::dag_raycast::gpu_raycast::LEVEL_TABLE as u64,
                vk::BufferUsageFlags::UNIFORM_BUFFER,
                MemoryLocation::GpuOnly,
            )?,
            no_texels: (no_texels.0, no_texels.1, none),
            splat: k(shaders::MEGAVIEWS_SPLAT_COMP, std::mem::size_of::<SplatPush>())?,
            push: k(shaders::MEGAVIEWS_PUSH_COMP, std::mem::size_of::<PushPush>())?,
            fuse: k(shaders::MEGAVIEWS_FUSE_COMP, std::mem::size_of::<FusePush>())?,
            brute: k(shaders::MEGAVIEWS_BRUTE_COMP, std::mem::size_of::<BrutePush>())?,
        })
    }

    /// The traversal pipeline for a frame's TEXEL bits over its kind of scene.
    fn traverse_for(&self, texels: u32, dag: bool) -> &ComputePipeline {
        match dag {
            true => &self.traverse_dag[texels as usize],
            false => &self.traverse[texels as usize],
        }
    }

    /// Records `p` with `push`, as `how` says, declaring what every MegaViews dispatch may
    /// touch: it writes the frame's buffers and reads the scene's and the views'.
    fn run<'a, P: PushConstants + 'static>(
        f: &mut Frame<'a>,
        touch: &Touch<'a>,
        p: &'a ComputePipeline,
        push: &P,
        how: How<'a>,
    ) -> GpuResult<()> {
        let d = f
            .compute(p)
            .writes_all(touch.writes.iter().copied())
            .reads_all(touch.reads.iter().copied())
            .push(push);
        match how {
            How::Items(n) => {
                let groups = n.div_ceil(GROUP as u64);
                if groups == 0 {
                    return Ok(());
                }
                let (x, y) = even_rows(groups);
                d.dispatch(x, y, 1)
            }
            How::Groups(x, y) => d.dispatch(x, y, 1),
            How::Indirect(buf, offset) => d.dispatch_indirect(buf, offset),
        }
    }

    fn args<'a>(&'a self, f: &mut Frame<'a>, touch: &Touch<'a>, pf: &'a PendingFrame, mode: ArgsMode) -> GpuResult<()> {
        let mode = match mode {
            ArgsMode::Traverse => 0,
            ArgsMode::Splat => 1,
            ArgsMode::Push => 2,
            ArgsMode::Fuse => 3,
            ArgsMode::NoRootWithoutViews => 4,
        };
        let q = &pf.q;
        let push = ArgsPush {
            counters: addr(&q.counters),
            step: addr(&q.step),
            count: pf.fuse.count,
            fuse_args: addr(&q.fuse_args),
            mode,
            capacity: pf.traverse.capacity,
            views: pf.fuse.views,
            per_page: pf.fuse.per_page,
            texel_pages: pf.fuse_texels.unwrap_or(0) as u32,
            pad: 0,
        };
        Self::run(f, touch, &self.args, &push, How::Groups(1, 1))
    }

    /// Resets the counters, the map index and the mip flags, and makes the frame's seeds
    /// level 0 (written here when small, else uploaded by `prepare`).
    fn reset<'a>(&self, f: &mut Frame<'a>, pf: &'a PendingFrame) {
        let q = &pf.q;
        f.fill(&pf.map_index, u32::MAX);
        f.fill(&pf.mip_flags, 0);
        f.fill(&q.counters, 0);
        if !pf.inline_seeds.is_empty() {
            f.update(&q.seeds, 0, &pf.inline_seeds);
        }
        // No chunk scheduled yet (level VW_NONE); level 0 holds the seeds.
        f.update(&q.counters, 0, &[u32::MAX]);
        f.update(&q.counters, LEVELS_OFFSET, &[pf.seed_count]);
    }

    /// The pair-queue traversal of `views` against `scene` into node maps; then the push and
    /// the fusion into one map per view. `method` is MegaViews (a hierarchy) or ManyLoDs
    /// (`views` flat; see [`GpuViews::flat`]). One submission unless the queue overflows
    /// ([`Self::prepare`], [`Self::record`], [`Self::finish`]).
    pub fn traverse_and_fuse(
        &self,
        ctx: &GpuContext,
        scene: &GpuScene,
        views: &GpuViews,
        opts: &GpuOptions,
        method: Method,
    ) -> GpuResult<GpuFrame> {
        let pf = self.prepare(ctx, scene, views, opts, method)?;
        let done = Frame::run(ctx, |f| self.record(f, &pf, (scene, views), &[]))?;
        self.finish(ctx, pf, (scene, views), &[], done.timings)
    }

    /// Allocates a frame's queues and maps and checks its options; nothing is recorded yet.
    /// `scene` and `views` must outlive the frame's submissions.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        scene: &GpuScene,
        views: &GpuViews,
        opts: &GpuOptions,
        method: Method,
    ) -> GpuResult<PendingFrame> {
        check_options(ctx, opts)?;
        let res = opts.res;
        let texels = map_texels(res) as u64;
        let per_pair = scene.bytes_per_pair();
        let capacity = (opts.max_queue_bytes / per_pair).min(u32::MAX as u64 / 2) as u32;
        if capacity < 64 {
            return Err(GpuError::Invalid(format!(
                "a pair queue of {} bytes holds {capacity} pairs; at least 64 are needed ({} bytes)",
                opts.max_queue_bytes,
                64 * per_pair
            )));
        }
        // The maps are paged: --max-map-mb bounds them, each page the largest allocation.
        let map_capacity = views
            .node_capacity
            // Slots stay below the traversal's VW_FRESH bit.
            .min((opts.max_map_bytes / (4 * texels)).min(0x7FFF_FFFF) as u32)
            .max(1);
        let iterations_max = scene.levels() + views.depth + 2;
        if iterations_max > MAX_ITERS {
            return Err(GpuError::Invalid(format!(
                "{iterations_max} traversal iterations exceed {MAX_ITERS}"
            )));
        }
        // Seeds (level 0): (root, root) for MegaViews, (root, view i) for ManyLoDs; a DAG
        // entry adds the root's cell and level (0).
        let pairs: Vec<[u32; 2]> = match method {
            Method::MegaViews => vec![[0, 0]],
            Method::ManyLods => {
                if views.count != 0 {
                    return Err(GpuError::Invalid(
                        "ManyLoDs needs a view count known to the host".into(),
                    ));
                }
                (0..views.views).map(|i| [0, i]).collect()
            }
            Method::BruteForce => return Err(GpuError::Invalid("brute force has its own entry point".into())),
        };
        let seed_count = pairs.len() as u32;
        let root = match scene {
            GpuScene::Dag(d) => d.root,
            GpuScene::Tree(_) => 0,
        };
        let seeds: Vec<u32> = pairs
            .iter()
            .flat_map(|p| [root, p[1], 0, 0].into_iter().take(scene.pair_bytes() as usize / 4))
            .collect();
        let pb = scene.pair_bytes();
        let mut q = Queues {
            seeds: storage(ctx, "megaviews seeds", 4 * seeds.len() as u64)?,
            stacks: [
                storage(ctx, "megaviews pair stack 0", pb * capacity as u64)?,
                storage(ctx, "megaviews pair stack 1", pb * capacity as u64)?,
            ],
            renders: storage(ctx, "megaviews render list", 16 * capacity as u64)?,
            counters: storage(ctx, "megaviews counters", COUNTERS_BYTES)?,
            step: Buffer::new(
                ctx,
                "megaviews step",
                16,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_BUFFER,
                MemoryLocation::GpuOnly,
            )?,
            fuse_args: storage(ctx, "megaviews fusion arguments", 16 * FUSE_TEXEL_PAGES as u64)?,
        };
        // MegaViews fuses through texel views where the view nodes have one (ManyLoDs copies
        // each view's own map: fuse.comp).
        let texel_fuse = method == Method::MegaViews && views.node_texels.is_some();
        let map_index = Buffer::new(
            ctx,
            "megaviews map index",
            4 * views.node_capacity.max(4) as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_DST
                | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        // Per map, the mip levels that got a multi-pixel splat: the push skips the others.
        let mip_flags = storage(ctx, "megaviews mip flags", 4 * map_capacity as u64)?;
        let maps = MapPages::new(
            ctx,
            "megaviews maps",
            map_capacity,
            texels as u32,
            map_page_bytes(ctx, opts),
            texel_fuse,
        )?;
        let index_texels = match texel_fuse {
            true => TexelView::if_fits(ctx, &map_index, vk::Format::R32_UINT, 4)?,
            false => None,
        };
        let fuse_texels = match (&index_texels, &views.node_texels) {
            // The first pages: the claimed slots fill pages from the first, and a frame
            // whose claimed maps need more pages fuses by address.
            (Some(_), Some(_)) => Some(maps.views.len().min(FUSE_TEXEL_PAGES)),
            _ => None,
        };
        let level0 = 2 * (res * res) as u64;
        let fused = fused_buffer(ctx, "megaviews fused maps", level0, views.views)?;
        // Larger seeds than a command's inline update go through an upload before the frame.
        let inline = seeds.len() * 4 <= 65536;
        if !inline {
            ctx.upload(&mut q.seeds, 0, &seeds)?;
        }
        let fuse_mode = match method {
            Method::ManyLods => 2,
            _ if opts.min_depth_fusion => 1,
            _ => 0,
        };
        let (scene_address, boxes_address) = scene.addresses();
        Ok(PendingFrame {
            traverse: TraversePush {
                scene: scene_address,
                boxes: boxes_address,
                views: views.nodes,
                seeds: addr(&q.seeds),
                stacks: [addr(&q.stacks[0]), addr(&q.stacks[1])],
                renders: addr(&q.renders),
                counters: addr(&q.counters),
                map_index: addr(&map_index),
                maps: maps.table_address(),
                mip_flags: addr(&mip_flags),
                levels: scene.levels(),
                res,
                pixel: opts.pixel,
                cull: opts.cull as u32,
                capacity,
                map_capacity,
                per_page: maps.per_page,
                dag_opts: match scene {
                    GpuScene::Dag(d) => d.options.bits(),
                    GpuScene::Tree(_) => 0,
                },
            },
            fuse: FusePush {
                nodes: views.nodes,
                sorted: views.sorted,
                order: views.order,
                leaf_of: views.leaf_of,
                map_index: addr(&map_index),
                maps: maps.table_address(),
                fused: addr(&fused),
                count: views.count,
                res,
                texels: texels as u32,
                views: views.views,
                mode: fuse_mode,
                map_capacity,
                per_page: maps.per_page,
            },
            seed_count,
            inline_seeds: if inline { seeds } else { Vec::new() },
            iterations_max,
            hierarchy: method == Method::MegaViews,
            recorded: std::cell::Cell::new(false),
            scene_nodes: scene_address,
            view_nodes: views.nodes,
            memory: MemoryReport {
                pair_queue: capacity as u64 * per_pair,
                maps: 0,
                scene: scene.bytes(),
                views: views.bytes,
                fused: 4 * level0 * views.views as u64,
            },
            texels: scene.reads_texels() as u32 | (views.node_texels.is_some() as u32) << 1,
            fuse_texels,
            index_texels,
            q,
            map_index,
            mip_flags,
            maps,
            fused,
            max_map_bytes: opts.max_map_bytes,
        })
    }

    /// What every dispatch of frame `pf` over `scene` and `views` may touch (and the
    /// buffers `made_from` the GPU-made views and their count live in).
    fn touch<'a>(
        &self,
        pf: &'a PendingFrame,
        (scene, views): (&'a GpuScene, &'a GpuViews),
        made_from: &[&'a Buffer],
    ) -> GpuResult<Touch<'a>> {
        if pf.scene_nodes != scene.addresses().0 || pf.view_nodes != views.nodes {
            return Err(GpuError::Invalid(
                "a MegaViews frame is recorded with the scene and views it was prepared for".into(),
            ));
        }
        let q = &pf.q;
        let mut writes = vec![
            &q.seeds,
            &q.stacks[0],
            &q.stacks[1],
            &q.renders,
            &q.counters,
            &q.step,
            &q.fuse_args,
            &pf.map_index,
            &pf.mip_flags,
            &pf.fused,
        ];
        writes.extend(pf.maps.buffers());
        let mut reads = scene.buffers();
        reads.extend(views.buffers());
        reads.extend_from_slice(made_from);
        Ok(Touch { writes, reads })
    }

    /// Records the frame's traversal steps, the push and the fusion into `f` (spans
    /// "traversal", "push", "fusion"), every dispatch sized by the GPU's counters. If the
    /// traversal needs more steps than recorded, the push and the fusion dispatch nothing and
    /// [`Self::finish`] completes the frame. `made_from`: the buffers of GPU-made views.
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        pf: &'a PendingFrame,
        sv: (&'a GpuScene, &'a GpuViews),
        made_from: &[&'a Buffer],
    ) -> GpuResult<()> {
        let touch = self.touch(pf, sv, made_from)?;
        if pf.recorded.replace(true) {
            return Err(GpuError::Invalid("a MegaViews frame is recorded once".into()));
        }
        let t = f.begin_span("traversal")?;
        self.reset(f, pf);
        if pf.fuse.count != 0 {
            self.args(f, &touch, pf, ArgsMode::NoRootWithoutViews)?;
        }
        // One step per level when every level fits; more for chunked levels, so that most
        // frames need one submission.
        let extra = first_extra_steps(pf.fuse.views, pf.hierarchy);
        self.record_steps(f, &touch, pf, sv, pf.iterations_max + extra)?;
        f.end_span(t);
        self.record_push_and_fusion(f, &touch, pf, sv)
    }

    /// `steps` traversal steps: schedule a chunk, traverse it, splat its renderings. Steps
    /// past the end of the traversal dispatch nothing.
    fn record_steps<'a>(
        &'a self,
        f: &mut Frame<'a>,
        touch: &Touch<'a>,
        pf: &'a PendingFrame,
        (scene, views): (&'a GpuScene, &'a GpuViews),
        steps: u32,
    ) -> GpuResult<()> {
        let traverse = self.traverse_for(pf.texels, scene.is_dag());
        let (n, b) = scene.texels().unwrap_or((&self.no_texels.0, &self.no_texels.1));
        let levels = match scene {
            GpuScene::Dag(d) => &d.level_table,
            GpuScene::Tree(_) => &self.no_levels,
        };
        let v = views.node_texels.as_ref().unwrap_or(&self.no_texels.0);
        let splat = SplatPush {
            renders: addr(&pf.q.renders),
            counters: addr(&pf.q.counters),
            map_index: addr(&pf.map_index),
            maps: pf.maps.table_address(),
            mip_flags: addr(&pf.mip_flags),
            texels: pf.fuse.texels,
            map_capacity: pf.fuse.map_capacity,
            per_page: pf.fuse.per_page,
            res: pf.traverse.res,
        };
        for _ in 0..steps {
            self.args(f, touch, pf, ArgsMode::Traverse)?;
            f.compute(traverse)
                .texel(0, n)
                .texel(1, b)
                .texel(2, v)
                .buffer(3, &pf.q.step)
                .buffer(4, levels)
                .writes_all(touch.writes.iter().copied())
                .reads_all(touch.reads.iter().copied())
                .push(&pf.traverse)
                .dispatch_indirect(&pf.q.counters, 32)?;
            self.args(f, touch, pf, ArgsMode::Splat)?;
            Self::run(f, touch, &self.splat, &splat, How::Indirect(&pf.q.counters, 48))?;
        }
        Ok(())
    }

    /// The push over the allocated maps and the fusion, as timed spans; both empty while
    /// pairs are pending.
    fn record_push_and_fusion<'a>(
        &'a self,
        f: &mut Frame<'a>,
        touch: &Touch<'a>,
        pf: &'a PendingFrame,
        (_, views): (&'a GpuScene, &'a GpuViews),
    ) -> GpuResult<()> {
        let t = f.begin_span("push")?;
        self.args(f, touch, pf, ArgsMode::Push)?;
        let push = PushPush {
            counters: addr(&pf.q.counters),
            maps: pf.maps.table_address(),
            mip_flags: addr(&pf.mip_flags),
            res: pf.traverse.res,
            texels: pf.fuse.texels,
            slots: pf.fuse.map_capacity,
            per_page: pf.fuse.per_page,
        };
        Self::run(f, touch, &self.push, &push, How::Indirect(&pf.q.counters, 64))?;
        f.end_span(t);
        let t = f.begin_span("fusion")?;
        self.args(f, touch, pf, ArgsMode::Fuse)?;
        if let (Some(pages), Some(index), Some(nodes)) = (pf.fuse_texels, &pf.index_texels, &views.node_texels) {
            // One dispatch per page count; args.comp gives groups to the one whose pages the
            // claimed maps fill (reading fewer pages costs fewer gathers per map read).
            for p in 1..=pages {
                let slot = &self.fuse_texels[p - 1];
                if slot.get().is_none() {
                    let made = ComputePipeline::new(
                        f.ctx(),
                        shaders::MEGAVIEWS_FUSE_TEXELS_COMP,
                        &[&self.fuse_texels_layout],
                        PushBlock::of::<FusePush>(),
                        &Specialization(vec![(0, p as u32), (1, fuse_texels_group(f.ctx()))]),
                    )?;
                    // Another thread may have set it meanwhile: either pipeline is the same.
                    let _ = slot.set(made);
                }
                let fuse = slot.get().expect("set above");
                let mut d = f.compute(fuse).texel(0, index).texel(1, nodes);
                for k in 0..FUSE_TEXEL_PAGES {
                    d = d.texel(2 + k as u32, pf.maps.views.get(k).unwrap_or(&self.no_words));
                }
                // One workgroup per view.
                d.writes_all(touch.writes.iter().copied())
                    .reads_all(touch.reads.iter().copied())
                    .push(&pf.fuse)
                    .dispatch_indirect(&pf.q.fuse_args, 16 * (p as u64 - 1))?;
            }
        }
        // By address: when the texel views are missing or the claimed maps fill more pages.
        Self::run(f, touch, &self.fuse, &pf.fuse, How::Indirect(&pf.q.counters, 80))?;
        f.end_span(t);
        Ok(())
    }

    /// After the recorded submission: reads the counters (statistics per level, errors);
    /// while pairs are pending (more chunks than recorded), records and runs more steps, then
    /// the push and the fusion again ([`GpuFrame::rewritten`]).
    /// `spans` are the timings of the frame it was recorded in; `sv` and `made_from` what it
    /// was recorded with.
    pub fn finish(
        &self,
        ctx: &GpuContext,
        mut f: PendingFrame,
        sv: (&GpuScene, &GpuViews),
        made_from: &[&Buffer],
        spans: Vec<Timing>,
    ) -> GpuResult<GpuFrame> {
        if !f.recorded.get() {
            return Err(GpuError::Invalid(
                "a MegaViews frame must be recorded before it is finished".into(),
            ));
        }
        let span = |spans: &[Timing], name: &str| spans.iter().find(|s| s.name == name).map_or(0.0, |s| s.ms);
        let span_of = |name: &str| span(&spans, name);
        let mut stages = vec![
            ("traversal".to_string(), span_of("traversal")),
            ("push".to_string(), span_of("push")),
            ("fusion".to_string(), span_of("fusion")),
        ];
        let map_capacity = f.fuse.map_capacity;
        let host_started = Instant::now();
        let mut more = f.iterations_max.max(64);
        let mut rewritten = false;
        let c = loop {
            let c: Vec<u32> = ctx.readback(&mut f.q.counters, 0, (COUNTERS_BYTES / 4) as usize)?;
            if c[MAP_OVERFLOW_WORD] != 0 {
                return Err(GpuError::Invalid(format!(
                    "the view nodes that receive renderings need more than {map_capacity} maps ({} bytes each, {} MiB allowed): raise the map memory (--max-map-mb) or use fewer views",
                    4 * f.fuse.texels,
                    f.max_map_bytes >> 20
                )));
            }
            let pending: u64 = c[LEVELS_WORD..LEVELS_WORD + MAX_ITERS as usize]
                .iter()
                .map(|&n| n as u64)
                .sum();
            match c[STUCK_WORD] {
                0 => {}
                STUCK_ROOM => {
                    return Err(GpuError::Invalid(format!(
                        "the pair queue ({} bytes, {} pairs per stack) has no room left for the children of the traversal's {pending} pending pairs: raise --max-queue-mb",
                        f.memory.pair_queue, f.traverse.capacity
                    )));
                }
                why => {
                    let reason = match why {
                        STUCK_DEPTH => "deeper than the counters' levels",
                        STUCK_SPILL => "a chunk's children past its stack",
                        _ => "unknown",
                    };
                    return Err(GpuError::Invalid(format!(
                        "the MegaViews traversal stopped with {pending} pairs pending (reason {why}: {reason})"
                    )));
                }
            }
            if pending == 0 {
                break c;
            }
            // More chunks than recorded: more steps, in growing batches.
            rewritten = true;
            Frame::run(ctx, |fr| {
                let touch = self.touch(&f, sv, made_from)?;
                self.record_steps(fr, &touch, &f, sv, more)
            })?;
            more = more.saturating_mul(2).min(4096);
        };
        if rewritten {
            stages[0].1 += host_started.elapsed().as_secs_f64() * 1e3;
            let again = Frame::run(ctx, |fr| {
                let touch = self.touch(&f, sv, made_from)?;
                self.record_push_and_fusion(fr, &touch, &f, sv)
            })?;
            stages[1].1 = span(&again.timings, "push");
            stages[2].1 = span(&again.timings, "fusion");
        }
        let mut counts = (0..MAX_ITERS as usize)
            .map(|l| {
                let w = &c[STATS_WORD + 2 * STATS_PER_LEVEL * l..][..2 * STATS_PER_LEVEL];
                let s: Vec<u64> = w.chunks(2).map(|p| p[0] as u64 | (p[1] as u64) << 32).collect();
                let (pairs, culled, subdivided) = (s[0], s[2], s[3]);
                // Every pair is culled, rendered or subdivided.
                let rendered = pairs.checked_sub(culled + subdivided).ok_or_else(|| {
                    GpuError::Invalid(format!(
                        "traversal level {l}: {culled} culled and {subdivided} subdivided pairs of {pairs}"
                    ))
                })?;
                Ok(IterationCounts {
                    pairs,
                    culled,
                    rendered,
                    subdivided,
                    multi_pixel: s[1],
                })
            })
            .collect::<GpuResult<Vec<IterationCounts>>>()?;
        while counts.last().is_some_and(|c| c.pairs == 0) {
            counts.pop();
        }
        let maps_used = c[MAP_COUNT_WORD].min(map_capacity);
        Ok(GpuFrame {
            memory: MemoryReport {
                maps: maps_used as u64 * f.fuse.texels as u64 * 4,
                ..f.memory
            },
            fused: f.fused,
            maps: f.maps,
            map_index: f.map_index,
            maps_used,
            fusion_texel_pages: texel_pages_read(f.fuse_texels.unwrap_or(0), maps_used, f.fuse.per_page),
            iterations: counts,
            steps: c[STEPS_WORD],
            rewritten,
            stages,
            res: f.traverse.res,
        })
    }

    /// Brute force: every scene leaf into every view's own map, then the push.
    pub fn brute_force(
        &self,
        ctx: &GpuContext,
        scene: &GpuScene,
        views: &GpuViews,
        opts: &GpuOptions,
    ) -> GpuResult<GpuFrame> {
        check_options(ctx, opts)?;
        let (leaf_nodes, first_leaf, leaf_count) = scene.leaves()?;
        let res = opts.res;
        let texels = map_texels(res) as u64;
        let n = views.views;
        let need = 4 * texels * n as u64;
        if need > opts.max_map_bytes {
            return Err(GpuError::Invalid(format!(
                "brute force needs {need} bytes of maps for {n} views, more than the {} allowed (--max-map-mb)",
                opts.max_map_bytes
            )));
        }
        let maps = MapPages::new(
            ctx,
            "brute force maps",
            n,
            texels as u32,
            map_page_bytes(ctx, opts),
            false,
        )?;
        let per_page = maps.per_page;
        let identity: Vec<u32> = (0..n).collect();
        let map_index = ctx.buffer_from("brute force map index", vk::BufferUsageFlags::STORAGE_BUFFER, &identity)?;
        let level0 = 2 * (res * res) as u64;
        let fused = fused_buffer(ctx, "brute force fused maps", level0, n)?;
        let touch = Touch {
            writes: maps.buffers().chain([&map_index, &fused]).collect(),
            // The scene's buffers hold the leaves (the expanded nodes or the DAG's leaf list).
            reads: scene.buffers().into_iter().chain(views.buffers()).collect(),
        };
        let t = Instant::now();
        Frame::run(ctx, |f| {
            maps.record_fill(f, 0x7F80_0000);
            Ok(())
        })?;
        // Batches keep each submission short: (leaves ≤ 4M) × (views ≤ 65535) per dispatch,
        // ~2^27 pairs per submission.
        let leaf_batch = (GROUP as u64 * 65535).min(leaf_count.max(1) as u64) as u32;
        let view_batch = ((1u64 << 27) / leaf_batch as u64).clamp(1, 65535) as u32;
        let mut v0 = 0;
        while v0 < n {
            let vc = view_batch.min(n - v0);
            Frame::run(ctx, |f| {
                let mut l0 = 0;
                while l0 < leaf_count {
                    let lc = leaf_batch.min(leaf_count - l0);
                    let push = BrutePush {
                        scene: addr(leaf_nodes),
                        views: views.sorted,
                        maps: maps.table_address(),
                        levels: scene.levels(),
                        res,
                        first_leaf: first_leaf + l0,
                        leaf_count: lc,
                        view_begin: v0,
                        view_count: vc,
                        texels: texels as u32,
                        per_page,
                    };
                    Self::run(f, &touch, &self.brute, &push, How::Groups(lc.div_ceil(GROUP), vc))?;
                    l0 += lc;
                }
                Ok(())
            })?;
            v0 += vc;
        }
        let mut stages = vec![("brute force".to_string(), t.elapsed().as_secs_f64() * 1e3)];
        let t = Instant::now();
        Frame::run(ctx, |f| {
            let push = PushPush {
                counters: 0,
                maps: maps.table_address(),
                mip_flags: 0,
                res,
                texels: texels as u32,
                slots: n,
                per_page,
            };
            // A workgroup per map.
            Self::run(f, &touch, &self.push, &push, How::Items(n as u64 * GROUP as u64))?;
            let push = FusePush {
                nodes: views.nodes,
                sorted: views.sorted,
                order: views.order,
                leaf_of: views.leaf_of,
                map_index: addr(&map_index),
                maps: maps.table_address(),
                fused: addr(&fused),
                count: 0,
                res,
                texels: texels as u32,
                views: n,
                mode: 2,
                map_capacity: n,
                per_page,
            };
            Self::run(f, &touch, &self.fuse, &push, How::Items(n as u64 * GROUP as u64))
        })?;
        stages.push(("push + copy".to_string(), t.elapsed().as_secs_f64() * 1e3));
        Ok(GpuFrame {
            memory: MemoryReport {
                pair_queue: 0,
                maps: need,
                scene: scene.bytes(),
                views: views.bytes,
                fused: 4 * level0 * n as u64,
            },
            fused,
            maps,
            map_index,
            maps_used: n,
            fusion_texel_pages: 0,
            iterations: Vec::new(),
            steps: 0,
            rewritten: false,
            stages,
            res,
        })
    }
}

fn traverse_pipeline(
    ctx: &GpuContext,
    layout: &DescriptorSetLayout,
    texel: u32,
    dag: bool,
) -> GpuResult<ComputePipeline> {
    ComputePipeline::new(
        ctx,
        shaders::MEGAVIEWS_TRAVERSE_COMP,
        &[layout],
        std::mem::size_of::<TraversePush>() as u32,
        &Specialization(vec![(0, texel), (1, dag as u32)]),
    )
}

/// The largest view resolution on lavapipe, which ends every loop of a shader
/// invocation after 65,535 iterations in all; at 256 the traversal's map clear (one thread,
/// 2·Σ (res >> m)² ≈ 174,762 words) and the fusion's per-view loop pass it, at 128 they take
/// at most about 44K and 57K.
pub const LAVAPIPE_MAX_RES: u32 = 128;

fn check_options(ctx: &GpuContext, opts: &GpuOptions) -> GpuResult<()> {
    if opts.res == 0 || opts.res > 256 || !opts.res.is_power_of_two() {
        return Err(GpuError::Invalid(format!(
            "view resolution {} must be a power of two in 1..=256",
            opts.res
        )));
    }
    if opts.res > LAVAPIPE_MAX_RES && ctx.info().has_loop_limit() {
        return Err(GpuError::Invalid(format!(
            "view resolution {} is more than {LAVAPIPE_MAX_RES}, the most lavapipe ({}) can render: its shaders stop \
             after 65,535 loop iterations, and a {}² map takes more",
            opts.res,
            ctx.info().name,
            opts.res
        )));
    }
    if !(opts.pixel.is_finite() && opts.pixel >= 0.0) {
        return Err(GpuError::Invalid(format!(
            "pixel threshold {} must be finite and ≥ 0",
            opts.pixel
        )));
    }
    Ok(())
}

impl GpuFrame {
    /// The fused maps (caller order, 2·R² per view; +∞ = empty).
    pub fn read_fused(&mut self, ctx: &GpuContext) -> GpuResult<Vec<f32>> {
        let n = (self.fused.size / 4) as usize;
        ctx.readback(&mut self.fused, 0, n)
    }

    /// Node maps with every mip level (after the push), keyed by view node.
    pub fn read_node_maps(&mut self, ctx: &GpuContext, nodes: u32) -> GpuResult<Vec<(u32, Vec<f32>)>> {
        let index: Vec<u32> = ctx.readback(&mut self.map_index, 0, nodes as usize)?;
        let texels = map_texels(self.res);
        let all: Vec<f32> = self.maps.read(ctx, self.maps_used)?;
        Ok(index
            .iter()
            .enumerate()
            .filter(|(_, s)| (**s) < self.maps_used)
            .map(|(n, &s)| (n as u32, all[s as usize * texels..(s as usize + 1) * texels].to_vec()))
            .collect())
    }
}
