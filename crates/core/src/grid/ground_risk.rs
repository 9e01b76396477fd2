//! Ground risk you can defend: the critical area of a crash from the
//! aircraft (the JARUS SORA Annex F model of an inert impact, glide and
//! slide with the Annex's obstacle reduction, as the `casex` package
//! computes it), and the safety threshold from a target level of safety.
//!
//! A cell's risk in the density model is the chance that the aircraft comes
//! down while crossing it times the chance that the impact kills someone in
//! its critical area; summed along a route that is the expected number of
//! fatalities of the flight (for small risks, `-ln(safety)`). Holding it to a
//! target level of safety of `tls` fatalities per flight hour over a flight
//! of `hours` gives the threshold `exp(-tls * hours)`.

/// Standard gravity, m/s² (casex's `GRAVITY`).
const G: f64 = 9.81;
/// Annex F's person: radius and height, m.
const PERSON_RADIUS_M: f64 = 0.3;
const PERSON_HEIGHT_M: f64 = 1.8;
/// Kinetic energy below which a sliding aircraft no longer kills, J (doubled
/// for aircraft up to 1 m, as Annex F concedes).
const LETHAL_KE_J: f64 = 290.0;
/// Annex F's obstacle reduction, for aircraft wider than 1 m and narrower than 40 m.
const OBSTACLE_REDUCTION: f64 = 0.6;
/// Annex F's friction coefficient, and its glide speed as a share of cruise speed.
const FRICTION: f64 = 0.65;
const GLIDE_SHARE: f64 = 0.65;
/// Annex F's impact angle of the glide scenario, degrees.
pub const DEFAULT_IMPACT_ANGLE_DEG: f64 = 35.0;

/// An aircraft, as the critical-area model sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aircraft {
    /// Characteristic dimension (wingspan, rotor diameter), m.
    pub width_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Cruise speed, m/s (the impact comes at Annex F's glide speed, 0.65 of it).
    pub cruise_mps: f64,
    /// Impact angle to the ground, degrees (0 horizontal, 90 straight down).
    pub impact_angle_deg: f64,
}

/// Annex F's size classes: characteristic dimension (m), mass (kg) and cruise speed (m/s).
pub const CLASSES: [(f64, f64, f64); 5] =
    [(1.0, 3.0, 25.0), (3.0, 50.0, 35.0), (8.0, 400.0, 75.0), (20.0, 5000.0, 150.0), (40.0, 10000.0, 200.0)];

impl Aircraft {
    /// Annex F's class of characteristic dimension `width_m` (1, 3, 8, 20 or 40 m).
    pub fn class(width_m: f64) -> Option<Aircraft> {
        CLASSES.iter().find(|c| c.0 == width_m).map(|&(width_m, mass_kg, cruise_mps)| Aircraft {
            width_m,
            mass_kg,
            cruise_mps,
            impact_angle_deg: DEFAULT_IMPACT_ANGLE_DEG,
        })
    }

    /// Checks the numbers; the reason names the value.
    pub fn check(&self) -> Result<(), String> {
        let positive = [("width", self.width_m), ("mass", self.mass_kg), ("speed", self.cruise_mps)];
        if let Some((k, v)) = positive.iter().find(|(_, v)| !(*v > 0.0 && v.is_finite())) {
            return Err(format!("{k} is {v}; it must be a positive number"));
        }
        if !(self.impact_angle_deg > 0.0 && self.impact_angle_deg <= 90.0) {
            return Err(format!("angle is {}; it must be in (0, 90] degrees", self.impact_angle_deg));
        }
        Ok(())
    }

    /// Annex F's coefficient of restitution: 0.8 at a 10° impact, 0.6 at
    /// 90°, affine between (the 1 m class uses 0.8 throughout).
    fn restitution(&self) -> f64 {
        if self.width_m <= 1.0 {
            return 0.8;
        }
        0.8 + (self.impact_angle_deg - 10.0) * (0.6 - 0.8) / (90.0 - 10.0)
    }

    /// The critical area of an inert crash, m²: the glide of a person's
    /// height through the air and the lethal slide on the ground, each a
    /// band as wide as the aircraft plus a person either side, with a half
    /// disc at the end; Annex F's obstacle reduction applied. As casex's
    /// `CriticalAreaModels.critical_area` (JARUS model, no fuel).
    pub fn critical_area_m2(&self) -> f64 {
        let w = self.width_m;
        let speed = GLIDE_SHARE * self.cruise_mps;
        let angle = self.impact_angle_deg.to_radians();
        let lethal_ke = if w <= 1.0 { 2.0 * LETHAL_KE_J } else { LETHAL_KE_J };
        let horizontal = angle.cos().abs() * speed;
        let glide_m = PERSON_HEIGHT_M / angle.tan();
        let v_min_kill = (2.0 * lethal_ke / self.mass_kg).sqrt();
        let decel = FRICTION * G;
        let e = self.restitution();
        let t_safe = ((e * horizontal - v_min_kill) / decel).max(0.0);
        let slide_m = e * horizontal * t_safe - 0.5 * decel * t_safe * t_safe;
        let half_width = PERSON_RADIUS_M + w / 2.0;
        let end = std::f64::consts::PI * half_width * half_width / 2.0;
        let glide = 2.0 * half_width * glide_m + end;
        // Annex F concedes no slide to aircraft up to 1 m.
        let slide = if w <= 1.0 { 0.0 } else { slide_m * (2.0 * PERSON_RADIUS_M + w) + end };
        let reduction = if w > 1.0 && w < 40.0 { OBSTACLE_REDUCTION } else { 1.0 };
        (glide + slide) * reduction
    }
}

/// The safety threshold that holds the expected fatalities of a flight of
/// `hours` to a target level of safety of `tls` fatalities per flight hour:
/// `exp(-tls * hours)`. `None` unless both are positive and finite.
pub fn threshold_for(tls: f64, hours: f64) -> Option<f64> {
    (tls > 0.0 && tls.is_finite() && hours > 0.0 && hours.is_finite()).then(|| (-tls * hours).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bigger_and_faster_aircraft_have_bigger_critical_areas_within_annex_fs_classes() {
        let areas: Vec<f64> = CLASSES.iter().map(|c| Aircraft::class(c.0).unwrap().critical_area_m2()).collect();
        assert!(areas.windows(2).all(|w| w[0] < w[1]), "{areas:?}");
        // Annex F's largest critical area per class bounds the model's.
        for (a, most) in areas.iter().zip([8.0, 80.0, 800.0, 8000.0, 43000.0]) {
            assert!(*a <= most, "{a} > {most}");
        }
        // The 1 m class: no slide, a glide band of 1.6 m over 1.8 / tan(35°) plus a half disc.
        let one = Aircraft::class(1.0).unwrap().critical_area_m2();
        let want = 1.6 * 1.8 / 35f64.to_radians().tan() + std::f64::consts::PI * 0.8 * 0.8 / 2.0;
        assert!((one - want).abs() < 1e-12, "{one} vs {want}");
    }

    #[test]
    fn a_target_level_of_safety_gives_a_threshold() {
        assert_eq!(threshold_for(1e-6, 0.5), Some((-5e-7f64).exp()));
        assert_eq!(threshold_for(0.0, 1.0), None);
        assert_eq!(threshold_for(1e-6, f64::INFINITY), None);
        assert!(Aircraft { width_m: 2.0, mass_kg: -1.0, cruise_mps: 10.0, impact_angle_deg: 35.0 }.check().is_err());
    }
}
