//! The plain SVO as a GPU layout (the seed's uncompressed reference): every node stored,
//! children contiguous (breadth-first), attributes in the nodes.
//!
//! ```text
//! header[d]   word base of level d (d = 0..=L; level L holds the leaf voxels)
//! level d < L node (6 words): mask | first child word address in level d + 1 | color |
//!                             normal | pre-order index lo | hi
//! level L node (4 words):     color | normal | pre-order index lo | hi
//! child k of a node: first + rank(k) · (record size of level d + 1)
//! ```

use super::Dag;

pub const INNER_WORDS: u32 = 6;
pub const LEAF_WORDS: u32 = 4;

pub struct SvoLayout {
    pub header: Vec<u32>,
    pub words: Vec<u32>,
}

impl SvoLayout {
    pub fn size_bytes(&self) -> u64 {
        4 * (self.header.len() + self.words.len()) as u64
    }
}

/// Expands `dag` into its SVO, level by level; refuses beyond `max_svo_nodes` nodes.
pub fn build(dag: &Dag, max_svo_nodes: u64) -> Result<SvoLayout, String> {
    if dag.svo_node_count() > max_svo_nodes {
        return Err(format!(
            "the SVO layout stores all Λ = {} nodes; the limit is {max_svo_nodes}",
            dag.svo_node_count()
        ));
    }
    let l = dag.levels;
    // (DAG node id, pre-order index) of every SVO node of the current level, in BFS order.
    let mut level: Vec<(u32, u64)> = vec![(0, 0)];
    let mut levels_words: Vec<Vec<u32>> = Vec::with_capacity(l as usize + 1);
    for d in 0..=l {
        let mut words = Vec::with_capacity(level.len() * INNER_WORDS as usize);
        let mut next: Vec<(u32, u64)> = Vec::new();
        let child_words = if d + 1 == l { LEAF_WORDS } else { INNER_WORDS };
        for &(node, index) in &level {
            let (c, n) = dag.attributes_at(index).unwrap_or((0, 0));
            if d == l {
                words.extend_from_slice(&[c, n, index as u32, (index >> 32) as u32]);
                continue;
            }
            let mask = dag.nodes[d as usize].masks[node as usize];
            let first = next.len() as u64 * child_words as u64;
            if first > u32::MAX as u64 {
                return Err("the SVO layout exceeds 2^32 words per level".into());
            }
            words.extend_from_slice(&[mask as u32, first as u32, c, n, index as u32, (index >> 32) as u32]);
            for k in 0..8 {
                if let Some((child, off)) = dag.child(d, node, k) {
                    next.push((child, index + off));
                }
            }
        }
        levels_words.push(words);
        level = next;
    }
    let mut header = Vec::with_capacity(l as usize + 1);
    let mut words = Vec::new();
    for w in levels_words {
        header.push(u32::try_from(words.len()).map_err(|_| "the SVO layout exceeds 2^32 words".to_string())?);
        words.extend_from_slice(&w);
    }
    Ok(SvoLayout { header, words })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::VoxelScene;
    use crate::voxel::{GridTransform, VoxSource};

    #[test]
    fn every_svo_node_is_stored_with_its_index() {
        let voxels = (0..300u32)
            .map(|i| {
                (
                    [i * 7 % 15, i * 13 % 14, i * 3 % 15],
                    glam::Vec3::splat((i % 5) as f32 / 5.0),
                )
            })
            .collect::<std::collections::BTreeMap<_, _>>()
            .into_iter()
            .collect();
        let src = VoxSource::new(
            &VoxelScene {
                size: [15, 14, 15],
                voxels,
            },
            None,
        )
        .unwrap();
        let dag = crate::dag::build::build(&src, GridTransform::identity(4), &Default::default()).unwrap();
        let s = build(&dag, 1 << 20).unwrap();
        let inner: u64 = dag.svo_counts[..4].iter().sum();
        assert_eq!(s.words.len() as u64, inner * 6 + dag.voxel_count() * 4);
        // The leaves' indices are exactly the DAG's leaf indices.
        let leaf_base = s.header[4] as usize;
        let mut got: Vec<u64> = s.words[leaf_base..]
            .chunks_exact(4)
            .map(|w| w[2] as u64 | (w[3] as u64) << 32)
            .collect();
        got.sort_unstable();
        let mut want: Vec<u64> = dag.leaves().iter().map(|l| l.1).collect();
        want.sort_unstable();
        assert_eq!(got, want);
        assert!(build(&dag, 10).is_err());
    }
}
