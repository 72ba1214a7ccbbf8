//! Shared octree construction for both hierarchies: given items sorted by the Morton code of
//! their leaf cell at depth `depth`, group them level by level into a breadth-first node array
//! (children of a node are contiguous: `first_child + rank` in the child mask, child index
//! bit 0 = x, 1 = y, 2 = z as in DESIGN §2).

/// One node of the grouping: its level (0 = root), its cell, the items under it and children.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Group {
    pub level: u32,
    /// Integer cell coordinates at `level` (each < 2^level).
    pub cell: [u32; 3],
    /// Range into the sorted item array.
    pub begin: u32,
    pub end: u32,
    /// Index of the first child in the node array (0 when a leaf).
    pub first_child: u32,
    pub child_mask: u8,
    /// Index of the parent (`u32::MAX` for the root).
    pub parent: u32,
}

/// Groups sorted Morton codes (cells at `depth`, each code < 8^depth) into a breadth-first
/// octree with its leaves at `depth`. `codes` must be non-empty and sorted.
pub fn group_sorted(codes: &[u64], depth: u32) -> Vec<Group> {
    debug_assert!(codes.windows(2).all(|w| w[0] <= w[1]));
    let mut nodes = vec![Group {
        level: 0,
        cell: [0; 3],
        begin: 0,
        end: codes.len() as u32,
        first_child: 0,
        child_mask: 0,
        parent: u32::MAX,
    }];
    let mut level_start = 0;
    for level in 0..depth {
        let level_end = nodes.len();
        let shift = 3 * (depth - 1 - level);
        for n in level_start..level_end {
            let (begin, end, cell) = (nodes[n].begin, nodes[n].end, nodes[n].cell);
            nodes[n].first_child = nodes.len() as u32;
            let mut i = begin;
            while i < end {
                let k = (codes[i as usize] >> shift & 7) as u32;
                // Items of one child are a contiguous run because the codes are sorted.
                let mut j = i + 1;
                while j < end && (codes[j as usize] >> shift & 7) as u32 == k {
                    j += 1;
                }
                nodes[n].child_mask |= 1 << k;
                nodes.push(Group {
                    level: level + 1,
                    cell: [
                        cell[0] * 2 + (k & 1),
                        cell[1] * 2 + (k >> 1 & 1),
                        cell[2] * 2 + (k >> 2 & 1),
                    ],
                    begin: i,
                    end: j,
                    first_child: 0,
                    child_mask: 0,
                    parent: n as u32,
                });
                i = j;
            }
        }
        level_start = level_end;
    }
    nodes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::voxel::morton;

    #[test]
    fn groups_cover_items_and_children_are_contiguous() {
        let mut codes: Vec<u64> = [[0, 0, 0], [3, 1, 2], [3, 1, 3], [1, 0, 0], [2, 3, 3]]
            .iter()
            .map(|p| morton::encode(p[0], p[1], p[2]))
            .collect();
        codes.sort_unstable();
        let g = group_sorted(&codes, 2);
        assert_eq!(g[0].end, 5);
        let leaves: Vec<_> = g.iter().filter(|n| n.level == 2).collect();
        assert_eq!(leaves.len(), 5);
        for (i, n) in g.iter().enumerate() {
            let mut c = n.first_child;
            for k in 0..8 {
                if n.child_mask >> k & 1 == 1 {
                    let ch = &g[c as usize];
                    assert_eq!(ch.parent as usize, i);
                    assert_eq!(ch.cell[0] & 1 | (ch.cell[1] & 1) << 1 | (ch.cell[2] & 1) << 2, k);
                    c += 1;
                }
            }
        }
    }
}
