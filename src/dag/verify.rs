//! Checks a DAG against a leaf source: every voxel present, no extra voxel, and every
//! leaf attribute equal to the source's (after encoding).

use super::Dag;
use super::attr::{pack_color, pack_normal};
use crate::voxel::{LeafSource, morton};

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct VerifyReport {
    pub source_voxels: u64,
    pub dag_voxels: u64,
    /// Source voxels the DAG lacks.
    pub missing: u64,
    /// Present voxels whose color or normal differs.
    pub attribute_mismatches: u64,
}

impl VerifyReport {
    pub fn ok(&self) -> bool {
        self.missing == 0 && self.attribute_mismatches == 0 && self.source_voxels == self.dag_voxels
    }
}

/// Re-generates every sub-cube of `source` and looks each voxel up in `dag`.
pub fn verify(dag: &Dag, source: &dyn LeafSource, sub_levels: u32) -> VerifyReport {
    verify_mapped(dag, source, sub_levels, &|c| c, &|n| n)
}

/// [`verify`] for a quantized build: the expected attributes pass through the maps.
pub fn verify_mapped(
    dag: &Dag,
    source: &dyn LeafSource,
    sub_levels: u32,
    color: &(dyn Fn(u32) -> u32 + Sync),
    normal: &(dyn Fn(u32) -> u32 + Sync),
) -> VerifyReport {
    use rayon::prelude::*;
    let s = sub_levels.clamp(1, dag.levels);
    let cubes = source.cubes(s);
    let parts: Vec<VerifyReport> = cubes
        .par_iter()
        .map(|(cube, items)| {
            let leaves = source.leaves(*cube, s, items);
            let base = cube << (3 * s);
            let mut r = VerifyReport {
                source_voxels: leaves.codes.len() as u64,
                ..Default::default()
            };
            // Colors repeat: map each distinct one once per sub-cube.
            let mut memo: rustc_hash::FxHashMap<u32, u32> = Default::default();
            for (code, a) in leaves.codes.iter().zip(&leaves.attrs) {
                let [x, y, z] = morton::decode(base + code);
                match dag.query(x, y, z, dag.levels).and_then(|h| dag.attributes_at(h.index)) {
                    None => r.missing += 1,
                    Some((c, n)) => {
                        let want = *memo.entry(pack_color(a.color)).or_insert_with_key(|&k| color(k));
                        if c != want || n != normal(pack_normal(a.normal)) {
                            r.attribute_mismatches += 1;
                        }
                    }
                }
            }
            r
        })
        .collect();
    let mut total = VerifyReport {
        dag_voxels: dag.voxel_count(),
        ..Default::default()
    };
    for p in parts {
        total.source_voxels += p.source_voxels;
        total.missing += p.missing;
        total.attribute_mismatches += p.attribute_mismatches;
    }
    total
}
