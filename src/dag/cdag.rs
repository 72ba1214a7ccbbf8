//! The naive colored DAG (CDAG) as a GPU layout: subtrees merged only when geometry *and*
//! attributes are identical, attributes stored in the nodes — the baseline the seed
//! compares its decoupled DAG against (Fig. 2.7).
//!
//! ```text
//! header[d]   word base of level d (d = 0..=L; level L holds the leaf voxels)
//! level d < L node: mask | color | normal | child word addresses within level d + 1 (popcount)
//! level L node:     color | normal
//! ```

use rustc_hash::FxHashMap;

use super::Dag;

pub struct CdagLayout {
    pub header: Vec<u32>,
    pub words: Vec<u32>,
    /// Nodes per level 0..=L.
    pub nodes: Vec<u64>,
}

impl CdagLayout {
    pub fn size_bytes(&self) -> u64 {
        4 * (self.header.len() + self.words.len()) as u64
    }
}

struct Builder<'a> {
    dag: &'a Dag,
    levels: Vec<Vec<u32>>,
    maps: Vec<FxHashMap<Vec<u32>, u32>>,
}

impl Builder<'_> {
    /// Interns a node record at level `d`; returns its word address.
    fn intern(&mut self, d: usize, record: Vec<u32>) -> u32 {
        if let Some(&a) = self.maps[d].get(&record) {
            return a;
        }
        let a = self.levels[d].len() as u32;
        self.levels[d].extend_from_slice(&record);
        self.maps[d].insert(record, a);
        a
    }

    fn node(&mut self, d: u32, node: u32, index: u64) -> u32 {
        let (c, n) = self.dag.attributes_at(index).unwrap_or((0, 0));
        if d == self.dag.levels {
            return self.intern(d as usize, vec![c, n]);
        }
        let mask = self.dag.nodes[d as usize].masks[node as usize];
        let mut record = vec![mask as u32, c, n];
        for k in 0..8 {
            if let Some((child, off)) = self.dag.child(d, node, k) {
                record.push(self.node(d + 1, child, index + off));
            }
        }
        self.intern(d as usize, record)
    }
}

/// Builds the CDAG of `dag`, walking its full SVO (Λ steps); refuses beyond `max_svo_nodes`.
pub fn build(dag: &Dag, max_svo_nodes: u64) -> Result<CdagLayout, String> {
    if dag.svo_node_count() > max_svo_nodes {
        return Err(format!(
            "the CDAG walks all Λ = {} SVO nodes; the limit is {max_svo_nodes}",
            dag.svo_node_count()
        ));
    }
    let l = dag.levels as usize;
    let mut b = Builder {
        dag,
        levels: vec![Vec::new(); l + 1],
        maps: vec![FxHashMap::default(); l + 1],
    };
    b.node(0, 0, 0);
    let mut header = Vec::with_capacity(l + 1);
    let mut words = Vec::new();
    let mut nodes = Vec::with_capacity(l + 1);
    for lv in &b.levels {
        header.push(words.len() as u32);
        words.extend_from_slice(lv);
    }
    for m in &b.maps {
        nodes.push(m.len() as u64);
    }
    if words.len() >= u32::MAX as usize {
        return Err("the CDAG exceeds 2^32 words".into());
    }
    Ok(CdagLayout { header, words, nodes })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::VoxelScene;
    use crate::voxel::{GridTransform, VoxSource};

    #[test]
    fn cdag_node_counts_match_the_size_report() {
        let voxels = (0..800u32)
            .map(|i| {
                (
                    [i * 7 % 31, i * 13 % 29, i * 3 % 30],
                    glam::Vec3::splat((i % 3) as f32 / 3.0),
                )
            })
            .collect::<std::collections::BTreeMap<_, _>>()
            .into_iter()
            .collect();
        let scene = VoxelScene {
            size: [31, 29, 30],
            voxels,
        };
        let src = VoxSource::new(&scene, None).unwrap();
        let dag = crate::dag::build::build(&src, GridTransform::identity(5), &Default::default()).unwrap();
        let c = build(&dag, 1 << 20).unwrap();
        assert_eq!(c.nodes.len(), 6);
        assert_eq!(c.nodes[0], 1);
        // Colors and normals split nodes the geometry-only DAG merges.
        assert!(c.nodes.iter().sum::<u64>() >= dag.dag_node_count());
        assert!(build(&dag, 10).is_err());
    }
}
