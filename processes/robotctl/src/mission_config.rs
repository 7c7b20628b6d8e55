//! `robotctl mission-config --world FILE --out DIR [--config-dir DIR]`: the config folder the
//! robot runs a world's `[mission]` with, as `robotctl experiment` runs it there: every file of
//! the config folder copied, each checked as its process checks it, and `door-relocation.toml`
//! replaced by its keys with the mission's `[mission.door-relocation]` over them.
//! `scripts/run-sim.sh --world FILE` starts the supervised pipeline on such a folder.

use crate::experiment::{Mission, Robot};
use anyhow::{Context, Result};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MissionConfigArgs {
    /// World file whose `[mission]` table sets the robot's mission keys.
    #[arg(long, value_name = "FILE")]
    pub world: PathBuf,
    /// The processes' config files to start from.
    #[arg(long, value_name = "DIR", default_value = "deploy/config")]
    pub config_dir: PathBuf,
    /// Folder to write the configs into (created; files of the same names are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

pub fn run(args: &MissionConfigArgs) -> Result<()> {
    let world = sim::World::load(&args.world)?;
    let mission = Mission::of(&world)?;
    let robot = Robot::load(&args.config_dir, None)?;
    let relocation = mission.door_relocation(&robot.relocation)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let read = std::fs::read_dir(&args.config_dir)
        .with_context(|| format!("reading {}", args.config_dir.display()))?;
    for entry in read {
        let path = entry?.path();
        if path.is_file() {
            let to = args.out.join(path.file_name().unwrap_or_default());
            std::fs::copy(&path, &to)
                .with_context(|| format!("copying {} to {}", path.display(), to.display()))?;
        }
    }
    if !mission.door_relocation.is_empty() {
        let to = args.out.join("door-relocation.toml");
        let text = format!(
            "# {}, with [mission.door-relocation] of {} over it (robotctl mission-config).\n{}",
            args.config_dir.join("door-relocation.toml").display(),
            args.world.display(),
            toml::to_string(&relocation).context("writing door-relocation's config")?
        );
        std::fs::write(&to, text).with_context(|| format!("writing {}", to.display()))?;
    }
    println!(
        "{}: the configs of {} for world {} ({} mission key(s) of door-relocation)",
        args.out.display(),
        args.config_dir.display(),
        world.name(),
        mission.door_relocation.len()
    );
    Ok(())
}
