//! Map generators: the paper's random "thirds" maps and city wind-risk
//! maps, reproducible from a seed on every machine (see [`crate::rng`]).

pub mod city;
pub mod random;

pub use city::{city_map, CityParams, Wake};
pub use random::{random_map, RandomParams};

use crate::grid::{save_map_json, GridError, RiskMap};
use std::path::{Path, PathBuf};

/// How generated maps are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Our georeferenced JSON.
    Json,
    /// A NumPy float64 array (no georeference).
    Npy,
}

/// The seed of map `index` in a set seeded by `seed`: sets with different
/// seeds never share a map seed unless the 64-bit hashes collide.
pub fn map_seed(seed: u64, index: u64) -> u64 {
    crate::rng::derive_seed(seed, index)
}

/// Writes one generated map to `dir/name.{json,npy}` and returns the path.
pub fn write_map(
    map: &RiskMap,
    dir: &Path,
    name: &str,
    format: Format,
    generator: serde_json::Value,
) -> Result<PathBuf, GridError> {
    std::fs::create_dir_all(dir).map_err(|cause| GridError::Io { path: dir.into(), cause })?;
    match format {
        Format::Json => {
            let path = dir.join(format!("{name}.json"));
            save_map_json(map, &path, name, Some(generator))?;
            Ok(path)
        }
        Format::Npy => {
            let path = dir.join(format!("{name}.npy"));
            let g = &map.grid;
            let bytes = crate::grid::npy::write_f64(g.height(), g.width(), g.risks());
            std::fs::write(&path, bytes).map_err(|cause| GridError::Io { path: path.clone(), cause })?;
            Ok(path)
        }
    }
}
