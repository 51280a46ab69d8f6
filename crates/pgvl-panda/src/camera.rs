//! A headless depth camera: a pinhole camera whose rays are cast against a scene's obstacles
//! (exact ray-box, ray-cylinder and ray-ball intersections) and the Panda's fine spheres (the
//! sphere tree culls the rays that miss a link), giving a depth image in metres, each pixel's
//! segment label (which link or obstacle it sees), the point cloud of the same rays, and an
//! RGB-shaded view to look at.
//!
//! Depth is measured along the camera's optical axis (as depth cameras report it), in metres;
//! a pixel that sees nothing within `far` holds `far`. Pixels run row by row from the top left.

use serde::{Deserialize, Serialize};

use crate::kinematics::{DOF, Frames, forward_open};
use crate::math::{Vec3, add, dot, norm, scale, sub};
use crate::obstacle::{Obstacle, Shape, ShapeKind};
use crate::spheres::{COARSE, FINE, LINK_NODES, MID, Sphere};

/// A pinhole camera looking from `eye` at `target`, `up` upwards in the image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Where it is (metres, base frame).
    pub eye: Vec3,
    /// The point at the image's centre.
    pub target: Vec3,
    /// The direction that is up in the image.
    pub up: Vec3,
    /// The vertical field of view (degrees).
    pub fov_deg: f64,
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// The farthest depth seen (metres); what a pixel that sees nothing holds.
    pub far: f64,
}

impl Default for Camera {
    /// 64×64, 60° vertical, over the arm's right shoulder, looking at the workspace in front
    /// of it (where every scene family puts its objects and opens towards the arm).
    fn default() -> Self {
        Self {
            eye: [-0.7, -0.9, 1.5],
            target: [0.55, 0.0, 0.35],
            up: [0.0, 0.0, 1.0],
            fov_deg: 60.0,
            width: 64,
            height: 64,
            far: 4.0,
        }
    }
}

/// What a pixel sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Label {
    /// Nothing within the far plane.
    None,
    /// A link of the arm (an index into [`LINKS`](crate::spheres::LINKS)).
    Robot(u8),
    /// An obstacle (its index in the scene).
    Obstacle(u16),
}

/// A depth image with its labels.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// Depth along the optical axis (metres), row by row; `far` where nothing is seen.
    pub depth: Vec<f32>,
    /// What each pixel sees.
    pub labels: Vec<Label>,
    /// The camera's far plane.
    pub far: f32,
}

/// A camera that cannot be used: the field and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("camera `{field}` = {value}: expected {expected}")]
pub struct CameraError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: String,
    /// What it must be.
    pub expected: &'static str,
}

impl Camera {
    /// Checks the settings: finite points, `eye` away from `target`, `up` not along the view,
    /// a field of view within (0°, 170°], 1 to 4,096 pixels a side, `far` > 0.
    pub fn validate(&self) -> Result<(), CameraError> {
        let bad = |field, value: String, expected| Err(CameraError { field, value, expected });
        for (field, p) in [("eye", self.eye), ("target", self.target), ("up", self.up)] {
            if !p.iter().all(|v| v.is_finite()) {
                return bad(field, format!("{p:?}"), "three finite coordinates");
            }
        }
        let view = sub(self.target, self.eye);
        if norm(view) < 1e-6 {
            return bad("target", format!("{:?}", self.target), "a point away from `eye`");
        }
        if norm(cross(view, self.up)) < 1e-6 * norm(view) * norm(self.up).max(1e-300) {
            return bad("up", format!("{:?}", self.up), "a direction not along the view");
        }
        if !(self.fov_deg > 0.0 && self.fov_deg <= 170.0) {
            return bad("fov_deg", self.fov_deg.to_string(), "a field of view in (0, 170] degrees");
        }
        for (field, n) in [("width", self.width), ("height", self.height)] {
            if !(1..=4096).contains(&n) {
                return bad(field, n.to_string(), "1 to 4096 pixels");
            }
        }
        if !(self.far.is_finite() && self.far > 0.0) {
            return bad("far", self.far.to_string(), "a finite distance > 0 (metres)");
        }
        Ok(())
    }

    /// The camera's axes and focal length, for its rays.
    fn pinhole(&self) -> Pinhole {
        let forward = unit(sub(self.target, self.eye));
        let right = unit(cross(forward, self.up));
        let down = cross(forward, right);
        let focal = 0.5 * self.height as f64 / (0.5 * self.fov_deg.to_radians()).tan();
        Pinhole { axes: [right, down, forward], focal, size: [self.width, self.height] }
    }

    /// The ray of pixel (`row`, `col`) through its centre: a unit direction, and the cosine to
    /// the optical axis (depth = distance along the ray × the cosine).
    pub fn ray(&self, row: usize, col: usize) -> (Vec3, f64) {
        self.pinhole().ray(row, col)
    }

    /// Where point `p` (base frame) appears in the image: `(column, row)` with pixel centres at
    /// whole numbers (the top left pixel's centre is `(0, 0)`); `None` when `p` is not in front
    /// of the camera. Call [`Camera::validate`] first.
    pub fn project(&self, p: Vec3) -> Option<[f64; 2]> {
        let pinhole = self.pinhole();
        let [right, down, forward] = pinhole.axes;
        let d = sub(p, self.eye);
        let z = dot(d, forward);
        if z <= 0.0 {
            return None;
        }
        let [w, h] = pinhole.size.map(|s| s as f64);
        Some([
            pinhole.focal * dot(d, right) / z + 0.5 * w - 0.5,
            pinhole.focal * dot(d, down) / z + 0.5 * h - 0.5,
        ])
    }

    /// The depth image of the arm at `q` (fingers `opening` from the middle) among `obstacles`
    /// (each validated first; see [`Obstacle::validate`]). Call [`Camera::validate`] first.
    pub fn depth(&self, obstacles: &[Obstacle], q: &[f64; DOF], opening: f64) -> DepthImage {
        let shapes: Vec<Shape> = obstacles.iter().map(Obstacle::shape).collect();
        let frames = forward_open(q, opening);
        let n = self.width * self.height;
        let (mut depth, mut labels) = (vec![self.far as f32; n], vec![Label::None; n]);
        let pinhole = self.pinhole();
        for row in 0..self.height {
            for col in 0..self.width {
                let (dir, cos) = pinhole.ray(row, col);
                let mut best = (self.far / cos, Label::None);
                for (i, s) in shapes.iter().enumerate() {
                    if let Some(t) = ray_shape(s, self.eye, dir)
                        && t < best.0
                    {
                        best = (t, Label::Obstacle(i as u16));
                    }
                }
                if let Some((t, link)) = ray_robot(&frames, self.eye, dir, best.0) {
                    best = (t, Label::Robot(link as u8));
                }
                let k = row * self.width + col;
                if best.1 != Label::None {
                    depth[k] = (best.0 * cos) as f32;
                    labels[k] = best.1;
                }
            }
        }
        DepthImage { width: self.width, height: self.height, depth, labels, far: self.far as f32 }
    }

    /// The points the image's rays hit (base frame), each with its label: what a depth camera's
    /// point cloud holds, segmented.
    pub fn point_cloud(&self, image: &DepthImage) -> Vec<(Vec3, Label)> {
        let mut out = Vec::new();
        let pinhole = self.pinhole();
        for row in 0..image.height {
            for col in 0..image.width {
                let k = row * image.width + col;
                if image.labels[k] == Label::None {
                    continue;
                }
                let (dir, cos) = pinhole.ray(row, col);
                out.push((add(self.eye, scale(dir, f64::from(image.depth[k]) / cos)), image.labels[k]));
            }
        }
        out
    }
}

impl DepthImage {
    /// The depth scaled to 0-1 over `[0, far]` (1: nothing seen).
    pub fn normalised(&self) -> Vec<f32> {
        self.depth.iter().map(|d| d / self.far).collect()
    }

    /// An RGB view to look at, row by row: the arm in orange, obstacles in blue-grey shades by
    /// index, nothing in white; nearer is brighter.
    pub fn shaded(&self) -> Vec<[u8; 3]> {
        self.depth
            .iter()
            .zip(&self.labels)
            .map(|(&d, l)| {
                let light = 1.0 - 0.6 * (d / self.far).clamp(0.0, 1.0);
                let base: [f32; 3] = match l {
                    Label::None => return [255, 255, 255],
                    Label::Robot(_) => [1.0, 0.55, 0.1],
                    Label::Obstacle(i) => {
                        let k = f32::from(*i % 4) * 0.1;
                        [0.45 + k, 0.55 + k, 0.75]
                    }
                };
                base.map(|c| (255.0 * (c * light).clamp(0.0, 1.0)) as u8)
            })
            .collect()
    }
}

/// A camera's axes (right, down, forward: unit, base frame), focal length (pixels) and size.
struct Pinhole {
    axes: [Vec3; 3],
    focal: f64,
    size: [usize; 2],
}

impl Pinhole {
    /// See [`Camera::ray`].
    fn ray(&self, row: usize, col: usize) -> (Vec3, f64) {
        let [right, down, forward] = self.axes;
        let x = col as f64 + 0.5 - 0.5 * self.size[0] as f64;
        let y = row as f64 + 0.5 - 0.5 * self.size[1] as f64;
        let d = add(add(scale(forward, self.focal), scale(right, x)), scale(down, y));
        let dir = unit(d);
        (dir, dot(dir, forward))
    }
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn unit(a: Vec3) -> Vec3 {
    scale(a, 1.0 / norm(a))
}

/// The nearest `t > 0` where the ray `o + t d` (`d` unit) enters the ball, or `None`.
fn ray_ball(c: Vec3, r: f64, o: Vec3, d: Vec3) -> Option<f64> {
    let oc = sub(o, c);
    let b = dot(oc, d);
    let disc = b * b - (dot(oc, oc) - r * r);
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t = if -b - s > 0.0 { -b - s } else { -b + s };
    (t > 0.0).then_some(t)
}

/// The nearest `t > 0` where the ray meets the shape's surface.
fn ray_shape(shape: &Shape, o: Vec3, d: Vec3) -> Option<f64> {
    // In the shape's frame (a rotation keeps `d` unit and `t` the same).
    let lo = shape.pose.unapply(o);
    let ld = shape.pose.unrotate(d);
    match shape.kind {
        ShapeKind::Sphere(r) => ray_ball([0.0; 3], r, lo, ld),
        ShapeKind::Cuboid(h) => {
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            for i in 0..3 {
                if ld[i].abs() < 1e-300 {
                    if lo[i].abs() > h[i] {
                        return None;
                    }
                    continue;
                }
                let (a, b) = ((-h[i] - lo[i]) / ld[i], (h[i] - lo[i]) / ld[i]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            if t0 > t1 || t1 <= 0.0 {
                return None;
            }
            Some(if t0 > 0.0 { t0 } else { t1 })
        }
        ShapeKind::Cylinder(r, h) => {
            let mut best: Option<f64> = None;
            let mut keep = |t: f64| {
                if t > 0.0 && best.is_none_or(|b| t < b) {
                    best = Some(t);
                }
            };
            // The side: x² + y² = r² with |z| <= h.
            let a = ld[0] * ld[0] + ld[1] * ld[1];
            if a > 1e-300 {
                let b = lo[0] * ld[0] + lo[1] * ld[1];
                let c = lo[0] * lo[0] + lo[1] * lo[1] - r * r;
                let disc = b * b - a * c;
                if disc >= 0.0 {
                    let s = disc.sqrt();
                    for t in [(-b - s) / a, (-b + s) / a] {
                        if (lo[2] + t * ld[2]).abs() <= h {
                            keep(t);
                        }
                    }
                }
            }
            // The caps: z = ±h with x² + y² <= r².
            if ld[2].abs() > 1e-300 {
                for z in [-h, h] {
                    let t = (z - lo[2]) / ld[2];
                    let (x, y) = (lo[0] + t * ld[0], lo[1] + t * ld[1]);
                    if x * x + y * y <= r * r {
                        keep(t);
                    }
                }
            }
            best
        }
    }
}

/// The nearest fine sphere of the arm the ray meets before `limit`, and its link (an index into
/// [`LINKS`](crate::spheres::LINKS)); a node whose sphere the ray misses, or meets only beyond the best so far, is
/// passed over with its children.
fn ray_robot(frames: &Frames, o: Vec3, d: Vec3, limit: f64) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    let mut bound = limit;
    let enters = |s: &Sphere, bound: f64| -> Option<f64> {
        let c = frames[s.link as usize].apply(s.centre);
        let oc = sub(o, c);
        // Inside the node's sphere: its children may be anywhere ahead.
        if dot(oc, oc) <= s.radius * s.radius {
            return Some(0.0);
        }
        ray_ball(c, s.radius, o, d).filter(|&t| t < bound)
    };
    for (k, link) in LINK_NODES.iter().enumerate() {
        if enters(&link.sphere, bound).is_none() {
            continue;
        }
        for mid in &MID[link.children.clone()] {
            if enters(&mid.sphere, bound).is_none() {
                continue;
            }
            for coarse in &COARSE[mid.children.clone()] {
                if enters(&coarse.sphere, bound).is_none() {
                    continue;
                }
                for s in &FINE[coarse.children.clone()] {
                    let c = frames[s.link as usize].apply(s.centre);
                    if let Some(t) = ray_ball(c, s.radius, o, d)
                        && t < bound
                    {
                        bound = t;
                        best = Some((t, k));
                    }
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::JOINT_LIMITS;
    use crate::scene::READY;
    use crate::spheres::LINKS;

    #[test]
    fn a_point_on_a_pixels_ray_projects_onto_that_pixel() {
        let camera = Camera { width: 48, height: 32, ..Camera::default() };
        camera.validate().unwrap();
        for (row, col) in [(0, 0), (5, 40), (31, 47), (16, 24)] {
            let (dir, _) = camera.ray(row, col);
            let [c, r] = camera.project(add(camera.eye, scale(dir, 1.7))).unwrap();
            assert!((c - col as f64).abs() < 1e-9 && (r - row as f64).abs() < 1e-9, "{row} {col}: {r} {c}");
        }
        assert!(camera.project(sub(camera.eye, sub(camera.target, camera.eye))).is_none());
    }

    #[test]
    fn rays_hit_each_shape_where_the_geometry_says() {
        let o = [0.0, 0.0, 0.0];
        let x = [1.0, 0.0, 0.0];
        let ball = Obstacle::Sphere { centre: [2.0, 0.0, 0.0], radius: 0.5 }.shape();
        assert!((ray_shape(&ball, o, x).unwrap() - 1.5).abs() < 1e-12);
        let turned = Obstacle::Cuboid {
            centre: [2.0, 0.0, 0.0],
            half_extents: [0.5, 0.2, 0.2],
            orientation: [0.0, 0.0, std::f64::consts::FRAC_PI_4.sin(), std::f64::consts::FRAC_PI_4.cos()],
        }
        .shape();
        // Turned a quarter about z: its 0.2 half side faces the ray.
        assert!((ray_shape(&turned, o, x).unwrap() - 1.8).abs() < 1e-12);
        let cyl = Obstacle::Cylinder {
            centre: [2.0, 0.0, 0.0],
            radius: 0.3,
            half_length: 1.0,
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
        .shape();
        assert!((ray_shape(&cyl, o, x).unwrap() - 1.7).abs() < 1e-12);
        // Down the axis onto the cap.
        assert!((ray_shape(&cyl, [2.0, 0.0, 3.0], [0.0, 0.0, -1.0]).unwrap() - 2.0).abs() < 1e-12);
        assert!(ray_shape(&cyl, o, [0.0, 1.0, 0.0]).is_none());
        // From inside: where the ray leaves.
        assert!((ray_shape(&ball, [2.0, 0.0, 0.0], x).unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_image_sees_the_arm_and_a_wall_behind_it_at_their_depths() {
        let cam = Camera::default();
        cam.validate().unwrap();
        // A wall beyond the arm, across the view.
        let wall = Obstacle::Cuboid {
            centre: [1.2, 0.6, 0.5],
            half_extents: [0.02, 2.0, 2.0],
            orientation: [0.0, 0.0, 0.5f64.sin(), 0.5f64.cos()],
        };
        let img = cam.depth(std::slice::from_ref(&wall), &READY, 0.04);
        let robot = img.labels.iter().filter(|l| matches!(l, Label::Robot(_))).count();
        let walls = img.labels.iter().filter(|l| **l == Label::Obstacle(0)).count();
        assert!(robot > 50 && walls > 500, "{robot} robot pixels, {walls} wall pixels");
        // Each point of the cloud lies on what it is labelled with.
        let frames = forward_open(&READY, 0.04);
        for (p, l) in cam.point_cloud(&img) {
            match l {
                Label::Obstacle(_) => assert!(wall.shape().signed_distance(p).abs() < 1e-5, "{p:?}"),
                Label::Robot(k) => {
                    let on = FINE
                        .iter()
                        .filter(|s| s.link == LINKS[k as usize])
                        .map(|s| norm(sub(p, frames[s.link as usize].apply(s.centre))) - s.radius)
                        .fold(f64::INFINITY, f64::min);
                    assert!(on.abs() < 1e-5, "{p:?} {on}");
                }
                Label::None => unreachable!(),
            }
        }
        // Shaded and normalised views have a value per pixel.
        assert_eq!(img.shaded().len(), 64 * 64);
        assert!(img.normalised().iter().all(|v| (0.0..=1.0).contains(v)));
        // The arm elsewhere gives another image.
        let mut q = READY;
        q[0] = JOINT_LIMITS[0][1] - 0.1;
        assert_ne!(cam.depth(&[wall], &q, 0.04).depth, img.depth);
    }

    #[test]
    fn bad_cameras_name_their_field() {
        let c = Camera { fov_deg: 0.0, ..Camera::default() };
        assert_eq!(c.validate().unwrap_err().field, "fov_deg");
        let c = Camera { up: [-0.7 - 0.55, -0.9, 1.5 - 0.35], ..Camera::default() };
        assert_eq!(c.validate().unwrap_err().field, "up");
        let c = Camera { width: 0, ..Camera::default() };
        assert_eq!(c.validate().unwrap_err().field, "width");
    }
}
