//! The hand of the catch, Eq. 11 of Kim, Gribovskaya & Billard (2010):
//! q_finger = ρ q₁ + (1 − ρ) q₀ for the 9 hand joints of the iCub right_arm board (joints
//! 7–15), with ρ the grasp variable of the DS state ξ = [x; o; ρ] (1 = open, 0 = closed),
//! q₁ the fully open hand and q₀ the closed hand. Presets and limits come from
//! [`catchds_robot::HandDescription`] (icub-main `hand_sequences.ini`,
//! robots-configuration hand `*-mec.xml`; see ICUB.md).
//!
//! Clamping: ρ is clamped into [0, 1] (a DS may overshoot slightly), the presets are clamped
//! into the hand limits once at construction (the iCub closing presets ask 0° of the
//! abduction joint `r_hand_finger`, whose board minimum is 10°, so q₀ uses 10°), and the
//! result is clamped into the limits again. NaN/∞ ρ is a typed error.
//!
//! ```
//! use catchds_robot::hand::{ClosedPreset, Hand};
//! let hand = Hand::icub(ClosedPreset::Real);
//! let open = hand.joints(1.0).unwrap();
//! assert!((open[0] - 20f64.to_radians()).abs() < 1e-12);
//! let closed = hand.joints(0.0).unwrap();
//! assert!((closed[8] - 150f64.to_radians()).abs() < 1e-12); // pinky
//! assert!((closed[0] - 10f64.to_radians()).abs() < 1e-12);  // clamped from 0° to the limit
//! ```

use crate::description::{HAND_DOF, HandDescription, RobotError};

/// Which closing preset is q₀.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ClosedPreset {
    /// `close` of the real robot (0 90 50 50 50 60 50 70 150°).
    #[default]
    Real,
    /// `close` for the simulator (0 90 50 40 60 60 60 60 100°).
    Sim,
}

/// Why a hand could not be built or driven.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum HandError {
    /// The hand description is invalid.
    #[error("invalid hand description: {0}")]
    Robot(#[from] RobotError),
    /// ρ is NaN or infinite.
    #[error("grasp ρ = {0}: it must be a finite number (1 = open, 0 = closed)")]
    NonFinite(f64),
}

/// Eq. 11 with validated, clamped presets.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    open: [f64; HAND_DOF],
    closed: [f64; HAND_DOF],
    lower: [f64; HAND_DOF],
    upper: [f64; HAND_DOF],
}

impl Hand {
    /// Validates `desc` and clamps its open and `closed` presets into the hand limits.
    pub fn new(desc: &HandDescription, closed: ClosedPreset) -> Result<Self, HandError> {
        desc.validate()?;
        let q0 = match closed {
            ClosedPreset::Real => &desc.close_real_rad,
            ClosedPreset::Sim => &desc.close_sim_rad,
        };
        let lower = desc.limits.map(|l| l.min_rad);
        let upper = desc.limits.map(|l| l.max_rad);
        let clamp = |v: &[f64; HAND_DOF]| std::array::from_fn(|i| v[i].max(lower[i]).min(upper[i]));
        Ok(Self {
            open: clamp(&desc.open_rad),
            closed: clamp(q0),
            lower,
            upper,
        })
    }

    /// The iCub hand with the given closing preset.
    pub fn icub(closed: ClosedPreset) -> Self {
        Self::new(&HandDescription::icub(), closed)
            .expect("the built-in iCub hand passes validation (unit-tested)")
    }

    /// q₁, the open hand \[rad\] (after clamping).
    pub fn open(&self) -> &[f64; HAND_DOF] {
        &self.open
    }

    /// q₀, the closed hand \[rad\] (after clamping).
    pub fn closed(&self) -> &[f64; HAND_DOF] {
        &self.closed
    }

    /// Eq. 11: the 9 hand joints \[rad\] for grasp `rho` (clamped into [0, 1]).
    pub fn joints(&self, rho: f64) -> Result<[f64; HAND_DOF], HandError> {
        if !rho.is_finite() {
            return Err(HandError::NonFinite(rho));
        }
        let r = rho.clamp(0.0, 1.0);
        Ok(std::array::from_fn(|i| {
            let q = r * self.open[i] + (1.0 - r) * self.closed[i];
            q.max(self.lower[i]).min(self.upper[i])
        }))
    }

    /// The ρ that best explains measured hand joints `q` (least squares on Eq. 11, clamped
    /// into [0, 1]); NaN/∞ entries are an error.
    pub fn grasp_of(&self, q: &[f64; HAND_DOF]) -> Result<f64, HandError> {
        if let Some(&v) = q.iter().find(|v| !v.is_finite()) {
            return Err(HandError::NonFinite(v));
        }
        let (mut num, mut den) = (0.0, 0.0);
        for ((&qi, &o), &c) in q.iter().zip(&self.open).zip(&self.closed) {
            let d = o - c;
            num += (qi - c) * d;
            den += d * d;
        }
        Ok(if den > 0.0 {
            (num / den).clamp(0.0, 1.0)
        } else {
            1.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::JointLimit;

    fn deg(v: f64) -> f64 {
        v.to_radians()
    }

    #[test]
    fn eq11_interpolates_between_presets() {
        let h = Hand::icub(ClosedPreset::Real);
        let open = h.joints(1.0).expect("finite");
        let closed = h.joints(0.0).expect("finite");
        let half = h.joints(0.5).expect("finite");
        for i in 0..HAND_DOF {
            assert!((half[i] - 0.5 * (open[i] + closed[i])).abs() < 1e-12);
        }
        assert!((open[3] - deg(10.0)).abs() < 1e-12);
        assert!((closed[3] - deg(50.0)).abs() < 1e-12);
        let sim = Hand::icub(ClosedPreset::Sim).joints(0.0).expect("finite");
        assert!((sim[3] - deg(40.0)).abs() < 1e-12);
        assert!((sim[8] - deg(100.0)).abs() < 1e-12);
    }

    #[test]
    fn output_is_clamped_to_the_hand_limits() {
        let h = Hand::icub(ClosedPreset::Real);
        // The closing preset's 0° abduction is below the 10° minimum.
        assert!((h.joints(0.0).expect("finite")[0] - deg(10.0)).abs() < 1e-12);
        // ρ outside [0, 1] is clamped, not extrapolated.
        assert_eq!(h.joints(1.7).expect("finite"), h.joints(1.0).expect("finite"));
        assert_eq!(h.joints(-3.0).expect("finite"), h.joints(0.0).expect("finite"));
        // A description whose presets leave the limits everywhere.
        let mut d = HandDescription::icub();
        d.limits = [JointLimit::from_deg(5.0, 30.0); HAND_DOF];
        d.open_rad = [deg(-40.0); HAND_DOF];
        d.close_real_rad = [deg(200.0); HAND_DOF];
        let h = Hand::new(&d, ClosedPreset::Real).expect("valid");
        for rho in [0.0, 0.3, 1.0] {
            for v in h.joints(rho).expect("finite") {
                assert!((deg(5.0) - 1e-12..=deg(30.0) + 1e-12).contains(&v), "{v}");
            }
        }
        assert!((h.joints(1.0).expect("finite")[2] - deg(5.0)).abs() < 1e-12);
        assert!((h.joints(0.0).expect("finite")[2] - deg(30.0)).abs() < 1e-12);
    }

    #[test]
    fn bad_rho_and_bad_description_are_typed_errors() {
        let h = Hand::icub(ClosedPreset::Real);
        assert!(matches!(h.joints(f64::NAN), Err(HandError::NonFinite(_))));
        let mut d = HandDescription::icub();
        d.limits[4] = JointLimit::from_deg(90.0, 0.0);
        assert!(matches!(
            Hand::new(&d, ClosedPreset::Real),
            Err(HandError::Robot(RobotError::InvertedLimit { .. }))
        ));
    }

    #[test]
    fn grasp_of_inverts_eq11() {
        let h = Hand::icub(ClosedPreset::Sim);
        for rho in [0.0, 0.25, 0.8, 1.0] {
            let q = h.joints(rho).expect("finite");
            assert!((h.grasp_of(&q).expect("finite") - rho).abs() < 1e-12);
        }
    }
}
