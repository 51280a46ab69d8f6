//! Animated GIFs of rollouts: the world's image at every step, scaled up, with the planner's
//! path and the policy's path so far drawn over it; in a world with a colour view
//! ([`World::render_rgb`], the Panda's shaded view) that view on the left and the image the
//! policies see on the right, both with the paths.

use pgvl_world::World;

use crate::{EvalError, Rollout, TestTrajectory};

/// Palette: 16 grays (index = pixel / 17), then the planner's path, the policy's path and the
/// policy's current position, then a 6 × 6 × 6 colour cube for the colour view.
const PLANNER: u8 = 16;
const POLICY: u8 = 17;
const CURRENT: u8 = 18;
/// The colour cube's first index: red, green and blue in six levels each, red most significant.
const CUBE: u8 = 19;

fn palette() -> Vec<u8> {
    let mut p: Vec<u8> = (0..16u8).flat_map(|i| [i * 17; 3]).collect();
    p.extend([40, 200, 80, 230, 50, 50, 255, 210, 0]);
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                p.extend([r * 51, g * 51, b * 51]);
            }
        }
    }
    p
}

/// The colour cube's index nearest to an RGB colour.
fn cube_index(rgb: &[u8]) -> u8 {
    let level = |v: u8| (u16::from(v) * 5 + 127) / 255; // 0..=5, nearest of 0, 51, .., 255
    CUBE + (level(rgb[0]) * 36 + level(rgb[1]) * 6 + level(rgb[2])) as u8
}

/// One view in a frame: `w × h` pixels from column `x0` of a frame `stride` pixels wide.
#[derive(Clone, Copy)]
struct Panel {
    x0: usize,
    w: usize,
    h: usize,
    stride: usize,
}

impl Panel {
    /// Sets the pixels along the segment from `a` to `b` (panel coordinates), clipped to it.
    fn line(self, frame: &mut [u8], a: [f32; 2], b: [f32; 2], color: u8) {
        let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let (x, y) = ((a[0] + (b[0] - a[0]) * t) as i64, (a[1] + (b[1] - a[1]) * t) as i64);
            if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
                frame[y as usize * self.stride + self.x0 + x as usize] = color;
            }
        }
    }
}

/// An animated GIF (bytes) of `rollout` from `truth`'s start in `world`, `scale` times the
/// image size, one frame per step at 0.15 s, looping. In a world with a colour view the frame
/// is twice as wide: the colour view (in a 216-colour cube) on the left, the image on the right.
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
    let mut rgb = vec![0u8; ih * iw * 3];
    if let Some(first) = rollout.states.chunks(dx).next() {
        world.set_state(first, &truth.y)?;
    }
    let colour = world.render_rgb(&mut rgb)?;
    let stride = if colour { 2 * w } else { w };
    let panels: Vec<Panel> =
        (0..if colour { 2 } else { 1 }).map(|k| Panel { x0: k * w, w, h, stride }).collect();
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, stride as u16, h as u16, &palette()).map_err(gif_err)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        let mut image = vec![0u8; ih * iw];
        for (t, state) in rollout.states.chunks(dx).enumerate() {
            world.set_state(state, &truth.y)?;
            world.render(&mut image)?;
            let mut frame = vec![0u8; stride * h];
            let grey = panels[panels.len() - 1];
            for y in 0..h {
                for x in 0..w {
                    let k = (y / s) * iw + x / s;
                    frame[y * stride + grey.x0 + x] = image[k] / 17;
                }
            }
            if colour {
                world.render_rgb(&mut rgb)?;
                for y in 0..h {
                    for x in 0..w {
                        let k = (y / s) * iw + x / s;
                        frame[y * stride + x] = cube_index(&rgb[3 * k..3 * k + 3]);
                    }
                }
            }
            for panel in &panels {
                for pair in planner.windows(2) {
                    panel.line(&mut frame, pair[0], pair[1], PLANNER);
                }
                for pair in policy[..=t].windows(2) {
                    panel.line(&mut frame, pair[0], pair[1], POLICY);
                }
                let c = policy[t];
                for d in -1..=1 {
                    let (a, b) = ([c[0] - 2.0, c[1] + d as f32], [c[0] + 2.0, c[1] + d as f32]);
                    panel.line(&mut frame, a, b, CURRENT);
                }
            }
            let mut f = gif::Frame::from_indexed_pixels(stride as u16, h as u16, frame, None);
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

    #[test]
    fn the_colour_cube_holds_its_corners_and_rounds_to_the_nearest_level() {
        let p = palette();
        assert!(p.len() <= 256 * 3, "{} colours", p.len() / 3);
        for rgb in [[0u8, 0, 0], [255, 255, 255], [255, 0, 51], [102, 153, 204]] {
            let i = usize::from(cube_index(&rgb));
            assert_eq!(p[3 * i..3 * i + 3], rgb, "{rgb:?} is in the cube exactly");
        }
        assert_eq!(cube_index(&[25, 26, 77]), cube_index(&[0, 51, 102]));
    }
}
