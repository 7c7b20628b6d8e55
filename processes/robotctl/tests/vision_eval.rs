//! `robotctl vision-eval` in the test suite (issue #7 item 7): a short run on paper-room with
//! thresholds, and the `--json` records through the binary.
//!
//! What it proves: on views rendered by `libs/sim` the detector finds the exit door (not the
//! decoy side doorway) in nearly every fully visible view, reports no wrong door, within a few
//! centimetres, with a `P0` of the right size; and the JSON contract of DESIGN.md section 8
//! holds. The thresholds leave margin over the measured figures (100 % detected, no false door,
//! millimetre errors, mean NEES about 3 on 200 views) so that a small change of the renderer's
//! random streams does not break the test, while a regression of the detector does.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

fn world_path() -> PathBuf {
    testkit::deploy("worlds/paper-room.toml")
}

/// `robotctl vision-eval --world WORLD --json JSON` with `extra` arguments; stdout once it passed.
fn vision_eval(world: &Path, json: &Path, extra: &[&str]) -> String {
    let (world, json) = (world.to_str().unwrap(), json.to_str().unwrap());
    let mut args = vec!["vision-eval", "--world", world, "--json", json];
    args.extend_from_slice(extra);
    let out = testkit::run(env!("CARGO_BIN_EXE_robotctl"), &args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}{}", testkit::stderr(&out));
    stdout
}

#[test]
fn paper_room_views_meet_the_detection_thresholds() {
    let world = sim::World::load(world_path()).unwrap();
    let rig = runtime::config::load_rig(None).unwrap();
    let cfg = robotctl::vision_eval::load_vision_config(None).unwrap();
    let records = robotctl::vision_eval::evaluate(&world, &rig, &cfg, 3, 30, None).unwrap();
    assert_eq!(records.len(), 30);
    let s = robotctl::vision_eval::summarize(&records);
    println!("{}", robotctl::vision_eval::table(&records));
    assert!(s.fully_visible >= 6, "too few fully visible views: {s:?}");
    assert!(
        s.detected_visible as f64 >= 0.8 * s.fully_visible as f64,
        "detection rate: {s:?}"
    );
    assert!(s.false_doors <= 1, "false doors: {s:?}");
    assert!(s.median_depth_error_m.abs() <= 0.03, "depth error: {s:?}");
    assert!(
        s.median_lateral_error_m.abs() <= 0.01,
        "lateral error: {s:?}"
    );
    // A consistent P0 gives 3 on average; a short run and a heavy tail allow a wide band,
    // but not the 0.01-0.1 of an inflated P0 nor the hundreds of an overconfident one.
    assert!(
        (0.8..=10.0).contains(&s.mean_nees),
        "mean NEES of P0: {s:?}"
    );
}

#[test]
fn saved_views_are_binary_pgm_triplets() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("views.json");
    let views = dir.path().join("views");
    let save = views.to_str().unwrap();
    vision_eval(&world_path(), &json, &["--poses", "2", "--save", save]);
    for name in ["000000", "000001"] {
        for c in 0..3 {
            let path = views.join(format!("{name}_{c}.pgm"));
            let bytes = std::fs::read(&path).unwrap();
            let header: Vec<&[u8]> = bytes.split(u8::is_ascii_whitespace).take(4).collect();
            assert_eq!(
                header,
                [&b"P5"[..], b"640", b"480", b"255"],
                "{}",
                path.display()
            );
            let image = image::load_from_memory(&bytes).unwrap();
            assert_eq!((image.width(), image.height()), (640, 480));
            assert_eq!(image.color(), image::ColorType::L8);
        }
    }
}

#[test]
fn the_json_records_carry_the_documented_fields() {
    let dir = std::env::temp_dir().join(format!("vision-eval-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("views.json");
    let stdout = vision_eval(&world_path(), &json, &["--poses", "4", "--seed", "5"]);
    assert!(stdout.contains("| within 5 m |"), "{stdout}");
    let text = std::fs::read_to_string(&json).unwrap();
    let records: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(records.len(), 4);
    for r in &records {
        let distance = r["distance_m"].as_f64().unwrap();
        assert!((1.5..8.0).contains(&distance), "{r}");
        let detected = r["detected"].as_bool().unwrap();
        assert!(r["false_door"].is_boolean(), "{r}");
        for key in ["depth_error_m", "lateral_error_m", "nees"] {
            // Errors are numbers when detected; NaN serializes as null otherwise.
            assert_eq!(r[key].is_f64(), detected, "{key} in {r}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_detector_config_is_read_from_door_visions_own_file() {
    use robotctl::vision_eval::load_vision_config;
    let shipped = testkit::deploy("config/door-vision.toml");
    // The shipped file states the defaults.
    assert_eq!(
        load_vision_config(Some(&shipped)).unwrap(),
        load_vision_config(None).unwrap()
    );
    // A value in the [vision] table of a door-vision config is the one the detector runs with.
    let dir = std::env::temp_dir().join(format!("vision-eval-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let edited = dir.join("door-vision.toml");
    let text = "frame_deadline_ms = 2000\n[vision]\ncovariance_scale = 1.2\n";
    std::fs::write(&edited, text).unwrap();
    assert_eq!(
        load_vision_config(Some(&edited)).unwrap().covariance_scale,
        1.2
    );
    // And a bad one is refused with door-vision's reason.
    std::fs::write(&edited, "[vision]\ncovariance_scale = -1\n").unwrap();
    let err = load_vision_config(Some(&edited)).unwrap_err().to_string();
    assert!(err.contains("covariance_scale"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_folder_of_worlds_gives_a_row_each_the_pooled_figures_and_the_targets_met() {
    let dir = std::env::temp_dir().join(format!("vision-eval-worlds-{}", std::process::id()));
    let worlds = dir.join("worlds");
    std::fs::create_dir_all(&worlds).unwrap();
    for name in ["paper-room.toml", "lab-door-0.85.toml"] {
        std::fs::copy(
            testkit::deploy(&format!("worlds/{name}")),
            worlds.join(name),
        )
        .unwrap();
    }
    let json = dir.join("views.json");
    let stdout = vision_eval(&worlds, &json, &["--poses", "2"]);
    // Sorted by file name: lab-door before paper-room.
    let lab = stdout.find("| lab-door-0.85 | 2 |").expect(&stdout);
    let paper = stdout.find("| paper-room | 2 |").expect(&stdout);
    assert!(lab < paper, "{stdout}");
    assert!(stdout.contains("| all (pooled) | 4 |"), "{stdout}");
    assert!(
        stdout.contains("worlds meeting the targets: detection >= 90 % on "),
        "{stdout}"
    );
    assert!(stdout.contains("mean NEES 2-4 on "), "{stdout}");
    let names: Vec<String> = std::fs::read_to_string(&json)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["world"].to_string())
        .collect();
    assert_eq!(
        names,
        [
            "\"lab-door-0.85\"",
            "\"lab-door-0.85\"",
            "\"paper-room\"",
            "\"paper-room\""
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
