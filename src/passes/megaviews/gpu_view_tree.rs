//! The view hierarchy built on the GPU every frame, bit-identical to [`ViewTree::new`]
//! (view_tree.rs states the node definition). Recorded into a command buffer with no host
//! round trip: every size comes from (n, levels) or from GPU buffers.
//!
//! 1. keys (glsl/megaviews/view_keys.comp): Morton code of `floor(pos)` << 31 | caller index,
//!    padded to a power of two `npad` ≥ 512 with sentinels ~0;
//! 2. bitonic sort (view_sort_local: 512-key blocks in shared memory, view_sort_global: the
//!    compare distances ≥ 512), then view_gather: `order` and the sorted views;
//! 3. per level l = 0..=levels, a three-phase scan of flag[i] = (code prefix of level l changes
//!    at i): block scans (view_scan_blocks), the scan of the block totals and
//!    `level_base[l + 1]` (view_scan_sums), then view_emit: node `level_base[l] + rank` with
//!    offset, level, side, parent, its parent's child mask bit (atomicOr) and first child;
//!    `leaf_of` at the leaf level;
//! 4. bounds: view_bounds pass 0 (per level and chunk of [`BOUNDS_CHUNK`] sorted views, in
//!    registers on order-preserving keys: bounding boxes of positions and directions, min cos φ;
//!    atomics only for nodes that cross a chunk edge), view_nodes pass 0 (per node: count,
//!    center, normal), view_bounds pass 1 (max squared distance, min n·d), view_nodes pass 1
//!    (radius, cos θ, cos φ). Node passes are indirect dispatches over `level_base[levels + 1]`
//!    nodes.
//!
//! Bit-exactness: the GPU uses +, −, × in the CPU's order on `precise` variables (no
//! contraction), min/max through integer keys (IEEE total order, as the CPU) and sqrt and 1/x
//! in integer arithmetic, correctly rounded like the CPU's (so no device's float sqrt or
//! division precision matters). The checked views have no subnormal intermediates
//! ([`super::view_tree::SNAP`]), so denormal flushing does not matter either.
//!
//! Every array is reached by buffer device address (the node array exceeds one 128 MiB storage
//! binding at a million views), so nothing but push constants is bound.

use glam::Vec3;

use super::MegaViewsError;
use super::view_tree::{MAX_GRID_LEVELS, View, ViewNode, ViewTree, depth_and_shift};
use crate::gpu::{
    Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, MemoryLocation, PushBlock, Specialization,
    shaders, vk,
};

/// An input view as the GPU reads it (std430 `VwView`, 32 B): xyz position, w = cos φ; xyz
/// normalized direction, w = φ.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuView {
    pub pos_cos_phi: [f32; 4],
    pub dir_phi: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuView>() == 32);

impl From<&View> for GpuView {
    /// `v` must be a checked view ([`ViewTree::check`], [`super::view_tree::check_views`]):
    /// its direction is taken as it is (normalized by the check), cos φ is [`View::cos_phi`].
    fn from(v: &View) -> Self {
        GpuView {
            pos_cos_phi: [v.pos.x, v.pos.y, v.pos.z, v.cos_phi()],
            dir_phi: [v.dir.x, v.dir.y, v.dir.z, v.phi],
        }
    }
}

impl From<&GpuView> for View {
    fn from(v: &GpuView) -> Self {
        View {
            pos: Vec3::from_slice(&v.pos_cos_phi[..3]),
            dir: Vec3::from_slice(&v.dir_phi[..3]),
            phi: v.dir_phi[3],
        }
    }
}

/// A view node as the GPU stores it (std430 `VwViewNode`, 64 B).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuViewNode {
    pub center_radius: [f32; 4],
    pub normal_cos_theta: [f32; 4],
    pub cos_phi: f32,
    pub side: f32,
    pub offset: u32,
    pub count: u32,
    pub first_child: u32,
    /// `child_mask | level << 8`.
    pub mask_level: u32,
    /// `u32::MAX` for the root.
    pub parent: u32,
    pub pad: u32,
}
const _: () = assert!(std::mem::size_of::<GpuViewNode>() == 64);

impl From<&ViewNode> for GpuViewNode {
    fn from(n: &ViewNode) -> Self {
        GpuViewNode {
            center_radius: [n.center.x, n.center.y, n.center.z, n.radius],
            normal_cos_theta: [n.normal.x, n.normal.y, n.normal.z, n.cos_theta],
            cos_phi: n.cos_phi,
            side: n.side,
            offset: n.offset,
            count: n.count,
            first_child: n.first_child,
            mask_level: n.child_mask as u32 | n.level << 8,
            parent: n.parent,
            pad: 0,
        }
    }
}

impl From<&GpuViewNode> for ViewNode {
    fn from(n: &GpuViewNode) -> Self {
        ViewNode {
            center: Vec3::from_slice(&n.center_radius[..3]),
            radius: n.center_radius[3],
            side: n.side,
            level: n.mask_level >> 8,
            normal: Vec3::from_slice(&n.normal_cos_theta[..3]),
            cos_theta: n.normal_cos_theta[3],
            cos_phi: n.cos_phi,
            offset: n.offset,
            count: n.count,
            first_child: n.first_child,
            child_mask: n.mask_level as u8,
            parent: n.parent,
        }
    }
}

/// Bad input or a GPU failure on the upload path.
#[derive(Debug, thiserror::Error)]
pub enum ViewUploadError {
    #[error(transparent)]
    Views(#[from] MegaViewsError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// The checks of [`ViewTree::new`] ([`ViewTree::check`]), then the views in the GPU layout
/// (caller order): what [`GpuViewTreeBuilder::record`] reads. Upload them into a reused
/// buffer each frame, or use [`upload_views`].
pub fn gpu_views(views: &[View], levels: u32) -> Result<Vec<GpuView>, MegaViewsError> {
    Ok(ViewTree::check(views, levels)?.iter().map(GpuView::from).collect())
}

/// [`gpu_views`] uploaded into a new device-local storage buffer (with a device address).
pub fn upload_views(ctx: &GpuContext, views: &[View], levels: u32) -> Result<Buffer, ViewUploadError> {
    let data = gpu_views(views, levels)?;
    Ok(ctx.buffer_from("megaviews views", vk::BufferUsageFlags::STORAGE_BUFFER, &data)?)
}

/// Largest view count a GPU tree is allocated for.
pub const MAX_CAPACITY: u32 = 1 << 24;

/// Keys per shared-memory sort block (view_sort_local.comp).
const SORT_BLOCK: u32 = 512;
/// Views per scan block (view_scan_blocks.comp).
const SCAN_BLOCK: u32 = 1024;
/// Threads per workgroup of every build kernel.
const GROUP: u32 = 256;
/// Sorted views per thread of view_bounds (its `CHUNK`): a bound on each thread's loop, far
/// below lavapipe's 65,535 loop iterations per invocation.
const BOUNDS_CHUNK: u32 = 128;

/// Upper bound of the node count of `capacity` views at `levels`: Σ_l min(8^l, capacity).
pub fn max_nodes(capacity: u32, levels: u32) -> u64 {
    (0..=levels).map(|l| (1u64 << (3 * l)).min(capacity as u64)).sum()
}

/// The buffers of one GPU view tree, sized for `capacity` views at `levels` and reused every
/// frame. The first four and `level_base` are the result; the rest are build temporaries.
pub struct GpuViewTree {
    /// `VwViewNode[max_nodes]`: node 0 the root, breadth first, as [`ViewTree::nodes`].
    pub nodes: Buffer,
    /// `VwView[n]`, sorted order.
    pub sorted: Buffer,
    /// `u32[n]`: caller index of sorted view i.
    pub order: Buffer,
    /// `u32[n]`: leaf node of sorted view i.
    pub leaf_of: Buffer,
    /// `u32[levels + 2]`: first node of each level; the last entry is the node count.
    pub level_base: Buffer,
    pub max_nodes: u32,
    /// The tree's depth (at most [`super::view_tree::MAX_LEVELS`]).
    pub levels: u32,
    /// The grid it spans, [0, 2^grid)³ ([`super::view_tree::depth_and_shift`]).
    pub grid: u32,
    pub capacity: u32,
    keys: Buffer,
    scratch: Buffer,
    scan: [Buffer; 2],
    sums: Buffer,
    args: Buffer,
    npad: u32,
}

impl GpuViewTree {
    /// Every buffer of the tree (what each build kernel may read or write by address).
    fn buffers(&self) -> [&Buffer; 11] {
        [
            &self.nodes,
            &self.sorted,
            &self.order,
            &self.leaf_of,
            &self.level_base,
            &self.keys,
            &self.scratch,
            &self.scan[0],
            &self.scan[1],
            &self.sums,
            &self.args,
        ]
    }
}

/// The push constants of every build kernel (`VwBuildPush` of megaviews_views.glsl).
#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    views: u64,
    keys: u64,
    sorted: u64,
    order: u64,
    leaf_of: u64,
    nodes: u64,
    level_base: u64,
    scratch: u64,
    scan_cur: u64,
    scan_prev: u64,
    sums: u64,
    args: u64,
    /// A u32 view count on the GPU (0: `n` is the count).
    count: u64,
    /// The view count, or its upper bound when `count` is set.
    n: u32,
    npad: u32,
    levels: u32,
    level: u32,
    j: u32,
    k: u32,
}
crate::push_constants!(Push {
    views,
    keys,
    sorted,
    order,
    leaf_of,
    nodes,
    level_base,
    scratch,
    scan_cur,
    scan_prev,
    sums,
    args,
    count,
    n,
    npad,
    levels,
    level,
    j,
    k
});

/// How many views a build reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewCount {
    /// Known to the host.
    Host(u32),
    /// A u32 at this device address, written by earlier work of the same submission (views
    /// the GPU made); at most the tree's capacity are read. A count of 0 gives a tree with no
    /// nodes.
    Gpu(u64),
}

/// Views the GPU makes in the same submission (VPLs), for [`GpuViewTreeBuilder::record_check`]:
/// records of `stride` u32 words, position xyz (grid units), φ, direction xyz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuMadeViews {
    pub records: u64,
    pub stride: u32,
    /// Address of the u32 record count, written before the check runs.
    pub count: u64,
    /// Most records read (the count is clamped to it).
    pub capacity: u32,
    /// Every record's φ (a record with another one is an error).
    pub phi: f32,
}

/// The push constants of glsl/megaviews/view_check.comp.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CheckPush {
    records: u64,
    count: u64,
    out: u64,
    errors: u64,
    capacity: u32,
    stride: u32,
    levels: u32,
    phi: f32,
    cos_phi: f32,
    pad: u32,
}
crate::push_constants!(CheckPush {
    records,
    count,
    out,
    errors,
    capacity,
    stride,
    levels,
    phi,
    cos_phi,
    pad
});

/// Bytes of a check report (u32[2]).
pub const CHECK_REPORT_BYTES: u64 = 8;

/// The pipelines of the build.
pub struct GpuViewTreeBuilder {
    check: ComputePipeline,
    keys: ComputePipeline,
    sort_local: ComputePipeline,
    sort_global: ComputePipeline,
    gather: ComputePipeline,
    scan_blocks: ComputePipeline,
    scan_sums: ComputePipeline,
    emit: ComputePipeline,
    bounds: [ComputePipeline; 2],
    nodes: [ComputePipeline; 2],
}

/// A device-local storage buffer of `bytes` reached by device address.
fn device_buffer(ctx: &GpuContext, name: &str, bytes: u64, extra: vk::BufferUsageFlags) -> GpuResult<Buffer> {
    Buffer::new(
        ctx,
        name,
        bytes.max(4),
        vk::BufferUsageFlags::STORAGE_BUFFER | extra,
        MemoryLocation::GpuOnly,
    )
}

/// One dispatch of `groups` workgroups (at least one), in even rows of ≤ 65535.
fn split(groups: u32) -> (u32, u32) {
    super::gpu_traverse::even_rows(groups.max(1) as u64)
}

impl GpuViewTreeBuilder {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let make = |spirv: &[u32], pass: Option<u32>| {
            let spec = pass.map_or_else(Specialization::default, |p| Specialization(vec![(0, p)]));
            ComputePipeline::new(ctx, spirv, &[], PushBlock::of::<Push>(), &spec)
        };
        Ok(Self {
            check: ComputePipeline::new(
                ctx,
                shaders::MEGAVIEWS_VIEW_CHECK_COMP,
                &[],
                PushBlock::of::<CheckPush>(),
                &Specialization::default(),
            )?,
            keys: make(shaders::MEGAVIEWS_VIEW_KEYS_COMP, None)?,
            sort_local: make(shaders::MEGAVIEWS_VIEW_SORT_LOCAL_COMP, None)?,
            sort_global: make(shaders::MEGAVIEWS_VIEW_SORT_GLOBAL_COMP, None)?,
            gather: make(shaders::MEGAVIEWS_VIEW_GATHER_COMP, None)?,
            scan_blocks: make(shaders::MEGAVIEWS_VIEW_SCAN_BLOCKS_COMP, None)?,
            scan_sums: make(shaders::MEGAVIEWS_VIEW_SCAN_SUMS_COMP, None)?,
            emit: make(shaders::MEGAVIEWS_VIEW_EMIT_COMP, None)?,
            bounds: [
                make(shaders::MEGAVIEWS_VIEW_BOUNDS_COMP, Some(0))?,
                make(shaders::MEGAVIEWS_VIEW_BOUNDS_COMP, Some(1))?,
            ],
            nodes: [
                make(shaders::MEGAVIEWS_VIEW_NODES_COMP, Some(0))?,
                make(shaders::MEGAVIEWS_VIEW_NODES_COMP, Some(1))?,
            ],
        })
    }

    /// The buffers of a tree of up to `capacity` views over the grid of `grid` levels
    /// (1..=17; the tree is at most 11 deep).
    pub fn alloc(&self, ctx: &GpuContext, capacity: u32, grid: u32) -> GpuResult<GpuViewTree> {
        if !(1..=MAX_GRID_LEVELS).contains(&grid) {
            return Err(GpuError::Invalid(MegaViewsError::BadViewLevels(grid).to_string()));
        }
        let (levels, _) = depth_and_shift(grid);
        if !(1..=MAX_CAPACITY).contains(&capacity) {
            return Err(GpuError::Invalid(format!(
                "view tree capacity {capacity} outside 1..={MAX_CAPACITY}"
            )));
        }
        let max_nodes = max_nodes(capacity, levels);
        let max_nodes = u32::try_from(max_nodes)
            .map_err(|_| GpuError::Invalid(format!("{max_nodes} view nodes exceed u32 indices")))?;
        let cap = capacity as u64;
        let npad = capacity.next_power_of_two().max(SORT_BLOCK);
        let none = vk::BufferUsageFlags::empty();
        let nodes = max_nodes as u64;
        Ok(GpuViewTree {
            // Also a texel buffer: the traversal reads the nodes as texels (GpuViews::node_texels).
            nodes: device_buffer(
                ctx,
                "view tree nodes",
                nodes * 64,
                vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            )?,
            sorted: device_buffer(ctx, "view tree sorted views", cap * 32, none)?,
            order: device_buffer(ctx, "view tree order", cap * 4, none)?,
            leaf_of: device_buffer(ctx, "view tree leaf_of", cap * 4, none)?,
            level_base: device_buffer(ctx, "view tree level_base", (levels as u64 + 2) * 4, none)?,
            max_nodes,
            levels,
            grid,
            capacity,
            keys: device_buffer(ctx, "view tree keys", npad as u64 * 8, none)?,
            scratch: device_buffer(ctx, "view tree bound scratch", nodes * 48, none)?,
            scan: [
                device_buffer(ctx, "view tree scan 0", cap * 4, none)?,
                device_buffer(ctx, "view tree scan 1", cap * 4, none)?,
            ],
            sums: device_buffer(ctx, "view tree block sums", cap.div_ceil(SCAN_BLOCK as u64) * 4, none)?,
            args: device_buffer(
                ctx,
                "view tree node dispatch",
                12,
                vk::BufferUsageFlags::INDIRECT_BUFFER,
            )?,
            npad,
        })
    }

    /// Records the whole build into `f`; `views` holds `count` [`GpuView`] in caller order
    /// (checked at `tree.levels`: [`gpu_views`] / [`upload_views`]; unchecked positions outside
    /// the grid would corrupt the tree), reached by device address. A GPU count lives in one
    /// of `made_from` (the buffers of the work that made the views). The tree can be used
    /// (and rebuilt next frame) in the same frame.
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        tree: &'a GpuViewTree,
        views: &'a Buffer,
        count: ViewCount,
        made_from: &[&'a Buffer],
    ) -> GpuResult<()> {
        let (n, count) = match count {
            ViewCount::Host(n) => {
                if n == 0 || n > tree.capacity {
                    return Err(GpuError::Invalid(format!(
                        "{n} views for a view tree of capacity {}",
                        tree.capacity
                    )));
                }
                (n, 0)
            }
            ViewCount::Gpu(0) => return Err(GpuError::Invalid("a GPU view count needs an address".into())),
            ViewCount::Gpu(a) => (tree.capacity, a),
        };
        if views.size < n as u64 * 32 {
            return Err(GpuError::Invalid(format!(
                "views buffer `{}` of {} bytes holds fewer than {n} views",
                views.name(),
                views.size
            )));
        }
        let base = Push {
            views: views.device_address()?,
            keys: tree.keys.device_address()?,
            sorted: tree.sorted.device_address()?,
            order: tree.order.device_address()?,
            leaf_of: tree.leaf_of.device_address()?,
            nodes: tree.nodes.device_address()?,
            level_base: tree.level_base.device_address()?,
            scratch: tree.scratch.device_address()?,
            scan_cur: tree.scan[0].device_address()?,
            scan_prev: tree.scan[1].device_address()?,
            sums: tree.sums.device_address()?,
            args: tree.args.device_address()?,
            count,
            n,
            npad: tree.npad,
            levels: tree.levels | (tree.grid - tree.levels) << 8,
            ..Default::default()
        };
        let made_from = made_from.to_vec();
        // Every kernel may read the views and write any of the tree's buffers.
        let dispatch = |f: &mut Frame<'a>, p: &'a ComputePipeline, push: &Push, groups: Option<u32>| {
            let d = f
                .compute(p)
                .reads(views)
                .reads_all(made_from.iter().copied())
                .writes_all(tree.buffers())
                .push(push);
            match groups {
                Some(g) => {
                    let (x, y) = split(g);
                    d.dispatch(x, y, 1)
                }
                None => d.dispatch_indirect(&tree.args, 0),
            }
        };
        let view_groups = n.div_ceil(GROUP);
        dispatch(f, &self.keys, &base, Some(tree.npad / GROUP))?;
        let blocks = tree.npad / SORT_BLOCK;
        dispatch(f, &self.sort_local, &base, Some(blocks))?;
        let mut k = 2 * SORT_BLOCK;
        while k <= tree.npad {
            let mut j = k / 2;
            while j >= SORT_BLOCK {
                dispatch(
                    f,
                    &self.sort_global,
                    &Push { j, k, ..base },
                    Some(tree.npad / 2 / GROUP),
                )?;
                j /= 2;
            }
            dispatch(f, &self.sort_local, &Push { k, ..base }, Some(blocks))?;
            k *= 2;
        }
        dispatch(f, &self.gather, &base, Some(view_groups))?;
        for level in 0..=tree.levels {
            let push = Push {
                level,
                scan_cur: tree.scan[level as usize % 2].device_address()?,
                scan_prev: tree.scan[(level as usize + 1) % 2].device_address()?,
                ..base
            };
            dispatch(f, &self.scan_blocks, &push, Some(n.div_ceil(SCAN_BLOCK)))?;
            dispatch(f, &self.scan_sums, &push, Some(1))?;
            dispatch(f, &self.emit, &push, Some(view_groups))?;
        }
        let bound_groups = ((tree.levels + 1) * n.div_ceil(BOUNDS_CHUNK)).div_ceil(GROUP);
        for pass in 0..2 {
            dispatch(f, &self.bounds[pass], &base, Some(bound_groups))?;
            dispatch(f, &self.nodes[pass], &base, None)?;
        }
        Ok(())
    }

    /// Records the check of views the GPU made ([`ViewTree::check`] on the GPU, bit-identical)
    /// into `out` (`VwView[input.capacity]`, caller order: the build's input with
    /// [`ViewCount::Gpu`]`(input.count)`) and its report into `report`
    /// ([`CHECK_REPORT_BYTES`]; read it with [`check_report`] after the submission). The
    /// records and their count live in `made_from`.
    pub fn record_check<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (input, made_from): (&GpuMadeViews, &[&'a Buffer]),
        levels: u32,
        out: &'a Buffer,
        report: &'a Buffer,
    ) -> GpuResult<()> {
        check_made(input, levels)?;
        if out.size < input.capacity as u64 * 32 || report.size < CHECK_REPORT_BYTES {
            return Err(GpuError::Invalid(format!(
                "view check buffers `{}` ({} bytes) and `{}` ({} bytes) are too small for {} views",
                out.name(),
                out.size,
                report.name(),
                report.size,
                input.capacity
            )));
        }
        f.fill_bytes(report, 0, CHECK_REPORT_BYTES, u32::MAX);
        let push = CheckPush {
            records: input.records,
            count: input.count,
            out: out.device_address()?,
            errors: report.device_address()?,
            capacity: input.capacity,
            stride: input.stride,
            levels,
            phi: input.phi,
            cos_phi: View {
                pos: Vec3::ZERO,
                dir: Vec3::X,
                phi: input.phi,
            }
            .cos_phi(),
            pad: 0,
        };
        let (x, y) = split(input.capacity.div_ceil(GROUP));
        f.compute(&self.check)
            .reads_all(made_from.iter().copied())
            .writes(out)
            .writes(report)
            .push(&push)
            .dispatch(x, y, 1)
    }

    /// Records and submits the build of `views` (checked here) and waits: for tests and tools.
    /// Returns the uploaded views buffer.
    pub fn build(&self, ctx: &GpuContext, tree: &GpuViewTree, views: &[View]) -> Result<Buffer, ViewUploadError> {
        let buf = upload_views(ctx, views, tree.grid)?;
        let n = u32::try_from(views.len()).map_err(|_| GpuError::Invalid("too many views".into()))?;
        Frame::run(ctx, |f| self.record(f, tree, &buf, ViewCount::Host(n), &[]))?;
        Ok(buf)
    }
}

fn check_made(input: &GpuMadeViews, levels: u32) -> GpuResult<()> {
    if !(1..=MAX_GRID_LEVELS).contains(&levels) {
        return Err(GpuError::Invalid(MegaViewsError::BadViewLevels(levels).to_string()));
    }
    if !(input.phi > 0.0 && input.phi <= std::f32::consts::PI) {
        return Err(GpuError::Invalid(
            MegaViewsError::BadFov {
                index: 0,
                phi: input.phi,
            }
            .to_string(),
        ));
    }
    if input.stride < 7 || input.records == 0 || input.count == 0 || !(1..=MAX_CAPACITY).contains(&input.capacity) {
        return Err(GpuError::Invalid(format!(
            "GPU-made views need records of ≥ 7 words, a count address and a capacity in 1..={MAX_CAPACITY}: {input:?}"
        )));
    }
    Ok(())
}

/// The error [`ViewTree::check`] would give for the views that
/// [`GpuViewTreeBuilder::record_check`] checked, from its `report` (after the submission);
/// `records` is the buffer the records' address points into, at `records_offset` bytes, to
/// name the bad value.
pub fn check_report(
    ctx: &GpuContext,
    report: &mut Buffer,
    records: &mut Buffer,
    records_offset: u64,
    input: &GpuMadeViews,
    levels: u32,
) -> Result<(), ViewUploadError> {
    let r: Vec<u32> = ctx.readback(report, 0, 2)?;
    let (bad, outside) = (r[0], r[1]);
    let record = |ctx: &GpuContext, records: &mut Buffer, index: u32| -> Result<Vec<f32>, ViewUploadError> {
        let at = records_offset + index as u64 * input.stride as u64 * 4;
        Ok(ctx.readback::<f32>(records, at, 7)?)
    };
    if bad != u32::MAX {
        let index = bad >> 3;
        let i = index as usize;
        let v = record(ctx, records, index)?;
        return Err(match bad & 7 {
            1 => MegaViewsError::NonFinite {
                index: i,
                what: "position",
            },
            2 => MegaViewsError::NonFinite {
                index: i,
                what: "direction",
            },
            3 if !(v[3] > 0.0 && v[3] <= std::f32::consts::PI) => MegaViewsError::BadFov { index: i, phi: v[3] },
            3 => MegaViewsError::MixedFov {
                index: i,
                phi: v[3],
                expected: input.phi,
            },
            _ => MegaViewsError::ZeroDirection { index: i },
        }
        .into());
    }
    if outside != u32::MAX {
        let v = record(ctx, records, outside)?;
        return Err(MegaViewsError::ViewOutside {
            index: outside as usize,
            pos: [v[0], v[1], v[2]],
            levels,
        }
        .into());
    }
    Ok(())
}

/// `level_base` of a built tree: the first node of each level, then the node count.
pub fn read_level_base(ctx: &GpuContext, tree: &mut GpuViewTree) -> GpuResult<Vec<u32>> {
    let levels = tree.levels as usize;
    ctx.readback(&mut tree.level_base, 0, levels + 2)
}

/// Reads a tree built from `n` views back into the CPU form: nodes, sorted views, order,
/// rank, leaf_of (after all submitted work).
pub fn read_back(ctx: &GpuContext, tree: &mut GpuViewTree, n: u32) -> GpuResult<ViewTree> {
    if n == 0 || n > tree.capacity {
        return Err(GpuError::Invalid(format!(
            "{n} views for a view tree of capacity {}",
            tree.capacity
        )));
    }
    let base = read_level_base(ctx, tree)?;
    let count = *base.last().expect("levels + 2 entries");
    if count == 0 || count > tree.max_nodes {
        return Err(GpuError::Invalid(format!(
            "GPU view tree has {count} nodes (at most {})",
            tree.max_nodes
        )));
    }
    let nodes: Vec<GpuViewNode> = ctx.readback(&mut tree.nodes, 0, count as usize)?;
    let sorted: Vec<GpuView> = ctx.readback(&mut tree.sorted, 0, n as usize)?;
    let order: Vec<u32> = ctx.readback(&mut tree.order, 0, n as usize)?;
    let leaf_of: Vec<u32> = ctx.readback(&mut tree.leaf_of, 0, n as usize)?;
    let mut rank = vec![u32::MAX; n as usize];
    for (sorted_index, &caller) in order.iter().enumerate() {
        match rank.get_mut(caller as usize) {
            Some(r) if *r == u32::MAX => *r = sorted_index as u32,
            _ => {
                return Err(GpuError::Invalid(format!(
                    "GPU view order is not a permutation (caller index {caller} at {sorted_index})"
                )));
            }
        }
    }
    Ok(ViewTree {
        nodes: nodes.iter().map(ViewNode::from).collect(),
        views: sorted.iter().map(View::from).collect(),
        order,
        rank,
        leaf_of,
        depth: tree.levels,
    })
}
