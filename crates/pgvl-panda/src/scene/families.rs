//! Procedural scene families like MotionBenchMaker's and MπNets': a table with objects on it, a
//! table to reach under, bookshelves (small, tall, thin), an open box on a table, a cage, a
//! cubby and a dresser with a drawer open; each with its sizes and pose drawn within ranges from
//! a seed, in front of the arm (`+x`).

use pgvl_world::SplitMix64;

use super::{Region, Scene};
use crate::math::Vec3;
use crate::obstacle::Obstacle;

/// A procedural family of scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// A table 0.15-0.45 m high with two to five boxes and cylinders on it; the target just
    /// above the table among them.
    Table,
    /// A table 0.5-0.7 m high; the target under it.
    TableUnder,
    /// A bookshelf 0.6-0.9 m high with two or three shelves; the target in one of its cells.
    ShelfSmall,
    /// A bookshelf 1.2-1.6 m high with four or five shelves.
    ShelfTall,
    /// A small bookshelf 0.15-0.2 m deep.
    ShelfThin,
    /// An open box on a table; the target inside it.
    Box,
    /// A cage of bars about the target.
    Cage,
    /// A cabinet of two or three rows and columns of compartments on a plinth; the target in
    /// one of them.
    Cubby,
    /// A chest of drawers 0.6-0.9 m high, one drawer pulled out; the target inside it.
    Dresser,
}

impl Family {
    /// Every family, in `--help` order.
    pub const ALL: [Family; 9] = [
        Family::Table,
        Family::TableUnder,
        Family::ShelfSmall,
        Family::ShelfTall,
        Family::ShelfThin,
        Family::Box,
        Family::Cage,
        Family::Cubby,
        Family::Dresser,
    ];

    /// The family's name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Family::Table => "table",
            Family::TableUnder => "table_under",
            Family::ShelfSmall => "shelf_small",
            Family::ShelfTall => "shelf_tall",
            Family::ShelfThin => "shelf_thin",
            Family::Box => "box",
            Family::Cage => "cage",
            Family::Cubby => "cubby",
            Family::Dresser => "dresser",
        }
    }

    /// The family named `name`, if any.
    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The families named `names`, or the offending name (`[]` for none) and what was expected.
    pub fn parse_list(names: &[String]) -> Result<Vec<Family>, (String, String)> {
        let all: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
        if names.is_empty() {
            return Err(("[]".into(), format!("at least one of {}", all.join(", "))));
        }
        names
            .iter()
            .map(|n| Family::from_name(n).ok_or_else(|| (n.clone(), format!("one of {}", all.join(", ")))))
            .collect()
    }

    /// The scene of this family drawn from `seed`: the same seed, the same scene.
    pub fn generate(self, seed: u64) -> Scene {
        let mut rng = SplitMix64::new(seed);
        let mut d = Draw { rng: &mut rng };
        let (obstacles, target) = match self {
            Family::Table => table(&mut d),
            Family::TableUnder => table_under(&mut d),
            Family::ShelfSmall => shelf(&mut d, [0.6, 0.9], [2, 3], [0.25, 0.4]),
            Family::ShelfTall => shelf(&mut d, [1.2, 1.6], [4, 5], [0.25, 0.4]),
            Family::ShelfThin => shelf(&mut d, [0.6, 0.9], [2, 3], [0.15, 0.2]),
            Family::Box => open_box(&mut d),
            Family::Cage => cage(&mut d),
            Family::Cubby => cubby(&mut d),
            Family::Dresser => dresser(&mut d),
        };
        Scene { family: Some(self.name().to_string()), obstacles, target }
    }
}

/// Uniform draws from the scene's seed.
struct Draw<'a> {
    rng: &'a mut SplitMix64,
}

impl Draw<'_> {
    fn u(&mut self, [lo, hi]: [f64; 2]) -> f64 {
        lo + (hi - lo) * self.rng.uniform()
    }

    fn int(&mut self, [lo, hi]: [usize; 2]) -> usize {
        lo + self.rng.below((hi - lo + 1) as u64) as usize
    }
}

/// A frame on the floor: a position and a turn about `z`.
#[derive(Clone, Copy)]
struct Place {
    at: Vec3,
    yaw: f64,
}

impl Place {
    /// The point `local` of this frame in the base frame.
    fn point(&self, local: Vec3) -> Vec3 {
        let (s, c) = self.yaw.sin_cos();
        [
            self.at[0] + c * local[0] - s * local[1],
            self.at[1] + s * local[0] + c * local[1],
            self.at[2] + local[2],
        ]
    }

    fn quaternion(&self) -> [f64; 4] {
        let h = self.yaw / 2.0;
        [0.0, 0.0, h.sin(), h.cos()]
    }

    /// A box of half sides `half` about `local`, turned with the frame.
    fn cuboid(&self, local: Vec3, half: Vec3) -> Obstacle {
        Obstacle::Cuboid { centre: self.point(local), half_extents: half, orientation: self.quaternion() }
    }

    /// An upright cylinder about `local`.
    fn post(&self, local: Vec3, radius: f64, half_length: f64) -> Obstacle {
        Obstacle::Cylinder {
            centre: self.point(local),
            radius,
            half_length,
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// A table top `half` wide about `top` (its upper face at `top[2]`) on four legs.
fn table_top(p: &Place, half: [f64; 2], height: f64, out: &mut Vec<Obstacle>) {
    let t = 0.02;
    out.push(p.cuboid([0.0, 0.0, height - t], [half[0], half[1], t]));
    let leg = (height - 2.0 * t) / 2.0;
    for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        out.push(p.post([sx * (half[0] - 0.03), sy * (half[1] - 0.03), leg], 0.02, leg));
    }
}

/// A table in front of the arm, its top `height` high: its frame, half sides and obstacles.
fn a_table(d: &mut Draw, height: [f64; 2]) -> (Place, [f64; 2], f64, Vec<Obstacle>) {
    let p = Place { at: [d.u([0.5, 0.65]), d.u([-0.15, 0.15]), 0.0], yaw: d.u([-0.3, 0.3]) };
    let half = [d.u([0.2, 0.3]), d.u([0.3, 0.45])];
    let height = d.u(height);
    let mut out = Vec::new();
    table_top(&p, half, height, &mut out);
    (p, half, height, out)
}

fn table(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    let (p, half, height, mut out) = a_table(d, [0.15, 0.45]);
    // Objects on the table, clear of the middle, where the target is.
    for _ in 0..d.int([2, 5]) {
        let side = if d.rng.below(2) == 0 { -1.0 } else { 1.0 };
        let local = [d.u([-0.6, 0.6]) * half[0], side * d.u([0.15, 0.8]) * half[1], 0.0];
        let size = d.u([0.03, 0.06]);
        let tall = d.u([0.04, 0.1]);
        out.push(if d.rng.below(2) == 0 {
            p.cuboid([local[0], local[1], height + tall], [size, size, tall])
        } else {
            p.post([local[0], local[1], height + tall], size, tall)
        });
    }
    let target = Region { centre: p.point([0.0, 0.0, height + 0.12]), half_extents: [0.06, 0.06, 0.04] };
    (out, target)
}

fn table_under(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    let (p, _, height, out) = a_table(d, [0.5, 0.7]);
    let target = Region { centre: p.point([0.0, 0.0, height - 0.2]), half_extents: [0.06, 0.06, 0.04] };
    (out, target)
}

fn shelf(d: &mut Draw, height: [f64; 2], levels: [usize; 2], depth: [f64; 2]) -> (Vec<Obstacle>, Region) {
    // The shelf's frame: x its depth (its open side facing the arm), y its width.
    let depth = d.u(depth);
    let p = Place { at: [d.u([0.5, 0.6]) + depth / 2.0, d.u([-0.2, 0.2]), 0.0], yaw: d.u([-0.4, 0.4]) };
    let (width, height, levels) = (d.u([0.6, 1.0]), d.u(height), d.int(levels));
    let t = 0.01;
    let mut out = Vec::new();
    let (hd, hw) = (depth / 2.0, width / 2.0);
    // Sides, back, and `levels + 1` boards from the floor to the top.
    out.push(p.cuboid([0.0, -hw, height / 2.0], [hd, t, height / 2.0]));
    out.push(p.cuboid([0.0, hw, height / 2.0], [hd, t, height / 2.0]));
    out.push(p.cuboid([hd, 0.0, height / 2.0], [t, hw, height / 2.0]));
    let gap = height / levels as f64;
    for k in 0..=levels {
        out.push(p.cuboid([0.0, 0.0, (k as f64 * gap).max(t)], [hd, hw, t]));
    }
    // The target in a cell within the arm's reach (below 1 m), at its middle.
    let reachable: Vec<usize> = (0..levels).filter(|&k| (k as f64 + 0.5) * gap < 1.0).collect();
    let cell = reachable[d.rng.below(reachable.len() as u64) as usize];
    let y = d.u([-0.5, 0.5]) * (hw - 0.1);
    let z = (cell as f64 + 0.5) * gap;
    let target = Region { centre: p.point([0.0, y, z]), half_extents: [0.04, 0.04, (gap / 4.0).min(0.05)] };
    (out, target)
}

fn open_box(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    let p = Place { at: [d.u([0.5, 0.6]), d.u([-0.15, 0.15]), 0.0], yaw: d.u([-0.5, 0.5]) };
    let mut out = Vec::new();
    let height = d.u([0.2, 0.35]);
    table_top(&p, [0.3, 0.35], height, &mut out);
    let (hx, hy, wall) = (d.u([0.12, 0.17]), d.u([0.15, 0.2]), d.u([0.12, 0.2]));
    let t = 0.01;
    let base = height;
    out.push(p.cuboid([-hx, 0.0, base + wall / 2.0], [t, hy, wall / 2.0]));
    out.push(p.cuboid([hx, 0.0, base + wall / 2.0], [t, hy, wall / 2.0]));
    out.push(p.cuboid([0.0, -hy, base + wall / 2.0], [hx, t, wall / 2.0]));
    out.push(p.cuboid([0.0, hy, base + wall / 2.0], [hx, t, wall / 2.0]));
    let target = Region { centre: p.point([0.0, 0.0, base + 0.1]), half_extents: [0.04, 0.04, 0.03] };
    (out, target)
}

fn cage(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    let centre = [d.u([0.45, 0.6]), d.u([-0.15, 0.15]), d.u([0.3, 0.5])];
    let p = Place { at: centre, yaw: d.u([-0.5, 0.5]) };
    let h = d.u([0.15, 0.2]);
    let r = 0.01;
    let mut out = Vec::new();
    // Twelve bars along the edges of a cube of half side `h`.
    for a in [-1.0, 1.0] {
        for b in [-1.0, 1.0] {
            out.push(p.post([a * h, b * h, 0.0], r, h));
            out.push(p.cuboid([a * h, 0.0, b * h], [r, h, r]));
            out.push(p.cuboid([0.0, a * h, b * h], [h, r, r]));
        }
    }
    let target = Region { centre, half_extents: [0.04, 0.04, 0.04] };
    (out, target)
}

fn cubby(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    // As the shelf: x its depth (open towards the arm), y its width.
    let depth = d.u([0.25, 0.35]);
    let p = Place { at: [d.u([0.4, 0.5]) + depth / 2.0, d.u([-0.2, 0.2]), 0.0], yaw: d.u([-0.4, 0.4]) };
    let (width, base, height) = (d.u([0.6, 0.9]), d.u([0.2, 0.35]), d.u([0.45, 0.7]));
    // Compartments at least 0.22 m high and 0.28 m wide, room for the hand to reach in.
    let most = |size: f64, least: f64| ((size / least) as usize).clamp(2, 3);
    let (rows, cols) = (d.int([2, most(height, 0.22)]), d.int([2, most(width, 0.28)]));
    let t = 0.01;
    let (hd, hw) = (depth / 2.0, width / 2.0);
    let mut out = vec![p.cuboid([0.0, 0.0, base / 2.0], [hd, hw, base / 2.0])];
    let mid = base + height / 2.0;
    out.push(p.cuboid([0.0, -hw, mid], [hd, t, height / 2.0]));
    out.push(p.cuboid([0.0, hw, mid], [hd, t, height / 2.0]));
    out.push(p.cuboid([hd, 0.0, mid], [t, hw, height / 2.0]));
    let (gap, cell) = (height / rows as f64, width / cols as f64);
    for k in 1..=rows {
        out.push(p.cuboid([0.0, 0.0, base + k as f64 * gap], [hd, hw, t]));
    }
    for k in 1..cols {
        out.push(p.cuboid([0.0, -hw + k as f64 * cell, mid], [hd, t, height / 2.0]));
    }
    let (row, col) = (d.int([0, rows - 1]), d.int([0, cols - 1]));
    let y = -hw + (col as f64 + 0.5) * cell + d.u([-0.25, 0.25]) * (cell / 2.0 - 0.06);
    let z = base + (row as f64 + 0.5) * gap;
    // Nearer the open side than the back.
    let target =
        Region { centre: p.point([-hd / 3.0, y, z]), half_extents: [0.04, 0.04, (gap / 4.0).min(0.05)] };
    (out, target)
}

fn dresser(d: &mut Draw) -> (Vec<Obstacle>, Region) {
    // x its depth (the drawers open towards the arm, along -x), y its width.
    let depth = d.u([0.4, 0.5]);
    let p = Place { at: [d.u([0.65, 0.8]) + depth / 2.0, d.u([-0.15, 0.15]), 0.0], yaw: d.u([-0.3, 0.3]) };
    let (width, height) = (d.u([0.6, 0.9]), d.u([0.6, 0.9]));
    let (hd, hw, t) = (depth / 2.0, width / 2.0, 0.01);
    // The open drawer's slot: `z0` to `z0 + slot`, below the top.
    let slot = d.u([0.12, 0.18]);
    let z0 = d.u([0.25, height - slot - 0.1]);
    let mut out = vec![
        p.cuboid([0.0, 0.0, z0 / 2.0], [hd, hw, z0 / 2.0]),
        p.cuboid([0.0, 0.0, (z0 + slot + height) / 2.0], [hd, hw, (height - z0 - slot) / 2.0]),
    ];
    let zs = z0 + slot / 2.0;
    out.push(p.cuboid([0.0, -hw + t, zs], [hd, t, slot / 2.0]));
    out.push(p.cuboid([0.0, hw - t, zs], [hd, t, slot / 2.0]));
    out.push(p.cuboid([hd - t, 0.0, zs], [t, hw, slot / 2.0]));
    // The drawer, pulled out by `pulled`: its front, bottom, sides and back.
    let pulled = d.u([0.2, 0.3]);
    let inner = hw - 3.0 * t;
    let (front, length) = (-hd - pulled, 2.0 * hd - 0.05);
    let (xc, wall) = (front + length / 2.0, slot - 0.03);
    out.push(p.cuboid([front, 0.0, zs], [t, hw, slot / 2.0]));
    out.push(p.cuboid([xc, 0.0, z0 + t], [length / 2.0, inner, t]));
    out.push(p.cuboid([xc, -inner, z0 + wall / 2.0], [length / 2.0, t, wall / 2.0]));
    out.push(p.cuboid([xc, inner, z0 + wall / 2.0], [length / 2.0, t, wall / 2.0]));
    out.push(p.cuboid([front + length, 0.0, z0 + wall / 2.0], [t, inner, wall / 2.0]));
    // The target in the part of the drawer outside the chest.
    let y = d.u([-1.0, 1.0]) * (inner - 0.1);
    let target = Region {
        centre: p.point([-hd - pulled / 2.0, y, z0 + 2.0 * t + 0.05]),
        half_extents: [0.04, 0.04, 0.03],
    };
    (out, target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_family_draws_valid_scenes_the_same_from_the_same_seed() {
        for f in Family::ALL {
            assert_eq!(Family::from_name(f.name()), Some(f));
            let a = f.generate(7);
            assert_eq!(a.to_json(), f.generate(7).to_json(), "{f:?}");
            assert_ne!(a.to_json(), f.generate(8).to_json(), "{f:?}");
            a.validate("test").unwrap();
            assert!(a.obstacles.len() >= 5, "{f:?}");
            // The target is free: no obstacle reaches into it.
            let corner = |i: usize| {
                let t = &a.target;
                [0, 1, 2].map(|k| {
                    t.centre[k] + if i >> k & 1 == 1 { t.half_extents[k] } else { -t.half_extents[k] }
                })
            };
            for o in &a.obstacles {
                let s = o.shape();
                for i in 0..8 {
                    assert!(s.signed_distance(corner(i)) > 0.0, "{f:?}: {o:?} reaches the target");
                }
                assert!(s.signed_distance(a.target.centre) > 0.02, "{f:?}: {o:?}");
            }
        }
        assert_eq!(Family::from_name("kitchen"), None);
    }
}
