//! Fusion of buildings whose footprints overlap: the canonical-view depth function orders
//! buildings by footprint, which only works when footprints are disjoint (seed §4.3.2).

use super::{Building, footprint};

/// Footprints overlapping by more than this (m²) fuse; touching ones do not.
pub const MIN_OVERLAP_AREA: f64 = 0.01;

/// What [`fuse`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FuseStats {
    /// Groups of two or more buildings that became one.
    pub groups: usize,
    /// Buildings removed by fusion (input count − output count).
    pub fusions: usize,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Fuses buildings with overlapping footprints (transitively). A fused building holds the
/// concatenated meshes, the merged bbox, the union footprint (at most `max_vertices`) and
/// the names joined with `+`; it takes the place of its first member.
pub fn fuse(buildings: Vec<Building>, max_vertices: usize) -> (Vec<Building>, FuseStats) {
    let n = buildings.len();
    let mut parent: Vec<usize> = (0..n).collect();
    // Sweep over x: only pairs whose (x, z) boxes overlap with positive extent are tested.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| buildings[a].bbox_min[0].total_cmp(&buildings[b].bbox_min[0]));
    for (k, &a) in order.iter().enumerate() {
        let ba = &buildings[a];
        for &b in &order[k + 1..] {
            let bb = &buildings[b];
            if bb.bbox_min[0] >= ba.bbox_max[0] {
                break;
            }
            if bb.bbox_min[2] >= ba.bbox_max[2] || ba.bbox_min[2] >= bb.bbox_max[2] {
                continue;
            }
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra == rb {
                continue;
            }
            if footprint::intersection_area(&ba.footprint, &bb.footprint) > MIN_OVERLAP_AREA {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        let r = find(&mut parent, i);
        groups[r].push(i);
    }
    let mut slots: Vec<Option<Building>> = buildings.into_iter().map(Some).collect();
    let mut out = Vec::new();
    let mut stats = FuseStats::default();
    for g in groups.into_iter().filter(|g| !g.is_empty()) {
        let mut members = g.into_iter().filter_map(|i| slots[i].take());
        let Some(mut first) = members.next() else { continue };
        let mut merged = 0;
        for b in members {
            merged += 1;
            let base = first.mesh.vertices.len() as u32;
            first.mesh.vertices.extend_from_slice(&b.mesh.vertices);
            first.mesh.indices.extend(b.mesh.indices.iter().map(|i| i + base));
            first.footprint = footprint::union(&first.footprint, &b.footprint, max_vertices);
            first.name.push('+');
            first.name.push_str(&b.name);
        }
        if merged > 0 {
            stats.groups += 1;
            stats.fusions += merged;
            first.update_bbox();
        }
        out.push(first);
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::city::flat::push_box;
    use crate::mesh::Mesh;

    pub(crate) fn box_building(name: &str, lo: [f32; 3], hi: [f32; 3]) -> Building {
        let mut mesh = Mesh::default();
        push_box(&mut mesh, lo, hi, [1.0; 3]);
        let mut b = Building {
            name: name.into(),
            footprint: footprint::footprint_of_mesh(&mesh, 64),
            mesh,
            ..Default::default()
        };
        b.update_bbox();
        b
    }

    #[test]
    fn overlapping_boxes_fuse_touching_ones_do_not() {
        let a = box_building("a", [0.0; 3], [4.0, 5.0, 4.0]);
        let b = box_building("b", [3.0, 0.0, 1.0], [7.0, 9.0, 3.0]);
        let c = box_building("c", [7.0, 0.0, 0.0], [9.0, 5.0, 4.0]); // touches b only
        let d = box_building("d", [20.0, 0.0, 0.0], [22.0, 5.0, 2.0]);
        let (out, stats) = fuse(vec![a, b, c, d], 64);
        assert_eq!(stats, FuseStats { groups: 1, fusions: 1 });
        assert_eq!(out.len(), 3);
        let ab = &out[0];
        assert_eq!(ab.name, "a+b");
        assert_eq!(ab.mesh.triangle_count(), 24);
        assert_eq!(ab.bbox_min, [0.0, 0.0, 0.0]);
        assert_eq!(ab.bbox_max, [7.0, 9.0, 4.0]);
        assert!((footprint::area(&ab.footprint) - (16.0 + 6.0)).abs() < 1e-4);
        assert_eq!(out[1].name, "c");
    }

    #[test]
    fn fusion_is_transitive() {
        let a = box_building("a", [0.0; 3], [2.0, 1.0, 2.0]);
        let b = box_building("b", [1.0, 0.0, 0.0], [3.0, 1.0, 2.0]);
        let c = box_building("c", [2.5, 0.0, 0.0], [4.0, 1.0, 2.0]);
        let (out, stats) = fuse(vec![c, a, b], 64);
        assert_eq!(out.len(), 1);
        assert_eq!(stats, FuseStats { groups: 1, fusions: 2 });
        assert_eq!(out[0].name.split('+').count(), 3);
    }
}
