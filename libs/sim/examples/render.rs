//! Renders the three camera images of a world from a pose and writes them as PGM files, for
//! looking at: `cargo run -p sim --example render -- WORLD.toml OUT_DIR [x y theta_deg] [--noise-free]`
//! (default pose: the world's start). Uses the shipped rig (`RigConfig::standard()`, the values
//! of `deploy/config/cameras.toml`) and the world's `[render]` table; frame seed 1.

use geometry::Pose2;
use geometry::camera::RigConfig;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim::{RenderConfig, Renderer, World};
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("render: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let noise_free = args.iter().any(|a| a == "--noise-free");
    args.retain(|a| a != "--noise-free");
    let (Some(world_path), Some(out_dir)) = (args.first(), args.get(1)) else {
        return Err("usage: render WORLD.toml OUT_DIR [x y theta_deg] [--noise-free]".into());
    };
    let world = World::load(world_path).map_err(|e| e.to_string())?;
    let pose = match &args[2..] {
        [] => world.robot().start,
        [x, y, t] => {
            let num = |s: &String| s.parse::<f64>().map_err(|e| format!("{s}: {e}"));
            Pose2::new(num(x)?, num(y)?, num(t)?.to_radians())
        }
        _ => return Err("a pose is three numbers: x y theta_deg".into()),
    };
    let rig = RigConfig::standard()
        .validate()
        .map_err(|e| e.to_string())?;
    let cfg = if noise_free {
        RenderConfig::noise_free()
    } else {
        world.render_config().clone()
    };
    let mut renderer = Renderer::new(&world, &rig, &cfg).map_err(|e| e.to_string())?;
    let sizes: Vec<(usize, usize)> = (0..3)
        .map(|i| renderer.image_size(i).unwrap_or((0, 0)))
        .collect();
    let mut images: Vec<Vec<u8>> = sizes.iter().map(|(w, h)| vec![0; w * h]).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let [a, b, c] = &mut images[..] else {
        return Err("three cameras expected".into());
    };
    renderer
        .render(pose, &mut rng, [a, b, c])
        .map_err(|e| e.to_string())?;
    let dir = PathBuf::from(out_dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for ((name, img), (w, h)) in ["left", "right", "top"].iter().zip(&images).zip(&sizes) {
        let path = dir.join(format!("{name}.pgm"));
        let mut bytes = format!("P5\n{w} {h}\n255\n").into_bytes();
        bytes.extend_from_slice(img);
        std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("{}", path.display());
    }
    Ok(())
}
