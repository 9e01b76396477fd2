//! Missions: grid routes turned into MAVLink mission items, fences from
//! maps, and the plan files people already use (QGroundControl `.plan`
//! and QGC WPL 110 `.waypoints`).
//!
//! Items are kept in our own plain type, [`MissionItem`], with the wire's
//! numbers (MAV_CMD, MAV_FRAME, lat/lon scaled by 1e7), so that this module
//! needs no MAVLink library and the link only converts at its edge.

pub mod commands;
pub mod export;
pub mod fence;
pub mod footprint;
pub mod gate;
pub mod legs;
pub mod plan_file;
pub mod trace;
pub mod waypoints;
pub mod zones;

pub use commands::*;
pub use fence::{fence_items, Fence, FenceCapacity, FenceOptions};
pub use footprint::{FlightParams, VehicleFix};
pub use gate::{gate, CheckedLists, GateError, GateInput, GateLimits};
pub use legs::Legs;
pub use plan_file::{read_plan_file, write_plan_file, PlanFile};
pub use trace::{trace_mission, trace_path, MissionTrace};
pub use waypoints::{route_to_mission, EndAction, Flavour, MissionOptions};

/// MAV_FRAME_GLOBAL (absolute altitude, float lat/lon in files).
pub const FRAME_GLOBAL: u8 = 0;
/// MAV_FRAME_MISSION (no position).
pub const FRAME_MISSION: u8 = 2;
/// MAV_FRAME_GLOBAL_RELATIVE_ALT (float lat/lon, as in plan files).
pub const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
/// MAV_FRAME_GLOBAL_INT.
pub const FRAME_GLOBAL_INT: u8 = 5;
/// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: altitude relative to home, lat/lon * 1e7.
pub const FRAME_GLOBAL_RELATIVE_ALT_INT: u8 = 6;

/// Which list of the autopilot an item belongs to (MAV_MISSION_TYPE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MissionType {
    /// The flight plan (0).
    Mission,
    /// The geofence (1).
    Fence,
    /// Rally points (2).
    Rally,
}

impl MissionType {
    /// The wire value.
    pub fn wire(self) -> u8 {
        match self {
            MissionType::Mission => 0,
            MissionType::Fence => 1,
            MissionType::Rally => 2,
        }
    }

    /// From the wire value.
    pub fn from_wire(v: u8) -> Option<Self> {
        match v {
            0 => Some(MissionType::Mission),
            1 => Some(MissionType::Fence),
            2 => Some(MissionType::Rally),
            _ => None,
        }
    }

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            MissionType::Mission => "mission",
            MissionType::Fence => "fence",
            MissionType::Rally => "rally",
        }
    }
}

/// One mission item as MISSION_ITEM_INT carries it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MissionItem {
    /// Sequence number.
    pub seq: u16,
    /// MAV_FRAME.
    pub frame: u8,
    /// MAV_CMD.
    pub command: u16,
    /// 1 for the current item.
    pub current: u8,
    /// 1 to continue to the next item automatically.
    pub autocontinue: u8,
    /// Command parameters 1 to 4.
    pub params: [f32; 4],
    /// Latitude * 1e7 (or local x).
    pub x: i32,
    /// Longitude * 1e7 (or local y).
    pub y: i32,
    /// Altitude, metres (meaning set by the frame).
    pub z: f32,
    /// Mission, fence or rally.
    pub mission_type: MissionType,
}

impl MissionItem {
    /// The fields a report shows (seq, command, frame, x, y, z), as the
    /// `upload --json` and daemon JSON lines print them.
    pub fn summary_json(&self) -> serde_json::Value {
        serde_json::json!({"seq": self.seq, "command": self.command, "frame": self.frame, "x": self.x, "y": self.y, "z": self.z})
    }

    /// An item with a position in degrees and metres.
    pub fn at(command: u16, frame: u8, lat: f64, lon: f64, alt: f32, mission_type: MissionType) -> Self {
        MissionItem {
            seq: 0,
            frame,
            command,
            current: 0,
            autocontinue: 1,
            params: [0.0; 4],
            x: degrees_to_e7(lat),
            y: degrees_to_e7(lon),
            z: alt,
            mission_type,
        }
    }

    /// Latitude in degrees.
    pub fn lat(&self) -> f64 {
        self.x as f64 / 1e7
    }

    /// Longitude in degrees.
    pub fn lon(&self) -> f64 {
        self.y as f64 / 1e7
    }

    /// True when two items say the same thing on the wire (NaN params equal).
    /// For tests only (`--features test-hooks`).
    #[cfg(any(test, feature = "test-hooks"))]
    pub fn same_as(&self, o: &MissionItem) -> bool {
        let pe = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
        self.seq == o.seq
            && self.frame == o.frame
            && self.command == o.command
            && self.autocontinue == o.autocontinue
            && self.params.iter().zip(&o.params).all(|(&a, &b)| pe(a, b))
            && self.x == o.x
            && self.y == o.y
            && pe(self.z, o.z)
            && self.mission_type == o.mission_type
    }
}

/// Degrees to the wire's 1e-7 degree integers, rounded to nearest.
pub fn degrees_to_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

/// Renumbers items 0, 1, 2, ... in order.
pub fn renumber(items: &mut [MissionItem]) {
    for (k, it) in items.iter_mut().enumerate() {
        it.seq = k as u16;
    }
}

/// Errors building or reading missions.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    /// The route is too short to fly.
    #[error("the route has {0} cells; a mission needs at least a start and a goal")]
    RouteTooShort(usize),
    /// The fence does not fit, even with every conservative merge.
    #[error("the fence needs {needed} vertices to cover the blocked cells exactly, and even merged as far as possible without covering the route it does not fit the limit of {limit} vertices and the autopilot's {capacity}; nothing uploaded (fly without --fence, raise --fence-max-vertices, or simplify the map)")]
    FenceTooLarge {
        /// Vertices the exact fence needs.
        needed: usize,
        /// The vertex limit.
        limit: usize,
        /// The autopilot's capacity, in words.
        capacity: String,
    },
    /// A plan file could not be read or written.
    #[error("{file}: {cause}")]
    Io {
        /// The file.
        file: String,
        /// Why (in the message, so not a `source`, which would say it twice).
        cause: std::io::Error,
    },
    /// A plan file is malformed.
    #[error("{file}: {reason}")]
    Format {
        /// The file.
        file: String,
        /// What is wrong, and where.
        reason: String,
    },
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: MissionError);
