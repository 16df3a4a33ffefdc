//! FK of the palm frame against the official iCub model: composes
//! `root_link → r_hand_dh_frame` of the icub-models URDF `iCubGazeboV2_5` from its joint
//! origins (xyz, rpy) and revolute axes, and compares it with
//! `catchds_robot::kinematics` (iKin v2 table) over 1,000 random in-limit
//! configurations of the 10 joints: rotations must agree to 1e-6, positions to 12 mm (the
//! URDF comes from CAD, iKin's table from measured link lengths; see the kinematics module
//! doc for the measured gap).
//!
//! The URDF is found through `CATCHDS_ICUB_URDF`, else through the project venv's python
//! (`target/venv/bin/python`, made by `make venv`). Without it the test fails: it never
//! passes silently.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::rng::Rng;
use catchds_robot::{ArmDescription, CHAIN_JOINT_NAMES, TorsoLock};

type M3 = [[f64; 3]; 3];

#[derive(Debug, Clone, Copy)]
struct Tf {
    r: M3,
    p: [f64; 3],
}

impl Tf {
    const IDENTITY: Tf = Tf {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        p: [0.0; 3],
    };

    fn then(&self, o: &Tf) -> Tf {
        let r = mul(&self.r, &o.r);
        let mut p = self.p;
        for (i, pi) in p.iter_mut().enumerate() {
            *pi += (0..3).map(|k| self.r[i][k] * o.p[k]).sum::<f64>();
        }
        Tf { r, p }
    }
}

fn mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, cij) in row.iter_mut().enumerate() {
            *cij = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// URDF rpy: R = Rz(yaw) · Ry(pitch) · Rx(roll).
fn rpy(r: f64, p: f64, y: f64) -> M3 {
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    let (sy, cy) = y.sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
    let ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
    let rz = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    mul(&rz, &mul(&ry, &rx))
}

/// Rodrigues: rotation by `angle` about the unit `axis`.
fn axis_angle(axis: [f64; 3], angle: f64) -> M3 {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let [x, y, z] = axis.map(|v| v / n);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

#[derive(Debug)]
struct UrdfJoint {
    name: String,
    parent: String,
    origin: Tf,
    /// `Some((axis, chain index))` for the revolute joints of the arm chain.
    revolute: Option<([f64; 3], usize)>,
}

fn triple(s: Option<&str>, what: &str) -> [f64; 3] {
    let Some(s) = s else { return [0.0; 3] };
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|x| x.parse().unwrap_or_else(|e| panic!("URDF {what} {s:?}: {e}")))
        .collect();
    assert_eq!(v.len(), 3, "URDF {what} {s:?} must have 3 numbers");
    [v[0], v[1], v[2]]
}

/// The joints from `r_hand_dh_frame` back to `root_link`, root first.
fn chain_to_palm(urdf: &str) -> Vec<UrdfJoint> {
    let doc = roxmltree::Document::parse(urdf).expect("the URDF is well-formed XML");
    let mut by_child: HashMap<String, roxmltree::Node> = HashMap::new();
    for j in doc.root_element().children().filter(|n| n.has_tag_name("joint")) {
        let child = j
            .children()
            .find(|n| n.has_tag_name("child"))
            .and_then(|n| n.attribute("link"))
            .expect("every URDF joint has a child link");
        by_child.insert(child.to_owned(), j);
    }
    let mut out = Vec::new();
    let mut link = "r_hand_dh_frame".to_owned();
    while link != "root_link" {
        let j = by_child
            .get(&link)
            .unwrap_or_else(|| panic!("no joint has child {link:?}: is this an iCub URDF?"));
        let name = j.attribute("name").expect("joint name").to_owned();
        let parent = j
            .children()
            .find(|n| n.has_tag_name("parent"))
            .and_then(|n| n.attribute("link"))
            .expect("joint parent")
            .to_owned();
        let origin = j.children().find(|n| n.has_tag_name("origin"));
        let xyz = triple(origin.and_then(|o| o.attribute("xyz")), "origin xyz");
        let [r, p, y] = triple(origin.and_then(|o| o.attribute("rpy")), "origin rpy");
        let kind = j.attribute("type").expect("joint type");
        let revolute = match kind {
            "fixed" => None,
            "revolute" | "continuous" => {
                let axis = triple(
                    j.children()
                        .find(|n| n.has_tag_name("axis"))
                        .and_then(|n| n.attribute("xyz"))
                        .or(Some("1 0 0")),
                    "axis",
                );
                let idx = CHAIN_JOINT_NAMES
                    .iter()
                    .position(|n| *n == name)
                    .unwrap_or_else(|| panic!("joint {name:?} is not one of the arm chain's"));
                Some((axis, idx))
            }
            other => panic!("joint {name:?} of type {other:?} on the arm chain"),
        };
        out.push(UrdfJoint {
            name,
            parent: parent.clone(),
            origin: Tf {
                r: rpy(r, p, y),
                p: xyz,
            },
            revolute,
        });
        link = parent;
    }
    out.reverse();
    out
}

fn urdf_fk(chain: &[UrdfJoint], q: &[f64]) -> Tf {
    chain.iter().fold(Tf::IDENTITY, |t, j| {
        let t = t.then(&j.origin);
        match j.revolute {
            Some((axis, i)) => t.then(&Tf {
                r: axis_angle(axis, q[i]),
                p: [0.0; 3],
            }),
            None => t,
        }
    })
}

fn find_urdf() -> PathBuf {
    if let Ok(p) = std::env::var("CATCHDS_ICUB_URDF") {
        let p = PathBuf::from(p);
        assert!(
            p.is_file(),
            "CATCHDS_ICUB_URDF={} is not a file: point it at iCubGazeboV2_5/model.urdf or unset it",
            p.display()
        );
        return p;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join("target/venv/bin/python");
    let how = "run `make venv` (it installs PyPI icub-models into target/venv), or set \
               CATCHDS_ICUB_URDF to iCubGazeboV2_5/model.urdf";
    let out = Command::new(&python)
        .args([
            "-c",
            "import icub_models; print(icub_models.get_model_file('iCubGazeboV2_5'))",
        ])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}; {how}", python.display()));
    assert!(
        out.status.success(),
        "{} could not locate icub-models' iCubGazeboV2_5 ({}); {how}",
        python.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let p = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    assert!(
        p.is_file(),
        "icub-models names {} but it is not a file; {how}",
        p.display()
    );
    p
}

#[test]
fn palm_frame_matches_official_urdf_over_1000_configurations() {
    let path = find_urdf();
    let text =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let chain = chain_to_palm(&text);

    // The URDF's revolute joints are the chain's, in chain order.
    let order: Vec<usize> = chain.iter().filter_map(|j| j.revolute.map(|r| r.1)).collect();
    assert_eq!(
        order,
        (0..10).collect::<Vec<_>>(),
        "URDF joint order: {:?}",
        chain.iter().map(|j| (&j.name, &j.parent)).collect::<Vec<_>>()
    );

    let kin = ArmKinematics::new(&ArmDescription::default().with_torso(TorsoLock::free()))
        .expect("built-in v2 arm is valid");
    let mut rng = Rng::new(2010);
    let (mut max_rot, mut max_pos, mut sum_pos) = (0.0f64, 0.0f64, 0.0f64);
    let n = 1000;
    for _ in 0..n {
        let q = kin.random_configuration(&mut rng);
        let qs: Vec<f64> = q.iter().copied().collect();
        let ours = kin.fk(&q);
        let theirs = urdf_fk(&chain, &qs);
        let mut rot = 0.0f64;
        for (i, row) in theirs.r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                rot = rot.max((ours.rotation[(i, j)] - v).abs());
            }
        }
        let pos = (0..3)
            .map(|i| (ours.position_m[i] - theirs.p[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        max_rot = max_rot.max(rot);
        max_pos = max_pos.max(pos);
        sum_pos += pos;
    }
    println!(
        "iKin v2 vs {} over {n} configurations: max rotation error {max_rot:.3e}, \
         max position error {:.2} mm (mean {:.2} mm)",
        path.display(),
        max_pos * 1e3,
        sum_pos / n as f64 * 1e3
    );
    assert!(max_rot < 1e-6, "rotation differs by {max_rot:e}");
    assert!(max_pos < 0.012, "position differs by {} mm", max_pos * 1e3);
}
