//! The scene hierarchy on the GPU: its nodes (spheres, child masks) and leaf boxes as the
//! traversal reads them, packed from a [`SceneTree`].

use super::*;

/// A scene node as the shaders read it (`VwSceneNodes`).
pub fn pack_scene(tree: &SceneTree) -> Result<Vec<[u32; 4]>, GpuError> {
    if tree.levels > 11 {
        return Err(GpuError::Invalid(format!(
            "scene of {} levels: the GPU scene nodes hold cells of at most 11 levels",
            tree.levels
        )));
    }
    Ok(tree
        .nodes
        .iter()
        .map(|n| {
            let cell = n.cell();
            [
                cell[0] | cell[1] << 16,
                cell[2] | n.level << 16 | (n.child_mask as u32) << 24,
                n.first_child,
                crate::dag::attr::pack_color(n.color),
            ]
        })
        .collect())
}

/// Per scene node the box of its leaves (`VwSceneBoxes`, read by `vw_scene_box`): x packs
/// lo − cell low corner, y packs cell high corner − hi, 10 bits per axis (x | y << 10 |
/// z << 20). Both are below the cell side, so 10 bits hold them for cells of at most 1024;
/// larger cells have their cell as box ([`super::scene_tree::MAX_BOX_SIDE`]), offsets 0.
pub fn pack_boxes(tree: &SceneTree) -> Result<Vec<[u32; 2]>, GpuError> {
    tree.nodes
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let (cell_lo, cell_hi) = n.cell_bounds();
            let lo: [u32; 3] = std::array::from_fn(|k| n.lo[k].wrapping_sub(cell_lo[k]));
            let hi: [u32; 3] = std::array::from_fn(|k| cell_hi[k].wrapping_sub(n.hi[k]));
            if lo.iter().chain(&hi).any(|&o| o >= 1024) {
                return Err(GpuError::Invalid(format!(
                    "scene node {i}: leaf box {:?}..{:?} is not inside its cell by < 1024",
                    n.lo, n.hi
                )));
            }
            Ok([lo[0] | lo[1] << 10 | lo[2] << 20, hi[0] | hi[1] << 10 | hi[2] << 20])
        })
        .collect()
}

/// The scene hierarchy on the GPU.
pub struct GpuSceneTree {
    /// Texel views of `nodes` (RGBA32UI) and `boxes` (RG32UI) when they fit
    /// maxTexelBufferElements: the traversal then reads them as texels, which CPU devices
    /// fetch as vector gathers (they run buffer loads lane by lane). Declared first: views
    /// are destroyed before their buffers.
    pub texels: Option<(TexelView, TexelView)>,
    pub nodes: Buffer,
    /// Leaf boxes ([`pack_boxes`]), parallel to `nodes`.
    pub boxes: Buffer,
    pub node_count: u32,
    pub levels: u32,
    /// Leaves are the last nodes of the breadth-first array (all at level `levels`).
    pub first_leaf: u32,
    pub leaf_count: u32,
    pub bytes: u64,
}

impl GpuSceneTree {
    /// Whether the traversal reads the nodes and boxes through texel views.
    pub fn reads_texels(&self) -> bool {
        self.texels.is_some()
    }

    /// Drops the texel views: the traversal then reads by buffer address, as it does beyond
    /// maxTexelBufferElements (tests compare both paths).
    pub fn read_by_reference(&mut self) {
        self.texels = None;
    }

    pub fn upload(ctx: &GpuContext, tree: &SceneTree) -> GpuResult<Self> {
        let packed = pack_scene(tree)?;
        if packed.len() >= u32::MAX as usize {
            return Err(GpuError::Invalid(format!(
                "{} scene nodes exceed 32-bit indices",
                packed.len()
            )));
        }
        let first_leaf = tree.nodes.iter().position(|n| n.is_leaf()).unwrap_or(tree.nodes.len()) as u32;
        if tree.nodes[first_leaf as usize..].iter().any(|n| !n.is_leaf()) {
            return Err(GpuError::Invalid(
                "scene leaves are not the last nodes of the hierarchy".into(),
            ));
        }
        let boxes = pack_boxes(tree)?;
        let bytes = 24 * packed.len() as u64;
        let heap = ctx.info().device_local_bytes;
        if heap != 0 && bytes > heap {
            return Err(GpuError::Invalid(format!(
                "the scene hierarchy needs {bytes} bytes, the device has {heap}"
            )));
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        let nodes = ctx.buffer_from("megaviews scene nodes", usage, &packed)?;
        let boxes = ctx.buffer_from("megaviews scene boxes", usage, &boxes)?;
        // Nodes and boxes have one texel per node each: both views exist or neither.
        let texels = TexelView::if_fits(ctx, &nodes, vk::Format::R32G32B32A32_UINT, 16)?.zip(TexelView::if_fits(
            ctx,
            &boxes,
            vk::Format::R32G32_UINT,
            8,
        )?);
        Ok(Self {
            nodes,
            boxes,
            texels,
            node_count: packed.len() as u32,
            levels: tree.levels,
            first_leaf,
            leaf_count: packed.len() as u32 - first_leaf,
            bytes,
        })
    }
}
