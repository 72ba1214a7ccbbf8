//! Deterministic random views for the MegaViews tests.

use glam::Vec3;
use vastworld::passes::megaviews::View;

/// Xorshift: the same sequence on every run.
#[allow(dead_code)]
pub struct Rng(pub u64);

#[allow(dead_code)]
impl Rng {
    pub fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn v3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.f(), self.f(), self.f()) * (hi - lo) + lo
    }
}

/// `count` views inside a 2^levels grid (1.2 units from its faces): omni, hemispheres and
/// narrow cones in turn.
#[allow(dead_code)]
pub fn random_views(rng: &mut Rng, count: usize, levels: u32) -> Vec<View> {
    let n = (1u32 << levels) as f32;
    (0..count)
        .map(|i| View {
            pos: rng.v3(1.2, n - 1.2),
            dir: rng.v3(-1.0, 1.0) + Vec3::Y * 0.01,
            phi: [std::f32::consts::PI, std::f32::consts::FRAC_PI_2, 0.6][i % 3],
        })
        .collect()
}
