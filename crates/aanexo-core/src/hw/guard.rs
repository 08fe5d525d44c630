//! The output guard: the last check every frame passes before the bus, independent of the
//! controller and of the supervisor's state machine.
//!
//! It knows only the rig (each motor's Kt, direction and joint), the torque and slew limits and
//! the controlled stop's speed bound, and it sees only the frames and the joint velocities. It
//! refuses, as category 0:
//! - a control command (0xA1 torque, 0x77 brake release) after the shutdown (0x80) went out, or
//!   to a motor whose 0xB3 echo did not confirm the comm-loss timeout;
//! - a 0xA1 current whose torque, after the current's rounding, exceeds the joint's limit;
//! - a 0xA1 torque that differs from the motor's previous one by more than the slew limit allows
//!   over the time between them (plus one current step for the rounding);
//! - during a controlled stop, a torque that drives a joint on in the direction it already moves
//!   faster than the stop allows: the larger of the lowering speed and the joint's speed at the
//!   stop's start decelerating at [`STOP_DECEL`], with a margin of [`STOP_SPEED_MARGIN`] × that
//!   plus [`STOP_SPEED_SLACK`]. A torque that resists the motion passes: a limb falling, or
//!   moved by the person, is held, not dropped (the supervisor's following-error check lowers
//!   a limb that sags, and makes one that is held or jammed category 0).
//!
//! Shutdown (0x80), brake lock (0x78), reads (0x92, 0x9A, 0x9C, 0xB5) and the comm-loss setting
//! (0xB3) always pass.

use super::rmd::{self, Protocol};
use super::supervisor::{GuardKind, STOP_DECEL};
use super::{Frame, MotorConfig};

/// The controlled stop's speed bound is this many times the stop's own speed profile…
pub const STOP_SPEED_MARGIN: f64 = 2.0;
/// …plus this, rad/s.
pub const STOP_SPEED_SLACK: f64 = 0.2;

#[derive(Clone, Debug)]
pub struct OutputGuard {
    motors: Vec<MotorConfig>,
    /// Per joint, N·m.
    tau_limit: Vec<f64>,
    /// Per joint, N·m/s.
    slew: Vec<f64>,
    lower_speed: f64,
    period: f64,
    confirmed: Vec<bool>,
    off: bool,
    /// Per motor: the torque of its last 0xA1 and when it went out.
    last_tau: Vec<f64>,
    last_t: Vec<f64>,
    stop_t0: f64,
    stop_v0: Vec<f64>,
}

/// A refused frame: the motor (0-based) and why.
pub type Violation = (usize, GuardKind);

impl OutputGuard {
    pub fn new(
        motors: Vec<MotorConfig>,
        tau_limit: Vec<f64>,
        slew: Vec<f64>,
        lower_speed: f64,
        period: f64,
    ) -> OutputGuard {
        let n = motors.len();
        let joints = tau_limit.len();
        OutputGuard {
            motors,
            tau_limit,
            slew,
            lower_speed,
            period,
            confirmed: vec![false; n],
            off: false,
            last_tau: vec![0.0; n],
            last_t: vec![f64::NAN; n],
            stop_t0: f64::NAN,
            stop_v0: vec![0.0; joints],
        }
    }

    /// Motor `m`'s 0xB3 echo carried the timeout written.
    pub fn confirm(&mut self, m: usize) {
        self.confirmed[m] = true;
    }

    pub fn confirmed(&self, m: usize) -> bool {
        self.confirmed[m]
    }

    /// The shutdown has gone out: no control command passes from now on.
    pub fn is_off(&self) -> bool {
        self.off
    }

    fn motor_of(&self, f: &Frame) -> Option<usize> {
        let Protocol::Old(id) = rmd::protocol_of(f.id) else {
            return None;
        };
        self.motors
            .iter()
            .position(|m| m.can_id == id && m.bus == f.bus)
    }

    /// Check the frames of one tick at time `t`; `stopping` says a controlled stop is on, `qd`
    /// the joint velocities (rad/s, per joint).
    pub fn check(
        &mut self,
        t: f64,
        frames: &[Frame],
        stopping: bool,
        qd: &[f64],
    ) -> Result<(), Violation> {
        if stopping && !self.stop_t0.is_finite() {
            self.stop_t0 = t;
            for (v0, v) in self.stop_v0.iter_mut().zip(qd) {
                *v0 = v.abs();
            }
        } else if !stopping {
            self.stop_t0 = f64::NAN;
        }
        for f in frames {
            let Some(m) = self.motor_of(f) else {
                continue;
            };
            match f.data[0] {
                rmd::CMD_SHUTDOWN => self.off = true,
                rmd::CMD_TORQUE | rmd::CMD_BRAKE_RELEASE => {
                    if self.off {
                        return Err((m, GuardKind::AfterOff));
                    }
                    if !self.confirmed[m] {
                        return Err((m, GuardKind::Unconfirmed));
                    }
                    if f.data[0] == rmd::CMD_TORQUE {
                        let tau = self.check_torque(m, t, f)?;
                        if stopping {
                            self.check_stop_speed(m, t, tau, qd)?;
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn check_stop_speed(&self, m: usize, t: f64, tau: f64, qd: &[f64]) -> Result<(), Violation> {
        let j = self.motors[m].joint;
        let v = qd[j];
        let profile = self
            .lower_speed
            .max(self.stop_v0[j] - STOP_DECEL * (t - self.stop_t0));
        let lsb = rmd::CURRENT_LSB_A * self.motors[m].kt;
        if v.abs() > STOP_SPEED_MARGIN * profile + STOP_SPEED_SLACK
            && tau * v > 0.0
            && tau.abs() > lsb
        {
            return Err((m, GuardKind::StopSpeed));
        }
        Ok(())
    }

    /// The joint torque of a 0xA1 frame to motor `m`, within its limit and slew.
    fn check_torque(&mut self, m: usize, t: f64, f: &Frame) -> Result<f64, Violation> {
        let mc = &self.motors[m];
        let iq = i16::from_le_bytes([f.data[4], f.data[5]]);
        let tau = mc.direction * rmd::torque_for_current(iq, mc.kt);
        let j = mc.joint;
        if tau.abs() > self.tau_limit[j] + 1e-9 {
            return Err((m, GuardKind::OverLimit));
        }
        let dt = if self.last_t[m].is_finite() {
            (t - self.last_t[m]).max(0.0)
        } else {
            self.period
        };
        let lsb = rmd::CURRENT_LSB_A * mc.kt;
        if (tau - self.last_tau[m]).abs() > self.slew[j] * dt + lsb + 1e-9 {
            return Err((m, GuardKind::Slew));
        }
        self.last_tau[m] = tau;
        self.last_t[m] = t;
        Ok(tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard() -> OutputGuard {
        let motors: Vec<_> = (0..2).map(MotorConfig::x8_v2).collect();
        let mut g = OutputGuard::new(motors, vec![9.0, 4.0], vec![180.0; 2], 0.26, 0.004);
        g.confirm(0);
        g.confirm(1);
        g
    }

    fn torque(m: u8, tau: f64) -> Frame {
        rmd::torque_request(0, m + 1, rmd::current_for_torque(tau, 2.09))
    }

    #[test]
    fn good_frames_pass() {
        let mut g = guard();
        for k in 0..20 {
            let t = k as f64 * 0.004;
            let frames = [
                torque(0, 0.7 * k as f64 * 0.5),
                torque(1, -0.1 * k as f64),
                rmd::request(0, 1, rmd::CMD_MULTI_TURN_ANGLE),
            ];
            g.check(t, &frames, false, &[0.0, 0.0]).unwrap();
        }
        // Shutdown, brake lock and reads always pass, even after the shutdown.
        let off = [
            rmd::request(0, 1, rmd::CMD_BRAKE_LOCK),
            rmd::request(0, 1, rmd::CMD_SHUTDOWN),
            rmd::request(0, 2, rmd::CMD_SHUTDOWN),
        ];
        g.check(1.0, &off, false, &[0.0, 0.0]).unwrap();
        g.check(1.004, &off, false, &[0.0, 0.0]).unwrap();
        assert!(g.is_off());
    }

    #[test]
    fn bad_frames_are_refused() {
        // Torque after the shutdown.
        let mut g = guard();
        g.check(
            0.0,
            &[rmd::request(0, 2, rmd::CMD_SHUTDOWN)],
            false,
            &[0.0; 2],
        )
        .unwrap();
        assert_eq!(
            g.check(0.004, &[torque(0, 0.0)], false, &[0.0; 2]),
            Err((0, GuardKind::AfterOff))
        );
        // To a motor whose 0xB3 was not confirmed (torque or brake release).
        let motors: Vec<_> = (0..2).map(MotorConfig::x8_v2).collect();
        let mut g = OutputGuard::new(motors, vec![9.0; 2], vec![180.0; 2], 0.26, 0.004);
        g.confirm(0);
        g.check(0.0, &[torque(0, 0.1)], false, &[0.0; 2]).unwrap();
        assert_eq!(
            g.check(0.0, &[torque(1, 0.0)], false, &[0.0; 2]),
            Err((1, GuardKind::Unconfirmed))
        );
        assert_eq!(
            g.check(
                0.0,
                &[rmd::request(0, 2, rmd::CMD_BRAKE_RELEASE)],
                false,
                &[0.0; 2]
            ),
            Err((1, GuardKind::Unconfirmed))
        );
        // Over the joint's limit (joint 2: 4 N·m), after rounding: 4.0 N·m rounds to 191 LSB,
        // 3.992 N·m, but 4.01 rounds to 192, 4.013 N·m.
        let mut g = guard();
        g.check(0.0, &[torque(1, 0.5)], false, &[0.0; 2]).unwrap();
        let mut slow = guard();
        let mut tau: f64 = 0.0;
        let mut k = 0;
        while tau < 4.0 {
            tau = (tau + 0.5).min(4.0);
            slow.check(k as f64 * 0.004, &[torque(1, tau)], false, &[0.0; 2])
                .unwrap();
            k += 1;
        }
        assert_eq!(
            slow.check(k as f64 * 0.004, &[torque(1, 4.01)], false, &[0.0; 2]),
            Err((1, GuardKind::OverLimit))
        );
        // A step: 0.72 N·m a tick passes, 2 N·m does not.
        let mut g = guard();
        g.check(0.0, &[torque(0, 0.72)], false, &[0.0; 2]).unwrap();
        assert_eq!(
            g.check(0.004, &[torque(0, 2.72)], false, &[0.0; 2]),
            Err((0, GuardKind::Slew))
        );
        // A stop: 0.3 rad/s at its start may decelerate; a torque that drives a joint faster
        // is refused, one that resists it passes.
        let mut g = guard();
        g.check(0.0, &[torque(1, 0.0)], true, &[0.3, 0.0]).unwrap();
        g.check(0.1, &[torque(1, -0.3)], true, &[0.25, -0.3])
            .unwrap();
        g.check(0.104, &[torque(1, 0.2)], true, &[0.0, -0.8])
            .unwrap();
        assert_eq!(
            g.check(0.108, &[torque(1, -0.3)], true, &[0.0, -0.8]),
            Err((1, GuardKind::StopSpeed))
        );
    }
}
