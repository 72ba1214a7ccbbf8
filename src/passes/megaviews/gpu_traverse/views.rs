//! The view hierarchy on the GPU: built there every frame (from uploaded views or views the
//! GPU made), uploaded from the CPU's, or flat (ManyLoDs).

use super::*;

/// The view hierarchy on the GPU, as the traversal and the fusion read it (addresses of
/// buffers it owns).
pub struct GpuViews {
    pub nodes: u64,
    /// Views in tree order.
    pub sorted: u64,
    /// Caller index of each sorted view.
    pub order: u64,
    /// Leaf node of each sorted view.
    pub leaf_of: u64,
    /// Node slots (the map index table's length; an upper bound for a GPU-built tree).
    pub node_capacity: u32,
    /// The view count, or its upper bound when `count` is set.
    pub views: u32,
    /// Device address of a u32 the GPU writes with the view count during the frame (0: the
    /// count is `views`); the fused maps have room for `views`.
    pub count: u64,
    pub depth: u32,
    pub bytes: u64,
    /// An RGBA32UI view of the nodes (4 texels each) when they fit maxTexelBufferElements:
    /// the traversal then reads them as texels. Declared before `owned`, which holds the
    /// buffer, so it is destroyed first.
    pub(super) node_texels: Option<TexelView>,
    owned: Owned,
}

enum Owned {
    Buffers(#[allow(dead_code)] Vec<Buffer>),
    Tree(#[allow(dead_code)] Box<GpuViewTree>, #[allow(dead_code)] Buffer),
    Made(Box<MadeViews>),
}

/// The buffers of a hierarchy over views the GPU makes.
struct MadeViews {
    tree: GpuViewTree,
    /// The checked views (the build's input).
    checked: Buffer,
    report: Buffer,
    input: GpuMadeViews,
}

/// The texel view of a view-node buffer ([`GpuViews::node_texels`]), None beyond the limit.
fn node_texels(ctx: &GpuContext, nodes: &Buffer) -> GpuResult<Option<TexelView>> {
    TexelView::if_fits(ctx, nodes, vk::Format::R32G32B32A32_UINT, 16)
}

impl GpuViews {
    /// Whether the traversal reads the nodes through a texel view.
    pub fn reads_texels(&self) -> bool {
        self.node_texels.is_some()
    }

    /// Drops the texel view: the traversal then reads the nodes by buffer address, as it
    /// does beyond maxTexelBufferElements (tests compare both paths).
    pub fn read_by_reference(&mut self) {
        self.node_texels = None;
    }

    /// Builds the hierarchy on the GPU (seed §3.3.1, every frame): the views are checked and
    /// uploaded, then sorted and grouped into the octree by [`GpuViewTreeBuilder`].
    pub fn build(
        ctx: &GpuContext,
        builder: &GpuViewTreeBuilder,
        views: &[View],
        levels: u32,
    ) -> Result<Self, ViewUploadError> {
        let tree = builder.alloc(ctx, views.len() as u32, levels)?;
        let input = builder.build(ctx, &tree, views)?;
        Ok(Self::on_tree(ctx, tree, views.len() as u32, 0, |tree| {
            Owned::Tree(Box::new(tree), input)
        })?)
    }

    /// The hierarchy a GPU-built `tree` holds, for `views` views (or their bound, with the
    /// GPU's `count`); `owned` keeps the tree and its inputs.
    fn on_tree(
        ctx: &GpuContext,
        tree: GpuViewTree,
        views: u32,
        count: u64,
        owned: impl FnOnce(GpuViewTree) -> Owned,
    ) -> GpuResult<Self> {
        Ok(Self {
            node_texels: node_texels(ctx, &tree.nodes)?,
            nodes: addr(&tree.nodes),
            sorted: addr(&tree.sorted),
            order: addr(&tree.order),
            leaf_of: addr(&tree.leaf_of),
            node_capacity: tree.max_nodes,
            views,
            count,
            depth: tree.levels,
            bytes: tree.nodes.size + tree.sorted.size + tree.order.size + tree.leaf_of.size,
            owned: owned(tree),
        })
    }

    /// The hierarchy of views the GPU makes in the same submission (VPLs), for up to
    /// `input.capacity` of them: buffers only. [`Self::record_build`] records the check and
    /// the build after the work that writes the views; the frame's passes read the GPU's
    /// count (`count`); [`Self::check_report`] gives any bad view's error afterwards.
    pub fn for_gpu_made(
        ctx: &GpuContext,
        builder: &GpuViewTreeBuilder,
        input: GpuMadeViews,
        levels: u32,
    ) -> GpuResult<Self> {
        let tree = builder.alloc(ctx, input.capacity, levels)?;
        let checked = storage(ctx, "megaviews checked views", input.capacity as u64 * 32)?;
        let report = Buffer::new(
            ctx,
            "megaviews view check report",
            CHECK_REPORT_BYTES,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuToCpu,
        )?;
        Self::on_tree(ctx, tree, input.capacity, input.count, |tree| {
            Owned::Made(Box::new(MadeViews {
                tree,
                checked,
                report,
                input,
            }))
        })
    }

    /// The buffers the hierarchy's addresses point into (nodes, sorted views, order,
    /// leaf of view, and what they were built from).
    pub fn buffers(&self) -> Vec<&Buffer> {
        fn tree(t: &GpuViewTree) -> [&Buffer; 4] {
            [&t.nodes, &t.sorted, &t.order, &t.leaf_of]
        }
        match &self.owned {
            Owned::Buffers(b) => b.iter().collect(),
            Owned::Tree(t, input) => tree(t).into_iter().chain([input]).collect(),
            Owned::Made(m) => tree(&m.tree).into_iter().chain([&m.checked, &m.report]).collect(),
        }
    }

    /// Records the check and the build of the GPU-made views ([`Self::for_gpu_made`]), which
    /// (and whose count) live in `made_from`.
    pub fn record_build<'a>(
        &'a self,
        f: &mut Frame<'a>,
        builder: &'a GpuViewTreeBuilder,
        made_from: &[&'a Buffer],
    ) -> GpuResult<()> {
        let Owned::Made(m) = &self.owned else {
            return Err(GpuError::Invalid(
                "only a hierarchy of GPU-made views is built in a frame".into(),
            ));
        };
        builder.record_check(f, (&m.input, made_from), m.tree.grid, &m.checked, &m.report)?;
        builder.record(f, &m.tree, &m.checked, ViewCount::Gpu(m.input.count), made_from)
    }

    /// After the submission: the error [`ViewTree::check`] gives for the GPU-made views, if
    /// any (`records` holds them at `records_offset`); Ok for other hierarchies.
    pub fn check_report(
        &mut self,
        ctx: &GpuContext,
        records: &mut Buffer,
        records_offset: u64,
    ) -> Result<(), ViewUploadError> {
        match &mut self.owned {
            Owned::Made(m) => check_report(ctx, &mut m.report, records, records_offset, &m.input, m.tree.grid),
            _ => Ok(()),
        }
    }

    /// Uploads a hierarchy built on the CPU.
    pub fn upload(ctx: &GpuContext, tree: &ViewTree) -> GpuResult<Self> {
        let nodes: Vec<GpuViewNode> = tree.nodes.iter().map(GpuViewNode::from).collect();
        let sorted: Vec<GpuView> = tree.views.iter().map(GpuView::from).collect();
        Self::from_parts(ctx, &nodes, &sorted, &tree.order, &tree.leaf_of, tree.depth)
    }

    fn from_parts(
        ctx: &GpuContext,
        nodes: &[GpuViewNode],
        sorted: &[GpuView],
        order: &[u32],
        leaf_of: &[u32],
        depth: u32,
    ) -> GpuResult<Self> {
        let s = vk::BufferUsageFlags::STORAGE_BUFFER;
        let b = [
            ctx.buffer_from(
                "megaviews view nodes",
                s | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
                nodes,
            )?,
            ctx.buffer_from("megaviews sorted views", s, sorted)?,
            ctx.buffer_from("megaviews view order", s, order)?,
            ctx.buffer_from("megaviews leaf of view", s, leaf_of)?,
        ];
        Ok(Self {
            nodes: addr(&b[0]),
            sorted: addr(&b[1]),
            order: addr(&b[2]),
            leaf_of: addr(&b[3]),
            node_capacity: nodes.len() as u32,
            views: sorted.len() as u32,
            count: 0,
            depth,
            bytes: b.iter().map(|b| b.size).sum(),
            node_texels: node_texels(ctx, &b[0])?,
            owned: Owned::Buffers(b.into()),
        })
    }

    /// The flat "hierarchy" of ManyLoDs: one leaf node per view, at the view (no sharing).
    pub fn flat(ctx: &GpuContext, views: &[View]) -> GpuResult<Self> {
        let trees: Vec<ViewTree> = views
            .iter()
            .map(ViewTree::single)
            .collect::<Result<_, _>>()
            .map_err(|e| GpuError::Invalid(e.to_string()))?;
        let nodes: Vec<GpuViewNode> = trees.iter().map(|t| GpuViewNode::from(&t.nodes[0])).collect();
        let sorted: Vec<GpuView> = trees.iter().map(|t| GpuView::from(&t.views[0])).collect();
        let order: Vec<u32> = (0..views.len() as u32).collect();
        Self::from_parts(ctx, &nodes, &sorted, &order, &order, 0)
    }
}
