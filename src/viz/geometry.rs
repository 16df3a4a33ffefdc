//! The world's shapes and poses as Rerun archetypes. The parts of one body group (the arm's
//! links, the hand, the torso, a scene) go to one entity, one batch per kind of shape: a
//! recording's size is mostly per-entity overhead (about 1.5 kB a chunk) and per-row ids, so
//! few entities and one row per period keep a throw trial near 40 kB.

use catchds_controller::arm::{ReachConfig, ReachModel};
use catchds_physics::{Part, Shape};
use catchds_robot::kinematics::ArmKinematics;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rerun::RecordingStream;

fn quat(q: &UnitQuaternion<f64>) -> rerun::Quaternion {
    let c = q.coords;
    rerun::Quaternion::from_xyzw([c.x as f32, c.y as f32, c.z as f32, c.w as f32])
}

pub(super) fn v32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// A rigid transform (translation and rotation, nothing else written).
pub(super) fn transform(pose: &Isometry3<f64>) -> rerun::Transform3D {
    rerun::Transform3D::update_fields()
        .with_translation(v32(&pose.translation.vector))
        .with_quaternion(quat(&pose.rotation))
}

/// What Rerun draws a shape as.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// Half extents.
    Box([f32; 3]),
    /// Length and radius; Rerun's capsule runs from its origin along +z.
    Capsule(f32, f32),
    /// Radius.
    Sphere(f32),
    /// Length and radius; Rerun's cylinder is centred, along z.
    Cylinder(f32, f32),
}

/// A shape and its frame in Rerun's convention, in the frame of the body it rides on.
#[derive(Debug, Clone, Copy)]
pub(super) struct Solid {
    kind: Kind,
    frame: Isometry3<f64>,
}

impl Solid {
    /// `part`'s shape at its local pose.
    pub(super) fn of(part: &Part) -> Self {
        let at = part.local;
        match part.shape {
            Shape::Cuboid { half_m } => Self {
                kind: Kind::Box(v32(&Vector3::from(half_m))),
                frame: at,
            },
            Shape::Capsule { a_m, b_m, radius_m } => {
                let a = at * Point3::from(Vector3::from(a_m));
                let b = at * Point3::from(Vector3::from(b_m));
                let axis = b - a;
                let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
                Self {
                    kind: Kind::Capsule(axis.norm() as f32, radius_m as f32),
                    frame: Isometry3::from_parts(Translation3::from(a.coords), rot),
                }
            }
            Shape::Sphere { radius_m } => Self {
                kind: Kind::Sphere(radius_m as f32),
                frame: at,
            },
            Shape::Cylinder {
                half_height_m,
                radius_m,
            } => {
                // The physics' cylinders stand on their local y, Rerun's on z.
                let z_to_y =
                    UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::y()).unwrap_or_default();
                Self {
                    kind: Kind::Cylinder(2.0 * half_height_m as f32, radius_m as f32),
                    frame: Isometry3::from_parts(at.translation, at.rotation * z_to_y),
                }
            }
        }
    }
}

/// A solid and its colour.
pub(super) type Coloured = (Solid, [u8; 3]);

fn same(a: Kind, b: Kind) -> bool {
    std::mem::discriminant(&a) == std::mem::discriminant(&b)
}

/// Poses of the solids of one kind, each `body` composed with its frame.
fn poses<'a>(
    solids: &'a [Coloured],
    bodies: &'a [Isometry3<f64>],
    kind: Kind,
) -> impl Iterator<Item = (Isometry3<f64>, &'a Coloured)> + 'a {
    solids
        .iter()
        .zip(bodies)
        .filter(move |((s, _), _)| same(s.kind, kind))
        .map(|(sc, body)| (body * sc.0.frame, sc))
}

const KINDS: [Kind; 4] = [
    Kind::Box([0.0; 3]),
    Kind::Capsule(0.0, 0.0),
    Kind::Sphere(0.0),
    Kind::Cylinder(0.0, 0.0),
];

/// Logs `solids` (with their colours) at `path`, each placed by its body's pose in
/// `bodies` (the entity's frame); with `full`, their sizes, colours and fill too (once), else
/// only their poses (each period).
pub(super) fn log_solids(
    rec: &RecordingStream,
    path: &str,
    solids: &[Coloured],
    bodies: &[Isometry3<f64>],
    full: bool,
) -> anyhow::Result<()> {
    let fill = rerun::FillMode::Solid;
    let colour = |c: &[u8; 3]| rerun::Color::from_rgb(c[0], c[1], c[2]);
    for kind in KINDS {
        let items: Vec<(Isometry3<f64>, &Coloured)> = poses(solids, bodies, kind).collect();
        if items.is_empty() {
            continue;
        }
        let at: Vec<[f32; 3]> = items.iter().map(|(p, _)| v32(&p.translation.vector)).collect();
        let rot: Vec<rerun::Quaternion> = items.iter().map(|(p, _)| quat(&p.rotation)).collect();
        let colours: Vec<rerun::Color> = items.iter().map(|(_, (_, c))| colour(c)).collect();
        let sizes = items.iter().map(|(_, (s, _))| s.kind);
        match kind {
            Kind::Box(_) => {
                let mut a = rerun::Boxes3D::update_fields()
                    .with_centers(at)
                    .with_quaternions(rot);
                if full {
                    let half = sizes.map(|k| if let Kind::Box(h) = k { h } else { [0.0; 3] });
                    a = a.with_half_sizes(half).with_colors(colours).with_fill_mode(fill);
                }
                rec.log(path, &a)?;
            }
            Kind::Capsule(..) => {
                let mut a = rerun::Capsules3D::update_fields()
                    .with_translations(at)
                    .with_quaternions(rot);
                if full {
                    let (len, r) = lengths_and_radii(sizes);
                    a = a
                        .with_lengths(len)
                        .with_radii(r)
                        .with_colors(colours)
                        .with_fill_mode(fill);
                }
                rec.log(path, &a)?;
            }
            Kind::Sphere(_) => {
                let mut a = rerun::Ellipsoids3D::update_fields()
                    .with_centers(at)
                    .with_quaternions(rot);
                if full {
                    let half = sizes.map(|k| if let Kind::Sphere(r) = k { [r; 3] } else { [0.0; 3] });
                    a = a.with_half_sizes(half).with_colors(colours).with_fill_mode(fill);
                }
                rec.log(path, &a)?;
            }
            Kind::Cylinder(..) => {
                let mut a = rerun::Cylinders3D::update_fields()
                    .with_centers(at)
                    .with_quaternions(rot);
                if full {
                    let (len, r) = lengths_and_radii(sizes);
                    a = a
                        .with_lengths(len)
                        .with_radii(r)
                        .with_colors(colours)
                        .with_fill_mode(fill);
                }
                rec.log(path, &a)?;
            }
        }
    }
    Ok(())
}

/// The lengths and radii of capsules or cylinders, for Rerun's columns.
fn lengths_and_radii(kinds: impl Iterator<Item = Kind>) -> (Vec<f32>, Vec<f32>) {
    kinds
        .map(|k| match k {
            Kind::Capsule(l, r) | Kind::Cylinder(l, r) => (l, r),
            Kind::Box(_) | Kind::Sphere(_) => (0.0, 0.0),
        })
        .unzip()
}

/// The reachable workspace's boundary (the catcher's default workspace model) as points.
pub fn workspace_boundary(kin: &ArmKinematics) -> anyhow::Result<Vec<[f32; 3]>> {
    let model = ReachModel::build(kin, &ReachConfig::default())?;
    Ok(model.boundary().iter().map(v32).collect())
}
