//! The point robot in a planar grid (paper Section III-A).

use serde::{Deserialize, Serialize};

use crate::{Result, SplitMix64, Step, World, WorldError, WorldSpec};

/// Pixel value of empty cells.
pub const BACKGROUND: u8 = 0;
/// Pixel value of the goal square.
pub const GOAL: u8 = 127;
/// Pixel value of the robot square, drawn over the goal.
pub const ROBOT: u8 = 255;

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
}

impl Default for GridConfig {
    fn default() -> Self {
        Self { size: 32, square: 5, margin: 2 }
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
        if self.size < 2 * self.margin + 2 {
            return Err(bad(
                "size",
                self.size,
                format!(
                    "expected at least 2 * margin + 2 = {} so that start and goal can differ",
                    2 * self.margin + 2
                ),
            ));
        }
        Ok(())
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
}

impl GridWorld {
    /// A world with the given parameters, robot and goal at the lowest valid cell until reset.
    pub fn new(config: GridConfig) -> Result<Self> {
        config.validate()?;
        let lo = config.lo();
        Ok(Self { config, robot: [lo, lo], goal: [lo, lo] })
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
            name: "grid",
            state_dim: 2,
            env_dim: 2,
            action_dim: 2,
            image_height: self.config.size,
            image_width: self.config.size,
            discrete_actions: true,
        }
    }

    /// Start and goal uniform over the valid cells, redrawn until they differ, so that every
    /// episode has at least one step.
    fn reset(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        self.goal = self.random_cell(&mut rng);
        loop {
            self.robot = self.random_cell(&mut rng);
            if self.robot != self.goal {
                break;
            }
        }
    }

    fn sample_scene(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        self.goal = self.random_cell(&mut rng);
        self.robot = self.random_cell(&mut rng);
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        let robot = self.cell_from("x", x)?;
        self.goal = self.cell_from("y", y)?;
        self.robot = robot;
        Ok(())
    }

    fn x(&self) -> Vec<f32> {
        vec![self.robot[0] as f32, self.robot[1] as f32]
    }

    fn y(&self) -> Vec<f32> {
        vec![self.goal[0] as f32, self.goal[1] as f32]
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
        Ok(Step { x: self.x(), done: self.at_goal(), refused })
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
        self.fill_square(image, self.goal, GOAL);
        self.fill_square(image, self.robot, ROBOT);
        Ok(())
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
            a.reset(seed);
            b.reset(seed);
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
}
