//! The fly camera: an eye and a target in world units (the `--camera-path` CSV's), moved
//! by WASD (Q/E down/up, Shift faster) and turned by the mouse.

use glam::Vec3;

/// Keys held down, as movement.
#[derive(Clone, Copy, Debug, Default)]
pub struct Held {
    pub forward: bool,
    pub back: bool,
    pub left: bool,
    pub right: bool,
    pub up: bool,
    pub down: bool,
    pub fast: bool,
}

#[derive(Clone, Copy, Debug)]
pub struct Fly {
    pub eye: Vec3,
    pub target: Vec3,
    pub fovy: f32,
    /// World units per second.
    pub speed: f32,
}

/// How far from straight up or down the camera may look (the view's up is +Y).
const MAX_PITCH: f32 = 89.0_f32 * std::f32::consts::PI / 180.0;

impl Fly {
    pub fn new(eye: Vec3, target: Vec3, fovy: f32, speed: f32) -> Self {
        Self {
            eye,
            target,
            fovy,
            speed,
        }
    }

    fn forward(&self) -> Vec3 {
        (self.target - self.eye).normalize_or(Vec3::NEG_Z)
    }

    /// Moves eye and target together by `held` over `dt` seconds.
    pub fn step(&mut self, held: Held, dt: f32) {
        let f = self.forward();
        let right = f.cross(Vec3::Y).normalize_or(Vec3::X);
        let mut d = Vec3::ZERO;
        let axis = |on: bool, v: Vec3| if on { v } else { Vec3::ZERO };
        d += axis(held.forward, f) - axis(held.back, f);
        d += axis(held.right, right) - axis(held.left, right);
        d += axis(held.up, Vec3::Y) - axis(held.down, Vec3::Y);
        if d == Vec3::ZERO {
            return;
        }
        let v = d.normalize() * self.speed * if held.fast { 4.0 } else { 1.0 } * dt;
        self.eye += v;
        self.target += v;
    }

    /// Turns the view by `yaw` and `pitch` radians; the target keeps its distance.
    pub fn turn(&mut self, yaw: f32, pitch: f32) {
        let dist = (self.target - self.eye).length().max(1e-3);
        let f = self.forward();
        let cur_pitch = f.y.clamp(-1.0, 1.0).asin();
        let cur_yaw = f.x.atan2(-f.z);
        let p = (cur_pitch + pitch).clamp(-MAX_PITCH, MAX_PITCH);
        let y = cur_yaw + yaw;
        let dir = Vec3::new(y.sin() * p.cos(), p.sin(), -y.cos() * p.cos());
        self.target = self.eye + dir * dist;
    }

    /// The camera as a `--camera-path` line: eye, target, fovy.
    pub fn csv_line(&self) -> String {
        let (e, t) = (self.eye, self.target);
        format!("{},{},{},{},{},{},{}", e.x, e.y, e.z, t.x, t.y, t.z, self.fovy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_keep_the_view_direction_and_turns_keep_the_distance() {
        let mut f = Fly::new(Vec3::new(0.0, 1.0, 5.0), Vec3::new(0.0, 1.0, 0.0), 60.0, 2.0);
        f.step(
            Held {
                forward: true,
                ..Default::default()
            },
            0.5,
        );
        assert!((f.eye - Vec3::new(0.0, 1.0, 4.0)).length() < 1e-6, "{:?}", f.eye);
        assert!((f.target - Vec3::new(0.0, 1.0, -1.0)).length() < 1e-6);
        f.turn(std::f32::consts::FRAC_PI_2, 0.0);
        // A quarter turn right of −Z is +X, at the same distance.
        assert!(
            (f.target - f.eye - Vec3::new(5.0, 0.0, 0.0)).length() < 1e-4,
            "{:?}",
            f.target
        );
        f.turn(0.0, 10.0);
        let d = (f.target - f.eye).normalize();
        assert!(d.y < 1.0 && d.y > 0.99, "pitch is clamped short of straight up: {d:?}");
    }

    #[test]
    fn a_saved_line_parses_back_as_a_camera_path() {
        let f = Fly::new(Vec3::new(1.5, -2.0, 3.25), Vec3::new(0.1, 0.2, 0.3), 45.0, 1.0);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cam.csv");
        std::fs::write(&p, f.csv_line() + "\n").unwrap();
        let keys = crate::cli::voxel_cmds::parse_camera_path(&p, 60.0).unwrap();
        assert_eq!(keys, vec![(f.eye, f.target, 45.0)]);
    }
}
