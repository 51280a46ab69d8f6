//! Where the wrist collides with itself: link 5 against link 7, the hand and the closed fingers.
//! Their relative poses depend on joints 6 and 7 alone, so `scripts/panda_wrist.py` tabulates
//! their meshes' contacts over a grid of (q6, q7) with FCL (`wrist.bin`, one bit per node, rows
//! of q6); a node is marked where the meshes come within a margin that covers every
//! configuration whose nearest node it is. Exact to the mesh where spheres would be far too
//! conservative (these meshes pass close to each other; `docs/panda.md`).

use crate::kinematics::VAMP_LIMITS;

/// The grid's first q6 and q7: [`VAMP_LIMITS`]' minima.
const LO: [f64; 2] = [VAMP_LIMITS[5][0], VAMP_LIMITS[6][0]];
/// The grid's step in both joints (radians).
const STEP: f64 = 0.01;
/// Nodes along q6 and q7.
const NODES: [usize; 2] = [392, 594];
/// The `[min, max]` of q6 and q7 that the grid holds (every value has a nearest node).
pub(crate) const RANGE: [[f64; 2]; 2] = [VAMP_LIMITS[5], VAMP_LIMITS[6]];

static BITS: &[u8; (NODES[0] * NODES[1]).div_ceil(8)] = include_bytes!("wrist.bin");

/// Whether link 5 touches link 7, the hand or a finger at joint angles `q6`, `q7` (true outside
/// the joint limits' grid).
pub(crate) fn hits(q6: f64, q7: f64) -> bool {
    let node = |q: f64, k: usize| {
        let i = ((q - LO[k]) / STEP).round();
        (i >= 0.0 && i < NODES[k] as f64).then_some(i as usize)
    };
    let (Some(i), Some(j)) = (node(q6, 0), node(q7, 1)) else { return true };
    let bit = i * NODES[1] + j;
    BITS[bit / 8] >> (bit % 8) & 1 == 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::JOINT_LIMITS;

    #[test]
    fn the_grid_spans_the_joint_limits_and_outside_it_is_a_hit() {
        for (k, j) in [(0, 5), (1, 6)] {
            let [lo, hi] = VAMP_LIMITS[j];
            assert_eq!(LO[k], lo);
            assert_eq!(((hi - lo) / STEP).round() as usize + 1, NODES[k]);
            // Franka's limits lie inside.
            assert!(JOINT_LIMITS[j][0] >= lo && JOINT_LIMITS[j][1] <= hi);
        }
        assert!(hits(-1.0, 0.0) && hits(0.0, 3.5));
        // Some of the range collides, most of it does not.
        let (mut n, mut marked) = (0, 0);
        for i in 0..NODES[0] {
            for j in 0..NODES[1] {
                n += 1;
                marked += usize::from(hits(LO[0] + i as f64 * STEP, LO[1] + j as f64 * STEP));
            }
        }
        assert!(marked > 0 && marked < n / 2, "{marked} of {n}");
    }
}
