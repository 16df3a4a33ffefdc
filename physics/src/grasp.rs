//! Whether the hand's contacts hold the ball: a force-closure test on frictional point
//! contacts (the grasp condition of the catch detector, [`crate::sim`]).
//!
//! A contact with unit normal n (the direction the hand pushes the ball) and Coulomb friction
//! μ can push the ball with any force in its friction cone {f : ‖f − (f·n) n‖ ≤ μ f·n}. The
//! contacts hold the ball against any force (its weight, the hand's acceleration, the
//! momentum it arrived with) when their cones together positively span R³: the classic
//! force-closure condition (Nguyen 1988; Murray, Li & Sastry 1994, ch. 5). Every normal of a
//! sphere passes through its centre, so contact forces exert no torque about it and forces
//! alone decide; spin about the centre does not let the ball out.
//!
//! Each cone is replaced by the pyramid inscribed in it with [`CONE_EDGES`] edges (the
//! usual linearisation, slightly conservative). The edges positively span R³ unless they
//! all lie in one closed half-space {x : w·x ≤ 0}; if they do, some such plane contains two
//! independent edges, so the test tries w = ±(a × b) for every pair of edges a, b: exact for
//! the pyramids, and no linear program is needed.
//!
//! Two contacts close when the chord between them lies inside both cones: on a sphere, when
//! their normals are at least 180° − 2·atan μ apart (90° for μ = 1, a finger curled over
//! the ball's equator against the palm). Contacts that fail that pairwise can still close
//! together, e.g. the palm and two fingers pressing the ball from either side.
//!
//! ```
//! use catchds_physics::grasp::force_closure;
//! use nalgebra::Vector3;
//! let palm = Vector3::z();
//! let over = Vector3::new(-0.7, 0.0, -0.7); // a finger over the ball
//! let side = |y: f64| Vector3::new(-0.9, y, 0.1).normalize(); // fingers in front
//! assert!(!force_closure(&[palm], 1.0));
//! assert!(!force_closure(&[palm, side(0.4), side(-0.4)], 1.0)); // it can roll out backwards
//! assert!(force_closure(&[palm, over], 1.0));
//! ```

use nalgebra::Vector3;

/// Edges of the pyramid standing for one friction cone.
pub const CONE_EDGES: usize = 8;
/// Contacts examined at most (palm + ten finger segments); further ones are ignored.
pub const MAX_CONTACTS: usize = 11;

/// Whether contacts with these unit normals (pointing from the hand into the ball) and
/// friction `mu` can resist any force on the ball (see the module docs). Non-finite or
/// zero normals are skipped; `mu` ≤ 0 or NaN leaves frictionless contacts.
pub fn force_closure(normals: &[Vector3<f64>], mu: f64) -> bool {
    let mu = if mu.is_finite() && mu > 0.0 { mu } else { 0.0 };
    let mut edges = [Vector3::zeros(); MAX_CONTACTS * CONE_EDGES];
    let mut n_edges = 0;
    for n in normals.iter().take(MAX_CONTACTS) {
        let norm = n.norm();
        if !(norm.is_finite() && norm > 1e-9) {
            continue;
        }
        let n = n / norm;
        // Two unit tangents: any vector not parallel to n, crossed.
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let t1 = n.cross(&helper).normalize();
        let t2 = n.cross(&t1);
        for k in 0..CONE_EDGES {
            let a = std::f64::consts::TAU * k as f64 / CONE_EDGES as f64;
            edges[n_edges] = n + (t1 * a.cos() + t2 * a.sin()) * mu;
            n_edges += 1;
        }
    }
    let edges = &edges[..n_edges];
    if edges.len() < 4 {
        return false; // fewer than four vectors never positively span R³
    }
    let mut planes = 0;
    for (i, a) in edges.iter().enumerate() {
        for b in &edges[i + 1..] {
            let w = a.cross(b);
            let len = w.norm();
            if len < 1e-9 {
                continue; // parallel edges span no plane
            }
            planes += 1;
            let w = w / len;
            for s in [1.0, -1.0] {
                if edges.iter().all(|e| s * w.dot(e) <= 1e-9) {
                    return false; // all force directions on one side of this plane
                }
            }
        }
    }
    // All edges on one line (frictionless contacts along one axis) span no space at all.
    planes > 0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z).normalize()
    }

    #[test]
    fn two_contacts_close_when_their_chord_lies_in_both_cones() {
        // Antipodal with friction: squeezing along the axis lets friction resist sideways
        // forces. Frictionless, nothing resists them.
        let up = Vector3::z();
        let down = -Vector3::z();
        assert!(force_closure(&[up, down], 1.0), "antipodal with μ = 1");
        assert!(!force_closure(&[up, down], 0.0), "antipodal, frictionless");
        // Normals 80° apart with μ = 1 (cone half-angle 45°): the chord between the
        // contacts lies outside the cones.
        let a = unit(0.0, 0.0, 1.0);
        let b = unit(-(80f64.to_radians().sin()), 0.0, 80f64.to_radians().cos());
        assert!(!force_closure(&[a, b], 1.0));
        // 100° apart: inside.
        let c = unit(-(100f64.to_radians().sin()), 0.0, 100f64.to_radians().cos());
        assert!(force_closure(&[a, c], 1.0));
    }

    #[test]
    fn palm_and_fingers_in_front_let_the_ball_roll_out_backwards() {
        let palm = Vector3::z();
        // Two fingers pushing the ball back (−x) from either side, below its equator: no
        // contact can push it forward except the palm's friction, whose lift nothing
        // pushes down against, so a pull towards the heel is not resisted.
        let left = unit(-0.9, 0.45, 0.1);
        let right = unit(-0.9, -0.32, 0.28);
        assert!(!force_closure(&[palm, left, right], 1.0));
        // The thumb pressing from behind the ball closes it.
        let heel = unit(0.8, 0.3, 0.3);
        assert!(force_closure(&[palm, left, right, heel], 1.0));
        assert!(!force_closure(&[palm, left, right, heel], 0.0), "frictionless");
        // A finger curled over the top does it alone with the palm.
        assert!(force_closure(&[palm, unit(-0.7, 0.0, -0.7)], 1.0));
    }

    #[test]
    fn contacts_on_one_side_never_hold() {
        let all_up = [
            unit(0.1, 0.0, 1.0),
            unit(-0.1, 0.1, 1.0),
            unit(0.0, -0.1, 1.0),
            Vector3::z(),
        ];
        assert!(!force_closure(&all_up, 1.0));
        assert!(!force_closure(&[], 1.0));
        assert!(!force_closure(
            &[Vector3::new(f64::NAN, 0.0, 1.0), Vector3::zeros()],
            1.0
        ));
    }

    #[test]
    fn the_test_is_independent_of_the_frame() {
        let set = [Vector3::z(), unit(-0.9, 0.45, 0.1), unit(-0.9, -0.32, 0.28)];
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        let turned: Vec<_> = set.iter().map(|n| r * n).collect();
        assert_eq!(force_closure(&set, 1.0), force_closure(&turned, 1.0));
        let open = [Vector3::z(), unit(-0.9, 0.45, 0.1)];
        let turned: Vec<_> = open.iter().map(|n| r * n).collect();
        assert_eq!(force_closure(&open, 1.0), force_closure(&turned, 1.0));
    }
}
