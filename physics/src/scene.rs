//! Scene set-up and motion: what [`crate::Sim::new`] draws from a [`Scene`] and a seeded
//! [`Rng`], and what it adds to the [`World`]. All sampling is pure (same settings and
//! generator state → same result, bit for bit) and exposed so tests and tools can inspect
//! an episode's initial conditions without simulating it.

use catchds_robot::rng::Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{ImpulseJointHandle, RigidBodyHandle};

use crate::ball::{BallState, rk4_flight};
use crate::config::WorldConfig;
use crate::scenario::{Range, Scene, SlopeScene, ThrowScene, WireScene};
use crate::world::{PHYSICS_DT_S, PhysicsError, World};

fn draw(rng: &mut Rng, r: Range) -> f64 {
    rng.range(r[0], r[1])
}

/// A throw's initial conditions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrowInit {
    /// Release point \[m\], root frame.
    pub release_m: Vector3<f64>,
    /// Release velocity \[m/s\].
    pub velocity_m_s: Vector3<f64>,
    /// The point the ball is aimed through \[m\].
    pub aim_m: Vector3<f64>,
    /// Time from release to the aim point \[s\].
    pub flight_time_s: f64,
    /// Whether the throw was drawn as one of the out-of-reach fraction.
    pub aimed_outside: bool,
}

impl ThrowScene {
    /// Draws a throw: release point, flight time, aim (inside the target box, or with
    /// probability [`ThrowScene::outside_fraction`] out of reach), and the velocity that
    /// reaches the aim after the flight time under `world`'s gravity and drag (shooting on
    /// the drag ODE with RK4, 8 corrections; the residual is far below a millimetre).
    pub fn sample(&self, world: &WorldConfig, rng: &mut Rng) -> ThrowInit {
        let release = Vector3::new(
            draw(rng, self.release_x_m),
            draw(rng, self.release_y_m),
            draw(rng, self.release_z_m),
        );
        let t = draw(rng, self.flight_time_s);
        let outside = rng.uniform() < self.outside_fraction;
        // Both branches draw the same number of uniforms.
        let u: [f64; 3] = std::array::from_fn(|_| rng.uniform());
        let aim = if outside {
            let c = Vector3::from(self.outside_centre_m);
            let x = self.target_min_m[0] + (self.target_max_m[0] - self.target_min_m[0]) * u[0];
            let r =
                self.outside_distance_m[0] + (self.outside_distance_m[1] - self.outside_distance_m[0]) * u[1];
            let phi = (-60.0 + 300.0 * u[2]).to_radians();
            Vector3::new(x, c.y + r * phi.cos(), c.z + r * phi.sin())
        } else {
            Vector3::from_fn(|i, _| {
                self.target_min_m[i] + (self.target_max_m[i] - self.target_min_m[i]) * u[i]
            })
        };
        let g = Vector3::new(0.0, 0.0, -world.gravity_m_s2);
        let k = world.ball.drag_per_mass();
        let mut v = (aim - release) / t - g * (0.5 * t);
        let n = 400;
        for _ in 0..8 {
            let end = rk4_flight(
                BallState {
                    position_m: release,
                    velocity_m_s: v,
                },
                &g,
                k,
                t / n as f64,
                n,
            );
            v += (aim - end.position_m) / t;
        }
        ThrowInit {
            release_m: release,
            velocity_m_s: v,
            aim_m: aim,
            flight_time_s: t,
            aimed_outside: outside,
        }
    }
}

/// Where a slope scene's parts are.
#[derive(Debug, Clone, PartialEq)]
pub struct SlopeLayout {
    /// Unit vector down the incline (towards the robot).
    pub down: Vector3<f64>,
    /// Unit normal of the plane (up, out of it).
    pub normal: Vector3<f64>,
    /// Obstacles: centre of the base circle on the plane \[m\] and radius \[m\].
    pub obstacles: Vec<(Vector3<f64>, f64)>,
    /// Ball start: centre \[m\] and velocity \[m/s\].
    pub ball: BallState,
}

impl SlopeScene {
    fn frame(&self) -> (Vector3<f64>, Vector3<f64>, UnitQuaternion<f64>) {
        let a = self.angle_deg.to_radians();
        // R_y(a) takes x to the down-slope direction and z to the plane's normal.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a);
        (rot * Vector3::x(), rot * Vector3::z(), rot)
    }

    /// Draws the obstacles and the ball's start for a ball of radius `ball_radius_m`.
    /// Obstacles are placed by rejection (at most 100 tries each, then left out) so that
    /// free gaps of at least [`SlopeScene::obstacle_gap_m`] remain between obstacles and
    /// between an obstacle and the plane's sides.
    pub fn sample(&self, ball_radius_m: f64, rng: &mut Rng) -> SlopeLayout {
        let (down, normal, _) = self.frame();
        let edge = Vector3::from(self.edge_m);
        let y = Vector3::y();
        let mut obstacles: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(self.obstacles);
        for _ in 0..self.obstacles {
            for _ in 0..100 {
                let r = draw(rng, self.obstacle_radius_m);
                let s = draw(rng, self.obstacle_span) * self.length_m;
                let half = 0.5 * self.width_m - r - self.obstacle_gap_m;
                let lat = rng.range(-1.0, 1.0) * half;
                let c = edge - down * s + y * lat;
                if half >= 0.0
                    && obstacles
                        .iter()
                        .all(|(o, ro)| (o - c).norm() - ro - r >= self.obstacle_gap_m)
                {
                    obstacles.push((c, r));
                    break;
                }
            }
        }
        let s = self.length_m - self.start_from_top_m;
        let lat = draw(rng, self.start_lateral_m);
        let speed = draw(rng, self.start_speed_m_s);
        let side = draw(rng, self.start_lateral_speed_m_s);
        SlopeLayout {
            down,
            normal,
            obstacles,
            ball: BallState {
                position_m: edge - down * s + y * lat + normal * ball_radius_m,
                velocity_m_s: down * speed + y * side,
            },
        }
    }
}

/// The anchor's drawn motion in a wire scene: its mean position plus a sum of sinusoids
/// a sin(2π f t + φ) (the world adds the swing-damping drift).
#[derive(Debug, Clone, PartialEq)]
pub struct WireMotion {
    /// Mean anchor position \[m\].
    pub base_m: Vector3<f64>,
    /// Vertical components (amplitude \[m\], frequency \[Hz\], phase \[rad\]).
    pub vertical: Vec<(f64, f64, f64)>,
    /// The x and y sway components (amplitude \[m\], frequency \[Hz\], phase \[rad\]).
    pub lateral: [(f64, f64, f64); 2],
}

fn wave((a, f, phi): (f64, f64, f64), t: f64) -> f64 {
    a * (std::f64::consts::TAU * f * t + phi).sin()
}

impl WireMotion {
    /// Anchor position at time `t_s` \[m\] (without the swing-damping drift).
    pub fn position(&self, t_s: f64) -> Vector3<f64> {
        let z: f64 = self.vertical.iter().map(|c| wave(*c, t_s)).sum();
        self.base_m + Vector3::new(wave(self.lateral[0], t_s), wave(self.lateral[1], t_s), z)
    }

    /// The anchor's downward acceleration at `t_s` \[m/s²\] (−z̈ of the vertical sum).
    pub fn downward_acceleration(&self, t_s: f64) -> f64 {
        self.vertical
            .iter()
            .map(|&(a, f, phi)| {
                let w = std::f64::consts::TAU * f;
                a * w * w * (w * t_s + phi).sin()
            })
            .sum()
    }

    /// Largest [`WireMotion::downward_acceleration`] over \[0, 10\] s, sampled every 1 ms.
    pub fn peak_downward_acceleration(&self) -> f64 {
        (0..=10_000)
            .map(|k| self.downward_acceleration(k as f64 * 1e-3))
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

impl WireScene {
    /// Draws the anchor's motion.
    pub fn sample(&self, rng: &mut Rng) -> WireMotion {
        fn comp(rng: &mut Rng, amp: f64, f: Range) -> (f64, f64, f64) {
            (amp, draw(rng, f), rng.range(0.0, std::f64::consts::TAU))
        }
        let mut vertical = Vec::with_capacity(self.components);
        for _ in 0..self.components {
            let a = draw(rng, self.amplitude_m);
            vertical.push(comp(rng, a, self.frequency_hz));
        }
        let lateral = [
            comp(rng, self.lateral_amplitude_m, self.lateral_frequency_hz),
            comp(rng, self.lateral_amplitude_m, self.lateral_frequency_hz),
        ];
        let mut m = WireMotion {
            base_m: Vector3::from(self.anchor_m),
            vertical,
            lateral,
        };
        if self.min_peak_acceleration_m_s2 > 0.0 {
            let peak = m.peak_downward_acceleration();
            if peak > 0.0 && peak < self.min_peak_acceleration_m_s2 {
                let k = self.min_peak_acceleration_m_s2 / peak;
                for c in &mut m.vertical {
                    c.0 *= k;
                }
            }
        }
        m
    }
}

/// An episode's scene, as drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneInit {
    /// A throw.
    Throw(ThrowInit),
    /// A slope.
    Slope(SlopeLayout),
    /// A wire.
    Wire(WireMotion),
}

/// The scene's moving parts during an episode.
#[derive(Debug)]
pub(crate) struct SceneRuntime {
    pub(crate) init: SceneInit,
    anchor: Option<RigidBodyHandle>,
    rope: Option<ImpulseJointHandle>,
    /// Wire: the swing-damping drift of the anchor in x and y \[m\], and its gain \[1/s\].
    drift: Vector3<f64>,
    damping_per_s: f64,
}

impl SceneRuntime {
    /// Draws the scene from `rng`, adds its bodies to `world` and places the ball.
    pub(crate) fn build(scene: &Scene, world: &mut World, rng: &mut Rng) -> Result<Self, PhysicsError> {
        let cfg = *world.config();
        let rt = match scene {
            Scene::Throw(t) => {
                let init = t.sample(&cfg, rng);
                world.set_ball(init.release_m, init.velocity_m_s)?;
                SceneRuntime {
                    init: SceneInit::Throw(init),
                    anchor: None,
                    rope: None,
                    drift: Vector3::zeros(),
                    damping_per_s: 0.0,
                }
            }
            Scene::Slope(s) => {
                let layout = s.sample(cfg.ball.radius_m, rng);
                let (down, normal, rot) = s.frame();
                let edge = Vector3::from(s.edge_m);
                let centre = edge - down * (0.5 * s.length_m);
                let slab = 0.01;
                let pose =
                    |p: Vector3<f64>, r: UnitQuaternion<f64>| Isometry3::from_parts(Translation3::from(p), r);
                world.add_fixed_cuboid(
                    &pose(centre - normal * slab, rot),
                    &Vector3::new(0.5 * s.length_m, 0.5 * s.width_m, slab),
                    s.friction,
                    s.restitution,
                );
                if s.rail_height_m > 0.0 {
                    for side in [-1.0, 1.0] {
                        let c = centre
                            + Vector3::y() * (side * (0.5 * s.width_m + 0.005))
                            + normal * (0.5 * s.rail_height_m);
                        world.add_fixed_cuboid(
                            &pose(c, rot),
                            &Vector3::new(0.5 * s.length_m, 0.005, 0.5 * s.rail_height_m),
                            s.friction,
                            s.restitution,
                        );
                    }
                }
                // Cylinders are built along their local y; turn y onto the plane's normal.
                let upright =
                    rot * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
                for (c, r) in &layout.obstacles {
                    world.add_fixed_cylinder(
                        &pose(c + normal * (0.5 * s.obstacle_height_m), upright),
                        0.5 * s.obstacle_height_m,
                        *r,
                        s.friction,
                        s.restitution,
                    );
                }
                world.set_ball(layout.ball.position_m, layout.ball.velocity_m_s)?;
                SceneRuntime {
                    init: SceneInit::Slope(layout),
                    anchor: None,
                    rope: None,
                    drift: Vector3::zeros(),
                    damping_per_s: 0.0,
                }
            }
            Scene::Wire(w) => {
                let motion = w.sample(rng);
                let a = motion.position(0.0);
                let anchor = world.add_anchor(&a);
                world.set_ball(a - Vector3::new(0.0, 0.0, w.rope_length_m), Vector3::zeros())?;
                let rope = world.attach_rope(anchor, w.rope_length_m);
                SceneRuntime {
                    init: SceneInit::Wire(motion),
                    anchor: Some(anchor),
                    rope: Some(rope),
                    drift: Vector3::zeros(),
                    damping_per_s: w.swing_damping_per_s,
                }
            }
        };
        Ok(rt)
    }

    /// Moves the scene's kinematic parts to where they are at the end of step `step`
    /// (call before that step).
    pub(crate) fn update(&mut self, world: &mut World, step: u64) {
        if let (SceneInit::Wire(m), Some(a)) = (&self.init, self.anchor) {
            if self.rope.is_some() {
                let mut gap = world.ball_state().position_m - world.body_position(a);
                gap.z = 0.0;
                self.drift += gap * (self.damping_per_s * PHYSICS_DT_S);
            }
            let t = (step + 1) as f64 * PHYSICS_DT_S;
            world.move_anchor(a, &(m.position(t) + self.drift));
        }
    }

    /// The hand has grasped the ball: a wire is let go.
    pub(crate) fn on_grasp(&mut self, world: &mut World) {
        if let Some(r) = self.rope.take() {
            world.remove_joint(r);
        }
    }

    /// Where the wire's anchor is now, if there is one \[m\].
    pub(crate) fn anchor_position(&self, world: &World) -> Option<Vector3<f64>> {
        self.anchor.map(|a| world.body_position(a))
    }

    /// Whether the ball still hangs on the wire.
    pub(crate) fn rope_attached(&self) -> bool {
        self.rope.is_some()
    }
}
