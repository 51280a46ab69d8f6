//! The reacher's camera: a top-down orthographic view of the arm's plane, drawn with tiny-skia
//! (anti-aliased capsules and discs) into 8-bit grayscale.

use tiny_skia::{Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::{Circle, PlanarArm, Result, WorldError};

/// Grey level of the arm.
pub const ARM: u8 = 255;
/// Grey level of the goal marker (the goal configuration's end-effector position).
pub const GOAL_MARKER: u8 = 127;
/// Grey level of the optional ghost arm at the goal configuration.
pub const GHOST: u8 = 64;
/// Grey level of obstacles (filled discs, under the arm).
pub const OBSTACLE: u8 = 191;
/// Radius of the goal marker, in the arm's length units.
pub const GOAL_MARKER_RADIUS: f64 = 0.15;
/// Free border around the arm's reach, in length units.
const BORDER: f64 = 0.1;

/// The fixed camera of one arm and image size: the arm's whole reach fills the square image,
/// its base at the centre, the plane's +y axis pointing up.
#[derive(Debug, Clone)]
pub(crate) struct ArmCanvas {
    side: usize,
    base: [f64; 2],
    /// Pixels per length unit.
    scale: f64,
    /// Half the visible width, in length units.
    extent: f64,
    /// The capsules' stroke width in pixels.
    width: f32,
}

impl ArmCanvas {
    pub(crate) fn new(arm: &PlanarArm, side: usize) -> Self {
        let extent = arm.link_lengths.iter().sum::<f64>() + arm.link_radius + BORDER;
        let scale = side as f64 / (2.0 * extent);
        Self { side, base: arm.base, scale, extent, width: (2.0 * arm.link_radius * scale) as f32 }
    }

    /// A point of the plane in pixel coordinates `(column, row)`, continuous (pixel `(c, r)`
    /// covers `[c, c + 1) × [r, r + 1)`).
    pub(crate) fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        [(p[0] - self.base[0] + self.extent) * self.scale, (self.extent - (p[1] - self.base[1])) * self.scale]
    }

    fn polyline(&self, arm: &PlanarArm, q: &[f64]) -> Option<tiny_skia::Path> {
        let mut pb = PathBuilder::new();
        let b = self.to_pixel(arm.base);
        pb.move_to(b[0] as f32, b[1] as f32);
        for (_, to) in arm.links(q) {
            let p = self.to_pixel(to);
            pb.line_to(p[0] as f32, p[1] as f32);
        }
        pb.finish()
    }

    /// Draws the obstacles, then, if given, the ghost arm at `ghost`, the goal marker at
    /// `goal`'s end effector and the arm at `q` on top, into `image` (`side²` bytes, row-major).
    pub(crate) fn draw(
        &self,
        arm: &PlanarArm,
        q: &[f64],
        goal: &[f64],
        ghost: Option<&[f64]>,
        obstacles: &[Circle],
        image: &mut [u8],
    ) -> Result<()> {
        let n = self.side * self.side;
        if image.len() != n {
            return Err(WorldError::Shape { what: "image buffer", expected: n, got: image.len() });
        }
        let side = self.side as u32;
        let mut pixmap = Pixmap::new(side, side).expect("validated image size");
        pixmap.fill(Color::BLACK);
        let stroke = Stroke {
            width: self.width.max(0.5),
            line_cap: LineCap::Round,
            line_join: LineJoin::Round,
            ..Stroke::default()
        };
        let paint = |v: u8| {
            let mut p = Paint::default();
            p.set_color_rgba8(v, v, v, 255);
            p.anti_alias = true;
            p
        };
        let id = Transform::identity();
        for o in obstacles {
            let c = self.to_pixel(o.center);
            if let Some(disc) =
                PathBuilder::from_circle(c[0] as f32, c[1] as f32, (o.radius * self.scale) as f32)
            {
                pixmap.fill_path(&disc, &paint(OBSTACLE), FillRule::Winding, id, None);
            }
        }
        if let Some(g) = ghost.and_then(|g| self.polyline(arm, g)) {
            pixmap.stroke_path(&g, &paint(GHOST), &stroke, id, None);
        }
        let tip = arm.links(goal).last().map_or(arm.base, |(_, to)| to);
        let c = self.to_pixel(tip);
        if let Some(disc) =
            PathBuilder::from_circle(c[0] as f32, c[1] as f32, (GOAL_MARKER_RADIUS * self.scale) as f32)
        {
            pixmap.fill_path(&disc, &paint(GOAL_MARKER), FillRule::Winding, id, None);
        }
        if let Some(path) = self.polyline(arm, q) {
            pixmap.stroke_path(&path, &paint(ARM), &stroke, id, None);
        }
        // Opaque grey on black: every channel holds the grey level; take red.
        for (px, rgba) in image.iter_mut().zip(pixmap.data().chunks_exact(4)) {
            *px = rgba[0];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ReacherConfig, ReacherWorld, World};

    fn render(w: &ReacherWorld) -> Vec<u8> {
        let mut img = vec![0u8; w.config().image_size.pow(2)];
        w.render(&mut img).unwrap();
        img
    }

    #[test]
    fn the_arm_lies_where_forward_kinematics_puts_it() {
        let mut w = ReacherWorld::kinematic(ReacherConfig::default()).unwrap();
        // Straight along +x: the arm covers the centre row from the base to x = 2.4.
        w.set_state(&[0.0, 0.0, 0.0], &[std::f32::consts::FRAC_PI_2, 0.0, 0.0]).unwrap();
        let img = render(&w);
        let s = 64;
        let canvas = ArmCanvas::new(&w.config().arm, s);
        let at = |p: [f64; 2]| {
            let [c, r] = canvas.to_pixel(p);
            img[r as usize * s + c as usize]
        };
        for x in [0.2, 1.0, 1.8, 2.3] {
            assert_eq!(at([x, 0.0]), ARM, "on the arm at x = {x}");
            assert_eq!(at([x, 0.4]), 0, "beside the arm at x = {x}");
            assert_eq!(at([-x, 0.0]), 0, "behind the base at x = {x}");
        }
        // The goal (joint 0 at 90°, the rest straight) puts the marker at (0, 2.4).
        assert_eq!(at([0.0, 2.4]), GOAL_MARKER);
        assert_eq!(at([0.0, 1.2]), 0, "no ghost arm by default");
        // Anti-aliased: some pixels lie strictly between background and arm.
        assert!(img.iter().any(|&p| p > 0 && p < GOAL_MARKER));
        assert_eq!(
            w.robot_pixel(&[0.0, 0.0, 0.0]).map(|v| v.round()),
            canvas.to_pixel([2.4, 0.0]).map(|v| v.round() as f32)
        );
    }

    #[test]
    fn the_ghost_arm_is_drawn_faintly_at_the_goal() {
        let cfg = ReacherConfig { ghost: true, image_size: 128, ..ReacherConfig::default() };
        let mut w = ReacherWorld::kinematic(cfg).unwrap();
        w.set_state(&[0.0, 0.0, 0.0], &[std::f32::consts::FRAC_PI_2, 0.0, 0.0]).unwrap();
        let img = render(&w);
        let canvas = ArmCanvas::new(&w.config().arm, 128);
        let [c, r] = canvas.to_pixel([0.0, 1.2]);
        assert_eq!(img[r as usize * 128 + c as usize], GHOST);
        assert_eq!(img.len(), 128 * 128);
        assert!(w.render(&mut [0; 10]).is_err());
    }
}
