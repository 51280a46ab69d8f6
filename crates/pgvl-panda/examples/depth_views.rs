//! Depth images and shaded views of every scene family, the arm at its problem's goal: one PNG
//! contact sheet (a column per family: the shaded view above, the depth below, nearer darker).
//!
//! `cargo run --release -p pgvl-panda --example depth_views -- OUT.png [SIZE] [SEED]` (SIZE
//! pixels a side, default 128).

use pgvl_panda::scene::DrawConfig;
use pgvl_panda::{Camera, Family, PandaChecker, draw_problem};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: depth_views OUT.png [SIZE] [SEED]")?;
    let size: usize = args.next().map_or(Ok(128), |a| a.parse())?;
    let seed: u64 = args.next().map_or(Ok(0), |a| a.parse())?;
    let camera = Camera { width: size, height: size, ..Camera::default() };
    camera.validate()?;
    let n = Family::ALL.len();
    let (w, h) = (n * size, 2 * size);
    let mut rgb = vec![0u8; w * h * 3];
    for (k, f) in Family::ALL.into_iter().enumerate() {
        let scene = f.generate(seed);
        let checker = PandaChecker::with_hand(&scene.obstacles, 0.0, 0.04)?;
        let problem = draw_problem(&scene, &checker, seed, &DrawConfig::default())?;
        let img = camera.depth(&scene.obstacles, &problem.goal, 0.04);
        let shaded = img.shaded();
        let depth = img.normalised();
        for row in 0..size {
            for col in 0..size {
                let p = row * size + col;
                let top = ((row * w) + k * size + col) * 3;
                rgb[top..top + 3].copy_from_slice(&shaded[p]);
                let g = (255.0 * depth[p].clamp(0.0, 1.0)) as u8;
                let bottom = (((row + size) * w) + k * size + col) * 3;
                rgb[bottom..bottom + 3].copy_from_slice(&[g, g, g]);
            }
        }
        println!("{}: {} obstacles, goal {:?}", f.name(), scene.obstacles.len(), problem.goal);
    }
    let file = std::fs::File::create(&out)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&rgb)?;
    println!("wrote {out} ({w}x{h})");
    Ok(())
}
