//! The point robot in a planar grid (paper Section III-A).

use serde::{Deserialize, Serialize};

use crate::{Bounds, Layout, Result, SplitMix64, Step, World, WorldError, WorldSpec};

/// Pixel value of empty cells.
pub const BACKGROUND: u8 = 0;
/// Pixel value of the goal square.
pub const GOAL: u8 = 127;
/// Pixel value of the robot square, drawn over the goal.
pub const ROBOT: u8 = 255;
/// Pixel value of blocked cells, under the goal and robot squares.
pub const BLOCKED: u8 = 64;

/// Rectangles of blocked cells (beyond the paper, whose grid has none). With `count = [0, 0]`
/// (the default) the world is the paper's and `y` is the goal alone; otherwise `y` is the goal
/// followed by `count[1]` slots of `(column, row, width, height, present)` (the rectangle's
/// lowest cell and its size in cells), the unused slots all zeros, so every `y` has the same
/// length. A robot whose centre enters a blocked cell has collided ([`Step::collided`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridObstacleConfig {
    /// Rectangles per episode, `[min, max]`; `max` is also the number of slots in `y`.
    pub count: [usize; 2],
    /// Side lengths in cells, `[min, max]`, drawn for width and height independently.
    pub size: [usize; 2],
    /// Keep only episodes whose diagonal-first path (diagonal moves while both coordinates
    /// differ, then straight) from start to goal crosses a blocked cell.
    pub detour: bool,
}

impl Default for GridObstacleConfig {
    fn default() -> Self {
        Self { count: [0, 0], size: [3, 8], detour: false }
    }
}

/// Most rectangle slots a grid's `y` may carry.
pub const MAX_GRID_OBSTACLES: usize = 16;

impl GridObstacleConfig {
    /// Whether every field has its default (no obstacles).
    pub fn is_unset(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the grid has obstacles at all.
    pub fn enabled(&self) -> bool {
        self.count[1] > 0
    }
}

/// Draws before [`GridWorld::reset`] gives up on finding a free start and goal.
const MAX_DRAWS: usize = 100_000;

/// The grid world's parameters. The defaults are the paper's: a 32×32 grid, 5×5 robot and
/// goal squares centred on cells in `[2, 29]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Cells per side; the image is `size × size` pixels, one pixel per cell.
    pub size: usize,
    /// Side of the robot and goal squares in cells (odd, so that a square has a centre cell).
    pub square: usize,
    /// Cells kept free between the grid's border and any square centre: centres lie in
    /// `[margin, size - 1 - margin]`. At least `square / 2`, so squares never leave the image.
    pub margin: usize,
    /// Blocked rectangles (none by default, as in the paper). Left out of the saved
    /// config when unset, so that datasets of the paper's world keep their bytes.
    #[serde(skip_serializing_if = "GridObstacleConfig::is_unset")]
    pub obstacles: GridObstacleConfig,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self { size: 32, square: 5, margin: 2, obstacles: GridObstacleConfig::default() }
    }
}

impl GridConfig {
    /// Checks that the fields describe a usable world.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, value: usize, expected: String| WorldError::InvalidConfig {
            world: "grid",
            field,
            value: value.to_string(),
            expected,
        };
        if self.square == 0 || self.square.is_multiple_of(2) {
            return Err(bad("square", self.square, "expected an odd number of cells ≥ 1".into()));
        }
        if self.margin < self.square / 2 {
            return Err(bad(
                "margin",
                self.margin,
                format!("expected at least square / 2 = {} so squares stay inside the grid", self.square / 2),
            ));
        }
        if self.size > 4096 {
            return Err(bad("size", self.size, "expected at most 4096 cells".into()));
        }
        let least = self.margin.saturating_mul(2).saturating_add(2);
        if self.size < least {
            return Err(bad(
                "size",
                self.size,
                format!("expected at least 2 * margin + 2 = {least} so that start and goal can differ"),
            ));
        }
        let o = &self.obstacles;
        let text = |v: [usize; 2]| format!("{v:?}");
        if o.count[0] > o.count[1] || o.count[1] > MAX_GRID_OBSTACLES {
            return Err(WorldError::InvalidConfig {
                world: "grid",
                field: "obstacles.count",
                value: text(o.count),
                expected: format!("[min, max] with min <= max <= {MAX_GRID_OBSTACLES}"),
            });
        }
        if o.size[0] == 0 || o.size[0] > o.size[1] || o.size[1] > self.size {
            return Err(WorldError::InvalidConfig {
                world: "grid",
                field: "obstacles.size",
                value: text(o.size),
                expected: format!("[min, max] cells with 1 <= min <= max <= size ({})", self.size),
            });
        }
        Ok(())
    }

    /// Length of `y`: the goal cell, then five values per rectangle slot.
    pub fn env_dim(&self) -> usize {
        2 + 5 * self.obstacles.count[1]
    }

    /// The smallest valid centre coordinate.
    pub fn lo(&self) -> i32 {
        self.margin as i32
    }

    /// The largest valid centre coordinate.
    pub fn hi(&self) -> i32 {
        (self.size - 1 - self.margin) as i32
    }
}

/// The grid world: `x` is the robot's centre cell `[column, row]`, `y` the goal's centre cell
/// `[column, row]`, `u ∈ {-1, 0, 1}²` a move to one of the eight neighbouring cells, or
/// `(0, 0)` to stay. A move that would put the robot's centre outside `[margin, size - 1 -
/// margin]` on either axis is refused: the robot stays where it is ([`Step::refused`]).
/// The image is `size × size`, `image[row][column]`: background 0, goal square 127, robot
/// square 255 drawn over the goal.
#[derive(Debug, Clone)]
pub struct GridWorld {
    config: GridConfig,
    robot: [i32; 2],
    goal: [i32; 2],
    /// Blocked rectangles as `[column, row, width, height]`.
    rects: Vec<[i32; 4]>,
}

impl GridWorld {
    /// The world's name in datasets and checkpoints (`WorldSpec::name`).
    pub const NAME: &'static str = "grid";

    /// A world with the given parameters, robot and goal at the lowest valid cell until reset.
    pub fn new(config: GridConfig) -> Result<Self> {
        config.validate()?;
        let lo = config.lo();
        let mut w = Self { config, robot: [lo, lo], goal: [lo, lo], rects: Vec::new() };
        if w.config.obstacles.enabled() {
            // Ranges that leave too few free episodes fail here, not in `reset`.
            let mut rng = SplitMix64::new(0);
            if let Err((found, draws)) = crate::world::probe_draws(|b| w.draw_free_episode(&mut rng, b)) {
                return Err(WorldError::InvalidConfig {
                    world: "grid",
                    field: "obstacles",
                    value: format!("{:?}", w.config.obstacles),
                    expected: format!(
                        "ranges that leave a free start and goal in at least one draw of {} ({found} of {} \
                         episodes found in {draws} draws)",
                        crate::world::MIN_ONE_IN,
                        crate::world::PROBE_EPISODES
                    ),
                });
            }
            w.rects.clear();
            w.robot = [lo, lo];
            w.goal = [lo, lo];
        }
        Ok(w)
    }

    /// The blocked rectangles of the current episode, as `[column, row, width, height]`.
    pub fn obstacles(&self) -> &[[i32; 4]] {
        &self.rects
    }

    /// Whether `cell` lies in a blocked rectangle.
    pub fn blocked(&self, cell: [i32; 2]) -> bool {
        self.rects
            .iter()
            .any(|r| (r[0]..r[0] + r[2]).contains(&cell[0]) && (r[1]..r[1] + r[3]).contains(&cell[1]))
    }

    fn draw_rects(&mut self, rng: &mut SplitMix64) {
        let o = &self.config.obstacles;
        let (lo, hi) = (i64::from(self.config.lo()), i64::from(self.config.hi()));
        let n = o.count[0] + rng.below((o.count[1] - o.count[0] + 1) as u64) as usize;
        let side = |rng: &mut SplitMix64| rng.range_inclusive(o.size[0] as i64, o.size[1] as i64) as i32;
        self.rects = (0..n)
            .map(|_| {
                let (w, h) = (side(rng), side(rng));
                let (c, r) = (rng.range_inclusive(lo, hi) as i32, rng.range_inclusive(lo, hi) as i32);
                // Kept within the valid cells.
                let (w, h) = (w.min(hi as i32 - c + 1), h.min(hi as i32 - r + 1));
                [c, r, w, h]
            })
            .collect();
    }

    /// Whether the diagonal-first path from the robot to the goal crosses a blocked cell.
    fn straight_path_blocked(&self) -> bool {
        let mut c = self.robot;
        while c != self.goal {
            c = [c[0] + (self.goal[0] - c[0]).signum(), c[1] + (self.goal[1] - c[1]).signum()];
            if self.blocked(c) {
                return true;
            }
        }
        false
    }

    /// Draws rectangles, goal and start until start and goal are free and apart (and, with
    /// `detour`, the straight path between them is blocked), at most `budget` times: the draws
    /// used, or `None` if none qualified.
    fn draw_free_episode(&mut self, rng: &mut SplitMix64, budget: usize) -> Option<usize> {
        for n in 1..=budget {
            self.draw_rects(rng);
            self.goal = self.random_cell(rng);
            self.robot = self.random_cell(rng);
            if self.robot == self.goal || self.blocked(self.robot) || self.blocked(self.goal) {
                continue;
            }
            if self.config.obstacles.detour && !self.straight_path_blocked() {
                continue;
            }
            return Some(n);
        }
        None
    }

    /// The world's parameters.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// The robot's centre cell `[column, row]`.
    pub fn robot(&self) -> [i32; 2] {
        self.robot
    }

    /// The goal's centre cell `[column, row]`.
    pub fn goal(&self) -> [i32; 2] {
        self.goal
    }

    fn random_cell(&self, rng: &mut SplitMix64) -> [i32; 2] {
        let (lo, hi) = (i64::from(self.config.lo()), i64::from(self.config.hi()));
        [rng.range_inclusive(lo, hi) as i32, rng.range_inclusive(lo, hi) as i32]
    }

    fn cell_from(&self, what: &'static str, v: &[f32]) -> Result<[i32; 2]> {
        if v.len() != 2 {
            return Err(WorldError::Shape { what, expected: 2, got: v.len() });
        }
        let (lo, hi) = (self.config.lo(), self.config.hi());
        let mut cell = [0; 2];
        for (i, (&c, out)) in v.iter().zip(&mut cell).enumerate() {
            if c.fract() != 0.0 || !(lo as f32..=hi as f32).contains(&c) {
                return Err(WorldError::OutOfRange {
                    what,
                    index: i,
                    value: c,
                    expected: format!("an integer cell in [{lo}, {hi}]"),
                });
            }
            *out = c as i32;
        }
        Ok(cell)
    }

    fn fill_square(&self, image: &mut [u8], centre: [i32; 2], value: u8) {
        let (size, half) = (self.config.size, (self.config.square / 2) as i32);
        for row in centre[1] - half..=centre[1] + half {
            let start = row as usize * size + (centre[0] - half) as usize;
            image[start..start + self.config.square].fill(value);
        }
    }
}

impl World for GridWorld {
    fn spec(&self) -> WorldSpec {
        WorldSpec {
            name: Self::NAME,
            state_dim: 2,
            env_dim: self.config.env_dim(),
            action_dim: 2,
            image_height: self.config.size,
            image_width: self.config.size,
            discrete_actions: true,
        }
    }

    /// Start and goal uniform over the valid cells, redrawn until they differ, so that every
    /// episode has at least one step.
    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = SplitMix64::new(seed);
        if self.config.obstacles.enabled() {
            // The constructor found one valid draw; ranges that leave very few fail here.
            if self.draw_free_episode(&mut rng, MAX_DRAWS).is_none() {
                return Err(WorldError::InvalidConfig {
                    world: "grid",
                    field: "obstacles",
                    value: format!("{:?}", self.config.obstacles),
                    expected: format!(
                        "ranges that leave a free start and goal (none in {MAX_DRAWS} draws for episode seed {seed})"
                    ),
                });
            }
            return Ok(());
        }
        self.goal = self.random_cell(&mut rng);
        loop {
            self.robot = self.random_cell(&mut rng);
            if self.robot != self.goal {
                break;
            }
        }
        Ok(())
    }

    fn sample_scene(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        if self.config.obstacles.enabled() {
            self.draw_rects(&mut rng);
        }
        self.goal = self.random_cell(&mut rng);
        self.robot = self.random_cell(&mut rng);
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        let dy = self.config.env_dim();
        if y.len() != dy {
            return Err(WorldError::Shape { what: "y", expected: dy, got: y.len() });
        }
        let robot = self.cell_from("x", x)?;
        let goal = self.cell_from("y", &y[..2])?;
        let size = self.config.size as f32;
        let mut rects = Vec::new();
        for (k, slot) in y[2..].chunks_exact(5).enumerate() {
            let at = 2 + 5 * k;
            match slot[4] {
                0.0 => {}
                1.0 => {
                    for (i, &v) in slot[..4].iter().enumerate() {
                        let lowest = if i < 2 { 0.0 } else { 1.0 };
                        if v.fract() != 0.0 || !(lowest..=size).contains(&v) {
                            return Err(WorldError::OutOfRange {
                                what: "y",
                                index: at + i,
                                value: v,
                                expected: format!(
                                    "a rectangle's {} as a whole number of cells in [{lowest}, {size}]",
                                    ["column", "row", "width", "height"][i]
                                ),
                            });
                        }
                    }
                    rects.push([slot[0] as i32, slot[1] as i32, slot[2] as i32, slot[3] as i32]);
                }
                v => {
                    return Err(WorldError::OutOfRange {
                        what: "y",
                        index: at + 4,
                        value: v,
                        expected: "a rectangle slot's present flag, 0 or 1".into(),
                    });
                }
            }
        }
        self.robot = robot;
        self.goal = goal;
        self.rects = rects;
        Ok(())
    }

    fn x(&self) -> Vec<f32> {
        vec![self.robot[0] as f32, self.robot[1] as f32]
    }

    fn y(&self) -> Vec<f32> {
        let mut y = vec![self.goal[0] as f32, self.goal[1] as f32];
        for k in 0..self.config.obstacles.count[1] {
            match self.rects.get(k) {
                Some(r) => y.extend([r[0] as f32, r[1] as f32, r[2] as f32, r[3] as f32, 1.0]),
                None => y.extend([0.0; 5]),
            }
        }
        y
    }

    /// Each component of `u` must be exactly -1, 0 or 1.
    fn step(&mut self, u: &[f32]) -> Result<Step> {
        if u.len() != 2 {
            return Err(WorldError::Shape { what: "u", expected: 2, got: u.len() });
        }
        let mut next = self.robot;
        for (i, (&c, n)) in u.iter().zip(&mut next).enumerate() {
            if c != -1.0 && c != 0.0 && c != 1.0 {
                return Err(WorldError::OutOfRange {
                    what: "u",
                    index: i,
                    value: c,
                    expected: "one of -1, 0, 1".into(),
                });
            }
            *n += c as i32;
        }
        let (lo, hi) = (self.config.lo(), self.config.hi());
        let refused = next.iter().any(|c| !(lo..=hi).contains(c));
        if !refused {
            self.robot = next;
        }
        let collided = !refused && !self.rects.is_empty() && self.blocked(next);
        Ok(Step { x: self.x(), done: self.at_goal(), refused, collided })
    }

    fn at_goal(&self) -> bool {
        self.robot == self.goal
    }

    fn render(&self, image: &mut [u8]) -> Result<()> {
        let expected = self.config.size * self.config.size;
        if image.len() != expected {
            return Err(WorldError::Shape { what: "image buffer", expected, got: image.len() });
        }
        image.fill(BACKGROUND);
        let size = self.config.size as i32;
        for r in &self.rects {
            for row in r[1].max(0)..(r[1] + r[3]).min(size) {
                let (a, b) = (r[0].max(0), (r[0] + r[2]).min(size));
                if a < b {
                    image[row as usize * size as usize + a as usize..][..(b - a) as usize].fill(BLOCKED);
                }
            }
        }
        self.fill_square(image, self.goal, GOAL);
        self.fill_square(image, self.robot, ROBOT);
        Ok(())
    }

    fn success_threshold(&self) -> f64 {
        0.5
    }

    /// The goal cell, then one slot per rectangle: `(column, row, width, height, present)`, all
    /// within `[0, size]`.
    fn layout(&self) -> Layout {
        let (lo, hi) = (self.config.lo() as f32, self.config.hi() as f32);
        Layout {
            goal_dim: 2,
            slot_width: 5,
            x: Bounds::uniform(2, lo, hi),
            goal: Bounds::uniform(2, lo, hi),
            slot: Bounds::uniform(5, 0.0, self.config.size as f32),
            max_step: None,
        }
    }

    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        [x[0] + 0.5, x[1] + 0.5]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> GridWorld {
        GridWorld::new(GridConfig::default()).unwrap()
    }

    #[test]
    fn render_draws_goal_then_robot() {
        let mut w = world();
        w.set_state(&[10.0, 4.0], &[12.0, 4.0]).unwrap();
        let mut img = vec![0u8; 32 * 32];
        w.render(&mut img).unwrap();
        let px = |c: usize, r: usize| img[r * 32 + c];
        assert_eq!(px(10, 4), ROBOT);
        assert_eq!(px(12, 2), ROBOT, "robot covers the goal where they overlap");
        assert_eq!(px(14, 6), GOAL);
        assert_eq!(px(15, 4), BACKGROUND);
        assert_eq!(px(7, 4), BACKGROUND);
        assert_eq!(img.iter().filter(|&&p| p == ROBOT).count(), 25);
        assert_eq!(img.iter().filter(|&&p| p == GOAL).count(), 10);
    }

    #[test]
    fn moves_off_the_grid_are_refused() {
        let mut w = world();
        w.set_state(&[2.0, 29.0], &[5.0, 5.0]).unwrap();
        let s = w.step(&[-1.0, 0.0]).unwrap();
        assert!(s.refused);
        assert_eq!(s.x, vec![2.0, 29.0]);
        let s = w.step(&[1.0, 1.0]).unwrap();
        assert!(s.refused, "a diagonal half off the grid is refused whole");
        let s = w.step(&[1.0, -1.0]).unwrap();
        assert!(!s.refused);
        assert_eq!(s.x, vec![3.0, 28.0]);
    }

    #[test]
    fn step_reports_the_goal_and_rejects_bad_actions() {
        let mut w = world();
        w.set_state(&[5.0, 5.0], &[6.0, 6.0]).unwrap();
        assert!(w.step(&[0.5, 0.0]).is_err());
        assert!(w.step(&[f32::NAN, 0.0]).is_err());
        assert!(w.step(&[1.0]).is_err());
        assert!(w.step(&[1.0, 1.0]).unwrap().done);
        assert!(!w.step(&[0.0, 1.0]).unwrap().done);
    }

    #[test]
    fn reset_is_seeded_and_start_differs_from_goal() {
        let mut a = world();
        let mut b = world();
        for seed in 0..500 {
            a.reset(seed).unwrap();
            b.reset(seed).unwrap();
            assert_eq!((a.x(), a.y()), (b.x(), b.y()));
            assert!(!a.at_goal());
            for v in a.x().into_iter().chain(a.y()) {
                assert!((2.0..=29.0).contains(&v));
            }
        }
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = GridWorld::new(GridConfig { square: 4, ..Default::default() }).unwrap_err();
        assert!(e.to_string().starts_with("grid.square = 4"), "{e}");
        let e = GridWorld::new(GridConfig { size: 5, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("grid.size"), "{e}");
        let e = GridWorld::new(GridConfig { margin: 1, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("grid.margin"), "{e}");
    }

    #[test]
    fn set_state_checks_ranges() {
        let mut w = world();
        assert!(w.set_state(&[1.0, 5.0], &[5.0, 5.0]).is_err());
        assert!(w.set_state(&[5.5, 5.0], &[5.0, 5.0]).is_err());
        assert!(w.set_state(&[5.0, 5.0], &[30.0, 5.0]).is_err());
    }

    fn obstacle_world() -> GridWorld {
        let obstacles = GridObstacleConfig { count: [1, 3], size: [3, 8], detour: true };
        GridWorld::new(GridConfig { obstacles, ..GridConfig::default() }).unwrap()
    }

    #[test]
    fn obstacle_ranges_that_leave_no_free_episode_are_errors_not_panics() {
        // One valid cell (its ranges changed after the constructor's check): start and goal
        // never differ, so no draw is valid.
        let mut w = obstacle_world();
        w.config.margin = (w.config.size - 1) / 2;
        w.config.size = 2 * w.config.margin + 1;
        assert_eq!(w.config.lo(), w.config.hi());
        let e = w.reset(3).unwrap_err().to_string();
        assert!(e.contains("grid.obstacles") && e.contains("episode seed 3"), "{e}");
    }

    #[test]
    fn obstacle_episodes_start_and_end_free_and_round_trip_through_y() {
        let mut w = obstacle_world();
        assert_eq!(w.spec().env_dim, 2 + 5 * 3);
        for seed in 0..200 {
            w.reset(seed).unwrap();
            assert!((1..=3).contains(&w.obstacles().len()));
            assert!(!w.blocked(w.robot()) && !w.blocked(w.goal()) && w.robot() != w.goal());
            assert!(w.straight_path_blocked(), "detour");
            let (x, y) = (w.x(), w.y());
            let mut v = obstacle_world();
            v.set_state(&x, &y).unwrap();
            assert_eq!((v.x(), v.y(), v.obstacles()), (x, y, w.obstacles()));
        }
    }

    #[test]
    fn entering_a_blocked_cell_is_a_collision_and_blocked_cells_are_drawn() {
        let mut w = obstacle_world();
        let mut y = vec![20.0, 20.0, 10.0, 10.0, 2.0, 3.0, 1.0];
        y.extend([0.0; 10]);
        w.set_state(&[9.0, 9.0], &y).unwrap();
        assert!(w.step(&[1.0, 1.0]).unwrap().collided, "into (10, 10)");
        assert!(w.step(&[1.0, 0.0]).unwrap().collided, "(11, 10) is blocked too");
        assert!(!w.step(&[1.0, 0.0]).unwrap().collided, "(12, 10) is free");
        w.set_state(&[26.0, 26.0], &y).unwrap();
        let mut img = vec![0u8; 32 * 32];
        w.render(&mut img).unwrap();
        assert_eq!(img[12 * 32 + 10], BLOCKED, "row 12 of the rectangle's rows 10..13");
        assert_eq!(img[13 * 32 + 10], BACKGROUND);
        let mut bad = y.clone();
        bad[6] = 2.0;
        assert!(w.set_state(&[9.0, 9.0], &bad).unwrap_err().to_string().contains("y[6]"));
        let mut bad = y.clone();
        bad[4] = 0.0;
        assert!(w.set_state(&[9.0, 9.0], &bad).unwrap_err().to_string().contains("width"));
        assert!(w.set_state(&[9.0, 9.0], &y[..2]).is_err());
        let mut cfg = GridConfig::default();
        cfg.obstacles.count = [2, 1];
        assert!(GridWorld::new(cfg).unwrap_err().to_string().starts_with("grid.obstacles.count"));
    }
}
