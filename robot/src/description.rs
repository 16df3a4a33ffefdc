//! The iCub right arm as data: the iKin `iCubArm` chain (standard DH tables for
//! hardware v1, v2 and v3, the base transform H0, torso links 0–2 blocked at 0 by default),
//! joint limits, joint names, the 16-joint `right_arm` control-board order (7 arm + 9 hand),
//! the hand limits and the hand presets used by Eq. 11 of Kim, Gribovskaya & Billard (2010).
//!
//! Sources (see `shared/ICUB.md`):
//! - DH tables, H0 and the iKin default limits: robotology/icub-main,
//!   `src/libraries/iKin/src/iKinFwd.cpp`, `iCubArm::allocate()`; the published DH page
//!   icub-tech-iit.github.io/documentation/icub_kinematics/. Link i is
//!   `H = Rz(q + offset) · Tz(d) · Tx(a) · Rx(α)` and the chain is `H0 · H_0 ⋯ H_9`.
//! - Control-board limits (the default [`ArmDescription::limits`]): robotology/
//!   robots-configuration, `iCubErzelli02/hardware/motorControl/*-mc.xml`. iKin overwrites its
//!   own defaults with the board limits at run time (`iCubArm::alignJointsBounds`), so these
//!   are the ones a real robot obeys; the iKin defaults stay available as [`ikin_limits`].
//! - Hand names and limits: robots-configuration `right_arm-eb2{7,8,9}-*-mec.xml`; presets:
//!   icub-main `app/actionsRenderingEngine/conf/hand_sequences.ini`.
//!
//! Everything here is plain data plus [`RobotDescription::validate`]. It is serde-loadable
//! (`deny_unknown_fields`; every field has a default, so a file may give only what differs,
//! e.g. another robot's limits):
//!
//! ```
//! use catchds_robot::{ArmVersion, RobotDescription};
//! let json = r#"{"arm": {"limits": [
//!     {"min_rad": -0.35, "max_rad": 1.22}, {"min_rad": -0.52, "max_rad": 0.52},
//!     {"min_rad": -0.87, "max_rad": 0.87}, {"min_rad": -1.66, "max_rad": 0.14},
//!     {"min_rad": 0.0, "max_rad": 2.8}, {"min_rad": -0.64, "max_rad": 1.39},
//!     {"min_rad": 0.26, "max_rad": 1.85}, {"min_rad": -1.04, "max_rad": 1.04},
//!     {"min_rad": -1.39, "max_rad": 0.43}, {"min_rad": -0.34, "max_rad": 0.43}]}}"#;
//! let robot: RobotDescription = serde_json::from_str(json).unwrap();
//! robot.validate().unwrap();
//! assert_eq!(robot.arm.links, RobotDescription::icub(ArmVersion::V2).arm.links);
//! assert_eq!(robot.arm.limits[6].min_rad, 0.26);
//! ```
//!
//! Units: metres and radians throughout (DESIGN.md); the tables in ICUB.md are in degrees and
//! are converted here once, by [`JointLimit::from_deg`].

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use catchds_schemas::messages::RIGHT_ARM_JOINTS;

/// Torso links at the start of the chain (pitch, roll, yaw for v1/v2).
pub const TORSO_DOF: usize = 3;
/// Arm joints: shoulder pitch, roll, yaw, elbow, wrist pro-supination, pitch, yaw.
pub const ARM_DOF: usize = 7;
/// Links of the iKin arm chain: 3 torso + 7 arm.
pub const CHAIN_DOF: usize = TORSO_DOF + ARM_DOF;
/// Hand joints on the right_arm board (board joints 7–15).
pub const HAND_DOF: usize = 9;
/// Joints on the right_arm control board: 7 arm + 9 hand.
pub const BOARD_DOF: usize = RIGHT_ARM_JOINTS;

const DEG: f64 = PI / 180.0;

/// Which iCub arm table to use (iKin's `right_v1`, `right_v2`, `right_v3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmVersion {
    /// Hardware v1.x (`right_v1`): wrist d₇ = −0.1373 m (v < 1.7), hand d₉ = 0.016 m.
    V1,
    /// Hardware v2.x (`right_v2`, also v2.5, v2.6, v2.7): d₇ = −0.1413 m, d₉ = 0.02598 m.
    #[default]
    V2,
    /// iCub 3 (`right_v3`): a different table and base.
    V3,
}

impl ArmVersion {
    /// `"v1"`, `"v2"` or `"v3"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::V1 => "v1",
            Self::V2 => "v2",
            Self::V3 => "v3",
        }
    }
}

impl fmt::Display for ArmVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ArmVersion {
    type Err = RobotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "v1" | "1" => Ok(Self::V1),
            "v2" | "2" => Ok(Self::V2),
            "v3" | "3" => Ok(Self::V3),
            _ => Err(RobotError::UnknownVersion(s.to_owned())),
        }
    }
}

/// One standard Denavit–Hartenberg link: `H = Rz(q + offset) · Tz(d) · Tx(a) · Rx(α)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// Link length a \[m\].
    pub a_m: f64,
    /// Link offset d \[m\].
    pub d_m: f64,
    /// Link twist α \[rad\].
    pub alpha_rad: f64,
    /// Joint offset added to q \[rad\].
    pub offset_rad: f64,
}

impl DhLink {
    /// A link from its table row.
    pub const fn new(a_m: f64, d_m: f64, alpha_rad: f64, offset_rad: f64) -> Self {
        Self {
            a_m,
            d_m,
            alpha_rad,
            offset_rad,
        }
    }
}

/// A closed joint range [min, max] in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimit {
    /// Lower bound \[rad\].
    pub min_rad: f64,
    /// Upper bound \[rad\].
    pub max_rad: f64,
}

impl JointLimit {
    /// A range given in degrees, as the iCub configuration files write them.
    pub const fn from_deg(min_deg: f64, max_deg: f64) -> Self {
        Self {
            min_rad: min_deg * DEG,
            max_rad: max_deg * DEG,
        }
    }

    /// Whether `q_rad` lies in the range (inclusive).
    pub fn contains(&self, q_rad: f64) -> bool {
        q_rad >= self.min_rad && q_rad <= self.max_rad
    }

    /// `q_rad` clamped into the range (NaN stays NaN).
    pub fn clamp(&self, q_rad: f64) -> f64 {
        q_rad.max(self.min_rad).min(self.max_rad)
    }

    /// Width of the range \[rad\].
    pub fn span_rad(&self) -> f64 {
        self.max_rad - self.min_rad
    }
}

/// Which torso links are blocked, and where. iKin's `iCubArm` blocks all three at 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorsoLock {
    /// Per torso link (chain order), whether it is blocked (default: `[true, true, true]`).
    pub blocked: [bool; TORSO_DOF],
    /// The value a blocked link is held at \[rad\] (default: `[0.0, 0.0, 0.0]`).
    pub blocked_at_rad: [f64; TORSO_DOF],
}

impl Default for TorsoLock {
    fn default() -> Self {
        Self {
            blocked: [true; TORSO_DOF],
            blocked_at_rad: [0.0; TORSO_DOF],
        }
    }
}

impl TorsoLock {
    /// All three torso links free.
    pub fn free() -> Self {
        Self {
            blocked: [false; TORSO_DOF],
            blocked_at_rad: [0.0; TORSO_DOF],
        }
    }
}

/// The arm chain: base, 10 DH links (3 torso + 7 arm), names, limits, torso lock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmDescription {
    /// Free-text label (default: `"iCub right arm v2 (iKin right_v2)"`).
    pub name: String,
    /// Base transform H0 from the root frame to the first DH frame, row-major 4×4, rigid
    /// (default for v1/v2: `[[0,−1,0,0],[0,0,−1,0],[1,0,0,0],[0,0,0,1]]`).
    pub base: [[f64; 4]; 4],
    /// The DH links, torso first (default: the v2 table of ICUB.md).
    pub links: [DhLink; CHAIN_DOF],
    /// Joint names in chain order (default: `torso_pitch, torso_roll, torso_yaw,
    /// r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow, r_wrist_prosup,
    /// r_wrist_pitch, r_wrist_yaw`, as the control boards and the official URDF name them).
    pub joint_names: [String; CHAIN_DOF],
    /// Joint limits in chain order, used by IK and the workspace (default: the control-board
    /// limits of iCubErzelli02, see [`control_board_limits`]).
    pub limits: [JointLimit; CHAIN_DOF],
    /// Torso links blocked and where (default: all blocked at 0, as iKin does).
    pub torso: TorsoLock,
}

impl Default for ArmDescription {
    fn default() -> Self {
        Self::icub(ArmVersion::V2)
    }
}

/// The v1/v2 base transform H0.
pub const BASE_V1_V2: [[f64; 4]; 4] = [
    [0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.0],
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// The v3 (iCub 3) base transform H0.
pub const BASE_V3: [[f64; 4]; 4] = [
    [0.0, 0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// The DH table of iKin's right arm for `version` (iKinFwd.cpp, `iCubArm::allocate()`).
pub fn dh_table(version: ArmVersion) -> [DhLink; CHAIN_DOF] {
    let h = FRAC_PI_2;
    match version {
        ArmVersion::V1 | ArmVersion::V2 => {
            let (d7, d9) = if version == ArmVersion::V1 {
                (-0.1373, 0.016)
            } else {
                (-0.1413, 0.02598)
            };
            [
                DhLink::new(0.032, 0.0, h, 0.0),
                DhLink::new(0.0, -0.0055, h, -h),
                DhLink::new(-0.0233647, -0.1433, h, -105.0 * DEG),
                DhLink::new(0.0, -0.10774, h, -h),
                DhLink::new(0.0, 0.0, -h, -h),
                DhLink::new(-0.015, -0.15228, -h, -105.0 * DEG),
                DhLink::new(0.015, 0.0, h, 0.0),
                DhLink::new(0.0, d7, h, -h),
                DhLink::new(0.0, 0.0, h, h),
                DhLink::new(0.0625, d9, 0.0, PI),
            ]
        }
        ArmVersion::V3 => [
            DhLink::new(0.0725, 0.0, -h, 0.0),
            DhLink::new(0.0, 0.0, h, -h),
            DhLink::new(-0.0304112, -0.161133, 75.489181 * DEG, 165.0 * DEG),
            DhLink::new(0.0, -0.163978, h, -h),
            DhLink::new(0.0, 0.0, -h, -104.5 * DEG),
            DhLink::new(-0.01065, -0.2005, -h, -105.0 * DEG),
            DhLink::new(0.0146593, 0.00308819, h, 0.0),
            DhLink::new(-0.0020075, -0.1628, h, -h),
            DhLink::new(0.0, 0.0, h, h),
            DhLink::new(0.0625, 0.016, 0.0, PI),
        ],
    }
}

/// iKin's built-in limits for `version` (iKinFwd.cpp), chain order. iKin replaces them with
/// the control-board limits when it connects to a robot.
pub fn ikin_limits(version: ArmVersion) -> [JointLimit; CHAIN_DOF] {
    degrees(match version {
        ArmVersion::V1 | ArmVersion::V2 => [
            (-22.0, 84.0),
            (-39.0, 39.0),
            (-59.0, 59.0),
            (-95.5, 5.0),
            (0.0, 160.8),
            (-37.0, 100.0),
            (5.5, 106.0),
            (-50.0, 50.0),
            (-65.0, 10.0),
            (-25.0, 25.0),
        ],
        ArmVersion::V3 => [
            (-20.0, 20.0),
            (-40.0, 40.0),
            (-20.0, 60.0),
            (-90.0, 2.0),
            (-5.0, 140.0),
            (-45.0, 80.0),
            (-5.0, 110.0),
            (-60.0, 60.0),
            (-70.0, 25.0),
            (-15.0, 35.0),
        ],
    })
}

/// Control-board limits of the real robot iCubErzelli02 (robots-configuration
/// `iCubErzelli02/hardware/motorControl/*-mc.xml`), chain order: torso pitch −20..70°, roll
/// −30..30°, yaw −50..50° (the torso board lists them as yaw, roll, pitch); shoulder pitch
/// −95.5..8°, roll 0..160°, yaw −32..80°, elbow 15..106°, wrist pro-supination −60..60°,
/// pitch −70..25°, yaw −15..35°. Limits differ per robot: load your robot's from a file.
pub fn control_board_limits() -> [JointLimit; CHAIN_DOF] {
    degrees([
        (-20.0, 70.0),
        (-30.0, 30.0),
        (-50.0, 50.0),
        (-95.5, 8.0),
        (0.0, 160.0),
        (-32.0, 80.0),
        (15.0, 106.0),
        (-60.0, 60.0),
        (-70.0, 25.0),
        (-15.0, 35.0),
    ])
}

/// Limits from (lower, upper) pairs in degrees.
fn degrees(pairs: [(f64, f64); CHAIN_DOF]) -> [JointLimit; CHAIN_DOF] {
    pairs.map(|(lo, hi)| JointLimit::from_deg(lo, hi))
}

/// Chain joint names (control boards and the official URDF agree on them).
pub const CHAIN_JOINT_NAMES: [&str; CHAIN_DOF] = [
    "torso_pitch",
    "torso_roll",
    "torso_yaw",
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
];

/// Hand joint names, right_arm board joints 7–15.
pub const HAND_JOINT_NAMES: [&str; HAND_DOF] = [
    "r_hand_finger",
    "r_thumb_oppose",
    "r_thumb_proximal",
    "r_thumb_distal",
    "r_index_proximal",
    "r_index_distal",
    "r_middle_proximal",
    "r_middle_distal",
    "r_pinky",
];

/// The 16 joints of the `right_arm` control board, in board order (7 arm + 9 hand). This is
/// the order of `JointState::q` and `JointCommand` on the wire.
pub const RIGHT_ARM_BOARD_ORDER: [&str; BOARD_DOF] = board_order();

/// The arm's chain names after the torso's, then the hand's.
const fn board_order() -> [&'static str; BOARD_DOF] {
    let mut out = [""; BOARD_DOF];
    let mut i = 0;
    while i < ARM_DOF {
        out[i] = CHAIN_JOINT_NAMES[TORSO_DOF + i];
        i += 1;
    }
    while i < BOARD_DOF {
        out[i] = HAND_JOINT_NAMES[i - ARM_DOF];
        i += 1;
    }
    out
}

impl ArmDescription {
    /// iKin's right arm for `version`, with the control-board limits (for v3, which ICUB.md
    /// gives no board limits for, iKin's own limits), torso blocked at 0.
    ///
    /// For v3 the torso links keep the v1/v2 names; iKin maps the iCub 3 torso board to the
    /// links in board order (v1/v2: reversed), so check the names against your robot.
    pub fn icub(version: ArmVersion) -> Self {
        let (base, limits) = match version {
            ArmVersion::V1 | ArmVersion::V2 => (BASE_V1_V2, control_board_limits()),
            ArmVersion::V3 => (BASE_V3, ikin_limits(version)),
        };
        Self {
            name: format!("iCub right arm {version} (iKin right_{version})"),
            base,
            links: dh_table(version),
            joint_names: CHAIN_JOINT_NAMES.map(str::to_owned),
            limits,
            torso: TorsoLock::default(),
        }
    }

    /// Same arm with iKin's built-in limits instead of the control-board ones.
    #[must_use]
    pub fn with_ikin_limits(mut self, version: ArmVersion) -> Self {
        self.limits = ikin_limits(version);
        self
    }

    /// Same arm with the three torso links free (or blocked again with [`TorsoLock::default`]).
    #[must_use]
    pub fn with_torso(mut self, torso: TorsoLock) -> Self {
        self.torso = torso;
        self
    }

    /// Checks that the description can drive kinematics: finite numbers, a rigid base,
    /// min ≤ max, named joints, blocked torso values inside their limits.
    pub fn validate(&self) -> Result<(), RobotError> {
        for (r, row) in self.base.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                finite(|| format!("arm.base[{r}][{c}]"), v)?;
            }
        }
        check_rigid(&self.base)?;
        for (i, link) in self.links.iter().enumerate() {
            finite(|| format!("arm.links[{i}].a_m"), link.a_m)?;
            finite(|| format!("arm.links[{i}].d_m"), link.d_m)?;
            finite(|| format!("arm.links[{i}].alpha_rad"), link.alpha_rad)?;
            finite(|| format!("arm.links[{i}].offset_rad"), link.offset_rad)?;
        }
        check_names("arm", &self.joint_names)?;
        check_limits("arm", &self.joint_names, &self.limits)?;
        for (i, (&blocked, &at)) in self
            .torso
            .blocked
            .iter()
            .zip(&self.torso.blocked_at_rad)
            .enumerate()
        {
            finite(|| format!("arm.torso.blocked_at_rad[{i}]"), at)?;
            let lim = self.limits[i];
            if blocked && !lim.contains(at) {
                return Err(RobotError::BlockedOutsideLimits {
                    joint: self.joint_names[i].clone(),
                    value_rad: at,
                    min_rad: lim.min_rad,
                    max_rad: lim.max_rad,
                });
            }
        }
        Ok(())
    }
}

/// The 9-DOF hand: names, limits and the presets of Eq. 11.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandDescription {
    /// Names, board joints 7–15 (default: [`HAND_JOINT_NAMES`]).
    pub joint_names: [String; HAND_DOF],
    /// Limits \[rad\] (default: min 10 10 0 0 0 0 0 0 0°, max 60 90 90 180 90 180 90 180 270°).
    pub limits: [JointLimit; HAND_DOF],
    /// Fully open hand q₁ \[rad\] (default: `open` of hand_sequences.ini,
    /// 20 10 10 10 10 10 10 10 10°).
    pub open_rad: [f64; HAND_DOF],
    /// Closed hand q₀ on the real robot \[rad\] (default: 0 90 50 50 50 60 50 70 150°).
    pub close_real_rad: [f64; HAND_DOF],
    /// Closed hand q₀ in the simulator \[rad\] (default: 0 90 50 40 60 60 60 60 100°).
    pub close_sim_rad: [f64; HAND_DOF],
    /// Hand joint speed used by the presets [rad/s] (default: 80°/s, pinky 100°/s).
    pub speed_rad_s: [f64; HAND_DOF],
}

impl Default for HandDescription {
    fn default() -> Self {
        Self::icub()
    }
}

fn deg9(v: [f64; HAND_DOF]) -> [f64; HAND_DOF] {
    v.map(|x| x * DEG)
}

impl HandDescription {
    /// The iCub hand (ICUB.md, "Hand"). Note that the closing presets give the abduction
    /// joint `r_hand_finger` 0°, below its 10° board minimum: the firmware clamps it, and so
    /// does [`crate::hand`].
    pub fn icub() -> Self {
        let mins = [10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let maxs = [60.0, 90.0, 90.0, 180.0, 90.0, 180.0, 90.0, 180.0, 270.0];
        let limits = std::array::from_fn(|i| JointLimit::from_deg(mins[i], maxs[i]));
        Self {
            joint_names: HAND_JOINT_NAMES.map(str::to_owned),
            limits,
            open_rad: deg9([20.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]),
            close_real_rad: deg9([0.0, 90.0, 50.0, 50.0, 50.0, 60.0, 50.0, 70.0, 150.0]),
            close_sim_rad: deg9([0.0, 90.0, 50.0, 40.0, 60.0, 60.0, 60.0, 60.0, 100.0]),
            speed_rad_s: deg9([80.0, 80.0, 80.0, 80.0, 80.0, 80.0, 80.0, 80.0, 100.0]),
        }
    }

    /// Checks finite numbers, min ≤ max, names. Presets may lie outside the limits (the iCub
    /// presets do); Eq. 11 clamps.
    pub fn validate(&self) -> Result<(), RobotError> {
        check_names("hand", &self.joint_names)?;
        check_limits("hand", &self.joint_names, &self.limits)?;
        for (field, values) in [
            ("open_rad", &self.open_rad),
            ("close_real_rad", &self.close_real_rad),
            ("close_sim_rad", &self.close_sim_rad),
            ("speed_rad_s", &self.speed_rad_s),
        ] {
            for (i, &v) in values.iter().enumerate() {
                finite(|| format!("hand.{field}[{i}]"), v)?;
            }
        }
        for (i, &v) in self.speed_rad_s.iter().enumerate() {
            if v <= 0.0 {
                return Err(RobotError::NonPositiveSpeed {
                    joint: self.joint_names[i].clone(),
                    value_rad_s: v,
                });
            }
        }
        Ok(())
    }
}

/// The whole right arm: chain and hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RobotDescription {
    /// The 10-link chain (default: iCub v2).
    pub arm: ArmDescription,
    /// The hand (default: iCub).
    pub hand: HandDescription,
}

impl RobotDescription {
    /// The iCub right arm and hand for `version`.
    pub fn icub(version: ArmVersion) -> Self {
        Self {
            arm: ArmDescription::icub(version),
            hand: HandDescription::icub(),
        }
    }

    /// Validates arm and hand; joint names must be unique across both.
    pub fn validate(&self) -> Result<(), RobotError> {
        self.arm.validate()?;
        self.hand.validate()?;
        for h in &self.hand.joint_names {
            if self.arm.joint_names.contains(h) {
                return Err(RobotError::DuplicateName { name: h.clone() });
            }
        }
        Ok(())
    }

    /// The 16 board joint names: arm chain links 3–9, then the hand.
    pub fn board_joint_names(&self) -> [&str; BOARD_DOF] {
        std::array::from_fn(|i| {
            if i < ARM_DOF {
                self.arm.joint_names[TORSO_DOF + i].as_str()
            } else {
                self.hand.joint_names[i - ARM_DOF].as_str()
            }
        })
    }

    /// The 16 board limits, in board order.
    pub fn board_limits(&self) -> [JointLimit; BOARD_DOF] {
        std::array::from_fn(|i| {
            if i < ARM_DOF {
                self.arm.limits[TORSO_DOF + i]
            } else {
                self.hand.limits[i - ARM_DOF]
            }
        })
    }
}

/// What is wrong with a robot description.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RobotError {
    /// A number is NaN or infinite.
    #[error("{field} is {value}, not a finite number: write a finite value (metres, radians)")]
    NonFinite {
        /// Path of the field, e.g. `arm.links[3].d_m`.
        field: String,
        /// The value found.
        value: f64,
    },
    /// The base transform is not rigid.
    #[error(
        "arm.base is not a rigid transform ({reason}): write H0 as [[R, p], [0, 0, 0, 1]] with R a rotation (orthonormal, det +1)"
    )]
    BadBase {
        /// What is wrong.
        reason: &'static str,
    },
    /// A joint range has min > max.
    #[error(
        "{part} joint {joint}: min {min_rad} rad > max {max_rad} rad; swap them (limits are radians, min first)"
    )]
    InvertedLimit {
        /// `arm` or `hand`.
        part: &'static str,
        /// Joint name.
        joint: String,
        /// Lower bound found.
        min_rad: f64,
        /// Upper bound found.
        max_rad: f64,
    },
    /// A joint name is empty.
    #[error("{part}.joint_names[{index}] is empty: give every joint a name")]
    EmptyName {
        /// `arm` or `hand`.
        part: &'static str,
        /// Position in the list.
        index: usize,
    },
    /// Two joints share a name.
    #[error("joint name {name:?} is used twice: joint names must be unique across arm and hand")]
    DuplicateName {
        /// The repeated name.
        name: String,
    },
    /// A blocked torso link is held outside its own range.
    #[error(
        "torso joint {joint} is blocked at {value_rad} rad, outside its limits [{min_rad}, {max_rad}] rad: block it inside the range or widen the limit"
    )]
    BlockedOutsideLimits {
        /// Joint name.
        joint: String,
        /// Blocking value.
        value_rad: f64,
        /// Lower bound.
        min_rad: f64,
        /// Upper bound.
        max_rad: f64,
    },
    /// A hand speed is zero or negative.
    #[error("hand joint {joint}: speed {value_rad_s} rad/s must be positive")]
    NonPositiveSpeed {
        /// Joint name.
        joint: String,
        /// Speed found.
        value_rad_s: f64,
    },
    /// An arm version string that is not v1, v2 or v3.
    #[error("unknown iCub arm version {0:?}: use v1, v2 or v3")]
    UnknownVersion(String),
}

fn finite(field: impl FnOnce() -> String, value: f64) -> Result<(), RobotError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(RobotError::NonFinite {
            field: field(),
            value,
        })
    }
}

fn check_rigid(h: &[[f64; 4]; 4]) -> Result<(), RobotError> {
    const TOL: f64 = 1e-6;
    if h[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(RobotError::BadBase {
            reason: "last row is not [0, 0, 0, 1]",
        });
    }
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| h[k][i] * h[k][j]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if (dot - want).abs() > TOL {
                return Err(RobotError::BadBase {
                    reason: "rotation columns are not orthonormal",
                });
            }
        }
    }
    let det = h[0][0] * (h[1][1] * h[2][2] - h[1][2] * h[2][1])
        - h[0][1] * (h[1][0] * h[2][2] - h[1][2] * h[2][0])
        + h[0][2] * (h[1][0] * h[2][1] - h[1][1] * h[2][0]);
    if (det - 1.0).abs() > TOL {
        return Err(RobotError::BadBase {
            reason: "rotation has det −1 (a reflection)",
        });
    }
    Ok(())
}

fn check_names(part: &'static str, names: &[String]) -> Result<(), RobotError> {
    for (i, n) in names.iter().enumerate() {
        if n.trim().is_empty() {
            return Err(RobotError::EmptyName { part, index: i });
        }
        if names[..i].contains(n) {
            return Err(RobotError::DuplicateName { name: n.clone() });
        }
    }
    Ok(())
}

fn check_limits(part: &'static str, names: &[String], limits: &[JointLimit]) -> Result<(), RobotError> {
    for (i, (lim, name)) in limits.iter().zip(names).enumerate() {
        finite(|| format!("{part}.limits[{i}].min_rad"), lim.min_rad)?;
        finite(|| format!("{part}.limits[{i}].max_rad"), lim.max_rad)?;
        if lim.min_rad > lim.max_rad {
            return Err(RobotError::InvertedLimit {
                part,
                joint: name.clone(),
                min_rad: lim.min_rad,
                max_rad: lim.max_rad,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
