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
