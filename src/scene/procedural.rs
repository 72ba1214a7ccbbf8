//! The embedded default scene, written in code (no data files): a courtyard enclosed by
//! arcaded walls, with columns, trees, a reflective pool and procedural textures
//! (cobblestones, brick). `vastworld build @courtyard` and `make demo` use it.

use glam::{Mat3, Vec2, Vec3, Vec4};

use super::{AlphaMode, Material, Scene, SceneData, Texture, TriangleScene, Wrap};
use crate::hash::hash32;

/// Scenes that can be named as `@name` inputs.
pub const NAMES: &[&str] = &["courtyard"];

pub fn load(name: &str) -> Option<Scene> {
    match name {
        "courtyard" => Some(Scene {
            data: SceneData::Triangles(courtyard()),
            warnings: vec![],
        }),
        _ => None,
    }
}

struct Builder {
    s: TriangleScene,
}

/// An arcaded wall (before its rotation about Y).
#[derive(Clone, Copy)]
struct Arcade {
    x0: f32,
    x1: f32,
    z: f32,
    depth: f32,
    height: f32,
    bays: u32,
}

impl Builder {
    fn material(&mut self, m: Material) -> u32 {
        self.s.materials.push(m);
        (self.s.materials.len() - 1) as u32
    }

    fn texture(&mut self, t: Texture) -> usize {
        self.s.textures.push(t);
        self.s.textures.len() - 1
    }

    /// A quad a, b, c, d (counter-clockwise seen from the front) with UVs scaled by `uv`.
    fn quad(&mut self, p: [Vec3; 4], uv: Vec2, color: Vec4, m: u32) {
        let n = (p[1] - p[0]).cross(p[3] - p[0]).normalize_or(Vec3::Y);
        let base = self.s.positions.len() as u32;
        let uvs = [Vec2::ZERO, Vec2::new(uv.x, 0.0), uv, Vec2::new(0.0, uv.y)];
        for k in 0..4 {
            self.s.positions.push(p[k]);
            self.s.normals.push(n);
            self.s.uvs.push(uvs[k]);
            self.s.colors.push(color);
        }
        self.s.triangles.push([base, base + 1, base + 2]);
        self.s.triangles.push([base, base + 2, base + 3]);
        self.s.triangle_material.extend([m, m]);
    }

    /// An axis-aligned box [lo, hi], UVs in meters / `tile`.
    fn cuboid(&mut self, lo: Vec3, hi: Vec3, tile: f32, color: Vec4, m: u32) {
        let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let (a, b) = (lo, hi);
        let d = (b - a) / tile;
        // +x, −x, +y, −y, +z, −z faces.
        self.quad(
            [c(b.x, a.y, b.z), c(b.x, a.y, a.z), c(b.x, b.y, a.z), c(b.x, b.y, b.z)],
            Vec2::new(d.z, d.y),
            color,
            m,
        );
        self.quad(
            [c(a.x, a.y, a.z), c(a.x, a.y, b.z), c(a.x, b.y, b.z), c(a.x, b.y, a.z)],
            Vec2::new(d.z, d.y),
            color,
            m,
        );
        self.quad(
            [c(a.x, b.y, b.z), c(b.x, b.y, b.z), c(b.x, b.y, a.z), c(a.x, b.y, a.z)],
            Vec2::new(d.x, d.z),
            color,
            m,
        );
        self.quad(
            [c(a.x, a.y, a.z), c(b.x, a.y, a.z), c(b.x, a.y, b.z), c(a.x, a.y, b.z)],
            Vec2::new(d.x, d.z),
            color,
            m,
        );
        self.quad(
            [c(a.x, a.y, b.z), c(b.x, a.y, b.z), c(b.x, b.y, b.z), c(a.x, b.y, b.z)],
            Vec2::new(d.x, d.y),
            color,
            m,
        );
        self.quad(
            [c(b.x, a.y, a.z), c(a.x, a.y, a.z), c(a.x, b.y, a.z), c(b.x, b.y, a.z)],
            Vec2::new(d.x, d.y),
            color,
            m,
        );
    }

    /// A vertical cylinder (column or trunk) of `segments` sides.
    fn cylinder(&mut self, base: Vec3, radius: f32, height: f32, segments: u32, color: Vec4, m: u32) {
        for i in 0..segments {
            let a0 = i as f32 / segments as f32 * std::f32::consts::TAU;
            let a1 = (i + 1) as f32 / segments as f32 * std::f32::consts::TAU;
            let p = |a: f32, y: f32| base + Vec3::new(a.cos() * radius, y, a.sin() * radius);
            self.quad(
                [p(a1, 0.0), p(a0, 0.0), p(a0, height), p(a1, height)],
                Vec2::new(1.0, height),
                color,
                m,
            );
        }
    }

    /// A UV sphere (tree crown).
    fn sphere(&mut self, c: Vec3, r: f32, color: Vec4, m: u32) {
        let (nu, nv) = (14u32, 8u32);
        for j in 0..nv {
            for i in 0..nu {
                let p = |i: u32, j: u32| {
                    let (phi, th) = (
                        i as f32 / nu as f32 * std::f32::consts::TAU,
                        j as f32 / nv as f32 * std::f32::consts::PI,
                    );
                    c + r * Vec3::new(th.sin() * phi.cos(), th.cos(), th.sin() * phi.sin())
                };
                // Slight per-facet color jitter, deterministic.
                let h = hash32(i * 131 + j * 7919) as f32 / u32::MAX as f32;
                let col = color * (0.85 + 0.3 * h);
                self.quad(
                    [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)],
                    Vec2::ONE,
                    col.with_w(1.0),
                    m,
                );
            }
        }
    }

    /// A wall along x from `a.x0` to `a.x1` at `a.z`, with round arches of `a.bays` bays.
    fn arcade(&mut self, a: &Arcade, rot: Mat3, color: Vec4, m: u32) {
        let Arcade {
            x0,
            x1,
            z,
            depth,
            height,
            bays: n,
        } = *a;
        let bay = (x1 - x0) / n as f32;
        let pier = bay * 0.25;
        let arch_r = (bay - pier) * 0.5;
        let spring = height * 0.45;
        for b in 0..n {
            let bx = x0 + b as f32 * bay;
            // Pier.
            self.rotated_cuboid(
                Vec3::new(bx, 0.0, z),
                Vec3::new(bx + pier, height, z + depth),
                rot,
                color,
                m,
            );
            // Arch ring: the wall above the opening, approximated by vertical slabs whose
            // bottom follows the semicircle.
            let cx = bx + pier + arch_r;
            let slabs = 10;
            for k in 0..slabs {
                let u0 = bx + pier + k as f32 / slabs as f32 * 2.0 * arch_r;
                let u1 = bx + pier + (k + 1) as f32 / slabs as f32 * 2.0 * arch_r;
                let um = 0.5 * (u0 + u1) - cx;
                let bottom = spring + (arch_r * arch_r - um * um).max(0.0).sqrt();
                self.rotated_cuboid(
                    Vec3::new(u0, bottom, z),
                    Vec3::new(u1, height, z + depth),
                    rot,
                    color,
                    m,
                );
            }
        }
        self.rotated_cuboid(
            Vec3::new(x1 - pier, 0.0, z),
            Vec3::new(x1, height, z + depth),
            rot,
            color,
            m,
        );
    }

    fn rotated_cuboid(&mut self, lo: Vec3, hi: Vec3, rot: Mat3, color: Vec4, m: u32) {
        let start = self.s.positions.len();
        self.cuboid(lo, hi, 0.5, color, m);
        for k in start..self.s.positions.len() {
            self.s.positions[k] = rot * self.s.positions[k];
            self.s.normals[k] = rot * self.s.normals[k];
        }
    }
}

/// A procedural texture of `size`² texels from a linear-color function of (x, y) in [0, 1).
fn texture(size: u32, f: impl Fn(f32, f32, u32, u32) -> Vec3) -> Texture {
    let mut texels = Vec::with_capacity((size * size) as usize);
    for y in 0..size {
        for x in 0..size {
            texels.push(f(x as f32 / size as f32, y as f32 / size as f32, x, y).extend(1.0));
        }
    }
    Texture {
        width: size,
        height: size,
        texels,
        wrap_s: Wrap::Repeat,
        wrap_t: Wrap::Repeat,
    }
}

/// The courtyard: 24 m × 24 m, arcades on four sides, columns, four trees, a pool.
pub fn courtyard() -> TriangleScene {
    let mut b = Builder {
        s: TriangleScene::default(),
    };
    // Cobblestones: cells with dark mortar and per-stone tint.
    let cobble = texture(128, |u, v, _, _| {
        let (cx, cy) = ((u * 8.0).floor(), (v * 8.0 + 0.5 * ((u * 8.0).floor() % 2.0)).floor());
        let (fx, fy) = ((u * 8.0).fract(), (v * 8.0 + 0.5 * ((u * 8.0).floor() % 2.0)).fract());
        let edge = fx.min(1.0 - fx).min(fy.min(1.0 - fy));
        let h = hash32(cx as u32 * 73 + cy as u32 * 977) as f32 / u32::MAX as f32;
        if edge < 0.08 {
            Vec3::new(0.05, 0.05, 0.045)
        } else {
            Vec3::new(0.32, 0.29, 0.25) * (0.7 + 0.6 * h)
        }
    });
    // Brick: running bond with mortar lines.
    let brick = texture(128, |u, v, _, _| {
        let row = (v * 16.0).floor();
        let shift = if row as u32 % 2 == 0 { 0.0 } else { 0.5 };
        let (fx, fy) = ((u * 8.0 + shift).fract(), (v * 16.0).fract());
        let h = hash32((u * 8.0 + shift).floor() as u32 * 31 + row as u32 * 613) as f32 / u32::MAX as f32;
        if fx < 0.06 || fy < 0.12 {
            Vec3::splat(0.45)
        } else {
            Vec3::new(0.48, 0.16, 0.09) * (0.75 + 0.5 * h)
        }
    });
    let (cobble, brick) = (b.texture(cobble), b.texture(brick));
    let ground = b.material(Material {
        name: "cobblestone".into(),
        texture: Some(cobble),
        ..Default::default()
    });
    let wall = b.material(Material {
        name: "brick".into(),
        texture: Some(brick),
        ..Default::default()
    });
    let stone = b.material(Material {
        name: "stone".into(),
        base_color: Vec4::new(0.75, 0.72, 0.64, 1.0),
        ..Default::default()
    });
    let bark = b.material(Material {
        name: "bark".into(),
        base_color: Vec4::new(0.25, 0.15, 0.08, 1.0),
        ..Default::default()
    });
    let leaves = b.material(Material {
        name: "leaves".into(),
        base_color: Vec4::new(0.12, 0.42, 0.10, 1.0),
        alpha: AlphaMode::Opaque,
        ..Default::default()
    });
    let water = b.material(Material {
        name: "pool".into(),
        base_color: Vec4::new(0.1, 0.25, 0.35, 1.0),
        reflectance: 0.75,
        ..Default::default()
    });
    let white = Vec4::ONE;
    // Ground, 28 m × 28 m.
    b.quad(
        [
            Vec3::new(-14.0, 0.0, 14.0),
            Vec3::new(14.0, 0.0, 14.0),
            Vec3::new(14.0, 0.0, -14.0),
            Vec3::new(-14.0, 0.0, -14.0),
        ],
        Vec2::splat(14.0),
        white,
        ground,
    );
    // Four arcades, 6 m high, 1 m deep, 6 bays, facing the center.
    for k in 0..4 {
        let rot = Mat3::from_rotation_y(k as f32 * std::f32::consts::FRAC_PI_2);
        let a = Arcade {
            x0: -12.0,
            x1: 12.0,
            z: 11.0,
            depth: 1.0,
            height: 6.0,
            bays: 6,
        };
        b.arcade(&a, rot, white, wall);
        // A cornice on top.
        b.rotated_cuboid(
            Vec3::new(-12.5, 6.0, 10.8),
            Vec3::new(12.5, 6.4, 12.2),
            rot,
            white,
            stone,
        );
    }
    // Columns in a ring.
    for i in 0..8 {
        let a = i as f32 / 8.0 * std::f32::consts::TAU;
        let c = Vec3::new(a.cos() * 7.0, 0.0, a.sin() * 7.0);
        b.cylinder(c, 0.35, 4.0, 12, white, stone);
        b.cuboid(
            c + Vec3::new(-0.5, 4.0, -0.5),
            c + Vec3::new(0.5, 4.3, 0.5),
            0.5,
            white,
            stone,
        );
    }
    // Trees at the four quadrants.
    for (x, z) in [(-4.0f32, -4.0f32), (4.0, -4.0), (-4.0, 4.0), (4.0, 4.0)] {
        b.cylinder(Vec3::new(x, 0.0, z), 0.25, 2.5, 8, white, bark);
        b.sphere(Vec3::new(x, 3.4, z), 1.4, white, leaves);
        b.sphere(Vec3::new(x + 0.6, 2.9, z - 0.4), 0.9, white, leaves);
    }
    // The pool: a stone rim and a reflective water surface.
    b.cuboid(
        Vec3::new(-2.2, 0.0, -2.2),
        Vec3::new(2.2, 0.35, -1.9),
        0.5,
        white,
        stone,
    );
    b.cuboid(Vec3::new(-2.2, 0.0, 1.9), Vec3::new(2.2, 0.35, 2.2), 0.5, white, stone);
    b.cuboid(
        Vec3::new(-2.2, 0.0, -1.9),
        Vec3::new(-1.9, 0.35, 1.9),
        0.5,
        white,
        stone,
    );
    b.cuboid(Vec3::new(1.9, 0.0, -1.9), Vec3::new(2.2, 0.35, 1.9), 0.5, white, stone);
    b.quad(
        [
            Vec3::new(-1.9, 0.25, 1.9),
            Vec3::new(1.9, 0.25, 1.9),
            Vec3::new(1.9, 0.25, -1.9),
            Vec3::new(-1.9, 0.25, -1.9),
        ],
        Vec2::ONE,
        white,
        water,
    );
    b.s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn courtyard_is_valid_and_has_its_parts() {
        let s = courtyard();
        s.validate(std::path::Path::new("@courtyard")).unwrap();
        assert!(s.triangles.len() > 2000, "{}", s.triangles.len());
        assert_eq!(s.textures.len(), 2);
        assert!(s.materials.iter().any(|m| m.reflectance > 0.0));
        let (lo, hi) = s.bounds().unwrap();
        assert!(lo.y >= 0.0 && hi.y > 6.0 && (hi.x - lo.x) > 27.0);
        assert!(load("courtyard").is_some() && load("nothing").is_none());
    }
}
