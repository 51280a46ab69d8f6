//! The Panda's collision model: a tree of spheres on its links, hand and fingers whose fine
//! spheres cover the Panda's collision meshes (every point of a link's mesh is inside one of
//! them) and reach no farther than a small tolerance outside them, and the pairs of links that
//! can touch each other.
//!
//! The tree has four levels: one sphere per link ([`LINK_NODES`]) encloses the link's mid
//! spheres ([`MID`]), each of which encloses a group of coarse spheres ([`COARSE`]), each of
//! which encloses a group of fine spheres ([`FINE`]); a test descends into a node's children only where the node itself touches. The spheres are fitted to
//! the meshes of the Panda URDF that `pybullet_data` ships, by `scripts/panda_spheres.py` (the
//! table is `spheres/table.rs`); each is given in its link's frame ([`crate::kinematics`]), the
//! fingers closed. The link pairs checked for self-collision are those that the Panda's MoveIt
//! configuration (`panda.srdf`) does not disable; `docs/panda.md` cites both. The wrist's pairs
//! ([`WRIST_PAIRS`]) are checked by a table of their meshes' contacts instead of by spheres.

use std::ops::Range;

use crate::kinematics::{DOF, Link, forward};
use crate::math::Vec3;

mod table;
pub mod wrist;

/// A sphere on a link: its centre in the link's frame and its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// The link it moves with.
    pub link: Link,
    /// Its centre in the link's frame.
    pub centre: Vec3,
    /// Its radius.
    pub radius: f64,
}

/// A sphere of the tree above the fine ones: it encloses every sphere of `children`.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// The enclosing sphere.
    pub sphere: Sphere,
    /// Its children: indices into [`MID`] for a [`LINK_NODES`] node, into [`COARSE`] for a
    /// [`MID`] one, into [`FINE`] for a [`COARSE`] one.
    pub children: Range<usize>,
}

pub use table::{COARSE, COARSE_COUNT, FINE, FINE_COUNT, LINK_NODES, MID, MID_COUNT, TOLERANCE};

/// The links with spheres, in [`FINE`]'s order: every frame but the flange and the tool
/// centre point.
pub const LINKS: [Link; 11] = {
    let a = Link::ALL;
    [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[9], a[10], a[11]]
};

/// The pairs of links whose spheres are checked against each other: all pairs of [`LINKS`] but
/// the 34 that `panda.srdf` disables (adjacent links, and links that cannot reach each other).
pub const SELF_PAIRS: [(Link, Link); 21] = [
    (Link::Link0, Link::Link5),
    (Link::Link0, Link::Link6),
    (Link::Link0, Link::Link7),
    (Link::Link0, Link::Hand),
    (Link::Link0, Link::LeftFinger),
    (Link::Link0, Link::RightFinger),
    (Link::Link1, Link::Link5),
    (Link::Link1, Link::Link6),
    (Link::Link1, Link::Link7),
    (Link::Link1, Link::Hand),
    (Link::Link1, Link::LeftFinger),
    (Link::Link1, Link::RightFinger),
    (Link::Link2, Link::Link5),
    (Link::Link2, Link::Link7),
    (Link::Link2, Link::Hand),
    (Link::Link2, Link::LeftFinger),
    (Link::Link2, Link::RightFinger),
    (Link::Link5, Link::Link7),
    (Link::Link5, Link::Hand),
    (Link::Link5, Link::LeftFinger),
    (Link::Link5, Link::RightFinger),
];

/// The pairs of [`SELF_PAIRS`] around the wrist, link 5 against link 7, the hand and the
/// fingers, which are checked by a table of their meshes' contacts over joints 6 and 7
/// (`wrist.rs`) rather than by spheres.
pub const WRIST_PAIRS: [(Link, Link); 4] = [
    (Link::Link5, Link::Link7),
    (Link::Link5, Link::Hand),
    (Link::Link5, Link::LeftFinger),
    (Link::Link5, Link::RightFinger),
];

/// The fine spheres of link `link`.
pub fn of_link(link: Link) -> impl Iterator<Item = &'static Sphere> {
    FINE.iter().filter(move |s| s.link == link)
}

/// Every fine sphere's centre in the base frame and its radius, at joint angles `q`, fingers
/// closed.
pub fn world_spheres(q: &[f64; DOF]) -> Vec<[f64; 4]> {
    let frames = forward(q);
    FINE.iter()
        .map(|s| {
            let c = frames[s.link as usize].apply(s.centre);
            [c[0], c[1], c[2], s.radius]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sphere_is_on_one_of_11_links_which_make_21_self_pairs() {
        assert_eq!(FINE.iter().filter(|s| LINKS.contains(&s.link)).count(), FINE_COUNT);
        // Each link's spheres are contiguous, in `LINKS`' order.
        let order: Vec<Link> = FINE.iter().map(|s| s.link).collect();
        let mut dedup = order.clone();
        dedup.dedup();
        assert_eq!(dedup, LINKS);
        for l in LINKS {
            assert!(of_link(l).count() >= 1, "{l:?}");
        }
        // `panda.srdf`'s disabled pairs, as it lists them (hand H, fingers L and R, links 0-7).
        let disabled = "HL H3 H4 H6 H7 HR L3 L4 L6 L7 LR 01 02 03 04 12 13 14 23 24 26 34 35 36 37 3R \
                        45 46 47 4R 56 67 6R 7R";
        let link = |c: char| match c {
            'H' => Link::Hand,
            'L' => Link::LeftFinger,
            'R' => Link::RightFinger,
            d => LINKS[d.to_digit(10).unwrap() as usize],
        };
        let off: Vec<(Link, Link)> = disabled
            .split_whitespace()
            .map(|p| {
                let mut c = p.chars().map(link);
                let (a, b) = (c.next().unwrap(), c.next().unwrap());
                (a.min(b), a.max(b))
            })
            .collect();
        assert_eq!(off.len(), 34);
        let mut on = Vec::new();
        for (i, &a) in LINKS.iter().enumerate() {
            for &b in &LINKS[i + 1..] {
                if !off.contains(&(a, b)) {
                    on.push((a, b));
                }
            }
        }
        assert_eq!(on, SELF_PAIRS);
    }

    #[test]
    fn every_node_encloses_its_children_which_are_on_its_link() {
        let encloses = |p: &Sphere, c: &Sphere| {
            let d = crate::obstacle::distance(p.centre, c.centre);
            p.link == c.link && d + c.radius <= p.radius
        };
        // Each level's nodes take the next level's entries in order, all of them, none empty.
        fn check_level(parents: &[Node], children: &[Sphere], encloses: &dyn Fn(&Sphere, &Sphere) -> bool) {
            let mut next = 0;
            for node in parents {
                assert_eq!(node.children.start, next, "{:?}", node.sphere);
                assert!(!node.children.is_empty());
                next = node.children.end;
                for c in &children[node.children.clone()] {
                    assert!(encloses(&node.sphere, c), "{:?} {c:?}", node.sphere);
                }
            }
            assert_eq!(next, children.len());
        }
        for (k, node) in LINK_NODES.iter().enumerate() {
            assert_eq!(node.sphere.link, LINKS[k]);
        }
        let spheres = |nodes: &[Node]| nodes.iter().map(|n| n.sphere).collect::<Vec<_>>();
        check_level(&LINK_NODES, &spheres(&MID), &encloses);
        check_level(&MID, &spheres(&COARSE), &encloses);
        check_level(&COARSE, &FINE, &encloses);
        assert!(TOLERANCE.iter().all(|&t| t > 0.0 && t <= 0.01));
    }
}
