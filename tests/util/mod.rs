//! Shared helpers for the integration tests: the independent oracle, the
//! mock autopilots, and a runner for the real `riskplan` executable.

pub mod faulty;
pub mod oracle;
pub mod real;
pub mod sitl;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the built `riskplan` binary with `args`.
pub fn riskplan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_riskplan")).args(args).output().expect("run riskplan")
}

/// The repository root.
/// Cells from a JSON array of `[x, y]` pairs (a route's `path`, its `waypoints`).
pub fn cells_of(v: &serde_json::Value) -> Vec<riskplan::grid::Cell> {
    let xy =
        |p: &serde_json::Value| riskplan::grid::Cell::new(p[0].as_u64().unwrap() as u32, p[1].as_u64().unwrap() as u32);
    v.as_array().unwrap().iter().map(xy).collect()
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A mock autopilot's `--home` standing the vehicle at the centre of
/// `cell` ("x,y") of the map at `map` (read with `options`), 20 m above sea level.
pub fn home_on(map: &std::path::Path, cell: &str, options: &riskplan::grid::LoadOptions) -> String {
    let m = riskplan::grid::load_map(map, options).unwrap();
    let (x, y) = cell.split_once(',').unwrap();
    let p = m.georef.cell_center(riskplan::grid::Cell::new(x.trim().parse().unwrap(), y.trim().parse().unwrap()));
    format!("{},{},20", p.lat, p.lon)
}

/// An autopilot heartbeat from `system`, as bytes on the wire.
pub fn autopilot_heartbeat(system: u8) -> Vec<u8> {
    use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
    frame_of(
        system,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }),
    )
}

/// A MAVLink 2 frame of `msg` from `system`, component 1.
pub fn frame_of(system: u8, msg: &mavlink::dialects::ardupilotmega::MavMessage) -> Vec<u8> {
    let header = mavlink::MavHeader { system_id: system.into(), component_id: 1, sequence: 0 };
    let mut out = Vec::new();
    mavlink::write_versioned_msg(&mut out, mavlink::MavlinkVersion::V2, header, msg).unwrap();
    out
}
