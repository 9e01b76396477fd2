//! `riskplan import`: a GeoTIFF risk raster to our JSON map.

use super::args::ImportArgs;
use super::{Failure, InputError, EXIT_OK};
use crate::grid::{geotiff, save_map_json, Geofence, GridError};
use serde_json::json;

pub(super) fn run(a: ImportArgs) -> Result<u8, Failure> {
    let file = a.tif.display().to_string();
    if !(a.flight_alt > 0.0 && a.flight_alt <= 10_000.0) {
        return Err(InputError(format!("--flight-alt {} must be in (0, 10000] metres", a.flight_alt)).into());
    }
    crate::grid::check_cell_size(a.cell_size, &file)?;
    let bytes = crate::bounded::read_bounded(&a.tif, crate::bounded::MAX_MAP_BYTES)
        .map_err(|cause| GridError::Io { path: a.tif.clone(), cause })?;
    let raster = geotiff::read(&bytes, &file)?;
    drop(bytes);
    let mut map = geotiff::resample(&raster, &file, a.cell_size, a.risk_model)?;
    map.flight_alt_m = a.flight_alt;
    if let Some(f) = &a.geofence {
        map.apply_geofence(Geofence::read(f)?)?;
    }
    let name = a.name.clone().unwrap_or_else(|| a.tif.file_stem().map_or("map".into(), |s| s.to_string_lossy().into()));
    let generator = json!({
        "kind": "geotiff",
        "source": file,
        "crs": format!("EPSG:{}", raster.crs.epsg()),
        "pixels": [raster.width, raster.height],
        "risk_model": a.risk_model.describe(),
    });
    save_map_json(&map, &a.out, &name, Some(generator))?;
    let g = &map.grid;
    let blocked = (0..g.len()).filter(|&i| g.is_blocked(i)).count();
    say!(
        "{}: {} x {} cells of {:.2} m from {} x {} pixels (EPSG:{}), {} blocked, origin {:.7}, {:.7}",
        a.out.display(),
        g.width(),
        g.height(),
        map.georef.cell_size_m,
        raster.width,
        raster.height,
        raster.crs.epsg(),
        blocked,
        map.georef.origin.lat,
        map.georef.origin.lon
    );
    Ok(EXIT_OK)
}
