//! `riskplan dataset riskmap2` and `riskplan dataset state`.

use super::args::{DatasetArgs, DatasetCommon, DatasetKind, MapKind};
use super::progress::Progress;
use super::{Failure, InputError, EXIT_OK};
use crate::dataset::{riskmap2, state, MapSource, Riskmap2Params, Split, StateParams};
use crate::mapgen::{CityParams, RandomParams};

fn source(c: &DatasetCommon, size: usize) -> Result<MapSource, InputError> {
    if size == 0 || size > 255 {
        return Err(InputError(format!("--size {size} must be 1 to 255 (labels are stored as bytes)")));
    }
    Ok(match c.kind {
        MapKind::Random => MapSource::Random(RandomParams { size, low_max: c.low_max, ..RandomParams::default() }),
        MapKind::City => {
            let fine = (128 / size).max(1) * size;
            MapSource::City(CityParams { size, fine, vary: c.vary, ..CityParams::default() })
        }
    })
}

fn bar(n: usize, what: &str) -> Progress {
    Progress::new(n as u64, what, "maps")
}

pub(super) fn run(a: DatasetArgs) -> Result<u8, Failure> {
    let threads =
        |c: &DatasetCommon| c.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let split = |c: &DatasetCommon| {
        Split::from_name(&c.split).ok_or_else(|| InputError(format!("--split `{}`: use train, val or test", c.split)))
    };
    match a.kind {
        DatasetKind::Riskmap2(r) => {
            let p = Riskmap2Params {
                source: source(&r.common, r.size)?,
                maps: r.maps,
                tasks_per_map: r.tasks_per_map,
                seed: r.common.seed,
                split: split(&r.common)?,
                penalty: r.penalty,
                threshold: r.common.threshold,
            };
            let b = bar(r.maps, "riskmap2");
            let d = riskmap2(&p, threads(&r.common), &|| b.inc());
            b.finish();
            let f = std::fs::File::create(&r.common.out)
                .map_err(|e| InputError(format!("{}: {e}", r.common.out.display())))?;
            d.write(std::io::BufWriter::new(f))?;
            say!(
                "{}: {} entries from {} maps of {}x{}, {} classes",
                r.common.out.display(),
                d.start.len(),
                r.maps,
                r.size,
                r.size,
                d.num_classes
            );
        }
        DatasetKind::State(s) => {
            let sources = s.sizes.iter().map(|&n| source(&s.common, n)).collect::<Result<Vec<_>, _>>()?;
            let p = StateParams {
                sources,
                maps_per_size: s.maps,
                labels_per_map: s.labels_per_map,
                seed: s.common.seed,
                split: split(&s.common)?,
                threshold: s.common.threshold,
            };
            let b = bar(s.maps * s.sizes.len(), "state");
            let d = state(&p, threads(&s.common), &|| b.inc());
            b.finish();
            let f = std::fs::File::create(&s.common.out)
                .map_err(|e| InputError(format!("{}: {e}", s.common.out.display())))?;
            d.write(std::io::BufWriter::new(f))?;
            let feasible = d.target.iter().filter(|&&t| t >= 0.0).count();
            say!(
                "{}: {} labels ({} feasible) from {} maps, padded to {}x{}",
                s.common.out.display(),
                d.x.len(),
                feasible,
                d.map_size.len(),
                d.pad,
                d.pad
            );
        }
    }
    Ok(EXIT_OK)
}
