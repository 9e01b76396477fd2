//! Plan files: QGroundControl `.plan` (JSON with mission, geoFence and
//! rallyPoints) and QGC WPL 110 `.waypoints` (tab-separated, line 0 is
//! home), both read and written, chosen by extension.
//!
//! Files hold positions as float degrees in `MAV_FRAME_GLOBAL_RELATIVE_ALT`
//! (3); on the wire we send `MAV_FRAME_GLOBAL_RELATIVE_ALT_INT` (6), so
//! frame 6 is written as 3 and read back as 6. The home position is kept
//! apart from the mission items ([`PlanFile::home`]); ArduPilot's seq 0
//! is made from it when uploading ([`PlanFile::mission_for`]).

use super::commands::*;
use super::gate::POSITIONAL;
use super::{
    degrees_to_e7, renumber, Flavour, MissionError, MissionItem, MissionType, CMD_FENCE_POLYGON_EXCLUSION,
    CMD_FENCE_POLYGON_INCLUSION, CMD_NAV_WAYPOINT, CMD_RALLY_POINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
};
use serde_json::{json, Value};
use std::path::Path;

/// The contents of a plan file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanFile {
    /// Home position (lat, lon, altitude AMSL), if known.
    pub home: Option<[f64; 3]>,
    /// Mission items, without ArduPilot's home item.
    pub mission: Vec<MissionItem>,
    /// Fence items.
    pub fence: Vec<MissionItem>,
    /// Rally items.
    pub rally: Vec<MissionItem>,
}

impl PlanFile {
    /// Builds a plan from items as uploaded to (or downloaded from) an
    /// autopilot of `flavour`: ArduPilot's seq 0 becomes the home.
    pub fn from_wire(mission: &[MissionItem], flavour: Flavour) -> Self {
        let mut plan = PlanFile::default();
        let rest = match (flavour, mission.first()) {
            (Flavour::ArduPilot, Some(home)) => {
                plan.home = Some([home.lat(), home.lon(), home.z as f64]);
                &mission[1..]
            }
            _ => mission,
        };
        plan.mission = rest.to_vec();
        renumber(&mut plan.mission);
        plan
    }

    /// The home position, or else the first positional item's place at
    /// altitude 0 (a plan made without a vehicle takes off where it starts).
    pub fn home_or_first(&self) -> [f64; 3] {
        self.home.unwrap_or_else(|| {
            self.mission.iter().find(|i| i.x != 0 || i.y != 0).map_or([0.0; 3], |i| [i.lat(), i.lon(), 0.0])
        })
    }

    /// The mission items to upload to an autopilot of `flavour`.
    pub fn mission_for(&self, flavour: Flavour) -> Vec<MissionItem> {
        let mut items = Vec::with_capacity(self.mission.len() + 1);
        if flavour == Flavour::ArduPilot {
            let [lat, lon, alt] = self.home_or_first();
            items.push(MissionItem::at(CMD_NAV_WAYPOINT, FRAME_GLOBAL, lat, lon, alt as f32, MissionType::Mission));
        }
        items.extend_from_slice(&self.mission);
        renumber(&mut items);
        items
    }
}

fn file_frame(f: u8) -> u8 {
    if f == FRAME_GLOBAL_RELATIVE_ALT_INT {
        FRAME_GLOBAL_RELATIVE_ALT
    } else {
        f
    }
}

fn wire_frame(f: u8) -> u8 {
    if f == FRAME_GLOBAL_RELATIVE_ALT {
        FRAME_GLOBAL_RELATIVE_ALT_INT
    } else {
        f
    }
}

fn num(v: f32) -> Value {
    if v.is_nan() {
        Value::Null
    } else {
        json!(v)
    }
}

/// Whether a plan file can be written to `path`: a `.plan`, or a
/// `.waypoints` when it is to hold a mission only (`beyond_mission` names
/// what else it would hold, such as "a fence"). The one rule `download`,
/// `plan --out` and [`write_plan_file`] check, before any work.
pub fn check_plan_path(path: &Path, beyond_mission: Option<&str>) -> Result<(), MissionError> {
    let file = path.display().to_string();
    match (extension(path).as_deref(), beyond_mission) {
        (Some("plan"), _) | (Some("waypoints") | Some("txt"), None) => Ok(()),
        (Some("waypoints") | Some("txt"), Some(what)) => Err(MissionError::Format {
            file,
            reason: format!("a QGC WPL .waypoints file holds only a mission, not {what}; use a .plan file"),
        }),
        _ => Err(MissionError::Format { file, reason: "unknown plan format (use .plan or .waypoints)".into() }),
    }
}

/// Writes `plan` to `path` (`.plan` or `.waypoints`).
pub fn write_plan_file(plan: &PlanFile, path: &Path, flavour: Flavour) -> Result<(), MissionError> {
    let beyond = (!plan.fence.is_empty() || !plan.rally.is_empty()).then_some("a fence or rally points");
    check_plan_path(path, beyond)?;
    let text = match extension(path).as_deref() {
        Some("plan") => to_qgc_plan(plan, flavour),
        _ => to_wpl(plan),
    };
    std::fs::write(path, text).map_err(|cause| MissionError::Io { file: path.display().to_string(), cause })
}

/// Reads a `.plan` or `.waypoints` file.
pub fn read_plan_file(path: &Path) -> Result<PlanFile, MissionError> {
    let file = path.display().to_string();
    let text = crate::bounded::read_bounded_text(path, crate::bounded::MAX_PLAN_BYTES)
        .map_err(|cause| MissionError::Io { file: file.clone(), cause })?;
    match extension(path).as_deref() {
        Some("plan") => from_qgc_plan(&text, &file),
        Some("waypoints") | Some("txt") => from_wpl(&text, &file),
        _ => Err(MissionError::Format { file, reason: "unknown plan format (use .plan or .waypoints)".into() }),
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase)
}

fn to_qgc_plan(plan: &PlanFile, flavour: Flavour) -> String {
    let items: Vec<Value> = plan
        .mission
        .iter()
        .map(|i| {
            json!({
                "type": "SimpleItem",
                "autoContinue": i.autocontinue != 0,
                "command": i.command,
                "doJumpId": i.seq as u32 + 1,
                "frame": file_frame(i.frame),
                "params": [num(i.params[0]), num(i.params[1]), num(i.params[2]), num(i.params[3]), i.lat(), i.lon(), num(i.z)],
            })
        })
        .collect();
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut k = 0;
    while k < plan.fence.len() {
        let it = plan.fence[k];
        match it.command {
            CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION => {
                let n = (it.params[0] as usize).max(1);
                let ring: Vec<Value> =
                    plan.fence[k..(k + n).min(plan.fence.len())].iter().map(|v| json!([v.lat(), v.lon()])).collect();
                polygons.push(
                    json!({"inclusion": it.command == CMD_FENCE_POLYGON_INCLUSION, "polygon": ring, "version": 1}),
                );
                k += n;
            }
            CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                circles.push(json!({"circle": {"center": [it.lat(), it.lon()], "radius": it.params[0]},
                    "inclusion": it.command == CMD_FENCE_CIRCLE_INCLUSION, "version": 1}));
                k += 1;
            }
            _ => k += 1,
        }
    }
    let rally: Vec<Value> = plan.rally.iter().map(|r| json!([r.lat(), r.lon(), r.z])).collect();
    let home = plan.home_or_first();
    let v = json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "riskplan",
        "mission": {
            "version": 2,
            "firmwareType": if flavour == Flavour::ArduPilot { 3 } else { 12 },
            "vehicleType": 2,
            "cruiseSpeed": 15,
            "hoverSpeed": 5,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": home,
            "items": items,
        },
        "geoFence": {"version": 2, "polygons": polygons, "circles": circles},
        "rallyPoints": {"version": 2, "points": rally},
    });
    serde_json::to_string_pretty(&v).expect("serialisable") + "\n"
}

fn from_qgc_plan(text: &str, file: &str) -> Result<PlanFile, MissionError> {
    let bad = |reason: String| MissionError::Format { file: file.into(), reason };
    crate::strict_json::check_unique_keys(text).map_err(|e| bad(e.to_string()))?;
    let v: Value = serde_json::from_str(text)
        .map_err(|e| bad(format!("invalid JSON at line {}, column {}: {e}", e.line(), e.column())))?;
    if v["fileType"] != "Plan" {
        return Err(bad("`fileType` must be \"Plan\" (a QGroundControl plan file)".into()));
    }
    let mut plan = PlanFile::default();
    if let Some(h) = v["mission"]["plannedHomePosition"].as_array() {
        let f = |k: usize| h.get(k).and_then(Value::as_f64).unwrap_or(0.0);
        plan.home = Some([f(0), f(1), f(2)]);
    }
    let items = v["mission"]["items"].as_array().ok_or_else(|| bad("`mission.items` must be an array".into()))?;
    for (k, it) in items.iter().enumerate() {
        if it["type"] != "SimpleItem" {
            return Err(bad(format!(
                "mission.items[{k}] is a {} (only SimpleItem is supported; save the plan with complex items converted)",
                it["type"]
            )));
        }
        let p = it["params"]
            .as_array()
            .filter(|p| p.len() == 7)
            .ok_or_else(|| bad(format!("mission.items[{k}].params must have 7 values")))?;
        let f = |j: usize| p[j].as_f64().map_or(f32::NAN, |x| x as f32);
        let command = it["command"].as_u64().and_then(|c| u16::try_from(c).ok()).ok_or_else(|| {
            bad(format!("mission.items[{k}].command {} is not a MAV_CMD number (0 to 65535)", it["command"]))
        })?;
        let frame = it["frame"].as_u64().and_then(|c| u8::try_from(c).ok()).ok_or_else(|| {
            bad(format!("mission.items[{k}].frame {} is not a MAV_FRAME number (0 to 255)", it["frame"]))
        })?;
        let degrees = |j: usize, what: &str| -> Result<f64, MissionError> {
            match p[j].as_f64() {
                Some(d) if d.is_finite() => Ok(d),
                None if !POSITIONAL.contains(&command) => Ok(0.0),
                _ => Err(bad(format!("mission.items[{k}].params[{j}] ({what}) is {}, not a {what} in degrees", p[j]))),
            }
        };
        let (lat, lon) = (degrees(4, "latitude")?, degrees(5, "longitude")?);
        crate::grid::LatLon::new(lat, lon)
            .map_err(|reason| bad(format!("mission.items[{k}].params[4..6] (latitude, longitude) {reason}")))?;
        plan.mission.push(MissionItem {
            seq: k as u16,
            frame: wire_frame(frame),
            command,
            current: 0,
            autocontinue: it["autoContinue"].as_bool().unwrap_or(true) as u8,
            params: [f(0), f(1), f(2), f(3)],
            x: degrees_to_e7(lat),
            y: degrees_to_e7(lon),
            z: f(6),
            mission_type: MissionType::Mission,
        });
    }
    for (k, poly) in v["geoFence"]["polygons"].as_array().into_iter().flatten().enumerate() {
        let ring = poly["polygon"]
            .as_array()
            .ok_or_else(|| bad(format!("geoFence.polygons[{k}].polygon must be an array")))?;
        let cmd = if poly["inclusion"].as_bool().unwrap_or(true) {
            CMD_FENCE_POLYGON_INCLUSION
        } else {
            CMD_FENCE_POLYGON_EXCLUSION
        };
        for p in ring {
            let (lat, lon) = (p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0));
            let mut it = MissionItem::at(cmd, FRAME_GLOBAL, lat, lon, 0.0, MissionType::Fence);
            it.params[0] = ring.len() as f32;
            plan.fence.push(it);
        }
    }
    for c in v["geoFence"]["circles"].as_array().into_iter().flatten() {
        let centre = &c["circle"]["center"];
        let cmd = if c["inclusion"].as_bool().unwrap_or(true) {
            CMD_FENCE_CIRCLE_INCLUSION
        } else {
            CMD_FENCE_CIRCLE_EXCLUSION
        };
        let mut it = MissionItem::at(
            cmd,
            FRAME_GLOBAL,
            centre[0].as_f64().unwrap_or(0.0),
            centre[1].as_f64().unwrap_or(0.0),
            0.0,
            MissionType::Fence,
        );
        it.params[0] = c["circle"]["radius"].as_f64().unwrap_or(0.0) as f32;
        plan.fence.push(it);
    }
    for p in v["rallyPoints"]["points"].as_array().into_iter().flatten() {
        let f = |j: usize| p[j].as_f64().unwrap_or(0.0);
        plan.rally.push(MissionItem::at(
            CMD_RALLY_POINT,
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            f(0),
            f(1),
            f(2) as f32,
            MissionType::Rally,
        ));
    }
    renumber(&mut plan.fence);
    renumber(&mut plan.rally);
    Ok(plan)
}

fn to_wpl(plan: &PlanFile) -> String {
    let mut s = String::from("QGC WPL 110\n");
    let home = plan.home_or_first();
    s.push_str(&format!("0\t1\t0\t16\t0\t0\t0\t0\t{:.7}\t{:.7}\t{:.6}\t1\n", home[0], home[1], home[2]));
    for (k, i) in plan.mission.iter().enumerate() {
        let p: Vec<String> = i.params.iter().map(|v| format!("{v:.8}")).collect();
        s.push_str(&format!(
            "{}\t0\t{}\t{}\t{}\t{:.7}\t{:.7}\t{:.6}\t{}\n",
            k + 1,
            file_frame(i.frame),
            i.command,
            p.join("\t"),
            i.lat(),
            i.lon(),
            i.z,
            i.autocontinue
        ));
    }
    s
}

fn from_wpl(text: &str, file: &str) -> Result<PlanFile, MissionError> {
    let bad = |line: usize, reason: String| MissionError::Format {
        file: file.into(),
        reason: format!("line {line}: {reason}"),
    };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim_start().starts_with("QGC WPL 110") => {}
        _ => return Err(bad(1, "the first line must be `QGC WPL 110`".into())),
    }
    let mut plan = PlanFile::default();
    for (n, line) in lines {
        let line_no = n + 1;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').map(str::trim).collect();
        if f.len() != 12 {
            return Err(bad(line_no, format!("has {} tab-separated fields, expected 12", f.len())));
        }
        let num = |k: usize| {
            f[k].parse::<f64>().map_err(|_| bad(line_no, format!("field {} `{}` is not a number", k + 1, f[k])))
        };
        let int = |k: usize, max: f64, what: &str| {
            let v = num(k)?;
            if v.fract() == 0.0 && (0.0..=max).contains(&v) {
                Ok(v)
            } else {
                Err(bad(line_no, format!("field {} `{}` is not a {what} number (0 to {max})", k + 1, f[k])))
            }
        };
        let (frame, command) = (int(2, 255.0, "MAV_FRAME")? as u8, int(3, 65535.0, "MAV_CMD")? as u16);
        let (lat, lon, alt) = (num(8)?, num(9)?, num(10)?);
        crate::grid::LatLon::new(lat, lon).map_err(|reason| bad(line_no, format!("position {reason}")))?;
        if plan.home.is_none() && plan.mission.is_empty() && num(0)? == 0.0 {
            plan.home = Some([lat, lon, alt]);
            continue;
        }
        plan.mission.push(MissionItem {
            seq: plan.mission.len() as u16,
            frame: wire_frame(frame),
            command,
            current: 0,
            autocontinue: num(11)? as u8,
            params: [num(4)? as f32, num(5)? as f32, num(6)? as f32, num(7)? as f32],
            x: degrees_to_e7(lat),
            y: degrees_to_e7(lon),
            z: alt as f32,
            mission_type: MissionType::Mission,
        });
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Cell, GeoRef, LatLon};
    use crate::mission::{route_to_mission, EndAction, MissionOptions};

    fn sample() -> PlanFile {
        let g = GeoRef { origin: LatLon { lat: 47.3977, lon: 8.5456 }, cell_size_m: 10.0 };
        let route: Vec<Cell> = [(0, 0), (1, 0), (1, 1), (2, 1)].iter().map(|&(x, y)| Cell::new(x, y)).collect();
        let opts = MissionOptions {
            altitude_m: 30.0,
            end: EndAction::Land,
            speed_mps: Some(4.0),
            flavour: Flavour::Px4,
            home: None,
        };
        let mission = route_to_mission(&route, &g, &opts).unwrap();
        let mut fence = Vec::new();
        for (lat, lon) in [(47.39, 8.54), (47.40, 8.54), (47.40, 8.55)] {
            let mut it = MissionItem::at(CMD_FENCE_POLYGON_INCLUSION, FRAME_GLOBAL, lat, lon, 0.0, MissionType::Fence);
            it.params[0] = 3.0;
            fence.push(it);
        }
        renumber(&mut fence);
        PlanFile { home: Some([47.3977, 8.5456, 488.0]), mission, fence, rally: vec![] }
    }

    #[test]
    fn qgc_plan_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.plan");
        let plan = sample();
        write_plan_file(&plan, &p, Flavour::Px4).unwrap();
        let back = read_plan_file(&p).unwrap();
        assert_eq!(back.home, plan.home);
        assert_eq!(back.mission.len(), plan.mission.len());
        for (a, b) in back.mission.iter().zip(&plan.mission) {
            assert!(a.same_as(b), "{a:?} vs {b:?}");
        }
        assert_eq!(back.fence, plan.fence);
    }

    #[test]
    fn waypoints_round_trip_with_home_on_line_zero() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.waypoints");
        let with_fence = sample();
        assert!(!with_fence.fence.is_empty());
        let e = write_plan_file(&with_fence, &p, Flavour::ArduPilot).unwrap_err().to_string();
        assert!(e.contains("holds only a mission"), "{e}");
        assert!(!p.exists(), "nothing written");
        let plan = PlanFile { fence: Vec::new(), rally: Vec::new(), ..with_fence };
        write_plan_file(&plan, &p, Flavour::ArduPilot).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("QGC WPL 110\n0\t1\t0\t16\t"));
        let back = read_plan_file(&p).unwrap();
        assert_eq!(back.home.map(|h| (h[0] * 1e7).round()), Some((47.3977f64 * 1e7).round()));
        for (a, b) in back.mission.iter().zip(&plan.mission) {
            assert!(a.same_as(b), "{a:?} vs {b:?}");
        }
        let ap = back.mission_for(Flavour::ArduPilot);
        assert_eq!(ap.len(), plan.mission.len() + 1);
        assert_eq!(ap[0].command, CMD_NAV_WAYPOINT);
    }

    #[test]
    fn reads_a_qgc_written_plan() {
        let text = r#"{"fileType":"Plan","geoFence":{"circles":[],"polygons":[],"version":2},"groundStation":"QGroundControl",
          "mission":{"cruiseSpeed":15,"firmwareType":12,"hoverSpeed":5,"items":[
            {"AMSLAltAboveTerrain":null,"Altitude":50,"AltitudeMode":1,"autoContinue":true,"command":22,"doJumpId":1,"frame":3,"params":[15,0,0,null,47.3979,8.5461,50],"type":"SimpleItem"},
            {"AMSLAltAboveTerrain":null,"Altitude":50,"AltitudeMode":1,"autoContinue":true,"command":16,"doJumpId":2,"frame":3,"params":[0,0,0,null,47.3985,8.5470,50],"type":"SimpleItem"}],
          "plannedHomePosition":[47.3977,8.5456,488],"vehicleType":2,"version":2},"rallyPoints":{"points":[],"version":2},"version":1}"#;
        let plan = from_qgc_plan(text, "q.plan").unwrap();
        assert_eq!(plan.mission.len(), 2);
        assert_eq!(plan.mission[0].frame, 6);
        assert!(plan.mission[0].params[3].is_nan());
        assert_eq!(plan.mission[1].x, 473985000);
    }
}
