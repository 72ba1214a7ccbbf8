//! `views --views-out FILE` and `--views-in FILE`: the views of a run, so that an outside
//! tool can check the maps or reuse the views. JSON or CSV by the file's extension.
//! (grid = (world − origin) × scale.)
//!
//! Per view: its position in grid units (voxel (x, y, z) covers [x, x+1]×[y, y+1]×[z, z+1]) and
//! in the scene's world units, its unit direction (the same in both: the grid transform is a
//! uniform scale and a translation) and φ, the half angle of its frustum in radians (π: an
//! omnidirectional view; VPLs have π/2).
//!
//! CSV: a header line `index,grid_x,grid_y,grid_z,world_x,world_y,world_z,dir_x,dir_y,dir_z,phi`,
//! then a line per view. JSON: `{"levels", "res", "world_to_grid": {"origin", "scale"},
//! "views": [{"grid": [x, y, z], "world": [x, y, z], "dir": [x, y, z], "phi"}], "atlas"}`,
//! where "atlas" describes the EXR the same run writes ([`ATLAS_LAYOUT`]).
//!
//! On input either position may be given (CSV: the grid_* or the world_* columns; JSON:
//! "grid" or "world" per view); grid wins when both are. The views are checked as every
//! view is (finite, inside the grid, a direction, 0 < φ ≤ π) before any GPU work.

use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::{DVec3, Vec3};
use vastworld::passes::megaviews::View;
use vastworld::voxel::GridTransform;

/// How `views -o MAPS.exr` lays the maps out (also in the JSON this module writes).
pub const ATLAS_LAYOUT: &str = "one float channel Z, depth in grid units from the view's position, +inf where empty \
     (also outside the view's frustum); view k of the file (k < --atlas-views) is the tile at column k mod 32, \
     row k div 32, each tile 2R wide and R high: the front hemisphere (directions with x >= 0) left, the back \
     (x < 0) right; texel (i, j) of a hemisphere holds the direction d with (d.y, d.z) / (1 + |d.x|) in \
     [(2i/R - 1), (2(i+1)/R - 1)) x [(2j/R - 1), (2(j+1)/R - 1)), j the row from the top";

const CSV_HEADER: &str = "index,grid_x,grid_y,grid_z,world_x,world_y,world_z,dir_x,dir_y,dir_z,phi";

fn is_csv(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

/// The views file for `views` (grid units; the world positions come from `grid`), as an
/// output of [`super::write_together`].
pub fn views_output(path: &Path, views: &[View], grid: &GridTransform, res: u32) -> Result<super::Output<'static>> {
    let world = |v: &View| grid.to_world(v.pos.as_dvec3()).as_vec3();
    let text = if is_csv(path) {
        let mut s = String::from(CSV_HEADER);
        s.push('\n');
        for (i, v) in views.iter().enumerate() {
            let w = world(v);
            s.push_str(&format!(
                "{i},{},{},{},{},{},{},{},{},{},{}\n",
                v.pos.x, v.pos.y, v.pos.z, w.x, w.y, w.z, v.dir.x, v.dir.y, v.dir.z, v.phi
            ));
        }
        s
    } else {
        let list: Vec<serde_json::Value> = views
            .iter()
            .map(|v| {
                serde_json::json!({
                    "grid": v.pos.to_array(), "world": world(v).to_array(),
                    "dir": v.dir.to_array(), "phi": v.phi,
                })
            })
            .collect();
        let j = serde_json::json!({
            "levels": grid.levels,
            "res": res,
            "world_to_grid": {"origin": grid.origin.to_array(), "scale": grid.scale},
            "atlas": ATLAS_LAYOUT,
            "views": list,
        });
        serde_json::to_string_pretty(&j)? + "\n"
    };
    Ok((
        path.to_path_buf(),
        Box::new(move |p: &Path| Ok(std::fs::write(p, &text)?)),
    ))
}

/// Reads views written by [`views_output`] (or by hand in the same form), in grid units.
pub fn read_views(path: &Path, grid: &GridTransform) -> Result<Vec<View>> {
    let meta = std::fs::metadata(path).with_context(|| format!("--views-in {}", path.display()))?;
    if meta.len() > 1 << 30 {
        bail!(
            "--views-in {}: {} bytes, over the 1 GiB a views file may have",
            path.display(),
            meta.len()
        );
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("--views-in {}", path.display()))?;
    let to_grid = |w: [f64; 3]| grid.to_grid(DVec3::from_array(w)).as_vec3();
    let views = if is_csv(path) {
        read_csv(&text, to_grid).map_err(|e| anyhow::anyhow!("--views-in {}: {e}", path.display()))?
    } else {
        read_json(&text, to_grid).map_err(|e| anyhow::anyhow!("--views-in {}: {e}", path.display()))?
    };
    if views.is_empty() {
        bail!("--views-in {}: no views", path.display());
    }
    Ok(views)
}

fn read_csv(text: &str, to_grid: impl Fn([f64; 3]) -> Vec3) -> Result<Vec<View>, String> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or("empty file")?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let has = |names: [&str; 3]| names.iter().map(|n| col(n)).collect::<Option<Vec<usize>>>();
    let grid_cols = has(["grid_x", "grid_y", "grid_z"]);
    let world_cols = has(["world_x", "world_y", "world_z"]);
    let dir_cols = has(["dir_x", "dir_y", "dir_z"]).ok_or("the header has no dir_x,dir_y,dir_z columns")?;
    let phi_col = col("phi").ok_or("the header has no phi column")?;
    if grid_cols.is_none() && world_cols.is_none() {
        return Err("the header has neither grid_x,grid_y,grid_z nor world_x,world_y,world_z columns".into());
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |i: usize| -> Result<f64, String> {
            let s = f.get(i).ok_or(format!(
                "line {}: {} fields, the header has {}",
                n + 1,
                f.len(),
                cols.len()
            ))?;
            s.parse::<f64>()
                .map_err(|_| format!("line {}: `{s}` ({}) is not a number", n + 1, cols[i]))
        };
        let three = |c: &[usize]| -> Result<[f64; 3], String> { Ok([num(c[0])?, num(c[1])?, num(c[2])?]) };
        let pos = match (&grid_cols, &world_cols) {
            (Some(g), _) => three(g)?.map(|x| x as f32).into(),
            (None, Some(w)) => to_grid(three(w)?),
            _ => unreachable!("checked above"),
        };
        let d = three(&dir_cols)?;
        out.push(View {
            pos,
            dir: Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32),
            phi: num(phi_col)? as f32,
        });
    }
    Ok(out)
}

fn read_json(text: &str, to_grid: impl Fn([f64; 3]) -> Vec3) -> Result<Vec<View>, String> {
    #[derive(serde::Deserialize)]
    struct Entry {
        grid: Option<[f64; 3]>,
        world: Option<[f64; 3]>,
        dir: [f64; 3],
        phi: f64,
    }
    #[derive(serde::Deserialize)]
    struct File {
        views: Vec<Entry>,
    }
    let f: File = serde_json::from_str(text).map_err(|e| format!("invalid views JSON: {e}"))?;
    f.views
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let pos = match (e.grid, e.world) {
                (Some(g), _) => Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32),
                (None, Some(w)) => to_grid(w),
                (None, None) => return Err(format!("view {i} has neither \"grid\" nor \"world\"")),
            };
            Ok(View {
                pos,
                dir: Vec3::new(e.dir[0] as f32, e.dir[1] as f32, e.dir[2] as f32),
                phi: e.phi as f32,
            })
        })
        .collect()
}
