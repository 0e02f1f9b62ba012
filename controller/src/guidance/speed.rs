//! Z speed control of the chaser (paper IV-B, eq. 9-10).
//!
//! Within each step the chaser's Z1 follows a quadratic, eq. 9:
//! z_c(τ) = C0 + C1·τ + C2·τ², τ from the start of the step. Its velocity is
//! v_z(τ) = C1 + 2·C2·τ: the paper's eq. 10 prints C1 + C2·t, which is not the
//! derivative of eq. 9; we use the derivative, so position and velocity stay consistent.
//!
//! The paper fixes the coefficients "by initial and final Z-direction coordinate and
//! velocity at each time step": four conditions for three coefficients, so the time to
//! arrive is the fourth unknown. [`ZProfile::to_arrival`] solves it: from the state
//! (z0, v0) at the start of the step to the goal z_g (the predicted target Z plus H_T) at
//! the arrival speed v_a (20 mm/s at phase 3), C0 = z0, C1 = v0, and
//! T = 2·(z_g − z0)/(v0 + v_a), C2 = (v_a − v0)/(2T): a constant acceleration from rest at
//! the start (v0 = 0), the paper's "small constant acceleration". T is eq. 8's Δt_{i+1}
//! for a chaser on this quadratic. The chaser flies min(T, T_s) of it; the next step
//! starts from [`ZProfile::state_at`] its end (continuity of position and velocity) with
//! the new prediction. [`ZProfile::reach_in`] is the other reading, from (z0, v0) to z_g
//! in a given Δt (no arrival speed): what a catch step of Δt < T_s needs.
//!
//! Signs follow O1: Z1 points down, so a chaser rising toward the target has negative
//! velocity; arrival speeds are magnitudes, directed from z0 toward z_g.

/// Why a speed profile cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpeedError {
    /// An input is NaN or infinite.
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// An input is out of range.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// The argument's name.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The chaser moves away from the goal faster than the arrival speed: no quadratic
    /// reaches the goal at that speed.
    #[error(
        "no arrival: from {z0_mm:.2} mm at {v0_mm_s:.2} mm/s the goal {goal_mm:.2} mm cannot \
         be reached at {arrival_speed_mm_s:.2} mm/s"
    )]
    NoArrival {
        /// Start position, mm.
        z0_mm: f64,
        /// Start velocity, mm/s.
        v0_mm_s: f64,
        /// Goal, mm.
        goal_mm: f64,
        /// Arrival speed, mm/s.
        arrival_speed_mm_s: f64,
    },
}

/// Position and velocity along Z1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ZState {
    /// Z1, mm.
    pub z_mm: f64,
    /// dZ1/dt, mm/s.
    pub v_mm_s: f64,
}

/// One step's quadratic, eq. 9: z(τ) = C0 + C1·τ + C2·τ².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZProfile {
    /// C0, mm.
    pub c0: f64,
    /// C1, mm/s.
    pub c1: f64,
    /// C2, mm/s².
    pub c2: f64,
    /// Time at which the profile reaches its goal, s.
    pub duration_s: f64,
}

fn finite(name: &'static str, v: f64) -> Result<f64, SpeedError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(SpeedError::NonFinite(name))
    }
}

impl ZProfile {
    /// From `start` to `goal_mm`, arriving at `arrival_speed_mm_s` (a magnitude, toward
    /// the goal): C0 = z0, C1 = v0, T = 2S/(v0 + v_a), C2 = (v_a − v0)/(2T), S = z_g − z0.
    /// A start on the goal gives T = 0 and C2 = 0.
    pub fn to_arrival(
        start: ZState,
        goal_mm: f64,
        arrival_speed_mm_s: f64,
    ) -> Result<Self, SpeedError> {
        let z0 = finite("start z", start.z_mm)?;
        let v0 = finite("start velocity", start.v_mm_s)?;
        let goal = finite("goal", goal_mm)?;
        let speed = finite("arrival speed", arrival_speed_mm_s)?;
        if speed <= 0.0 {
            return Err(SpeedError::Invalid {
                field: "arrival_speed_mm_s",
                reason: format!("must be positive, got {speed}"),
            });
        }
        let s = goal - z0;
        if s == 0.0 {
            return Ok(Self {
                c0: z0,
                c1: v0,
                c2: 0.0,
                duration_s: 0.0,
            });
        }
        let va = speed.copysign(s);
        let t = 2.0 * s / (v0 + va);
        if !(t.is_finite() && t > 0.0) {
            return Err(SpeedError::NoArrival {
                z0_mm: z0,
                v0_mm_s: v0,
                goal_mm: goal,
                arrival_speed_mm_s: speed,
            });
        }
        let c2 = (va - v0) / (2.0 * t);
        Ok(Self {
            c0: z0,
            c1: v0,
            c2: finite("C2", c2)?,
            duration_s: t,
        })
    }

    /// From `start` to `goal_mm` exactly `dt_s` later, whatever the arrival speed:
    /// C2 = (z_g − z0 − v0·Δt)/Δt².
    pub fn reach_in(start: ZState, goal_mm: f64, dt_s: f64) -> Result<Self, SpeedError> {
        let z0 = finite("start z", start.z_mm)?;
        let v0 = finite("start velocity", start.v_mm_s)?;
        let goal = finite("goal", goal_mm)?;
        let dt = finite("dt", dt_s)?;
        if dt <= 0.0 {
            return Err(SpeedError::Invalid {
                field: "dt_s",
                reason: format!("must be positive, got {dt}"),
            });
        }
        let c2 = finite("C2", (goal - z0 - v0 * dt) / (dt * dt))?;
        Ok(Self {
            c0: z0,
            c1: v0,
            c2,
            duration_s: dt,
        })
    }

    /// z(τ), mm (eq. 9).
    pub fn position(&self, tau_s: f64) -> f64 {
        self.c0 + (self.c1 + self.c2 * tau_s) * tau_s
    }

    /// v(τ) = C1 + 2·C2·τ, mm/s (eq. 10, as the derivative of eq. 9).
    pub fn velocity(&self, tau_s: f64) -> f64 {
        self.c1 + 2.0 * self.c2 * tau_s
    }

    /// The constant acceleration 2·C2, mm/s².
    pub fn acceleration(&self) -> f64 {
        2.0 * self.c2
    }

    /// Position and velocity at τ: the next step's start when τ is this step's length.
    pub fn state_at(&self, tau_s: f64) -> ZState {
        ZState {
            z_mm: self.position(tau_s),
            v_mm_s: self.velocity(tau_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gear::GearPose;
    use crate::guidance::predict::{PosePredictor, PredictorKind};
    use proptest::prelude::*;

    #[test]
    fn from_rest_to_arrival_speed() {
        let start = ZState {
            z_mm: 40.0,
            v_mm_s: 0.0,
        };
        let p = ZProfile::to_arrival(start, -56.2, 20.0).unwrap();
        assert_eq!(p.position(0.0), 40.0);
        assert_eq!(p.velocity(0.0), 0.0);
        let end = p.state_at(p.duration_s);
        assert!((end.z_mm - -56.2).abs() < 1e-9, "{end:?}");
        assert!((end.v_mm_s - -20.0).abs() < 1e-9, "{end:?}");
        // Constant acceleration a = v_a²/(2S) = 400/192.4 mm/s² upward.
        assert!((p.acceleration() - -400.0 / 192.4).abs() < 1e-9);
    }

    #[test]
    fn reach_in_hits_the_goal_at_dt() {
        let start = ZState {
            z_mm: -50.0,
            v_mm_s: -18.0,
        };
        let p = ZProfile::reach_in(start, -53.0, 0.1).unwrap();
        assert!((p.position(0.1) - -53.0).abs() < 1e-12);
        assert_eq!(p.velocity(0.0), -18.0);
        assert!(ZProfile::reach_in(start, -53.0, 0.0).is_err());
    }

    #[test]
    fn moving_away_too_fast_has_no_arrival() {
        let start = ZState {
            z_mm: 0.0,
            v_mm_s: 30.0,
        };
        let e = ZProfile::to_arrival(start, -50.0, 20.0).unwrap_err();
        assert!(matches!(e, SpeedError::NoArrival { .. }), "{e}");
        assert!(ZProfile::to_arrival(start, -50.0, 0.0).is_err());
        assert!(ZProfile::to_arrival(start, f64::NAN, 20.0).is_err());
        let on = ZProfile::to_arrival(start, 0.0, 20.0).unwrap();
        assert_eq!(on.duration_s, 0.0);
    }

    /// The paper's IV-B simulation: target z_t = −111.2 − 19·sin(2π·0.15·t), chaser O3
    /// from Z1 = 40 mm at rest, goal = H_T plus the linear prediction of z_t (eq. 6,
    /// Δt_i = min(T, T_s)), T_s = 0.5 s, no latency, 20 mm/s at arrival. Each step re-plans from the end
    /// of the last one. Measured: catch at 9.82 s, max |acceleration| 2.91 mm/s² over the
    /// chase and 4.56 mm/s² on the short catch step (0.32 s), miss 1.40 mm.
    #[test]
    fn chase_on_the_paper_sinusoid() {
        let ts = 0.5;
        let h_t = 55.0;
        let z_t = |t: f64| -111.2 - 19.0 * (std::f64::consts::TAU * 0.15 * t).sin();
        let mut pred = PosePredictor::new(PredictorKind::Linear);
        let mut state = ZState {
            z_mm: 40.0,
            v_mm_s: 0.0,
        };
        let mut dt = ts;
        let mut max_acc = 0.0f64;
        let mut last_acc = 0.0;
        let mut caught = None;
        for i in 0..200 {
            let t = i as f64 * ts;
            let pose = GearPose {
                position_mm: glam::DVec3::new(400.0, 0.0, z_t(t)),
                ..GearPose::default()
            };
            pred.update(t, &pose);
            let goal = pred.predict_z(t + dt).unwrap() + h_t;
            let p = ZProfile::to_arrival(state, goal, 20.0).unwrap();
            if p.duration_s < ts {
                last_acc = p.acceleration().abs();
                // Catch at the next step: fly the rest of this profile.
                let end = p.state_at(p.duration_s);
                assert!((end.v_mm_s - -20.0).abs() < 1e-9, "{end:?}");
                caught = Some((t + p.duration_s, end.z_mm));
                break;
            }
            max_acc = max_acc.max(p.acceleration().abs());
            let next = p.state_at(ts);
            // Continuity: the next profile starts where this one ends.
            let q = ZProfile::to_arrival(next, goal, 20.0).unwrap();
            assert!((q.position(0.0) - p.position(ts)).abs() < 1e-12);
            assert!((q.velocity(0.0) - p.velocity(ts)).abs() < 1e-12);
            state = next;
            dt = p.duration_s.min(ts);
        }
        let (t_catch, z_catch) = caught.unwrap();
        let miss = (z_catch - (z_t(t_catch) + h_t)).abs();
        eprintln!(
            "catch at {t_catch:.3} s, miss {miss:.3} mm, max |a| {max_acc:.3} mm/s² \
             (catch step {last_acc:.3})"
        );
        assert!((9.0..10.5).contains(&t_catch), "{t_catch}");
        assert!(max_acc < 3.0, "{max_acc}");
        assert!(last_acc < 5.0, "{last_acc}");
        assert!(miss < 4.0, "{miss}");
    }

    proptest! {
        #[test]
        fn arrival_profiles_are_consistent(
            z0 in -300.0f64..300.0, v0 in -50.0f64..50.0, goal in -300.0f64..300.0,
            speed in 1.0f64..50.0, tau in 0.0f64..1.0,
        ) {
            let start = ZState { z_mm: z0, v_mm_s: v0 };
            if let Ok(p) = ZProfile::to_arrival(start, goal, speed) {
                prop_assert!(p.duration_s >= 0.0 && p.duration_s.is_finite());
                let end = p.state_at(p.duration_s);
                prop_assert!((end.z_mm - goal).abs() < 1e-6 * (1.0 + goal.abs()));
                if goal != z0 {
                    prop_assert!((end.v_mm_s.abs() - speed).abs() < 1e-6 * (1.0 + speed));
                }
                // Velocity is the derivative of position.
                let h = 1e-5;
                let num = (p.position(tau + h) - p.position(tau - h)) / (2.0 * h);
                prop_assert!((num - p.velocity(tau)).abs() < 1e-5 * (1.0 + p.velocity(tau).abs()));
            }
        }
    }
}
