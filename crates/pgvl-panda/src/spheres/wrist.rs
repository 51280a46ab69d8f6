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
pub fn hits(q6: f64, q7: f64) -> bool {
    let node = |q: f64, k: usize| {
        let i = ((q - LO[k]) / STEP).round();
        (i >= 0.0 && i < NODES[k] as f64).then_some(i as usize)
    };
    let (Some(i), Some(j)) = (node(q6, 0), node(q7, 1)) else { return true };
    marked(i as i64, j as i64)
}

/// Whether node `(i, j)` is marked (true off the grid).
fn marked(i: i64, j: i64) -> bool {
    if !(0..NODES[0] as i64).contains(&i) || !(0..NODES[1] as i64).contains(&j) {
        return true;
    }
    let bit = i as usize * NODES[1] + j as usize;
    BITS[bit / 8] >> (bit % 8) & 1 == 1
}

/// Each node's Chebyshev distance (in nodes, at most 255) to the nearest marked node or to the
/// first node off the grid (which counts as marked): 0 on a marked node. Built once.
fn distances() -> &'static [u8] {
    static DIST: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    DIST.get_or_init(|| {
        let [n0, n1] = NODES;
        let mut d: Vec<u8> = (0..n0 * n1)
            .map(|k| {
                let (i, j) = (k / n1, k % n1);
                if marked(i as i64, j as i64) {
                    0
                } else {
                    (i + 1).min(j + 1).min(n0 - i).min(n1 - j).min(255) as u8
                }
            })
            .collect();
        // Two passes over the eight neighbours: exact for the Chebyshev distance.
        let at = |i: usize, j: usize| i * n1 + j;
        for i in 0..n0 {
            for j in 0..n1 {
                let mut v = d[at(i, j)];
                for (di, dj) in [(-1i64, -1i64), (-1, 0), (-1, 1), (0, -1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && (b as usize) < n1 {
                        v = v.min(d[at(a as usize, b as usize)].saturating_add(1));
                    }
                }
                d[at(i, j)] = v;
            }
        }
        for i in (0..n0).rev() {
            for j in (0..n1).rev() {
                let mut v = d[at(i, j)];
                for (di, dj) in [(1i64, 1i64), (1, 0), (1, -1), (0, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if (a as usize) < n0 && b >= 0 && (b as usize) < n1 {
                        v = v.min(d[at(a as usize, b as usize)].saturating_add(1));
                    }
                }
                d[at(i, j)] = v;
            }
        }
        d
    })
}

/// Whether any configuration on the straight segment from `a` to `b` (each `[q6, q7]`) is a hit:
/// every node whose cell (the configurations nearest to it) the segment crosses is looked up, so
/// no contact between two checked states is missed, unlike a motion checked at discrete states.
/// Where the segment passes exactly through a cell corner, a cell beside the corner is looked up
/// as well (conservative). Far from any marked node the walk jumps: from a cell `dist` nodes from
/// the nearest one ([`distances`]), every cell the segment reaches within `dist − 2` cells along
/// its faster axis is at most `dist − 1` away, so unmarked.
pub fn segment_hits(a: [f64; 2], b: [f64; 2]) -> bool {
    segment_walk(a, b, true)
}

/// [`segment_hits`], with the distance jumps (`jump`) or cell by cell.
fn segment_walk(a: [f64; 2], b: [f64; 2], jump: bool) -> bool {
    // Grid coordinates in which node `i`'s cell is `[i, i + 1)`.
    let u0 = [0, 1].map(|k| (a[k] - LO[k]) / STEP + 0.5);
    let u1 = [0, 1].map(|k| (b[k] - LO[k]) / STEP + 0.5);
    if u0.iter().chain(&u1).any(|u| !u.is_finite()) {
        return true;
    }
    let start = u0.map(|u| u.floor() as i64);
    let end = u1.map(|u| u.floor() as i64);
    let d = [u1[0] - u0[0], u1[1] - u0[1]];
    let step = [0, 1].map(|k| (end[k] - start[k]).signum());
    // Crossings along each axis, and when (0 to 1 along the segment) the first one and each
    // next one happen: crossing `m` of axis `k` at `first[k] + m * delta[k]`.
    let total = [0, 1].map(|k| (end[k] - start[k]).abs());
    let first = [0, 1].map(|k| {
        if total[k] == 0 {
            f64::INFINITY
        } else {
            let border = (start[k] + i64::from(step[k] > 0)) as f64;
            (border - u0[k]) / d[k]
        }
    });
    let delta = d.map(|v| if v == 0.0 { f64::INFINITY } else { 1.0 / v.abs() });
    let time = |k: usize, m: i64| if m >= total[k] { f64::INFINITY } else { first[k] + m as f64 * delta[k] };
    let fastest = d[0].abs().max(d[1].abs());
    let dist = distances();
    let mut n = [0i64; 2];
    let mut now = 0.0f64;
    loop {
        let cell = [start[0] + step[0] * n[0], start[1] + step[1] * n[1]];
        if marked(cell[0], cell[1]) {
            return true;
        }
        if n[0] == total[0] && n[1] == total[1] {
            break;
        }
        let far = if jump { dist[cell[0] as usize * NODES[1] + cell[1] as usize] } else { 0 };
        if far >= 3 {
            // Every crossing up to `until`, on both axes.
            let until = now + f64::from(far - 2) / fastest;
            let mut moved = false;
            for k in 0..2 {
                let upto =
                    if first[k] > until { 0 } else { ((until - first[k]) / delta[k]).floor() as i64 + 1 };
                let upto = upto.clamp(n[k], total[k]);
                moved |= upto > n[k];
                n[k] = upto;
            }
            now = (0..2).filter(|&k| n[k] > 0).map(|k| time(k, n[k] - 1)).fold(now, f64::max);
            if moved {
                continue;
            }
        }
        let k = usize::from(time(1, n[1]) < time(0, n[0]));
        now = time(k, n[k]);
        n[k] += 1;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::JOINT_LIMITS;

    #[test]
    fn a_segment_hits_wherever_a_dense_sampling_of_it_does() {
        let mut rng = pgvl_world::SplitMix64::new(5);
        let (mut dense_hits, mut extra) = (0, 0);
        for _ in 0..20_000 {
            let q = |rng: &mut pgvl_world::SplitMix64, k: usize| {
                let [lo, hi] = JOINT_LIMITS[5 + k];
                lo + rng.uniform() * (hi - lo)
            };
            let a = [q(&mut rng, 0), q(&mut rng, 1)];
            // Short and long motions, some along one joint only.
            let reach = [0.02, 0.1, 0.5][rng.below(3) as usize];
            let mut b = [0, 1].map(|k| a[k] + reach * (2.0 * rng.uniform() - 1.0));
            if rng.below(4) == 0 {
                b[1] = a[1];
            }
            let dense = (0..=2000).any(|s| {
                let t = s as f64 / 2000.0;
                hits(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            });
            let segment = segment_hits(a, b);
            assert_eq!(segment, segment_walk(a, b, false), "{a:?} -> {b:?}: the jumps change the answer");
            assert!(segment || !dense, "{a:?} -> {b:?}: dense sampling hits, the segment check does not");
            dense_hits += usize::from(dense);
            extra += usize::from(segment && !dense);
        }
        assert!(dense_hits > 1000, "{dense_hits}");
        // Beyond the samples: cells a dense sampling steps over, or corners.
        assert!(extra * 50 < dense_hits, "{extra} extra of {dense_hits}");
        assert!(segment_hits([0.5, 0.0], [0.5, 9.0]) && segment_hits([f64::NAN, 0.0], [0.5, 0.0]));
    }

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
