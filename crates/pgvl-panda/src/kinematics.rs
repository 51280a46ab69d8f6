//! The Panda's forward kinematics from Franka's modified (Craig) Denavit-Hartenberg parameters,
//! its joint limits, and the frames of its links, hand and fingers.
//!
//! Link `i`'s frame follows joint `i`: `T(i−1 → i) = Rx(α) · Tx(a) · Rz(q_i) · Tz(d)` with the
//! `(a, d, α)` of [`DH`]. These frames are the URDF's link frames (`panda_link0` ... `panda_link8`),
//! which the sphere model is given in. The hand is fixed at the flange, turned −π/4 about `z`;
//! the fingers are closed (their joints at 0), 0.0584 m along the hand's `z`; the tool centre
//! point is 0.105 m along it.

use crate::math::Iso;

/// Joints.
pub const DOF: usize = 7;

/// `(a, d, α)` of each joint and of the flange: Franka's "control parameters" (metres, radians).
pub const DH: [(f64, f64, f64); DOF + 1] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.316, std::f64::consts::FRAC_PI_2),
    (0.0825, 0.0, std::f64::consts::FRAC_PI_2),
    (-0.0825, 0.384, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0, std::f64::consts::FRAC_PI_2),
    (0.088, 0.0, std::f64::consts::FRAC_PI_2),
    // The flange: no joint.
    (0.0, 0.107, 0.0),
];

/// Each joint's `[min, max]` (radians): Franka's "control parameters".
pub const JOINT_LIMITS: [[f64; 2]; DOF] = [
    [-2.8973, 2.8973],
    [-1.7628, 1.7628],
    [-2.8973, 2.8973],
    [-3.0718, -0.0698],
    [-2.8973, 2.8973],
    [-0.0175, 3.7525],
    [-2.8973, 2.8973],
];

/// Each joint's `[min, max]` (radians) in the Panda that VAMP plans with (KavrakiLab/vamp,
/// `src/impl/vamp/robots/panda.hh`), which MotionBenchMaker's problems need: wider than
/// [`JOINT_LIMITS`] at every joint (franka_description's hard limits, joint 4 to +0.0873).
// VAMP's figure for joint 4's minimum is 3.1416, not π.
#[allow(clippy::approx_constant)]
pub const VAMP_LIMITS: [[f64; 2]; DOF] = [
    [-2.9671, 2.9671],
    [-1.8326, 1.8326],
    [-2.9671, 2.9671],
    [-3.1416, 0.0873],
    [-2.9671, 2.9671],
    [-0.0873, 3.8223],
    [-2.9671, 2.9671],
];

/// The hand's turn about the flange's `z`.
pub const HAND_YAW: f64 = -std::f64::consts::FRAC_PI_4;

/// The fingers' base along the hand's `z`.
pub const FINGER_OFFSET: f64 = 0.0584;

/// The tool centre point along the hand's `z`.
pub const TCP_OFFSET: f64 = 0.105;

/// The widest finger opening [`forward_open`] takes: each finger this far from the middle
/// (MotionBenchMaker's problems hold them at 0.065 m, past the URDF's 0.04 m).
pub const MAX_OPENING: f64 = 0.08;

/// A frame of the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Link {
    /// The base.
    Link0,
    /// After joint 1.
    Link1,
    /// After joint 2.
    Link2,
    /// After joint 3.
    Link3,
    /// After joint 4.
    Link4,
    /// After joint 5.
    Link5,
    /// After joint 6.
    Link6,
    /// After joint 7.
    Link7,
    /// The flange (`panda_link8`).
    Flange,
    /// The hand (`panda_hand`).
    Hand,
    /// The left finger, closed.
    LeftFinger,
    /// The right finger, closed.
    RightFinger,
    /// The tool centre point between the fingertips.
    Tcp,
}

impl Link {
    /// Every frame, in [`Frames`]' order.
    pub const ALL: [Link; 13] = [
        Link::Link0,
        Link::Link1,
        Link::Link2,
        Link::Link3,
        Link::Link4,
        Link::Link5,
        Link::Link6,
        Link::Link7,
        Link::Flange,
        Link::Hand,
        Link::LeftFinger,
        Link::RightFinger,
        Link::Tcp,
    ];

    /// The URDF's name of the frame.
    pub fn urdf_name(self) -> &'static str {
        match self {
            Link::Link0 => "panda_link0",
            Link::Link1 => "panda_link1",
            Link::Link2 => "panda_link2",
            Link::Link3 => "panda_link3",
            Link::Link4 => "panda_link4",
            Link::Link5 => "panda_link5",
            Link::Link6 => "panda_link6",
            Link::Link7 => "panda_link7",
            Link::Flange => "panda_link8",
            Link::Hand => "panda_hand",
            Link::LeftFinger => "panda_leftfinger",
            Link::RightFinger => "panda_rightfinger",
            Link::Tcp => "panda_grasptarget",
        }
    }
}

/// Every frame's pose in the base frame, indexed by [`Link`] (`frames[Link::Hand as usize]`).
pub type Frames = [Iso; 13];

/// The pose of every frame at joint angles `q`, the fingers closed.
pub fn forward(q: &[f64; DOF]) -> Frames {
    forward_open(q, 0.0)
}

/// The pose of every frame at joint angles `q` with each finger `opening` (metres, up to
/// [`MAX_OPENING`]) from the middle: the left along the hand's `+y`, the right along `−y`.
pub fn forward_open(q: &[f64; DOF], opening: f64) -> Frames {
    let mut frames = [Iso::IDENTITY; 13];
    let mut t = Iso::IDENTITY;
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        let angle = if i < DOF { q[i] } else { 0.0 };
        let step = Iso::rot_x(alpha)
            .then(&Iso::translation([a, 0.0, 0.0]))
            .then(&Iso::rot_z(angle))
            .then(&Iso::translation([0.0, 0.0, d]));
        t = t.then(&step);
        frames[i + 1] = t;
    }
    let hand = t.then(&Iso::rot_z(HAND_YAW));
    frames[Link::Hand as usize] = hand;
    frames[Link::LeftFinger as usize] = hand.then(&Iso::translation([0.0, opening, FINGER_OFFSET]));
    frames[Link::RightFinger as usize] = hand.then(&Iso::translation([0.0, -opening, FINGER_OFFSET]));
    frames[Link::Tcp as usize] = hand.then(&Iso::translation([0.0, 0.0, TCP_OFFSET]));
    frames
}

/// The tool centre point's pose at `q`.
pub fn tcp(q: &[f64; DOF]) -> Iso {
    forward(q)[Link::Tcp as usize]
}

/// Whether `q` is within [`JOINT_LIMITS`].
pub fn within_limits(q: &[f64]) -> bool {
    within(q, &JOINT_LIMITS)
}

/// Whether `q` is within `limits` (`[min, max]` per joint).
pub fn within(q: &[f64], limits: &[[f64; 2]; DOF]) -> bool {
    q.len() == DOF && q.iter().zip(limits).all(|(&v, &[lo, hi])| (lo..=hi).contains(&v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{norm, sub};

    #[test]
    fn the_zero_pose_stands_the_arm_up_with_the_flange_forward_of_the_base() {
        // With every joint at 0 the links stack up z (0.333 + 0.316 + 0.384 = 1.033) and the
        // offsets put the flange 0.088 forward and 0.107 down from joint 7.
        let f = forward(&[0.0; DOF]);
        let flange = f[Link::Flange as usize].pos;
        assert!(norm(sub(flange, [0.088, 0.0, 1.033 - 0.107])) < 1e-12, "{flange:?}");
        // Its z points down.
        assert!(norm(sub(f[Link::Flange as usize].rotate([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0])) < 1e-12);
        let t = tcp(&[0.0; DOF]).pos;
        assert!(norm(sub(t, [0.088, 0.0, 1.033 - 0.107 - 0.105])) < 1e-12, "{t:?}");
    }

    #[test]
    fn limits_are_checked_per_joint() {
        let mid: Vec<f64> = JOINT_LIMITS.iter().map(|[a, b]| 0.5 * (a + b)).collect();
        assert!(within_limits(&mid));
        let mut q = mid.clone();
        q[3] = 0.0; // joint 4 must stay below −0.0698
        assert!(!within_limits(&q));
        assert!(!within_limits(&mid[..6]));
    }
}
