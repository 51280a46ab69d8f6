//! Contact sheets: sampled frames with their trajectories drawn, so a person can see that a
//! dataset is right.

use std::path::Path;

use pgvl_world::{AnyWorld, World};

use crate::store::temporary_path;
use crate::{DataError, Result, SafetensorsFile};

/// Layout of a contact sheet.
#[derive(Debug, Clone)]
pub struct SheetConfig {
    /// Number of tiles (episodes, or images for an image-only split), sampled evenly.
    pub tiles: usize,
    /// Tiles per row.
    pub columns: usize,
    /// Upscaling of each frame (nearest neighbour).
    pub scale: usize,
}

impl Default for SheetConfig {
    fn default() -> Self {
        Self { tiles: 16, columns: 4, scale: 4 }
    }
}

/// Rebuilds the world a dataset file was generated in from its `world` and `world_config`
/// metadata.
fn world_of(file: &SafetensorsFile) -> Result<AnyWorld> {
    let name = file.meta("world")?;
    AnyWorld::from_meta(name, file.meta("world_config")?).map_err(|e| DataError::BadMetadata {
        path: file.path().to_path_buf(),
        key: "world_config".into(),
        reason: e.to_string(),
    })
}

/// The largest contact sheet drawn, in pixels (192 MiB of RGB): frames are upscaled less, down
/// to not at all, to stay within it, and a sheet of too many tiles even then is refused.
const MAX_SHEET_PIXELS: usize = 64 << 20;

/// A rectangle of canvas pixels, `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Rect {
    /// Whether `p` lies within `margin` pixels of the rectangle (false for a non-finite point).
    fn near(&self, p: [f32; 2], margin: f64) -> bool {
        let (x, y) = (f64::from(p[0]), f64::from(p[1]));
        x >= self.x0 - margin && x <= self.x1 + margin && y >= self.y0 - margin && y <= self.y1 + margin
    }

    /// The part of the segment `a`–`b` within the rectangle (Liang–Barsky), or `None` when none
    /// is or an end is not finite; the ends are within the rectangle. A segment inside is
    /// returned as it is, bit for bit.
    fn clip(&self, a: [f32; 2], b: [f32; 2]) -> Option<([f32; 2], [f32; 2])> {
        if !a.iter().chain(&b).all(|v| v.is_finite()) {
            return None;
        }
        let (ax, ay) = (f64::from(a[0]), f64::from(a[1]));
        let (dx, dy) = (f64::from(b[0]) - ax, f64::from(b[1]) - ay);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [(-dx, ax - self.x0), (dx, self.x1 - ax), (-dy, ay - self.y0), (dy, self.y1 - ay)] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if t0 > t1 {
            return None;
        }
        // A cut end lies on the rectangle; rounding (an end 1e30 pixels away) can put it far off,
        // so it is clamped back.
        let at = |t: f64| {
            [(ax + dx * t).clamp(self.x0, self.x1) as f32, (ay + dy * t).clamp(self.y0, self.y1) as f32]
        };
        Some((if t0 > 0.0 { at(t0) } else { a }, if t1 < 1.0 { at(t1) } else { b }))
    }
}

/// An RGB canvas.
struct Canvas {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// A disc at `at`, drawn only when its centre is within `radius` of `within`.
    fn dot(&mut self, at: [f32; 2], radius: i64, color: [u8; 3], within: Rect) {
        if !within.near(at, radius as f64) {
            return;
        }
        let (cx, cy) = (at[0].floor() as i64, at[1].floor() as i64);
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy <= radius * radius {
                    self.put(cx + dx, cy + dy, color);
                }
            }
        }
    }

    /// The segment `a`–`b`, its part within `within` only (nothing when an end is not finite).
    fn line(&mut self, a: [f32; 2], b: [f32; 2], color: [u8; 3], within: Rect) {
        let Some((a, b)) = within.clip(a, b) else { return };
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
            self.put(p[0].floor() as i64, p[1].floor() as i64, color);
        }
    }
}

/// The tensors of `file` that a contact sheet reads, each checked against the world's spec:
/// `image` `[N, H, W]`; for an episode split also `x`, `x_next` `[N, dx]`, `y` `[N, dy]` and
/// `episode_offsets` from 0, non-decreasing, to N.
struct Sheet<'a> {
    images: Option<&'a [u8]>,
    offsets: Option<Vec<i64>>,
    x: Vec<f32>,
    y: Vec<f32>,
    x_next: Vec<f32>,
    /// Episodes, or images of an image-only split.
    available: usize,
}

impl<'a> Sheet<'a> {
    fn read(file: &'a SafetensorsFile, spec: &pgvl_world::WorldSpec) -> Result<Self> {
        let (h, w) = (spec.image_height, spec.image_width);
        let bad = |name: &str, expected: String, found: String| DataError::BadTensor {
            path: file.path().to_path_buf(),
            name: name.into(),
            expected,
            found,
        };
        let images = match file.info("image") {
            None => None,
            Some(_) => {
                let (shape, v) = file.u8("image")?;
                if !(shape.len() == 3 && shape[1] == h && shape[2] == w) {
                    return Err(bad(
                        "image",
                        format!("shape [N, {h}, {w}] (the `{}` world's frames)", spec.name),
                        format!("shape {shape:?}"),
                    ));
                }
                Some((shape[0], v))
            }
        };
        let Some(_) = file.info("episode_offsets") else {
            let Some((n, v)) = images else {
                return Err(DataError::MissingTensor {
                    path: file.path().to_path_buf(),
                    name: "image".into(),
                });
            };
            if n == 0 {
                return Err(bad("image", "at least one image to draw".into(), "shape [0, ..]".into()));
            }
            return Ok(Self {
                images: Some(v),
                offsets: None,
                x: vec![],
                y: vec![],
                x_next: vec![],
                available: n,
            });
        };
        let (_, offsets) = file.i64("episode_offsets")?;
        let mut rows = None;
        let mut read = |name: &str, dim: usize| -> Result<Vec<f32>> {
            let (shape, v) = file.f32(name)?;
            if !(shape.len() == 2 && shape[1] == dim && rows.is_none_or(|n| n == shape[0])) {
                let n = rows.map_or("N".to_string(), |n: usize| n.to_string());
                return Err(bad(name, format!("shape [{n}, {dim}]"), format!("shape {shape:?}")));
            }
            rows = Some(shape[0]);
            Ok(v)
        };
        let x = read("x", spec.state_dim)?;
        let x_next = read("x_next", spec.state_dim)?;
        let y = read("y", spec.env_dim)?;
        let steps = rows.unwrap_or(0);
        if let Some((n, _)) = images
            && n != steps
        {
            return Err(bad("image", format!("{steps} frames, one per step of `x`"), format!("{n}")));
        }
        let offsets_bad = |found: String| {
            bad(
                "episode_offsets",
                format!("at least one episode: non-decreasing offsets from 0 to the {steps} steps of `x`"),
                found,
            )
        };
        if offsets.len() < 2 || offsets[0] != 0 || offsets[offsets.len() - 1] != steps as i64 {
            return Err(offsets_bad(format!(
                "{} offsets, {:?} to {:?}",
                offsets.len(),
                offsets.first(),
                offsets.last()
            )));
        }
        if let Some(w) = offsets.windows(2).find(|w| w[1] < w[0]) {
            return Err(offsets_bad(format!("offset {} after {}", w[1], w[0])));
        }
        Ok(Self {
            images: images.map(|(_, v)| v),
            available: offsets.len() - 1,
            offsets: Some(offsets),
            x,
            y,
            x_next,
        })
    }
}

/// Writes a PNG contact sheet of `file` to `out`: for an episode split, the first frame of
/// evenly sampled episodes with the trajectory drawn over it (path in cyan, start in green,
/// end in red; each drawn within its tile, and states off the frame or not finite are left
/// out); for an image-only split, evenly sampled images. Returns the number of tiles. Fails on
/// tensors whose shapes do not match the world's (frames of another size, states of another
/// dimension, offsets past the steps), on states the world refuses to render, and on a sheet
/// of more than 64 Mi pixels even with frames at their own size (too many tiles; frames are
/// upscaled less than `cfg.scale` where that keeps a sheet within it).
pub fn write_contact_sheet(file: &SafetensorsFile, out: &Path, cfg: &SheetConfig) -> Result<usize> {
    let mut world = world_of(file)?;
    let spec = world.spec();
    let (h, w) = (spec.image_height, spec.image_width);
    let sheet = Sheet::read(file, &spec)?;
    let (images, episodes, available) = (sheet.images, &sheet.offsets, sheet.available);
    let (x, y, x_next) = (&sheet.x, &sheet.y, &sheet.x_next);
    let tiles = cfg.tiles.min(available).max(1);
    let columns = cfg.columns.clamp(1, tiles);
    let rows = tiles.div_ceil(columns);
    let gap = 4;
    // The canvas at scale `s`, in pixels (None on overflow).
    let size = |s: usize| -> Option<(usize, usize)> {
        let width = columns.checked_mul(w.checked_mul(s)?.checked_add(gap)?)?.checked_add(gap)?;
        let height = rows.checked_mul(h.checked_mul(s)?.checked_add(gap)?)?.checked_add(gap)?;
        width.checked_mul(height).filter(|&p| p <= MAX_SHEET_PIXELS).map(|_| (width, height))
    };
    let s = (1..=cfg.scale.max(1)).rev().find(|&s| size(s).is_some()).ok_or_else(|| {
        DataError::InvalidConfig {
            field: "tiles".into(),
            value: cfg.tiles.to_string(),
            expected: format!(
                "few enough tiles of {w}×{h} frames for a contact sheet of at most {MAX_SHEET_PIXELS} pixels"
            ),
        }
    })?;
    let (width, height) = size(s).expect("found above");
    let (tw, th) = (w * s, h * s);
    let mut canvas = Canvas { width, height, rgb: vec![40; width * height * 3] };
    let mut frame = vec![0u8; h * w];
    for tile in 0..tiles {
        let item = tile * available / tiles;
        let (ox, oy) = (gap + (tile % columns) * (tw + gap), gap + (tile / columns) * (th + gap));
        let first_step = episodes.as_ref().map(|o| o[item] as usize);
        let index = first_step.unwrap_or(item);
        // An empty last episode starts past the last step: its tile has no frame.
        let steps = episodes.as_ref().map_or(available, |o| o[o.len() - 1] as usize);
        if index < steps {
            match images {
                Some(img) => frame.copy_from_slice(&img[index * h * w..(index + 1) * h * w]),
                None => {
                    let (dx, dy) = (spec.state_dim, spec.env_dim);
                    world
                        .set_state(&x[index * dx..(index + 1) * dx], &y[index * dy..(index + 1) * dy])
                        .map_err(|e| DataError::BadTensor {
                            path: file.path().to_path_buf(),
                            name: "x".into(),
                            expected: "states the world can render".into(),
                            found: format!("step {index}: {e}"),
                        })?;
                    world.render(&mut frame)?;
                }
            }
            for r in 0..th {
                for c in 0..tw {
                    let v = frame[(r / s) * w + c / s];
                    canvas.put((ox + c) as i64, (oy + r) as i64, [v, v, v]);
                }
            }
        }
        if let Some(offsets) = episodes {
            let (start, end) = (offsets[item] as usize, offsets[item + 1] as usize);
            let dx = spec.state_dim;
            let px = |state: &[f32]| {
                let p = world.robot_pixel(state);
                [ox as f32 + p[0] * s as f32, oy as f32 + p[1] * s as f32]
            };
            let mut points: Vec<[f32; 2]> = (start..end).map(|k| px(&x[k * dx..(k + 1) * dx])).collect();
            if end > start {
                points.push(px(&x_next[(end - 1) * dx..end * dx]));
            }
            let within = Rect { x0: ox as f64, y0: oy as f64, x1: (ox + tw) as f64, y1: (oy + th) as f64 };
            for pair in points.windows(2) {
                canvas.line(pair[0], pair[1], [0, 200, 255], within);
            }
            if let (Some(&a), Some(&b)) = (points.first(), points.last()) {
                canvas.dot(a, 2, [40, 220, 60], within);
                canvas.dot(b, 2, [240, 40, 40], within);
            }
        }
    }
    write_png(out, canvas.width, canvas.height, &canvas.rgb)?;
    Ok(tiles)
}

fn write_png(out: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<()> {
    let tmp = temporary_path(out);
    let encode = || -> std::result::Result<(), String> {
        let file = std::fs::File::create(&tmp).map_err(|e| e.to_string())?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(rgb).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())
    };
    encode().map_err(|reason| {
        let _ = std::fs::remove_file(&tmp);
        DataError::Png { path: out.to_path_buf(), reason }
    })?;
    std::fs::rename(&tmp, out).map_err(DataError::io(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_clipped_to_their_tile_and_left_alone_inside_it() {
        let r = Rect { x0: 4.0, y0: 4.0, x1: 132.0, y1: 132.0 };
        let (a, b) = ([10.25f32, 20.5], [100.75f32, 90.125]);
        assert_eq!(r.clip(a, b), Some((a, b)), "inside: bit for bit");
        let (c, d) = r.clip([-1e30, 50.0], [50.0, 50.0]).unwrap();
        assert_eq!(d, [50.0, 50.0]);
        assert!(r.near(c, 0.0) && c[0] < 10.0, "{c:?}");
        let (c, d) = r.clip([-10.0, 50.0], [50.0, 50.0]).unwrap();
        assert_eq!((c, d), ([4.0, 50.0], [50.0, 50.0]));
        assert_eq!(r.clip([1e30, 1e30], [2e30, 2e30]), None);
        assert_eq!(r.clip([f32::NAN, 5.0], [10.0, 10.0]), None);
        assert_eq!(r.clip([f32::INFINITY, 5.0], [10.0, 10.0]), None);
        let (c, d) = r.clip([-f32::MAX, -f32::MAX], [f32::MAX, f32::MAX]).unwrap();
        assert!(r.near(c, 0.0) && r.near(d, 0.0), "{c:?} {d:?}");
        assert!(!r.near([1e30, 10.0], 2.0) && !r.near([f32::NAN, 10.0], 2.0));
    }
}
