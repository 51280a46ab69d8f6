//! The batched, span and certified checks of [`super::ArmBatchChecker`] against the scalar
//! checker, the table `sin`/`cos` against the standard library, and the AVX2 builds against the
//! portable ones.

use pgvl_world::SplitMix64;

use std::f64::consts::PI;

use super::*;
use crate::arm::ArmChecker;
use crate::space::{BoxSpace, StateSpace, motion_valid, motion_valid_batched, motion_valid_certified};

fn random_circles(arm: &PlanarArm, rng: &mut SplitMix64, n: usize) -> Vec<Circle> {
    (0..n)
        .map(|_| {
            let d = 0.5 + 1.9 * rng.uniform();
            let a = std::f64::consts::TAU * rng.uniform();
            Circle {
                center: [arm.base[0] + d * a.cos(), arm.base[1] + d * a.sin()],
                radius: 0.3 * rng.uniform(),
            }
        })
        .collect()
}

#[test]
fn sin_cos_lanes_match_the_standard_library() {
    let mut rng = SplitMix64::new(1);
    let mut worst = 0.0f64;
    for i in 0..200_000 {
        let scale = [1.0, 10.0, 1e3, 4e4, 1e5][i % 5];
        let x = scale * (2.0 * rng.uniform() - 1.0);
        let ([s], [c]) = sin_cos_lanes([x]);
        let (ws, wc) = x.sin_cos();
        worst = worst.max((s - ws).abs()).max((c - wc).abs());
    }
    assert!(worst < 1e-15, "worst error {worst:e}");
    // Multiples of π/64 (the table's angles) and the points halfway between them, where the
    // reduction switches, with neighbours a few ulps away.
    for k in -1000..=1000 {
        for x in [k as f64 * (PI / 64.0), (k as f64 + 0.5) * (PI / 64.0)] {
            for x in [x, f64::from_bits(x.to_bits() + 3), f64::from_bits(x.to_bits().max(3) - 3)] {
                let ([s], [c]) = sin_cos_lanes([x]);
                assert!((s - x.sin()).abs() < 1e-15 && (c - x.cos()).abs() < 1e-15, "{x}");
            }
        }
    }
    // Each table entry agrees with the standard library at its angle (rounded to f64, which
    // moves it by up to 4.4e-16) and is a point of the unit circle.
    for (i, &[s, c]) in TRIG_TABLE.iter().enumerate() {
        let (ws, wc) = (i as f64 * (PI / 64.0)).sin_cos();
        assert!((s - ws).abs() < 1e-15 && (c - wc).abs() < 1e-15, "entry {i}");
        assert!((s * s + c * c - 1.0).abs() < 4.5e-16, "entry {i}");
    }
    // Near the reduction limit, on both sides.
    for x in [REDUCTION_LIMIT * (1.0 - 1e-12), -REDUCTION_LIMIT * (1.0 - 1e-12), REDUCTION_LIMIT] {
        let ([s], [c]) = sin_cos_lanes([x]);
        assert!((s - x.sin()).abs() < 1e-15 && (c - x.cos()).abs() < 1e-15, "{x}");
    }
    // Too large for the reduction, or not finite: the standard library's answer.
    for x in [1e6, -3e7, 1e300, f64::INFINITY, f64::NAN] {
        let ([s], [c]) = sin_cos_lanes([x]);
        let (ws, wc) = x.sin_cos();
        assert!(s.to_bits() == ws.to_bits() && c.to_bits() == wc.to_bits(), "{x}");
    }
    // Lanes do not depend on their neighbours.
    let xs = [0.3, 1e6, -2.0, 7.5];
    let (s4, c4) = sin_cos_lanes(xs);
    for l in 0..4 {
        let ([s], [c]) = sin_cos_lanes([xs[l]]);
        assert!(s4[l].to_bits() == s.to_bits() && c4[l].to_bits() == c.to_bits());
    }
}

#[test]
fn batches_agree_with_one_by_one_and_with_the_world_checker() {
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(2);
    let mut q = vec![0.0; 3];
    let (mut valid, mut invalid) = (0, 0);
    for trial in 0..400 {
        let circles = random_circles(&arm, &mut rng, 1 + trial % 6);
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        let world = ArmChecker { arm: &arm, circles: &circles };
        let count = 1 + trial % 23;
        let mut states = Vec::new();
        for _ in 0..count {
            space.sample(&mut rng, &mut q);
            // Some states outside the limits.
            if rng.uniform() < 0.05 {
                q[1] = 2.6;
            }
            states.extend_from_slice(&q);
        }
        let one_by_one: Vec<bool> = states.chunks(3).map(|s| fast.is_valid(s)).collect();
        for (s, &v) in states.chunks(3).zip(&one_by_one) {
            assert_eq!(v, world.is_valid(s), "{s:?} among {circles:?}");
            if v { valid += 1 } else { invalid += 1 }
        }
        assert_eq!(fast.first_invalid(&states), one_by_one.iter().position(|v| !v));
        // Every suffix, so that each state is first in some batch and the short last group
        // is exercised at every length; the portable build (the AVX2 one where the CPU has
        // it) agrees.
        let portable = crate::with_portable_builds(|| ArmBatchChecker::new(&arm, &circles).unwrap());
        for k in 0..count {
            let want = one_by_one[k..].iter().position(|v| !v);
            assert_eq!(fast.first_invalid(&states[3 * k..]), want, "suffix {k}");
            assert_eq!(portable.first_invalid(&states[3 * k..]), want, "suffix {k}, portable");
        }
    }
    assert!(valid > 1000 && invalid > 1000, "{valid} valid, {invalid} invalid");
}

/// Where [`contact_site`] puts a circle: link `j`, the point `p` at fraction `u` along it, the
/// direction `normal` to the circle's centre, and the circle's radius.
struct Site {
    j: usize,
    u: f64,
    p: [f64; 2],
    normal: [f64; 2],
    radius: f64,
}

/// A random configuration (into `q`) and a site on one of its links for a circle at a chosen
/// clearance: a point inside the segment, where the nearest point is the foot of the normal;
/// or, with probability `end_share`, the link's far end, where it is the end itself.
fn contact_site(
    arm: &PlanarArm,
    space: &BoxSpace,
    rng: &mut SplitMix64,
    q: &mut [f64],
    end_share: f64,
) -> Site {
    let mut joints = Vec::new();
    space.sample(rng, q);
    arm.joints_into(q, &mut joints);
    let j = rng.below(arm.dof() as u64) as usize;
    let (a, b) = (joints[j], joints[j + 1]);
    let (u, normal) = if end_share == 0.0 || rng.uniform() < 1.0 - end_share {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy);
        (0.1 + 0.8 * rng.uniform(), [-dy / l, dx / l])
    } else {
        let t = std::f64::consts::TAU * rng.uniform();
        (1.0, [t.cos(), t.sin()])
    };
    let p = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
    Site { j, u, p, normal, radius: 0.05 + 0.25 * rng.uniform() }
}

#[test]
fn near_contact_agrees_with_the_world_checker() {
    // A circle placed at clearance `gap` from a point of a link (positive: just apart).
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(3);
    let mut q = vec![0.0; 3];
    for _ in 0..5000 {
        let Site { j, u, p, normal, radius } = contact_site(&arm, &space, &mut rng, &mut q, 0.2);
        for gap in [1e-3, 1e-6, 1e-9, 1e-12, -1e-12, -1e-9, -1e-6] {
            let d = radius + arm.link_radius + gap;
            let c = Circle { center: [p[0] + d * normal[0], p[1] + d * normal[1]], radius };
            let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
            let world = ArmChecker { arm: &arm, circles: &[c] };
            let v = fast.is_valid(&q);
            assert_eq!(v, world.is_valid(&q), "gap {gap:e}, q {q:?}, link {j}, u {u}");
            assert_eq!(fast.first_invalid(&[q.clone(), q.clone()].concat()), (!v).then_some(0));
            // An end touching a circle can only be apart for a positive gap, and a link
            // overlapping it (negative gap) always collides.
            if gap < 0.0 {
                assert!(!v, "gap {gap:e}");
            }
        }
    }
}

#[test]
fn batched_motions_agree_with_one_by_one_motions() {
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(4);
    let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
    let (mut valid, mut invalid) = (0, 0);
    for trial in 0..3000 {
        let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        let world = ArmChecker { arm: &arm, circles: &circles };
        let mut draw = |q: &mut Vec<f64>| {
            (0..10_000).any(|_| {
                space.sample(&mut rng, q);
                fast.is_valid(q)
            })
        };
        if !(draw(&mut a) && draw(&mut b)) {
            continue;
        }
        // Short motions too, down to a single step.
        let t = [1.0, 0.3, 0.05, 0.01, 0.0][trial % 5];
        let end: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect();
        for res in [0.02, 0.2] {
            let want = motion_valid(&space, &fast, &a, &end, res);
            assert_eq!(motion_valid_batched(&space, &fast, &a, &end, res), want);
            assert_eq!(motion_valid(&space, &world, &a, &end, res), want);
            if want { valid += 1 } else { invalid += 1 }
        }
    }
    assert!(valid > 500 && invalid > 500, "{valid} valid, {invalid} invalid");
}

/// A random step direction for spans: sometimes along one joint only, sometimes zero.
fn random_step(rng: &mut SplitMix64, dof: usize) -> Vec<f64> {
    let scale = [0.02, 0.001, 0.2][rng.below(3) as usize];
    let mut step: Vec<f64> = (0..dof).map(|_| scale * (2.0 * rng.uniform() - 1.0)).collect();
    match rng.below(6) {
        0 => step.iter_mut().skip(1).for_each(|v| *v = 0.0),
        1 => step.iter_mut().take(dof - 1).for_each(|v| *v = 0.0),
        2 if rng.below(4) == 0 => step.iter_mut().for_each(|v| *v = 0.0),
        _ => {}
    }
    step
}

#[test]
fn spans_certify_every_state_they_cover() {
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(5);
    let mut q = vec![0.0; 3];
    let (mut covered, mut invalid, mut wide) = (0, 0, 0);
    for trial in 0..3000 {
        let circles = random_circles(&arm, &mut rng, 1 + trial % 6);
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        space.sample(&mut rng, &mut q);
        // Some states right at a joint limit, or just outside.
        match trial % 17 {
            0 => q[1] = 2.5,
            1 => q[2] = -2.5 - 1e-12,
            _ => {}
        }
        let step = random_step(&mut rng, 3);
        let [one] = fast.valid_spans([&q[..]], &step);
        // Lanes do not depend on their neighbours.
        let [with_other, _] = fast.valid_spans([&q[..], &[0.1, 2.0, -1.0][..]], &step);
        assert_eq!(one.map(f64::to_bits), with_other.map(f64::to_bits));
        assert_eq!(one.is_some(), fast.is_valid(&q), "{q:?} among {circles:?}");
        let Some(s) = one else {
            invalid += 1;
            continue;
        };
        assert!(s >= 0.0);
        if s >= 1.0 {
            wide += 1;
        }
        // States across the span, its ends included, as interpolation computes them.
        let s = s.min(1e6);
        for k in 0..=20 {
            let tau = -s + 2.0 * s * k as f64 / 20.0;
            let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
            assert!(fast.is_valid(&p), "{p:?}: tau {tau} of span {s} from {q:?}, step {step:?}");
            covered += 1;
        }
    }
    assert!(invalid > 300 && wide > 1000 && covered > 40_000, "{invalid} invalid, {wide} wide spans");
}

#[test]
fn lanes_agree_for_longer_arms() {
    // Four and five links: the sines and cosines are computed ahead for some lane counts
    // (links × lanes up to 8, 4 for one lane) and link by link for others; same bits.
    let (mut valid, mut invalid) = (0, 0);
    for links in [4usize, 5] {
        let arm = PlanarArm {
            link_lengths: vec![0.6; links],
            link_radius: 0.05,
            base: [0.0, 0.0],
            joint_limits: vec![[-2.5, 2.5]; links],
        };
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(9 + links as u64);
        for trial in 0..500 {
            let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            let qs: Vec<Vec<f64>> = (0..4)
                .map(|_| {
                    let mut q = vec![0.0; links];
                    space.sample(&mut rng, &mut q);
                    q
                })
                .collect();
            let step = random_step(&mut rng, links);
            let bits = |s: Option<f64>| s.map(f64::to_bits);
            let one: Vec<Option<f64>> = qs.iter().map(|q| fast.valid_spans([&q[..]], &step)[0]).collect();
            let two = fast.valid_spans([&qs[0][..], &qs[1][..]], &step);
            let four = fast.valid_spans([&qs[0][..], &qs[1][..], &qs[2][..], &qs[3][..]], &step);
            for l in 0..4 {
                assert_eq!(bits(four[l]), bits(one[l]), "{links} links, lane {l} of 4");
                assert_eq!(one[l].is_some(), fast.is_valid(&qs[l]));
                if one[l].is_some() { valid += 1 } else { invalid += 1 }
            }
            for l in 0..2 {
                assert_eq!(bits(two[l]), bits(one[l]), "{links} links, lane {l} of 2");
            }
            let mut certificate = vec![0.0; fast.certificate_len()];
            assert_eq!(bits(fast.certify(&qs[0], &step, &mut certificate)), bits(one[0]));
        }
    }
    assert!(valid > 300 && invalid > 300, "{valid} valid, {invalid} invalid");
}

#[test]
fn spans_hold_for_a_large_arm_too() {
    // The margin scales with the arm: the same world 10,000 times larger.
    let small = PlanarArm::three_link();
    let k = 1e4;
    let arm = PlanarArm {
        link_lengths: small.link_lengths.iter().map(|l| l * k).collect(),
        link_radius: small.link_radius * k,
        ..small.clone()
    };
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(8);
    let mut q = vec![0.0; 3];
    let mut wide = 0;
    for trial in 0..2000 {
        let circles: Vec<Circle> = random_circles(&small, &mut rng, 1 + trial % 4)
            .iter()
            .map(|c| Circle { center: [c.center[0] * k, c.center[1] * k], radius: c.radius * k })
            .collect();
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        space.sample(&mut rng, &mut q);
        let step = random_step(&mut rng, 3);
        let [Some(s)] = fast.valid_spans([&q[..]], &step) else { continue };
        wide += (s >= 1.0) as usize;
        let s = s.min(1e6);
        for tau in [-s, -s / 2.0, s / 3.0, s] {
            let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
            assert!(fast.is_valid(&p), "tau {tau} of span {s} from {q:?}, step {step:?}");
        }
    }
    assert!(wide > 300, "{wide} wide spans");
}

#[test]
fn spans_near_contact_stay_within_the_gap() {
    // A circle at clearance `gap` from a link: the span along any step cannot reach past it.
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(6);
    let mut q = vec![0.0; 3];
    for _ in 0..3000 {
        let Site { j, p, normal, radius, .. } = contact_site(&arm, &space, &mut rng, &mut q, 0.0);
        let step = random_step(&mut rng, 3);
        for gap in [1e-2, 1e-4, 1e-8, 1e-10, 1e-13, -1e-13] {
            let d = radius + arm.link_radius + gap;
            let c = Circle { center: [p[0] + d * normal[0], p[1] + d * normal[1]], radius };
            let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
            let [span] = fast.valid_spans([&q[..]], &step);
            assert_eq!(span.is_some(), fast.is_valid(&q), "gap {gap:e}");
            if let Some(s) = span {
                // Within the margin of contact nothing is certified, unless the step
                // leaves link `j` where it is.
                let mut cumulative = 0.0;
                let moves = (0..=j).any(|m| {
                    cumulative += step[m];
                    cumulative != 0.0
                });
                if gap <= fast.clear_margin && moves {
                    assert_eq!(s, 0.0, "gap {gap:e}, step {step:?}");
                }
                let s = s.min(1e6);
                for tau in [-s, s] {
                    let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
                    assert!(fast.is_valid(&p), "gap {gap:e}, tau {tau}");
                }
            }
        }
    }
}

#[test]
fn certified_motions_agree_with_one_by_one_motions() {
    let arm = PlanarArm::three_link();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(7);
    let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
    let (mut valid, mut invalid) = (0, 0);
    for trial in 0..3000 {
        let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        let mut draw = |q: &mut Vec<f64>| {
            (0..10_000).any(|_| {
                space.sample(&mut rng, q);
                fast.is_valid(q)
            })
        };
        if !(draw(&mut a) && draw(&mut b)) {
            continue;
        }
        // Motions that end on a joint limit, short motions, a single step, none at all.
        if trial % 7 == 0 {
            b[1] = 2.5;
        }
        let t = [1.0, 0.3, 0.05, 0.01, 0.0][trial % 5];
        let end: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect();
        for res in [0.02, 0.2, 0.002] {
            let want = motion_valid(&space, &fast, &a, &end, res);
            assert_eq!(
                motion_valid_certified(&space, &fast, &a, &end, res),
                want,
                "{a:?} → {end:?} at {res}"
            );
            if want { valid += 1 } else { invalid += 1 }
        }
    }
    assert!(valid > 500 && invalid > 500, "{valid} valid, {invalid} invalid");
}

#[test]
fn far_circles_are_not_tested_against_near_links() {
    let arm = PlanarArm::three_link();
    // 1.9 from the base: out of the first link's reach (1.0 + 0.05 + 0.1), within the others'.
    let c = Circle { center: [0.0, 1.9], radius: 0.1 };
    let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
    let per_link: Vec<usize> = fast.links.iter().map(|l| l.circles.1 - l.circles.0).collect();
    assert_eq!(per_link, [0, 1, 1]);
    // Beyond the whole arm: no tests at all.
    let far = Circle { center: [3.0, 0.0], radius: 0.1 };
    assert!(ArmBatchChecker::new(&arm, &[far]).unwrap().circles.is_empty());
    assert!(ArmBatchChecker::new(&arm, &[Circle { center: [0.0, 0.0], radius: -1.0 }]).is_err());
}
