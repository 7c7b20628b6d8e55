//! `robotctl experiment`: the paper's experiment as a Monte-Carlo harness (DESIGN.md section 8).
//!
//! The whole closed loop runs in this process on simulated time ([`trial::run_trial`]): the
//! stage step types of the processes, with the processes' configs (`--config-dir`, the rig of
//! `--cameras`), vision in the loop. It is deterministic per seed, whatever the number of
//! threads the trials run on (`--threads`; results are kept in world and seed order). It prints
//! a summary table, and optionally one JSON record per trial and the paper's Fig. 6 as SVG.
//!
//! A world file may carry a `[mission]` table ([`trial::Mission`]): `expect` (`pass`, the
//! default: pass the target door and reach the goal beyond it; `no_open_door`: stop within
//! the time limit, "no door found" or "door closed"; `door_closed`: stand before the closed
//! door), and
//! `[mission.door-relocation]`, keys of door-relocation's config file (`closed_door`, `[exit]`)
//! that this mission sets over the config folder's.

mod plot;
pub mod trial;

use anyhow::{Context as _, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::io::Write;
use std::path::PathBuf;
pub use trial::{Expect, Mission, Robot, TrialConfig, TrialRecord, VisionSource, run_trial};

#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// World file (deploy/worlds/*.toml), or a folder meaning every `*.toml` in it (sorted by
    /// name); repeat for several. Several worlds print one row each and a total.
    #[arg(long, value_name = "FILE|DIR", required = true)]
    pub world: Vec<PathBuf>,
    /// Trials per world, seeds `first-seed .. first-seed + seeds`.
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Never update the door estimate from the laser: the paper's baseline.
    #[arg(long)]
    pub no_relocation: bool,
    /// The processes' config files (lidar-stream.toml, motor-command.toml, camera-capture.toml,
    /// door-vision.toml, scan-correction.toml, door-relocation.toml, navigator.toml): the
    /// robot the trials run.
    #[arg(long, value_name = "DIR", default_value = "deploy/config")]
    pub config_dir: PathBuf,
    /// The camera rig; `cameras.toml` in the config folder without it.
    #[arg(long, value_name = "FILE")]
    pub cameras: Option<PathBuf>,
    /// Where door fixes come from: rendered frames through door-vision's detector, or the
    /// simulator's vision error model (no images; for comparison only).
    #[arg(long, value_enum, default_value_t = VisionSource::Detector)]
    pub vision: VisionSource,
    /// Run vision on every camera frame, also while door-relocation ignores it (by default it
    /// runs only while it can change what the robot does; this checks that claim).
    #[arg(long)]
    pub vision_every_frame: bool,
    /// Threads the trials run on (default: every core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Give up on a trial after this many simulated seconds (the navigator's own search gives
    /// up after 120 s).
    #[arg(long, default_value_t = 300.0, value_name = "SECONDS", value_parser = crate::seconds)]
    pub time_limit: f64,
    /// Write one JSON record per trial, one per line.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Draw the paper's Fig. 6 for the first seed of the first world (both runs, with and
    /// without relocation) as SVG.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
}

/// Aggregates of a set of trials.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Summary {
    pub trials: usize,
    pub success: usize,
    pub collisions: usize,
    pub stuck: usize,
    pub mean_time_s: f64,
    pub planar_scans_per_run: f64,
    pub relocations_per_run: f64,
    pub median_door_error_m: f64,
    pub mean_nees: f64,
    /// Over the trials with a fix.
    pub mean_time_to_first_fix_s: f64,
    pub vision_fixes_per_run: f64,
    pub mean_search_time_s: f64,
    pub false_door_fixes: u32,
    pub confirmations_rejected: u32,
}

pub fn summarize(records: &[TrialRecord]) -> Summary {
    let n = records.len() as f64;
    // The mean of nothing is no number.
    let mean_of = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let mean = |f: &dyn Fn(&TrialRecord) -> f64| records.iter().map(f).sum::<f64>() / n;
    let mut errors: Vec<f64> = records
        .iter()
        .map(|r| r.door_error_m)
        .filter(|e| e.is_finite())
        .collect();
    errors.sort_by(f64::total_cmp);
    let finite_nees: Vec<f64> = records
        .iter()
        .map(|r| r.nees_mean)
        .filter(|e| e.is_finite())
        .collect();
    Summary {
        trials: records.len(),
        success: records.iter().filter(|r| r.success).count(),
        collisions: records.iter().filter(|r| r.collision).count(),
        stuck: records.iter().filter(|r| r.stuck).count(),
        mean_time_s: mean(&|r| r.time_s),
        planar_scans_per_run: mean(&|r| f64::from(r.planar_scans)),
        relocations_per_run: mean(&|r| f64::from(r.relocations)),
        median_door_error_m: errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN),
        mean_nees: mean_of(&finite_nees),
        mean_time_to_first_fix_s: mean_of(
            &records
                .iter()
                .map(|r| r.time_to_first_fix_s)
                .filter(|t| t.is_finite())
                .collect::<Vec<_>>(),
        ),
        vision_fixes_per_run: mean(&|r| f64::from(r.vision_fixes)),
        mean_search_time_s: mean(&|r| r.search_time_s),
        false_door_fixes: records.iter().map(|r| r.false_door_fixes).sum(),
        confirmations_rejected: records.iter().map(|r| r.confirmations_rejected).sum(),
    }
}

/// The world files named by `--world`: files as given, folders expanded to their `*.toml` files
/// sorted by name (not recursive).
pub fn world_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for path in paths {
        if !path.is_dir() {
            files.push(path.clone());
            continue;
        }
        let mut found = Vec::new();
        for entry in
            std::fs::read_dir(path).with_context(|| format!("reading {}", path.display()))?
        {
            let p = entry
                .with_context(|| format!("reading {}", path.display()))?
                .path();
            if p.is_file() && p.extension().is_some_and(|e| e == "toml") {
                found.push(p);
            }
        }
        if found.is_empty() {
            bail!("{}: no *.toml world file in this folder", path.display());
        }
        found.sort();
        files.extend(found);
    }
    Ok(files)
}

/// Runs the trials `jobs` (world index, seed) on `threads` threads (every core when `None`),
/// calling `done` after each; the records come back in the order of `jobs`, whatever the
/// threads: each trial is deterministic on its own.
pub fn run_trials(
    worlds: &[sim::World],
    jobs: &[(usize, u64)],
    cfg: &TrialConfig,
    threads: Option<usize>,
    done: impl Fn() + Sync,
) -> Result<Vec<Result<TrialRecord, trial::TrialError>>> {
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the trial threads")?;
    Ok(pool.install(|| {
        jobs.par_iter()
            .map(|&(w, seed)| {
                let record = run_trial(&worlds[w], seed, cfg);
                done();
                record
            })
            .collect()
    }))
}

pub fn run(args: &ExperimentArgs) -> Result<()> {
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if args.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let robot = Robot::load(&args.config_dir, args.cameras.as_deref())?;
    let cfg = TrialConfig {
        time_limit_s: args.time_limit,
        relocation_enabled: !args.no_relocation,
        vision: args.vision,
        every_frame: args.vision_every_frame,
        ..TrialConfig::new(robot)
    };
    let mut json = match &args.json {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let files = world_files(&args.world)?;
    let worlds = files
        .iter()
        .map(|path| sim::World::load(path).map_err(|e| anyhow::anyhow!("{e}")))
        .collect::<Result<Vec<_>>>()?;
    let seeds = args.first_seed..args.first_seed + args.seeds;
    let jobs: Vec<(usize, u64)> = (0..worlds.len())
        .flat_map(|w| seeds.clone().map(move |seed| (w, seed)))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results = run_trials(&worlds, &jobs, &cfg, args.threads, || bar.inc(1))?;
    bar.finish_and_clear();
    let mut by_world: Vec<Vec<TrialRecord>> = vec![Vec::new(); worlds.len()];
    for (&(w, seed), record) in jobs.iter().zip(results) {
        let record = record.with_context(|| format!("{} seed {seed}", files[w].display()))?;
        if let Some(out) = &mut json {
            let mut value = serde_json::to_value(&record)?;
            value["world"] = serde_json::json!(worlds[w].name());
            serde_json::to_writer(&mut *out, &value)?;
            writeln!(out)?;
        }
        by_world[w].push(record);
    }
    println!(
        "{:<24} {:>6} {:>8} {:>6} {:>6} {:>8} {:>7} {:>7} {:>9} {:>6} {:>6} {:>8} {:>6}",
        "world",
        "trials",
        "success",
        "coll",
        "stuck",
        "time_s",
        "planar",
        "reloc",
        "door_err",
        "NEES",
        "fix_s",
        "search_s",
        "false"
    );
    let mut rows: Vec<(String, Summary)> = worlds
        .iter()
        .zip(&by_world)
        .map(|(w, r)| (w.name().to_owned(), summarize(r)))
        .collect();
    if worlds.len() > 1 {
        let all: Vec<TrialRecord> = by_world.concat();
        rows.push((format!("all ({} worlds)", worlds.len()), summarize(&all)));
    }
    for (name, s) in &rows {
        println!(
            "{:<24} {:>6} {:>7.1}% {:>6} {:>6} {:>8.1} {:>7.1} {:>7.1} {:>8.3}m {:>6.2} {:>6.1} {:>8.1} {:>6}",
            name,
            s.trials,
            100.0 * s.success as f64 / s.trials.max(1) as f64,
            s.collisions,
            s.stuck,
            s.mean_time_s,
            s.planar_scans_per_run,
            s.relocations_per_run,
            s.median_door_error_m,
            s.mean_nees,
            s.mean_time_to_first_fix_s,
            s.mean_search_time_s,
            s.false_door_fixes
        );
    }
    println!(
        "relocation {}, vision {}; door_err is the median estimated-vs-true door position as the robot \
         crosses the door line, fix_s the mean time to the first door fix, search_s the mean time spent \
         searching for a door, false the fixes on a door that is not the exit; success is what each \
         world's [mission] expects (default: passing its door)",
        if cfg.relocation_enabled {
            "on"
        } else {
            "off (baseline)"
        },
        match cfg.vision {
            VisionSource::Detector => "detector (rendered frames)",
            VisionSource::Model => "error model",
        }
    );
    if let Some(out) = &mut json {
        out.flush()?;
    }
    if let Some(svg) = &args.plot {
        let with = run_trial(
            &worlds[0],
            args.first_seed,
            &TrialConfig {
                relocation_enabled: true,
                ..cfg.clone()
            },
        )?;
        let without = run_trial(
            &worlds[0],
            args.first_seed,
            &TrialConfig {
                relocation_enabled: false,
                ..cfg
            },
        )?;
        plot::draw(svg, &worlds[0], &with, Some(&without))?;
        println!("figure written to {}", svg.display());
    }
    Ok(())
}
