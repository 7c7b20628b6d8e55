//! Config loading in two steps (STYLE.md): a TOML file into serde structs with
//! `deny_unknown_fields`, then the crate's own `validate()` with no I/O. Errors name the file.

use geometry::camera::{Rig, RigConfig};
use ipc_types::{IMAGE_HEIGHT, IMAGE_WIDTH};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("reading config {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("parsing config {path}: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("config {path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

/// Reads and parses `path`.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse(&text, path)
}

/// Parses `text` as the contents of `path` (only named in errors).
pub fn parse<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_owned(),
        reason: e.to_string().trim_end().replace('\n', " "),
    })
}

/// The camera rig of `path` (deploy/config/cameras.toml), or the shipped rig
/// ([`RigConfig::standard`]) without one; validated, and every camera's images the size a
/// `TrinocularFrame` carries. Every process that renders or reconstructs images loads it here,
/// so they all read the rig the same way.
pub fn load_rig(path: Option<&Path>) -> Result<Rig, ConfigError> {
    let cfg: RigConfig = match path {
        Some(p) => load(p)?,
        None => RigConfig::standard(),
    };
    let invalid = |reason: String| ConfigError::Invalid {
        path: path.map_or_else(|| PathBuf::from("<standard rig>"), Path::to_owned),
        reason,
    };
    let rig = cfg.validate().map_err(|e| invalid(e.to_string()))?;
    for (i, cam) in rig.cameras.iter().enumerate() {
        let k = &cam.intrinsics;
        if (k.width as usize, k.height as usize) != (IMAGE_WIDTH, IMAGE_HEIGHT) {
            return Err(invalid(format!(
                "camera {i}: {}x{} images, but a TrinocularFrame carries {IMAGE_WIDTH}x{IMAGE_HEIGHT}",
                k.width, k.height
            )));
        }
    }
    Ok(rig)
}

/// Loads `path` if given, else the defaults; then validates with `validate`.
pub fn load_validated<T, V, E>(
    path: Option<&Path>,
    validate: impl FnOnce(T) -> Result<V, E>,
) -> Result<V, ConfigError>
where
    T: DeserializeOwned + Default,
    E: std::fmt::Display,
{
    let raw = match path {
        Some(p) => load(p)?,
        None => T::default(),
    };
    validate(raw).map_err(|e| ConfigError::Invalid {
        path: path.map_or_else(|| PathBuf::from("<defaults>"), Path::to_owned),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        rate_hz: f64,
    }

    fn check(d: Demo) -> Result<f64, String> {
        if d.rate_hz > 0.0 {
            Ok(d.rate_hz)
        } else {
            Err("rate_hz must be positive".into())
        }
    }

    #[test]
    fn errors_name_the_file_and_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("demo.toml");
        std::fs::write(&p, "rate_hz = 10.0\n").unwrap();
        assert_eq!(load_validated(Some(&p), check).unwrap(), 10.0);
        std::fs::write(&p, "rate = 10.0\n").unwrap();
        let e = load_validated(Some(&p), check).unwrap_err().to_string();
        assert!(
            e.contains("demo.toml") && e.contains("unknown field"),
            "{e}"
        );
        std::fs::write(&p, "rate_hz = -1.0\n").unwrap();
        let e = load_validated(Some(&p), check).unwrap_err().to_string();
        assert!(e.contains("demo.toml") && e.contains("positive"), "{e}");
        let e = load_validated(Some(&dir.path().join("missing.toml")), check)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.toml"), "{e}");
        assert!(load_validated(None, check).is_err());
    }

    /// A rig whose images are not the frame's size is refused at start, not at the first frame.
    #[test]
    fn a_rig_must_match_the_frame_size() {
        assert!(load_rig(None).is_ok());
        let shipped = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/cameras.toml"),
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cameras.toml");
        std::fs::write(&p, &shipped).unwrap();
        assert!(load_rig(Some(&p)).is_ok());
        let small = shipped.replacen("width = 640, height = 480", "width = 320, height = 240", 1);
        assert_ne!(small, shipped);
        std::fs::write(&p, small).unwrap();
        let e = load_rig(Some(&p)).unwrap_err().to_string();
        assert!(
            e.contains("cameras.toml") && e.contains("camera 0: 320x240") && e.contains("640x480"),
            "{e}"
        );
    }
}
