/// The reacher experiment's expert (paper Section III-B): straight-line motion in joint space,
/// at full speed (the joint with the farthest to go moves `max_step`) until one last, shorter
/// step lands on the goal: the action is `d · min(1, max_step / max_i |d_i|)` for the remaining
/// offset `d`, which is continuous in the state. (Equal steps, `d / ceil(max|d| / max_step)`,
/// would take as many steps but jump wherever the step count changes, a function an MLP
/// smooths over: π_mp's goal deviation at the ground-truth length was 0.017 rad with them.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightLinePlanner {
    /// The largest change of any joint in one step (radians; the paper's 0.15).
    pub max_step: f64,
}

impl StraightLinePlanner {
    /// Steps needed from `from` to `to`: `ceil(max_i |to_i − from_i| / max_step)`, at least 1
    /// when they differ, 0 when equal. A relative slack of 1e-9 keeps a distance that is an
    /// exact multiple of `max_step` (up to rounding) from costing one step more.
    pub fn steps(&self, from: &[f64], to: &[f64]) -> usize {
        let m = from.iter().zip(to).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
        if m == 0.0 { 0 } else { ((m / self.max_step) * (1.0 - 1e-9)).ceil().max(1.0) as usize }
    }

    /// The next action from `from` towards `to`: the remaining offset scaled down so that no
    /// joint moves more than `max_step`; zeros at the goal. Taken from every state it reached, it
    /// keeps to the straight line of the first call.
    pub fn action(&self, from: &[f64], to: &[f64]) -> Vec<f64> {
        let m = from.iter().zip(to).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
        let scale = if m > self.max_step { self.max_step / m } else { 1.0 };
        from.iter().zip(to).map(|(a, b)| (b - a) * scale).collect()
    }

    /// The whole open-loop plan from `from` to `to` for an arm that realises every step
    /// exactly: `steps(from, to)` actions.
    pub fn plan(&self, from: &[f64], to: &[f64]) -> Vec<Vec<f64>> {
        let mut x = from.to_vec();
        (0..self.steps(from, to))
            .map(|_| {
                let u = self.action(&x, to);
                x.iter_mut().zip(&u).for_each(|(x, u)| *x += u);
                u
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_are_straight_clipped_and_markov() {
        let p = StraightLinePlanner { max_step: 0.15 };
        let (a, b) = ([0.0, 1.0, -1.0], [0.6, 0.7, -1.0]);
        assert_eq!(p.steps(&a, &b), 4);
        let u = p.action(&a, &b);
        assert!((u[0] - 0.15).abs() < 1e-12 && (u[1] + 0.075).abs() < 1e-12 && u[2] == 0.0, "{u:?}");
        // Full steps along one direction, then the short rest.
        let plan = p.plan(&a, &b);
        assert_eq!(plan.len(), 4);
        for step in &plan[..3] {
            assert!((step[0] - 0.15).abs() < 1e-12 && (step[1] + 0.075).abs() < 1e-12, "{step:?}");
        }
        assert!((plan[3][0] - 0.15).abs() < 1e-9 && (plan[3][1] + 0.075).abs() < 1e-9, "0.6 = 4 × 0.15");
        let mut x = a.to_vec();
        for step in &plan {
            x.iter_mut().zip(step).for_each(|(x, s)| *x += s);
        }
        assert!(x.iter().zip(&b).all(|(x, b)| (x - b).abs() < 1e-12));
        let short = p.plan(&[0.0], &[0.4]);
        assert_eq!(short.len(), 3);
        assert!((short[2][0] - 0.1).abs() < 1e-12, "{short:?}");
        // The action is continuous: just beyond one full step it is a full step.
        assert!((p.action(&[0.0], &[0.1500001])[0] - 0.15).abs() < 1e-9);
        assert_eq!(p.steps(&b, &b), 0);
        assert_eq!(p.action(&b, &b), vec![0.0; 3]);
        assert_eq!(p.steps(&[0.0], &[0.3]), 2, "an exact multiple costs no extra step");
    }
}
