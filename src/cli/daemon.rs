//! `riskplan daemon` and `riskplan replay`.

use super::args::{DaemonArgs, ReplayArgs};
use super::{Failure, InputError, EXIT_OK, EXIT_VIOLATIONS};
use crate::daemon::{self, Config};
use crate::grid::{load_map, LoadOptions};
use crate::heuristic::onnx::RuntimeSettings;
use crate::link::tlog::TlogReader;
use crate::render::{render_png, Picture};
use crate::replay::{reconstruct, report};

/// Resolves on SIGINT or SIGTERM.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = signal(SignalKind::terminate()).expect("a SIGTERM handler");
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = tokio::signal::ctrl_c().await;
}

pub(super) fn daemon(a: DaemonArgs, flags: RuntimeSettings) -> Result<u8, Failure> {
    let mut cfg = Config::load(&a.config)?;
    // The config's `planner.models` / `planner.model` over the flags'; the library and threads from the flags.
    let file = cfg.search.runtime().clone();
    let runtime = RuntimeSettings { models: file.models.or(flags.models), model: file.model.or(flags.model), ..flags };
    cfg.search = cfg.search.clone().with_runtime(runtime);
    if a.check {
        say!("{}", daemon::check(&cfg, a.goal.as_deref())?);
        return Ok(EXIT_OK);
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(daemon::run(cfg, shutdown_signal()))?;
    Ok(EXIT_OK)
}

pub(super) fn replay(a: ReplayArgs) -> Result<u8, Failure> {
    let threshold = a.threshold;
    let map = a.map.as_ref().map(|p| load_map(p, &LoadOptions::default())).transpose()?;
    let input = crate::bounded::open_regular(&a.tlog).map_err(|e| InputError(format!("{}: {e}", a.tlog.display())))?;
    let mut reader = TlogReader::new(std::io::BufReader::new(input));
    let mut read_error = None;
    let rec = reconstruct(reader.by_ref().map_while(|r| r.map_err(|e| read_error = Some(e)).ok()));
    if let Some(e) = read_error {
        return Err(InputError(format!("{}: cannot read it: {e}", a.tlog.display())).into());
    }
    if rec.frames == 0 {
        let why = if rec.skipped > 0 {
            format!("{} frames failed their checksum or are unknown messages", rec.skipped)
        } else {
            "no MAVLink frame in it".into()
        };
        return Err(InputError(format!("{}: not a tlog ({why})", a.tlog.display())).into());
    }
    // Only a tlog can be cut: a file that is none is refused above, without this warning first.
    if reader.cut_bytes() > 0 {
        eprintln!(
            "warning: {} is cut: its last {} bytes are not a whole record; it is read up to the cut",
            a.tlog.display(),
            reader.cut_bytes()
        );
    }
    if rec.skipped > 0 {
        eprintln!(
            "warning: {}: {} frames skipped (a bad checksum, or a message the ardupilotmega dialect does not know)",
            a.tlog.display(),
            rec.skipped
        );
    }
    let rep = report(&rec, map.as_ref(), threshold);
    if let (Some(png), Some(map)) = (&a.png, &map) {
        let cells: Vec<usize> = rep
            .missions
            .last()
            .map(|m| m.cells.iter().map(|c| map.grid.index(crate::grid::Cell::new(c[0], c[1]))).collect())
            .unwrap_or_default();
        let mut track = vec![0u32; map.grid.len()];
        for p in &rec.track {
            let (gx, gy) = map.georef.latlon_to_grid(p.pos);
            if gx >= 0.0 && gy >= 0.0 && (gx as usize) < map.grid.width() && (gy as usize) < map.grid.height() {
                track[gy as usize * map.grid.width() + gx as usize] += 1;
            }
        }
        // The mission's legs as lines through its positional items, not as the cells they cross.
        let mut legs: Vec<usize> = rep
            .missions
            .last()
            .map(|m| {
                m.items
                    .iter()
                    .filter(|it| it.x != 0 || it.y != 0)
                    .filter_map(|it| {
                        map.cell_on(crate::grid::LatLon { lat: it.x as f64 / 1e7, lon: it.y as f64 / 1e7 })
                    })
                    .map(|c| map.grid.index(c))
                    .collect()
            })
            .unwrap_or_default();
        legs.dedup();
        let pic = Picture {
            start: cells.first().copied(),
            goal: cells.last().copied(),
            legs: Some(&legs),
            expansions: Some(&track),
            tint: "TRACK",
            ..Picture::of(map, a.png_scale)
        };
        render_png(&pic, png)?;
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        say!(
            "{} frames ({} skipped), {} mission uploads, {} track points",
            rec.frames,
            rec.skipped,
            rep.missions.len(),
            rep.track_points
        );
        for (k, m) in rep.missions.iter().enumerate() {
            let verdict = if m.violations.is_empty() { "ok".to_string() } else { m.violations.join("; ") };
            say!(
                "mission {k}: {} items from system {} to {}; safety {}; recorded {} m, replanned {} m ({} grid moves); {verdict}",
                m.items.len(),
                m.from_system,
                m.target_system,
                m.safety.map_or("-".into(), |s| format!("{s:.6}")),
                m.recorded_m.map_or("-".into(), |l| format!("{l:.0}")),
                m.replanned_m.map_or("-".into(), |l| format!("{l:.0}")),
                m.replanned_length.map_or("-".into(), |l| l.to_string()),
            );
            let Some(f) = m.flight.as_ref().filter(|f| f.airborne_points > 0) else { continue };
            let outside = if f.outside_route.is_empty() {
                "none".to_string()
            } else {
                f.outside_route.iter().map(|c| format!("{},{}", c[0], c[1])).collect::<Vec<_>>().join(" ")
            };
            say!(
                "  flown: {} airborne points over {} cells, safety {:.6}; cells outside the mission's: {outside}{}",
                f.airborne_points,
                f.cells.len(),
                f.safety,
                if f.off_map_points > 0 { format!("; {} points off the map", f.off_map_points) } else { String::new() }
            );
        }
    }
    let broken = rep.missions.iter().any(|m| {
        !m.violations.is_empty()
            || m.flight.as_ref().is_some_and(|f| !f.outside_route.is_empty() || f.off_map_points > 0)
    });
    Ok(if broken { EXIT_VIOLATIONS } else { EXIT_OK })
}
