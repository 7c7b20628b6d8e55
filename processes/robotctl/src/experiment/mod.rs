//! `robotctl experiment`: the paper's experiment as a Monte-Carlo harness (DESIGN.md section 8).
//!
//! The whole closed loop runs in this process on simulated time ([`trial::run_trial`]), so it is
//! deterministic per seed and about a thousand times faster than real time. It prints a summary
//! table, and optionally one JSON record per trial and the paper's Fig. 6 as SVG.

mod plot;
pub mod trial;

use anyhow::{Context as _, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::PathBuf;
pub use trial::{TrialConfig, TrialRecord, run_trial};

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
    /// Give up on a trial after this many simulated seconds.
    #[arg(long, default_value_t = 120.0, value_name = "SECONDS", value_parser = crate::seconds)]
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
}

pub fn summarize(records: &[TrialRecord]) -> Summary {
    let n = records.len().max(1) as f64;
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
        mean_nees: finite_nees.iter().sum::<f64>() / finite_nees.len().max(1) as f64,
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

pub fn run(args: &ExperimentArgs) -> Result<()> {
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let cfg = TrialConfig {
        time_limit_s: args.time_limit,
        relocation_enabled: !args.no_relocation,
        ..TrialConfig::default()
    };
    let mut json = match &args.json {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let worlds = world_files(&args.world)?;
    let total = args.seeds * worlds.len() as u64;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut all = Vec::new();
    println!(
        "{:<24} {:>6} {:>8} {:>6} {:>6} {:>8} {:>7} {:>7} {:>9} {:>6}",
        "world",
        "trials",
        "success",
        "coll",
        "stuck",
        "time_s",
        "planar",
        "reloc",
        "door_err",
        "NEES"
    );
    let mut rows = Vec::new();
    for path in &worlds {
        let world = sim::World::load(path).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut records = Vec::new();
        for seed in args.first_seed..args.first_seed + args.seeds {
            let record = run_trial(&world, seed, &cfg)
                .with_context(|| format!("{} seed {seed}", path.display()))?;
            if let Some(out) = &mut json {
                let mut value = serde_json::to_value(&record)?;
                value["world"] = serde_json::json!(world.name());
                serde_json::to_writer(&mut *out, &value)?;
                writeln!(out)?;
            }
            records.push(record);
            bar.inc(1);
        }
        rows.push((world.name().to_owned(), summarize(&records)));
        all.extend(records);
    }
    bar.finish_and_clear();
    if worlds.len() > 1 {
        rows.push((format!("all ({} worlds)", worlds.len()), summarize(&all)));
    }
    for (name, s) in &rows {
        println!(
            "{:<24} {:>6} {:>7.1}% {:>6} {:>6} {:>8.1} {:>7.1} {:>7.1} {:>8.3}m {:>6.2}",
            name,
            s.trials,
            100.0 * s.success as f64 / s.trials.max(1) as f64,
            s.collisions,
            s.stuck,
            s.mean_time_s,
            s.planar_scans_per_run,
            s.relocations_per_run,
            s.median_door_error_m,
            s.mean_nees
        );
    }
    println!(
        "relocation {}; door_err is the median estimated-vs-true door position as the robot crosses the door line",
        if cfg.relocation_enabled {
            "on"
        } else {
            "off (baseline)"
        }
    );
    if let Some(out) = &mut json {
        out.flush()?;
    }
    if let Some(svg) = &args.plot {
        let world = sim::World::load(&worlds[0]).map_err(|e| anyhow::anyhow!("{e}"))?;
        let with = run_trial(
            &world,
            args.first_seed,
            &TrialConfig {
                relocation_enabled: true,
                ..cfg.clone()
            },
        )?;
        let without = run_trial(
            &world,
            args.first_seed,
            &TrialConfig {
                relocation_enabled: false,
                ..cfg
            },
        )?;
        plot::draw(svg, &world, &with, Some(&without))?;
        println!("figure written to {}", svg.display());
    }
    Ok(())
}
