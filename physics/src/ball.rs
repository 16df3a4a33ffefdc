//! The ball's flight law and a reference integrator for it.
//!
//! In free flight the ball obeys ẍ = g − k |ẋ| ẋ with k = ½ ρ C_d π r² / m
//! ([`crate::BallConfig::drag_per_mass`]): gravity plus quadratic air drag. The world applies
//! the drag term as an external force on the Rapier body every 1 ms step; [`rk4_flight`]
//! integrates the same ODE with classical RK4 so tests (and later the ball model's
//! validation) can compare the engine against it.

use nalgebra::Vector3;

/// The ball's state: position \[m\] and velocity [m/s], root frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallState {
    /// Centre of the ball \[m\], root frame.
    pub position_m: Vector3<f64>,
    /// Velocity [m/s], root frame.
    pub velocity_m_s: Vector3<f64>,
}

/// The drag acceleration −k |v| v [m/s²] for the drag constant `k` [1/m].
#[inline]
pub fn drag_acceleration(k_per_m: f64, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
    velocity_m_s * (-k_per_m * velocity_m_s.norm())
}

/// Integrates ẍ = g − k |ẋ| ẋ from `start` for `steps` steps of `dt_s` with classical RK4.
pub fn rk4_flight(
    start: BallState,
    gravity_m_s2: &Vector3<f64>,
    k_per_m: f64,
    dt_s: f64,
    steps: usize,
) -> BallState {
    let f = |v: &Vector3<f64>| gravity_m_s2 + drag_acceleration(k_per_m, v);
    let (mut x, mut v) = (start.position_m, start.velocity_m_s);
    for _ in 0..steps {
        let (k1x, k1v) = (v, f(&v));
        let v2 = v + k1v * (0.5 * dt_s);
        let (k2x, k2v) = (v2, f(&v2));
        let v3 = v + k2v * (0.5 * dt_s);
        let (k3x, k3v) = (v3, f(&v3));
        let v4 = v + k3v * dt_s;
        let (k4x, k4v) = (v4, f(&v4));
        x += (k1x + 2.0 * k2x + 2.0 * k3x + k4x) * (dt_s / 6.0);
        v += (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * (dt_s / 6.0);
    }
    BallState {
        position_m: x,
        velocity_m_s: v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::vector;

    #[test]
    fn rk4_without_drag_is_the_parabola() {
        let s0 = BallState {
            position_m: vector![3.0, 0.2, 0.1],
            velocity_m_s: vector![-6.0, 0.5, 4.0],
        };
        let g = vector![0.0, 0.0, -9.81];
        let s = rk4_flight(s0, &g, 0.0, 0.001, 1000);
        let exact = s0.position_m + s0.velocity_m_s + g * 0.5;
        assert!((s.position_m - exact).norm() < 1e-9);
    }

    #[test]
    fn rk4_matches_the_closed_form_of_vertical_drag_free_fall() {
        // Falling from rest with drag: v(t) = −v_t tanh(g t / v_t), v_t = √(g/k).
        let k = 0.02;
        let g = 9.81;
        let s0 = BallState {
            position_m: Vector3::zeros(),
            velocity_m_s: Vector3::zeros(),
        };
        let s = rk4_flight(s0, &vector![0.0, 0.0, -g], k, 0.001, 2000);
        let vt = (g / k).sqrt();
        let v_exact = -vt * (g * 2.0 / vt).tanh();
        let z_exact = -(vt * vt / g) * (g * 2.0 / vt).cosh().ln();
        assert!((s.velocity_m_s.z - v_exact).abs() < 1e-9);
        assert!((s.position_m.z - z_exact).abs() < 1e-9);
    }
}
