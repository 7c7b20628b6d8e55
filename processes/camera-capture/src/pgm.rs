//! Recorded frames: triplets of 8-bit PGM files `NAME_0.pgm`, `NAME_1.pgm`, `NAME_2.pgm` (camera
//! 0, 1, 2), replayed in name order. `robotctl vision-eval --save DIR` writes this layout.

use ipc_types::{CAMERAS, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};
use std::path::{Path, PathBuf};

/// Why a recording or one of its files cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PgmError {
    #[error("reading {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("decoding {path}: {reason}")]
    Decode { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Layout { path: PathBuf, reason: String },
}

/// The triplets of a recording folder, replayed one per call to [`PgmTriplets::next_paths`].
#[derive(Debug)]
pub struct PgmTriplets {
    dir: PathBuf,
    names: Vec<String>,
    next: usize,
    looping: bool,
}

fn file(dir: &Path, name: &str, camera: usize) -> PathBuf {
    dir.join(format!("{name}_{camera}.pgm"))
}

impl PgmTriplets {
    /// Lists the complete triplets in `dir`; a folder without any is an error (so a typo in the
    /// path fails at start, not silently).
    pub fn open(dir: &Path, looping: bool) -> Result<Self, PgmError> {
        let entries = std::fs::read_dir(dir).map_err(|source| PgmError::Read {
            path: dir.to_owned(),
            source,
        })?;
        let mut names: Vec<String> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let n = e.file_name().into_string().ok()?;
                n.strip_suffix("_0.pgm").map(str::to_owned)
            })
            .filter(|n| (1..CAMERAS).all(|c| file(dir, n, c).is_file()))
            .collect();
        names.sort();
        if names.is_empty() {
            return Err(PgmError::Layout {
                path: dir.to_owned(),
                reason: "no complete triplet NAME_0.pgm, NAME_1.pgm, NAME_2.pgm".into(),
            });
        }
        Ok(PgmTriplets {
            dir: dir.to_owned(),
            names,
            next: 0,
            looping,
        })
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The files of the next triplet, or `None` at the end of a recording that does not loop.
    pub fn next_paths(&mut self) -> Option<[PathBuf; CAMERAS]> {
        if self.next >= self.names.len() {
            if !self.looping {
                return None;
            }
            self.next = 0;
        }
        let name = &self.names[self.next];
        self.next += 1;
        Some([0, 1, 2].map(|c| file(&self.dir, name, c)))
    }
}

/// Reads one 8-bit gray 640x480 PGM into `image`.
pub fn read_into(path: &Path, image: &mut [u8; IMAGE_PIXELS]) -> Result<(), PgmError> {
    let decoded = image::ImageReader::open(path)
        .map_err(|source| PgmError::Read {
            path: path.to_owned(),
            source,
        })?
        .decode()
        .map_err(|e| PgmError::Decode {
            path: path.to_owned(),
            reason: e.to_string(),
        })?;
    let gray = decoded.as_luma8().ok_or_else(|| PgmError::Layout {
        path: path.to_owned(),
        reason: format!("expected 8-bit gray, found {:?}", decoded.color()),
    })?;
    if gray.width() as usize != IMAGE_WIDTH || gray.height() as usize != IMAGE_HEIGHT {
        return Err(PgmError::Layout {
            path: path.to_owned(),
            reason: format!("expected 640x480, found {}x{}", gray.width(), gray.height()),
        });
    }
    image.copy_from_slice(gray.as_raw());
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn write(path: &Path, w: usize, h: usize, value: u8) {
        testkit::write_pgm(path, w, h, |_, _| value);
    }

    #[test]
    fn triplets_replay_in_name_order_and_loop() {
        let dir = tempfile::tempdir().unwrap();
        for (name, v) in [("b", 20u8), ("a", 10)] {
            for c in 0..CAMERAS {
                write(&file(dir.path(), name, c), 640, 480, v + c as u8);
            }
        }
        // An incomplete triplet is ignored.
        write(&file(dir.path(), "c", 0), 640, 480, 0);
        let mut t = PgmTriplets::open(dir.path(), true).unwrap();
        assert_eq!(t.len(), 2);
        let mut image = vec![0u8; IMAGE_PIXELS];
        let image: &mut [u8; IMAGE_PIXELS] = (&mut image[..]).try_into().unwrap();
        for expect in [10u8, 20, 10] {
            let paths = t.next_paths().unwrap();
            for (c, p) in paths.iter().enumerate() {
                read_into(p, image).unwrap();
                assert!(image.iter().all(|&v| v == expect + c as u8));
            }
        }
        let mut once = PgmTriplets::open(dir.path(), false).unwrap();
        assert!(once.next_paths().is_some() && once.next_paths().is_some());
        assert!(once.next_paths().is_none());
    }

    #[test]
    fn bad_recordings_are_rejected_with_the_file_and_reason() {
        let dir = tempfile::tempdir().unwrap();
        let err = PgmTriplets::open(dir.path(), true).unwrap_err().to_string();
        assert!(err.contains("no complete triplet"), "{err}");
        let small = dir.path().join("s_0.pgm");
        write(&small, 320, 240, 1);
        let mut image = vec![0u8; IMAGE_PIXELS];
        let image: &mut [u8; IMAGE_PIXELS] = (&mut image[..]).try_into().unwrap();
        let err = read_into(&small, image).unwrap_err().to_string();
        assert!(err.contains("s_0.pgm") && err.contains("320x240"), "{err}");
        let junk = dir.path().join("j_0.pgm");
        std::fs::write(&junk, b"P5 not a pgm").unwrap();
        let err = read_into(&junk, image).unwrap_err().to_string();
        assert!(err.contains("decoding") && err.contains("j_0.pgm"), "{err}");
    }
}
