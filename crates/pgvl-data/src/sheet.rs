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

    fn dot(&mut self, at: [f32; 2], radius: i64, color: [u8; 3]) {
        let (cx, cy) = (at[0].floor() as i64, at[1].floor() as i64);
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy <= radius * radius {
                    self.put(cx + dx, cy + dy, color);
                }
            }
        }
    }

    fn line(&mut self, a: [f32; 2], b: [f32; 2], color: [u8; 3]) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
            self.put(p[0].floor() as i64, p[1].floor() as i64, color);
        }
    }
}

/// Writes a PNG contact sheet of `file` to `out`: for an episode split, the first frame of
/// evenly sampled episodes with the trajectory drawn over it (path in cyan, start in green,
/// end in red); for an image-only split, evenly sampled images. Returns the number of tiles.
pub fn write_contact_sheet(file: &SafetensorsFile, out: &Path, cfg: &SheetConfig) -> Result<usize> {
    let mut world = world_of(file)?;
    let spec = world.spec();
    let (h, w, s) = (spec.image_height, spec.image_width, cfg.scale.max(1));
    let images = file.info("image").map(|_| file.u8("image")).transpose()?.map(|(_, v)| v);
    let episodes =
        file.info("episode_offsets").map(|_| file.i64("episode_offsets")).transpose()?.map(|(_, v)| v);
    let (x, y, x_next) = if episodes.is_some() {
        (file.f32("x")?.1, file.f32("y")?.1, file.f32("x_next")?.1)
    } else {
        (Vec::new(), Vec::new(), Vec::new())
    };
    let available = match (&episodes, images) {
        (Some(offsets), _) => offsets.len().saturating_sub(1),
        (None, Some(img)) => img.len() / (h * w),
        (None, None) => {
            return Err(DataError::MissingTensor { path: file.path().to_path_buf(), name: "image".into() });
        }
    };
    let tiles = cfg.tiles.min(available).max(1);
    let columns = cfg.columns.clamp(1, tiles);
    let rows = tiles.div_ceil(columns);
    let gap = 4;
    let (tw, th) = (w * s, h * s);
    let mut canvas = Canvas {
        width: columns * (tw + gap) + gap,
        height: rows * (th + gap) + gap,
        rgb: vec![40; (columns * (tw + gap) + gap) * (rows * (th + gap) + gap) * 3],
    };
    let mut frame = vec![0u8; h * w];
    for tile in 0..tiles {
        let item = tile * available / tiles;
        let (ox, oy) = (gap + (tile % columns) * (tw + gap), gap + (tile / columns) * (th + gap));
        let first_step = episodes.as_ref().map(|o| o[item] as usize);
        let index = first_step.unwrap_or(item);
        match images {
            Some(img) => frame.copy_from_slice(&img[index * h * w..(index + 1) * h * w]),
            None => {
                let (dx, dy) = (spec.state_dim, spec.env_dim);
                world.set_state(&x[index * dx..(index + 1) * dx], &y[index * dy..(index + 1) * dy])?;
                world.render(&mut frame)?;
            }
        }
        for r in 0..th {
            for c in 0..tw {
                let v = frame[(r / s) * w + c / s];
                canvas.put((ox + c) as i64, (oy + r) as i64, [v, v, v]);
            }
        }
        if let Some(offsets) = &episodes {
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
            for pair in points.windows(2) {
                canvas.line(pair[0], pair[1], [0, 200, 255]);
            }
            if let (Some(&a), Some(&b)) = (points.first(), points.last()) {
                canvas.dot(a, 2, [40, 220, 60]);
                canvas.dot(b, 2, [240, 40, 40]);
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
