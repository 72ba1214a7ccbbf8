//! Hole filling by 2D morphological closing of the shadow map (seed §5.4.1).
//!
//! On shadow-map depth (nearer the light = smaller = more occluder) the seed's dilation
//! is the minimum over the kernel (occluders grow, holes shrink) and its erosion the
//! maximum (occluders shrink back). "A closure operation … consisting of a dilation
//! followed by an erosion": closing = erosion(dilation(x)). Holes narrower than the kernel
//! disappear in the dilation and the erosion cannot reopen them (it only reaches depths
//! within r of a texel, all of which the dilation filled), while outer silhouettes come
//! back to their original place. The result is never farther than the input
//! (closing(x) ≤ x): texels outside the map are skipped, not padded.

use super::error::{ShaftsError, param};
use super::map::Map;

/// Integer offsets of the circular kernel of radius `r` texels (dx² + dy² ≤ r²).
pub fn disc(r: f32) -> Vec<(i64, i64)> {
    let n = r.floor() as i64;
    let mut out = Vec::new();
    for dy in -n..=n {
        for dx in -n..=n {
            if ((dx * dx + dy * dy) as f32) <= r * r {
                out.push((dx, dy));
            }
        }
    }
    out
}

pub(crate) fn check_radius(map: &Map, r: f32) -> Result<(), ShaftsError> {
    if !r.is_finite() || r < 0.0 {
        return param(format!("closing radius {r} must be finite and ≥ 0"));
    }
    if r > map.width.max(map.height) as f32 {
        return param(format!(
            "closing radius {r} is larger than the {}x{} shadow map",
            map.width, map.height
        ));
    }
    Ok(())
}

fn filter(map: &Map, r: f32, pick: fn(f32, f32) -> f32) -> Map {
    let k = disc(r);
    let mut out = map.clone();
    for j in 0..map.height {
        for i in 0..map.width {
            let v = k
                .iter()
                .filter_map(|&(dx, dy)| map.get_signed(i as i64 + dx, j as i64 + dy))
                .fold(map.get(i, j), pick);
            out.set(i, j, v);
        }
    }
    out
}

/// Dilation: minimum depth over the disc of radius `r`.
pub fn dilate(map: &Map, r: f32) -> Result<Map, ShaftsError> {
    check_radius(map, r)?;
    Ok(filter(map, r, f32::min))
}

/// Erosion: maximum depth over the disc of radius `r`.
pub fn erode(map: &Map, r: f32) -> Result<Map, ShaftsError> {
    check_radius(map, r)?;
    Ok(filter(map, r, f32::max))
}

/// Closing = erosion(dilation(x)): fills occluder holes of radius ≤ `r` texels.
pub fn closing(map: &Map, r: f32) -> Result<Map, ShaftsError> {
    erode(&dilate(map, r)?, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seed Fig. 5.3: a torus seen from the light, a ring of depth 0.5 with 6 ≤ ρ ≤ 10
    /// texels around texel (32, 32), over a far background (1.0).
    fn ring() -> Map {
        Map::from_fn(64, 64, |i, j| {
            let rho = ((i as f32 - 32.0).powi(2) + (j as f32 - 32.0).powi(2)).sqrt();
            if (6.0..=10.0).contains(&rho) { 0.5 } else { 1.0 }
        })
        .unwrap()
    }

    fn hole_texels(m: &Map) -> Vec<(u32, u32)> {
        (0..64u32)
            .flat_map(|j| (0..64u32).map(move |i| (i, j)))
            .filter(|&(i, j)| ((i as f32 - 32.0).powi(2) + (j as f32 - 32.0).powi(2)) < 36.0)
            .filter(|&(i, j)| m.get(i, j) == 1.0)
            .collect()
    }

    #[test]
    fn torus_hole_closes_at_its_radius_and_not_below() {
        let x = ring();
        assert_eq!(hole_texels(&x).len(), 109, "texels with ρ < 6");
        // Radius 6 reaches the ring (ρ = 6) from the center: the whole hole fills.
        let c = closing(&x, 6.0).unwrap();
        assert!(hole_texels(&c).is_empty());
        // Just below, the center is 6 away from every ring texel: it stays open.
        let c = closing(&x, 5.9).unwrap();
        assert_eq!(c.get(32, 32), 1.0);
        assert!(!hole_texels(&c).is_empty());
        for c in [closing(&x, 6.0).unwrap(), closing(&x, 3.0).unwrap()] {
            // The ring stays, the outside far from it is restored, nothing gets farther.
            for j in 0..64 {
                for i in 0..64 {
                    assert!(c.get(i, j) <= x.get(i, j));
                    if x.get(i, j) == 0.5 {
                        assert_eq!(c.get(i, j), 0.5);
                    }
                }
            }
            assert_eq!(c.get(0, 0), 1.0);
            assert_eq!(c.get(32, 50), 1.0);
        }
    }

    #[test]
    fn dilation_and_erosion_pick_min_and_max() {
        let mut x = Map::new(9, 9, 1.0).unwrap();
        x.set(4, 4, 0.2);
        let d = dilate(&x, 1.0).unwrap();
        // Radius 1: the 4-neighborhood (a plus), not the diagonals.
        assert_eq!(
            (d.get(4, 3), d.get(5, 4), d.get(5, 5), d.get(4, 6)),
            (0.2, 0.2, 1.0, 1.0)
        );
        assert_eq!(erode(&d, 1.0).unwrap(), x);
        assert_eq!(disc(1.5).len(), 9);
    }

    #[test]
    fn bad_radius_is_an_error() {
        let x = ring();
        assert!(closing(&x, 65.0).unwrap_err().to_string().contains("larger than"));
        assert!(closing(&x, f32::NAN).is_err() && closing(&x, -1.0).is_err());
        assert!(closing(&x, 64.0).is_ok());
    }
}
