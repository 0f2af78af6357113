//! The scene and soil files of `envs/`, embedded in the library at build time.
//!
//! A file is named by its path relative to `envs/`, e.g. `soils/sand.toml`.

include!(concat!(env!("OUT_DIR"), "/assets.rs"));

/// The contents of the embedded asset at `path` (relative to `envs/`), if there is one.
pub fn get(path: &str) -> Option<&'static str> {
    ASSETS.iter().find(|(p, _)| *p == path).map(|(_, text)| *text)
}

/// The names (file stems) of the embedded assets directly in `folder` ("" for the top
/// of `envs/`), sorted.
pub fn names_in(folder: &str) -> Vec<&'static str> {
    ASSETS
        .iter()
        .filter_map(
            |(p, _)| if folder.is_empty() { Some(*p) } else { p.strip_prefix(folder)?.strip_prefix('/') },
        )
        .filter(|rest| !rest.contains('/'))
        .filter_map(|rest| rest.strip_suffix(".toml"))
        .collect()
}

/// Largest configuration file read from disk, bytes: far above any scene, material or
/// vehicle file (a few kB), low enough that a wrong path costs nothing.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// Reads a configuration file from disk: only a regular file (not a device, FIFO or
/// folder) of at most [`MAX_FILE_BYTES`], refused before any of it is read.
pub fn read_file(path: &str) -> crate::error::SimResult<String> {
    use std::io::Read;
    let io = |message: String| crate::error::SimError::Io { path: path.to_owned(), message };
    let meta = std::fs::metadata(path).map_err(|e| io(e.to_string()))?;
    if !meta.is_file() {
        return Err(io("expected a regular file, got a device, pipe or folder".into()));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(io(format!(
            "expected a file of at most {MAX_FILE_BYTES} bytes, got {} bytes",
            meta.len()
        )));
    }
    let mut text = String::new();
    // The bound holds even if the file grows after the check.
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_string(&mut text))
        .map_err(|e| io(e.to_string()))?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(io(format!("expected a file of at most {MAX_FILE_BYTES} bytes, got more")));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_small_regular_files_are_read() {
        let dir = std::env::temp_dir().join(format!("soildoze_assets_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let small = dir.join("small.toml");
        std::fs::write(&small, "name = \"x\"\n").unwrap();
        assert_eq!(read_file(&small.to_string_lossy()).unwrap(), "name = \"x\"\n");
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
        let e = read_file(&big.to_string_lossy()).unwrap_err().to_string();
        assert!(e.contains("at most"), "{e}");
        let e = read_file(&dir.to_string_lossy()).unwrap_err().to_string();
        assert!(e.contains("regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = read_file("/dev/zero").unwrap_err().to_string();
            assert!(e.contains("regular file"), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
