/// The reacher experiment's expert (paper Section III-B): straight-line motion in joint space,
/// in the fewest equal steps whose every component stays within `±max_step`.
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

    /// The next action from `from` towards `to`: `(to − from) / steps(from, to)`, or zeros at
    /// the goal. Taken from every state it reached, it retraces the straight line of the first
    /// call (the remaining step count falls by exactly one per step).
    pub fn action(&self, from: &[f64], to: &[f64]) -> Vec<f64> {
        let n = self.steps(from, to).max(1) as f64;
        from.iter().zip(to).map(|(a, b)| (b - a) / n).collect()
    }

    /// The whole open-loop plan from `from` to `to` for an arm that realises every step
    /// exactly: `steps(from, to)` equal actions.
    pub fn plan(&self, from: &[f64], to: &[f64]) -> Vec<Vec<f64>> {
        let n = self.steps(from, to);
        vec![self.action(from, to); n]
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
        // Re-planning from each state on the way gives the same actions.
        let mut x = a.to_vec();
        for step in p.plan(&a, &b) {
            let again = p.action(&x, &b);
            for (s, t) in step.iter().zip(&again) {
                assert!((s - t).abs() < 1e-12);
            }
            for (xi, s) in x.iter_mut().zip(&step) {
                *xi += s;
            }
        }
        assert!(x.iter().zip(&b).all(|(x, b)| (x - b).abs() < 1e-12));
        assert_eq!(p.steps(&b, &b), 0);
        assert_eq!(p.action(&b, &b), vec![0.0; 3]);
        assert_eq!(p.steps(&[0.0], &[0.3]), 2, "an exact multiple costs no extra step");
    }
}
