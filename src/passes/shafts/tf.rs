//! Transfer functions (seed §5.4.2): a 2D RGBA texture indexed by (average visibility,
//! linearized depth) that colors the scattering, built from layers (solid, gradient,
//! diffusion of point constraints, image) blended by multiply / add / alpha, key-framed
//! over time, saved and loaded as JSON.
//!
//! Texture axes: texel (i, j) of a W×H TF holds parameters (visibility u, depth v) =
//! ((i + ½)/W, (j + ½)/H); lookups are bilinear with clamping (a GPU linear sampler with
//! clamp-to-edge gives the same).

use serde::{Deserialize, Serialize};

use super::error::{ShaftsError, check_range, param};
use super::map::Map;

pub type Rgba = [f32; 4];

/// Largest TF side.
pub const MAX_TF_SIDE: u32 = 4096;
/// Largest side of a TF with a diffusion layer: the solver's sweeps grow with the side
/// (SOR takes O(side) sweeps of side² texels), so 512 already takes seconds.
pub const MAX_DIFFUSION_SIDE: u32 = 512;
/// Most layer texels one TF may blend (layers × width × height).
pub const MAX_LAYER_TEXELS: u64 = 1 << 30;
/// Largest color component (colors may be HDR multipliers).
pub const MAX_COLOR: f32 = 64.0;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Blend {
    /// rgb ← lerp(rgb, c.rgb, c.a); a ← c.a + a(1 − c.a).
    Alpha,
    /// rgb ← rgb · lerp(1, c.rgb, c.a).
    Multiply,
    /// rgb ← rgb + c.a · c.rgb.
    Add,
}

/// A point constraint of a diffusion layer at (visibility, depth).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    pub pos: [f32; 2],
    pub color: Rgba,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum LayerKind {
    Solid {
        color: Rgba,
    },
    /// Linear ramp from color0 at `from` to color1 at `to` (parameter-space points),
    /// clamped beyond them.
    Gradient {
        from: [f32; 2],
        to: [f32; 2],
        color0: Rgba,
        color1: Rgba,
    },
    /// Constraints diffused over the layer: the membrane (Laplace) interpolant with the
    /// constraint texels fixed and free (Neumann) borders.
    Diffusion {
        constraints: Vec<Constraint>,
    },
    /// An RGBA image stretched over the parameter domain (row 0 = depth 0).
    Image {
        width: u32,
        height: u32,
        pixels: Vec<Rgba>,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layer {
    pub blend: Blend,
    pub layer: LayerKind,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferFunction {
    pub width: u32,
    pub height: u32,
    pub layers: Vec<Layer>,
}

/// A baked TF (row-major, j = 0 is depth 0).
#[derive(Clone, Debug, PartialEq)]
pub struct TfTexture {
    pub width: u32,
    pub height: u32,
    pub data: Vec<Rgba>,
}

fn check_color(what: &str, c: &Rgba) -> Result<(), ShaftsError> {
    for (k, v) in c.iter().enumerate() {
        let hi = if k == 3 { 1.0 } else { MAX_COLOR };
        check_range(&format!("{what}[{k}]"), *v, 0.0, hi)?;
    }
    Ok(())
}

fn check_pos(what: &str, p: &[f32; 2]) -> Result<(), ShaftsError> {
    check_range(&format!("{what}[0]"), p[0], 0.0, 1.0)?;
    check_range(&format!("{what}[1]"), p[1], 0.0, 1.0)
}

impl TransferFunction {
    /// Checks sizes and that every number is finite and in range; errors name the field
    /// (e.g. `layers[1].constraints[0].color[2]`).
    pub fn validate(&self) -> Result<(), ShaftsError> {
        if self.width == 0 || self.height == 0 || self.width > MAX_TF_SIDE || self.height > MAX_TF_SIDE {
            return param(format!(
                "TF size {}x{} must lie in 1..={MAX_TF_SIDE}",
                self.width, self.height
            ));
        }
        let work = self.layers.len() as u64 * self.width as u64 * self.height as u64;
        if work > MAX_LAYER_TEXELS {
            return param(format!(
                "{} layers of {}x{} texels: more than {MAX_LAYER_TEXELS} texels to blend",
                self.layers.len(),
                self.width,
                self.height
            ));
        }
        for (n, l) in self.layers.iter().enumerate() {
            let at = format!("layers[{n}]");
            match &l.layer {
                LayerKind::Solid { color } => check_color(&format!("{at}.color"), color)?,
                LayerKind::Gradient {
                    from,
                    to,
                    color0,
                    color1,
                } => {
                    check_pos(&format!("{at}.from"), from)?;
                    check_pos(&format!("{at}.to"), to)?;
                    check_color(&format!("{at}.color0"), color0)?;
                    check_color(&format!("{at}.color1"), color1)?;
                    if from == to {
                        return param(format!("{at}: gradient from and to coincide"));
                    }
                }
                LayerKind::Diffusion { constraints } => {
                    if constraints.is_empty() {
                        return param(format!("{at}.constraints is empty"));
                    }
                    if self.width.max(self.height) > MAX_DIFFUSION_SIDE {
                        return param(format!(
                            "{at}: a diffusion layer needs a TF of at most {MAX_DIFFUSION_SIDE} texels a side, \
                             this one is {}x{}",
                            self.width, self.height
                        ));
                    }
                    for (k, c) in constraints.iter().enumerate() {
                        check_pos(&format!("{at}.constraints[{k}].pos"), &c.pos)?;
                        check_color(&format!("{at}.constraints[{k}].color"), &c.color)?;
                    }
                }
                LayerKind::Image { width, height, pixels } => {
                    if *width == 0 || *height == 0 || *width > MAX_TF_SIDE || *height > MAX_TF_SIDE {
                        return param(format!(
                            "{at}: image size {width}x{height} must lie in 1..={MAX_TF_SIDE}"
                        ));
                    }
                    if pixels.len() != (*width * *height) as usize {
                        return param(format!(
                            "{at}.pixels has {} entries, expected {width}x{height}",
                            pixels.len()
                        ));
                    }
                    for (k, c) in pixels.iter().enumerate() {
                        check_color(&format!("{at}.pixels[{k}]"), c)?;
                    }
                }
            }
        }
        Ok(())
    }

    pub fn from_json(text: &str) -> Result<Self, ShaftsError> {
        let tf: Self = serde_json::from_str(text).map_err(|e| ShaftsError::Json(format!("transfer function: {e}")))?;
        tf.validate()?;
        Ok(tf)
    }

    pub fn to_json(&self) -> Result<String, ShaftsError> {
        self.validate()?;
        serde_json::to_string_pretty(self).map_err(|e| ShaftsError::Json(e.to_string()))
    }

    pub fn load(path: &std::path::Path) -> Result<Self, ShaftsError> {
        let text = std::fs::read_to_string(path).map_err(|e| ShaftsError::Param(format!("{}: {e}", path.display())))?;
        Self::from_json(&text)
    }

    /// Writes the JSON through a temporary file: a failed save keeps the old file.
    pub fn save(&self, path: &std::path::Path) -> Result<(), ShaftsError> {
        let json = self.to_json()?;
        crate::image_io::write_atomic(
            path,
            |w| std::io::Write::write_all(w, json.as_bytes()),
            |source| crate::image_io::ImageIoError::Io {
                path: path.to_path_buf(),
                source,
            },
        )
        .map_err(|e| ShaftsError::Param(e.to_string()))
    }

    /// Rasterizes and blends the layers in order over transparent black.
    pub fn bake(&self) -> Result<TfTexture, ShaftsError> {
        self.validate()?;
        let (w, h) = (self.width, self.height);
        let mut out = vec![[0.0f32; 4]; (w * h) as usize];
        for l in &self.layers {
            let layer = layer_texels(&l.layer, w, h)?;
            for (o, c) in out.iter_mut().zip(&layer) {
                let a = c[3];
                match l.blend {
                    Blend::Alpha => {
                        for k in 0..3 {
                            o[k] += (c[k] - o[k]) * a;
                        }
                        o[3] = a + o[3] * (1.0 - a);
                    }
                    Blend::Multiply => (0..3).for_each(|k| o[k] *= 1.0 + (c[k] - 1.0) * a),
                    Blend::Add => (0..3).for_each(|k| o[k] += c[k] * a),
                }
            }
        }
        Ok(TfTexture {
            width: w,
            height: h,
            data: out,
        })
    }
}

fn texel_param(i: u32, n: u32) -> f32 {
    (i as f32 + 0.5) / n as f32
}

fn layer_texels(kind: &LayerKind, w: u32, h: u32) -> Result<Vec<Rgba>, ShaftsError> {
    let n = (w * h) as usize;
    Ok(match kind {
        LayerKind::Solid { color } => vec![*color; n],
        LayerKind::Gradient {
            from,
            to,
            color0,
            color1,
        } => {
            let (d0, d1) = (to[0] - from[0], to[1] - from[1]);
            let len2 = d0 * d0 + d1 * d1;
            (0..n as u32)
                .map(|k| {
                    let (u, v) = (texel_param(k % w, w), texel_param(k / w, h));
                    let t = (((u - from[0]) * d0 + (v - from[1]) * d1) / len2).clamp(0.0, 1.0);
                    std::array::from_fn(|c| color0[c] + (color1[c] - color0[c]) * t)
                })
                .collect()
        }
        LayerKind::Diffusion { constraints } => diffuse(constraints, w, h)?,
        LayerKind::Image { width, height, pixels } => {
            let img = TfTexture {
                width: *width,
                height: *height,
                data: pixels.clone(),
            };
            (0..n as u32)
                .map(|k| img.lookup(texel_param(k % w, w), texel_param(k / w, h)))
                .collect()
        }
    })
}

/// Solves the membrane equation Δc = 0 on the W×H grid (4-neighbor Laplacian, missing
/// neighbors dropped = free borders) with the constraint texels held at their colors, by
/// successive over-relaxation (ω = 2/(1 + sin(π/max(W, H))), the optimal Jacobi-radius
/// value) until no texel changes by more than 1e-6. One constraint gives a uniform layer.
pub fn diffuse(constraints: &[Constraint], w: u32, h: u32) -> Result<Vec<Rgba>, ShaftsError> {
    let n = (w * h) as usize;
    let mut fixed = vec![None; n];
    for c in constraints {
        let i = ((c.pos[0] * w as f32) as u32).min(w - 1);
        let j = ((c.pos[1] * h as f32) as u32).min(h - 1);
        fixed[(j * w + i) as usize] = Some(c.color);
    }
    let mean: Rgba =
        std::array::from_fn(|k| constraints.iter().map(|c| c.color[k]).sum::<f32>() / constraints.len() as f32);
    let mut x: Vec<Rgba> = fixed.iter().map(|f| f.unwrap_or(mean)).collect();
    let omega = 2.0 / (1.0 + (std::f32::consts::PI / w.max(h) as f32).sin());
    let max_iter = 200 * (w.max(h) as usize + 10);
    for _ in 0..max_iter {
        let mut change = 0.0f32;
        for j in 0..h as i64 {
            for i in 0..w as i64 {
                let o = (j * w as i64 + i) as usize;
                if fixed[o].is_some() {
                    continue;
                }
                let mut sum = [0.0f32; 4];
                let mut cnt = 0.0;
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (a, b) = (i + di, j + dj);
                    if a >= 0 && b >= 0 && a < w as i64 && b < h as i64 {
                        let q = x[(b * w as i64 + a) as usize];
                        (0..4).for_each(|k| sum[k] += q[k]);
                        cnt += 1.0;
                    }
                }
                if cnt == 0.0 {
                    continue;
                }
                for k in 0..4 {
                    let d = omega * (sum[k] / cnt - x[o][k]);
                    x[o][k] += d;
                    change = change.max(d.abs());
                }
            }
        }
        if change < 1e-6 {
            return Ok(x);
        }
    }
    param(format!("diffusion layer did not converge in {max_iter} iterations"))
}

impl TfTexture {
    /// Bilinear lookup at (visibility, linearized depth), clamped to the texel centers.
    pub fn lookup(&self, vis: f32, depth: f32) -> Rgba {
        let (w, h) = (self.width as f32, self.height as f32);
        let x = (vis.clamp(0.0, 1.0) * w - 0.5).clamp(0.0, w - 1.0);
        let y = (depth.clamp(0.0, 1.0) * h - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let t = |i: u32, j: u32| self.data[(j * self.width + i) as usize];
        std::array::from_fn(|k| {
            let top = t(x0, y0)[k] + (t(x1, y0)[k] - t(x0, y0)[k]) * fx;
            let bot = t(x0, y1)[k] + (t(x1, y1)[k] - t(x0, y1)[k]) * fx;
            top + (bot - top) * fy
        })
    }
}

/// Linearized depth in [0, 1] of a Vulkan depth-buffer value (z/w of [`crate::camera::Camera::proj`]).
pub fn linearize_depth(z: f32, near: f32, far: f32) -> f32 {
    let d = near * far / (far - z.clamp(0.0, 1.0) * (far - near));
    (d - near) / (far - near)
}

/// A constraint at the view-ray parameters of screen pixel (i, j): its average visibility
/// and linearized depth.
pub fn constraint_from_pixel(
    vis: &Map,
    depth_lin: &Map,
    i: u32,
    j: u32,
    color: Rgba,
) -> Result<Constraint, ShaftsError> {
    if i >= vis.width || j >= vis.height || (vis.width, vis.height) != (depth_lin.width, depth_lin.height) {
        return param(format!(
            "pixel ({i}, {j}) is outside the {}x{} image or the maps differ",
            vis.width, vis.height
        ));
    }
    let c = Constraint {
        pos: [vis.get(i, j).clamp(0.0, 1.0), depth_lin.get(i, j).clamp(0.0, 1.0)],
        color,
    };
    check_pos("pixel parameters", &c.pos)?;
    check_color("constraint color", &c.color)?;
    Ok(c)
}

/// One key of a key-framed TF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    pub time: f32,
    pub tf: TransferFunction,
}

/// TFs over time, linearly interpolated between keys (clamped outside).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframedTf {
    pub keys: Vec<Keyframe>,
}

impl KeyframedTf {
    pub fn validate(&self) -> Result<(), ShaftsError> {
        if self.keys.is_empty() {
            return param("keys is empty");
        }
        for (k, key) in self.keys.iter().enumerate() {
            check_range(&format!("keys[{k}].time"), key.time, -1e9, 1e9)?;
            key.tf
                .validate()
                .map_err(|e| ShaftsError::Param(format!("keys[{k}].tf: {e}")))?;
            if k > 0 && key.time <= self.keys[k - 1].time {
                return param(format!("keys[{k}].time must be greater than the previous key's"));
            }
            let t0 = &self.keys[0].tf;
            if (key.tf.width, key.tf.height) != (t0.width, t0.height) {
                return param(format!("keys[{k}].tf size differs from keys[0]"));
            }
        }
        Ok(())
    }

    pub fn from_json(text: &str) -> Result<Self, ShaftsError> {
        let k: Self = serde_json::from_str(text).map_err(|e| ShaftsError::Json(format!("key-framed TF: {e}")))?;
        k.validate()?;
        Ok(k)
    }

    /// The TF texture at `time`.
    pub fn eval(&self, time: f32) -> Result<TfTexture, ShaftsError> {
        self.validate()?;
        check_range("time", time, -1e9, 1e9)?;
        let k = self.keys.partition_point(|key| key.time <= time);
        if k == 0 {
            return self.keys[0].tf.bake();
        }
        if k == self.keys.len() {
            return self.keys[k - 1].tf.bake();
        }
        let (a, b) = (&self.keys[k - 1], &self.keys[k]);
        let t = (time - a.time) / (b.time - a.time);
        let (mut ta, tb) = (a.tf.bake()?, b.tf.bake()?);
        for (x, y) in ta.data.iter_mut().zip(&tb.data) {
            (0..4).for_each(|c| x[c] += (y[c] - x[c]) * t);
        }
        Ok(ta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(blend: Blend, color: Rgba) -> Layer {
        Layer {
            blend,
            layer: LayerKind::Solid { color },
        }
    }

    fn tf(layers: Vec<Layer>) -> TransferFunction {
        TransferFunction {
            width: 16,
            height: 8,
            layers,
        }
    }

    fn close(a: Rgba, b: Rgba, tol: f32) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn layers_blend_by_alpha_multiply_and_add() {
        let t = tf(vec![
            solid(Blend::Alpha, [0.8, 0.4, 0.2, 1.0]),
            solid(Blend::Multiply, [0.5, 0.5, 1.0, 1.0]),
            solid(Blend::Add, [0.2, 0.2, 0.2, 0.5]),
            solid(Blend::Alpha, [0.0, 0.0, 1.0, 0.25]),
        ])
        .bake()
        .unwrap();
        // (0.8, 0.4, 0.2) → ×(0.5, 0.5, 1) = (0.4, 0.2, 0.2) → +0.1 = (0.5, 0.3, 0.3) →
        // 25 % blue over it: (0.375, 0.225, 0.475).
        assert!(
            close(t.lookup(0.3, 0.7), [0.375, 0.225, 0.475, 1.0], 1e-6),
            "{:?}",
            t.lookup(0.3, 0.7)
        );
    }

    #[test]
    fn gradient_runs_along_visibility() {
        let t = tf(vec![Layer {
            blend: Blend::Alpha,
            layer: LayerKind::Gradient {
                from: [0.0, 0.5],
                to: [1.0, 0.5],
                color0: [0.0, 0.0, 0.0, 1.0],
                color1: [1.0, 0.5, 0.0, 1.0],
            },
        }])
        .bake()
        .unwrap();
        for i in 0..16 {
            let u = (i as f32 + 0.5) / 16.0;
            assert!(close(t.data[(3 * 16 + i) as usize], [u, 0.5 * u, 0.0, 1.0], 1e-6));
        }
        assert!(close(t.lookup(0.5, 0.0), [0.5, 0.25, 0.0, 1.0], 1e-6));
    }

    #[test]
    fn diffusion_interpolates_constraints() {
        let c = |u, v, x: f32| Constraint {
            pos: [u, v],
            color: [x, 1.0 - x, 0.5, 1.0],
        };
        // One constraint: uniform.
        let one = diffuse(&[c(0.2, 0.7, 0.3)], 16, 8).unwrap();
        assert!(one.iter().all(|p| close(*p, [0.3, 0.7, 0.5, 1.0], 1e-5)));
        // Two constraints symmetric about the center column of a 17×9 grid: the center is
        // their mean (antisymmetry), values stay between them (maximum principle), and
        // every free texel is the mean of its neighbors.
        let (w, h) = (17u32, 9u32);
        let d = diffuse(&[c(4.5 / 17.0, 4.5 / 9.0, 0.0), c(12.5 / 17.0, 4.5 / 9.0, 1.0)], w, h).unwrap();
        assert!((d[(4 * w + 8) as usize][0] - 0.5).abs() < 1e-4);
        assert!(d.iter().all(|p| p[0] >= -1e-5 && p[0] <= 1.0 + 1e-5));
        // Increasing from the 0 constraint to the 1 constraint along the row.
        assert!((4..12).all(|i| d[(4 * w + i) as usize][0] < d[(4 * w + i + 1) as usize][0]));
        assert!(d[(4 * w + 2) as usize][0] < 0.5 && d[(4 * w + 14) as usize][0] > 0.5);
        let at = |i: u32, j: u32| d[(j * w + i) as usize][0];
        let lap = (at(7, 3) + at(9, 3) + at(8, 2) + at(8, 4)) / 4.0 - at(8, 3);
        assert!(lap.abs() < 1e-4, "{lap}");
    }

    #[test]
    fn keyframes_interpolate_linearly() {
        let k = KeyframedTf {
            keys: vec![
                Keyframe {
                    time: 0.0,
                    tf: tf(vec![solid(Blend::Alpha, [1.0, 0.0, 0.0, 1.0])]),
                },
                Keyframe {
                    time: 2.0,
                    tf: tf(vec![solid(Blend::Alpha, [0.0, 0.0, 1.0, 1.0])]),
                },
            ],
        };
        assert!(close(
            k.eval(0.5).unwrap().lookup(0.5, 0.5),
            [0.75, 0.0, 0.25, 1.0],
            1e-6
        ));
        assert!(close(k.eval(-1.0).unwrap().data[0], [1.0, 0.0, 0.0, 1.0], 0.0));
        assert!(close(k.eval(9.0).unwrap().data[0], [0.0, 0.0, 1.0, 1.0], 0.0));
        let mut bad = k.clone();
        bad.keys[1].time = 0.0;
        assert!(bad.eval(0.0).unwrap_err().to_string().contains("keys[1].time"));
    }

    #[test]
    fn json_round_trip_and_errors_name_the_field() {
        let t = TransferFunction {
            width: 8,
            height: 4,
            layers: vec![
                solid(Blend::Alpha, [0.1, 0.2, 0.3, 1.0]),
                Layer {
                    blend: Blend::Add,
                    layer: LayerKind::Diffusion {
                        constraints: vec![Constraint {
                            pos: [0.5, 0.5],
                            color: [1.0, 0.0, 0.0, 0.5],
                        }],
                    },
                },
                Layer {
                    blend: Blend::Multiply,
                    layer: LayerKind::Image {
                        width: 1,
                        height: 1,
                        pixels: vec![[1.0; 4]],
                    },
                },
            ],
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("tf.json");
        t.save(&p).unwrap();
        assert_eq!(TransferFunction::load(&p).unwrap(), t);
        let e = TransferFunction::from_json("{\"width\": 8,").unwrap_err();
        assert!(matches!(e, ShaftsError::Json(_)), "{e}");
        let e = TransferFunction::from_json(
            r#"{"width":8,"height":4,"layers":[{"blend":"alpha","layer":{"type":"plasma"}}]}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("unknown variant `plasma`"), "{e}");
        let e = TransferFunction::from_json(
            r#"{"width":8,"height":4,"layers":[{"blend":"alpha","layer":{"type":"solid","color":[0,2,0,7]}}]}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("layers[0].color[3]"), "{e}");
        assert!(
            TransferFunction::from_json(
                r#"{"width":8,"height":4,"layers":[{"blend":"alpha","layer":{"type":"solid","color":[NaN,0,0,1]}}]}"#
            )
            .is_err()
        );
        let mut nan = t.clone();
        nan.layers[1] = Layer {
            blend: Blend::Add,
            layer: LayerKind::Diffusion {
                constraints: vec![Constraint {
                    pos: [f32::NAN, 0.5],
                    color: [0.0; 4],
                }],
            },
        };
        assert!(
            nan.to_json()
                .unwrap_err()
                .to_string()
                .contains("layers[1].constraints[0].pos[0]")
        );
        assert!(TransferFunction { width: 0, ..t.clone() }.bake().is_err());
        let e = TransferFunction::from_json(r#"{"width":8,"height":4,"layers":[],"extra":1}"#).unwrap_err();
        assert!(e.to_string().contains("extra"), "{e}");
    }

    /// Sizes whose work would take hours are refused by validation, before any texel is made.
    #[test]
    fn hostile_work_is_refused() {
        let diffusion = Layer {
            blend: Blend::Alpha,
            layer: LayerKind::Diffusion {
                constraints: vec![Constraint {
                    pos: [0.5, 0.5],
                    color: [1.0; 4],
                }],
            },
        };
        let wide = TransferFunction {
            width: MAX_DIFFUSION_SIDE + 1,
            height: 4,
            layers: vec![diffusion.clone()],
        };
        let e = wide.validate().unwrap_err().to_string();
        assert!(
            e.contains("layers[0]") && e.contains("at most 512 texels a side"),
            "{e}"
        );
        assert!(TransferFunction { width: 512, ..wide }.validate().is_ok());
        let solid = Layer {
            blend: Blend::Add,
            layer: LayerKind::Solid { color: [0.5; 4] },
        };
        let mut big = TransferFunction {
            width: 4096,
            height: 4096,
            layers: vec![solid; 64],
        };
        assert!(big.validate().is_ok());
        big.layers.push(big.layers[0].clone());
        let e = big.validate().unwrap_err().to_string();
        assert!(e.contains("65 layers of 4096x4096"), "{e}");
    }

    #[test]
    fn failed_saves_keep_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tf.json");
        let t = tf(vec![]);
        t.save(&path).unwrap();
        let before = std::fs::read(&path).unwrap();
        assert_eq!(TransferFunction::load(&path).unwrap(), t);
        assert!(TransferFunction { width: 0, ..t.clone() }.save(&path).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert!(t.save(&dir.path().join("missing/tf.json")).is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["tf.json"], "no temporary file left behind");
    }

    #[test]
    fn constraints_from_screen_pixels_and_linear_depth() {
        let vis = Map::from_fn(4, 4, |i, _| i as f32 / 4.0).unwrap();
        let dl = Map::from_fn(4, 4, |_, j| j as f32 / 8.0).unwrap();
        let c = constraint_from_pixel(&vis, &dl, 2, 3, [1.0, 0.5, 0.0, 1.0]).unwrap();
        assert_eq!(c.pos, [0.5, 0.375]);
        assert!(constraint_from_pixel(&vis, &dl, 4, 0, [0.0; 4]).is_err());
        assert!((linearize_depth(0.0, 0.1, 10.0)).abs() < 1e-6 && (linearize_depth(1.0, 0.1, 10.0) - 1.0).abs() < 1e-4);
        // z/w of view depth 5 → (5 − 0.1)/9.9.
        let z = 10.0 * (5.0 - 0.1) / (9.9 * 5.0);
        assert!((linearize_depth(z, 0.1, 10.0) - 4.9 / 9.9).abs() < 1e-5);
    }
}
