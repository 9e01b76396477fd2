//! `riskplan gen-maps`.

use super::args::{FormatName, GenMapsArgs, MapKind, WakeName};
use super::{Failure, InputError, EXIT_OK};
use crate::grid::{GeoRef, Geofence, RiskMap};
use crate::mapgen::{city_map, map_seed, random_map, write_map, CityParams, Format, RandomParams, Wake};
use serde_json::json;

fn check(a: &GenMapsArgs) -> Result<(), InputError> {
    let bad = |m: String| Err(InputError(m));
    if a.size == 0 || a.size > crate::grid::MAX_SIDE {
        return bad(format!("--size {} must be 1 to {}", a.size, crate::grid::MAX_SIDE));
    }
    if a.count == 0 {
        return bad("--count must be at least 1".into());
    }
    if !(0.0..=1.0).contains(&a.safe_share) || !(0.0..=1.0).contains(&a.high_share) || a.safe_share + a.high_share > 1.0
    {
        return bad(format!(
            "--safe-share {} and --high-share {} must be in [0, 1] and sum to at most 1",
            a.safe_share, a.high_share
        ));
    }
    if !(a.low_max > 0.0 && a.low_max < 1.0) {
        return bad(format!("--low-max {} must be in (0, 1)", a.low_max));
    }
    if let Some(fine) = a.fine.filter(|&f| a.kind == MapKind::City && (f < a.size || !f.is_multiple_of(a.size))) {
        return bad(format!("--fine {fine} must be a multiple of --size {}", a.size));
    }
    if a.cell_size.is_some_and(|c| !c.is_finite() || c <= 0.0) {
        return bad("--cell-size must be a positive number of metres".into());
    }
    Ok(())
}

/// The city model's fine grid side: `--fine`, else the multiple of `--size` nearest 128.
fn fine_side(a: &GenMapsArgs) -> usize {
    a.fine.unwrap_or_else(|| a.size.max(1) * ((128.0 / a.size.max(1) as f64).round() as usize).max(1))
}

pub(super) fn run(a: GenMapsArgs) -> Result<u8, Failure> {
    check(&a)?;
    let fence = a.geofence.as_deref().map(Geofence::read).transpose()?;
    let kind = match a.kind {
        MapKind::Random => "random",
        MapKind::City => "city",
    };
    let stem = a.name.clone().unwrap_or_else(|| format!("{kind}-{}", a.size));
    let format = match a.format {
        FormatName::Json => Format::Json,
        FormatName::Npy => Format::Npy,
    };
    for i in 0..a.count {
        let seed = map_seed(a.seed, i as u64);
        let (grid, cell_size, generator) = match a.kind {
            MapKind::Random => {
                let p = RandomParams {
                    size: a.size,
                    safe_share: a.safe_share,
                    high_share: a.high_share,
                    low_max: a.low_max,
                };
                let gen = json!({"kind": "random", "set_seed": a.seed, "index": i, "map_seed": seed,
                    "safe_share": p.safe_share, "high_share": p.high_share, "low_max": p.low_max});
                (random_map(&p, seed), a.cell_size.unwrap_or(10.0), gen)
            }
            MapKind::City => {
                let p = CityParams {
                    size: a.size,
                    fine: fine_side(&a),
                    cell_size_m: a.cell_size.unwrap_or(20.0),
                    wind_speed: a.wind_speed,
                    wind_dir_deg: a.wind_dir,
                    flight_alt_m: a.alt,
                    k_crit: a.k_crit,
                    pure_mean: a.pure_mean,
                    wake: match a.wake {
                        WakeName::Rockle => Wake::Rockle,
                        WakeName::Gaussian => Wake::Gaussian,
                    },
                    buildings: a.buildings,
                    side_m: a.side,
                    height_m: a.height,
                    vary: a.vary,
                };
                let m = city_map(&p, seed);
                let mut gen = json!({"kind": "city", "set_seed": a.seed, "index": i, "map_seed": seed,
                    "fine": p.fine, "wind_speed_mps": m.wind_speed, "wind_from_deg": m.wind_dir_deg,
                    "k_crit": p.k_crit, "buildings": m.buildings, "pure_mean": p.pure_mean});
                // Only what differs from the first generator, so its maps keep their bytes.
                if p.wake == Wake::Gaussian {
                    gen["wake"] = json!("gaussian");
                }
                if p.vary {
                    gen["varied"] = json!(true);
                }
                (m.grid, p.cell_size_m, gen)
            }
        };
        let mut map = RiskMap::new(grid, GeoRef { origin: a.origin, cell_size_m: cell_size }, a.alt, "generated");
        if let Some(f) = &fence {
            map.apply_geofence(f.clone())?;
        }
        let name = if a.count == 1 { stem.clone() } else { format!("{stem}-{i:03}") };
        let path = write_map(&map, &a.out, &name, format, generator)?;
        say!("{}", path.display());
    }
    Ok(EXIT_OK)
}
