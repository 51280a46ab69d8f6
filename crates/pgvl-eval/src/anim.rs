//! Animated GIFs of rollouts: the world's image at every step, scaled up, with the planner's
//! path and the policy's path so far drawn over it.

use pgvl_world::World;

use crate::{EvalError, Rollout, TestTrajectory};

/// Palette: 16 grays (index = pixel / 17), then the planner's path, the policy's path and the
/// policy's current position.
const PLANNER: u8 = 16;
const POLICY: u8 = 17;
const CURRENT: u8 = 18;

fn palette() -> Vec<u8> {
    let mut p: Vec<u8> = (0..16u8).flat_map(|i| [i * 17; 3]).collect();
    p.extend([40, 200, 80, 230, 50, 50, 255, 210, 0]);
    p
}

/// Sets the pixels along the segment from `a` to `b` (frame coordinates).
fn line(frame: &mut [u8], w: usize, h: usize, a: [f32; 2], b: [f32; 2], color: u8) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) * 2.0).ceil().max(1.0) as usize;
    for i in 0..=n {
        let t = i as f32 / n as f32;
        let (x, y) = ((a[0] + (b[0] - a[0]) * t) as i64, (a[1] + (b[1] - a[1]) * t) as i64);
        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
            frame[y as usize * w + x as usize] = color;
        }
    }
}

/// An animated GIF (bytes) of `rollout` from `truth`'s start in `world`, `scale` times the
/// image size, one frame per step at 0.15 s, looping.
pub fn rollout_gif<W: World>(
    world: &W,
    truth: &TestTrajectory,
    rollout: &Rollout,
    scale: usize,
) -> Result<Vec<u8>, EvalError> {
    let spec = world.spec();
    let (ih, iw, dx, s) = (spec.image_height, spec.image_width, spec.state_dim, scale.max(1));
    let (h, w) = (ih * s, iw * s);
    let mut world = world.clone();
    let px = |x: &[f32]| {
        let p = world.robot_pixel(x);
        [p[0] * s as f32, p[1] * s as f32]
    };
    let planner: Vec<[f32; 2]> = truth.states.chunks(dx).map(&px).collect();
    let policy: Vec<[f32; 2]> = rollout.states.chunks(dx).map(&px).collect();
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, w as u16, h as u16, &palette()).map_err(gif_err)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        let mut image = vec![0u8; ih * iw];
        for (t, state) in rollout.states.chunks(dx).enumerate() {
            world.set_state(state, &truth.y)?;
            world.render(&mut image)?;
            let mut frame: Vec<u8> = (0..h * w).map(|k| image[(k / w / s) * iw + (k % w) / s] / 17).collect();
            for pair in planner.windows(2) {
                line(&mut frame, w, h, pair[0], pair[1], PLANNER);
            }
            for pair in policy[..=t].windows(2) {
                line(&mut frame, w, h, pair[0], pair[1], POLICY);
            }
            let c = policy[t];
            for d in -1..=1 {
                line(&mut frame, w, h, [c[0] - 2.0, c[1] + d as f32], [c[0] + 2.0, c[1] + d as f32], CURRENT);
            }
            let mut f = gif::Frame::from_indexed_pixels(w as u16, h as u16, frame, None);
            f.delay = 15;
            enc.write_frame(&f).map_err(gif_err)?;
        }
    }
    Ok(out)
}

fn gif_err(e: gif::EncodingError) -> EvalError {
    EvalError::InvalidConfig {
        field: "gif".into(),
        value: e.to_string(),
        expected: "an encodable animation".into(),
    }
}

#[cfg(test)]
mod tests {
    use pgvl_world::{GridConfig, GridWorld};

    use super::*;

    #[test]
    fn one_frame_per_state() {
        let world = GridWorld::new(GridConfig::default()).unwrap();
        let truth = TestTrajectory {
            y: vec![8.0, 8.0],
            states: vec![6.0, 6.0, 7.0, 7.0, 8.0, 8.0],
            actions: vec![1.0; 4],
        };
        let r = Rollout { states: truth.states.clone(), actions: truth.actions.clone(), collisions: 0 };
        let bytes = rollout_gif(&world, &truth, &r, 4).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        let mut decoder = gif::DecodeOptions::new().read_info(bytes.as_slice()).unwrap();
        assert_eq!((decoder.width(), decoder.height()), (128, 128));
        let mut frames = 0;
        while decoder.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        assert_eq!(frames, 3);
    }
}
