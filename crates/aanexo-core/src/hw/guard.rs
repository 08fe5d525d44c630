//! The output guard: the last check every frame passes before the bus, independent of the
//! control law and of the supervisor's state machine.
//!
//! It knows only the rig (each motor's Kt, direction and joint), the torque and slew limits and
//! the controlled stop's speed bound, and it sees only the frames and, during a stop, the
//! joints' state and the torque that holds each. It **refuses** a frame (category 0: the torque
//! can no longer be trusted) only when it is
//! - a control command (0xA1 torque, 0x77 brake release) after the shutdown (0x80) went out, or
//!   to a motor whose 0xB3 echo did not confirm the comm-loss timeout;
//! - a 0xA1 current whose torque, after the current's rounding, exceeds the joint's absolute
//!   limit.
//!
//! Everything else it **bounds**, rewriting the frame, and says so ([`OutputGuard::bound_bits`],
//! the log's `bound` column):
//! - a 0xA1 torque that differs from the motor's previous one by more than the slew limit allows
//!   over the time between them (plus one current step for the rounding) is moved by the slew
//!   limit only;
//! - during a controlled stop, a torque that would drive a joint on, away from the rest pose,
//!   while it already moves that way faster than the stop allows (the larger of the yield speed
//!   and the joint's speed at the stop's start decelerating at [`STOP_DECEL`], times
//!   [`STOP_SPEED_MARGIN`], plus [`STOP_SPEED_SLACK`]), is saturated to the torque that holds
//!   the joint. A torque that resists the motion, or any torque of a limb moving toward rest,
//!   passes: a limb falling, or moved by the person, is held, never dropped.
//!
//! Shutdown (0x80), brake lock (0x78), reads (0x92, 0x9A, 0x9C, 0xB5) and the comm-loss setting
//! (0xB3) always pass.

use super::rmd::{self, Protocol};
use super::supervisor::stop_law::YIELD_SPEED_FACTOR;
use super::supervisor::STOP_DECEL;
use super::{Frame, MotorConfig};

/// The controlled stop's speed bound is this many times the stop's own speed profile…
pub const STOP_SPEED_MARGIN: f64 = 2.0;
/// …plus this, rad/s.
pub const STOP_SPEED_SLACK: f64 = 0.2;

/// What the output guard refused or bounded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GuardKind {
    /// A control command to a motor whose 0xB3 echo was not confirmed (refused).
    Unconfirmed = 1,
    /// A control command after the shutdown (refused).
    AfterOff = 2,
    /// A current whose torque exceeds the joint's limit (refused).
    OverLimit = 3,
    /// A torque step beyond the slew limit (bounded).
    Slew = 4,
    /// A torque driving a joint away from rest faster than the controlled stop allows (bounded).
    StopSpeed = 5,
}

impl GuardKind {
    pub fn from_u8(k: u8) -> Option<GuardKind> {
        use GuardKind::*;
        Some(match k {
            1 => Unconfirmed,
            2 => AfterOff,
            3 => OverLimit,
            4 => Slew,
            5 => StopSpeed,
            _ => return None,
        })
    }

    pub fn describe(self) -> &'static str {
        match self {
            GuardKind::Unconfirmed => "a torque command to a motor without a confirmed 0xB3",
            GuardKind::AfterOff => "a torque command after the shutdown",
            GuardKind::OverLimit => "a torque over the joint's limit",
            GuardKind::Slew => "a torque step over the slew limit",
            GuardKind::StopSpeed => "a joint driven away from rest faster than the stop allows",
        }
    }
}

/// What the guard needs to bound a controlled stop's frames, per joint.
#[derive(Clone, Copy, Debug)]
pub struct StopBound<'a> {
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub rest: &'a [f64],
    /// The torque that holds each joint (the stop's support).
    pub hold: &'a [f64],
}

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
    bound: u32,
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
            bound: 0,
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

    /// The joints whose frame the last [`OutputGuard::check`] bounded (bit `j`).
    pub fn bound_bits(&self) -> u32 {
        self.bound
    }

    fn motor_of(&self, f: &Frame) -> Option<usize> {
        let Protocol::Old(id) = rmd::protocol_of(f.id) else {
            return None;
        };
        self.motors
            .iter()
            .position(|m| m.can_id == id && m.bus == f.bus)
    }

    /// Check the frames of one tick at time `t`, bounding what may be bounded (the frames are
    /// rewritten); `stop` is the controlled stop's state while one is on.
    pub fn check(
        &mut self,
        t: f64,
        frames: &mut [Frame],
        stop: Option<&StopBound>,
    ) -> Result<(), Violation> {
        self.bound = 0;
        match stop {
            Some(s) if !self.stop_t0.is_finite() => {
                self.stop_t0 = t;
                for (v0, v) in self.stop_v0.iter_mut().zip(s.qd) {
                    *v0 = v.abs();
                }
            }
            Some(_) => {}
            None => self.stop_t0 = f64::NAN,
        }
        for f in frames.iter_mut() {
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
                        self.check_torque(m, t, f, stop)?;
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A 0xA1 frame to motor `m`: refused over the limit; bounded by the slew and, during a
    /// stop, by the stop's speed bound.
    fn check_torque(
        &mut self,
        m: usize,
        t: f64,
        f: &mut Frame,
        stop: Option<&StopBound>,
    ) -> Result<(), Violation> {
        let mc = &self.motors[m];
        let j = mc.joint;
        let lim = self.tau_limit[j];
        let mut tau = mc.direction * rmd::torque_for_current(current_of(f), mc.kt);
        if tau.abs() > lim + 1e-9 {
            return Err((m, GuardKind::OverLimit));
        }
        let dt = if self.last_t[m].is_finite() {
            (t - self.last_t[m]).max(0.0)
        } else {
            self.period
        };
        let lsb = rmd::CURRENT_LSB_A * mc.kt;
        let step = self.slew[j] * dt;
        let mut bounded = false;
        if (tau - self.last_tau[m]).abs() > step + lsb + 1e-9 {
            tau = self.last_tau[m] + (tau - self.last_tau[m]).clamp(-step, step);
            bounded = true;
        }
        if let Some(s) = stop {
            let v = s.qd[j];
            let away = v * (s.q[j] - s.rest[j]) > 0.0;
            let profile = (YIELD_SPEED_FACTOR * self.lower_speed)
                .max(self.stop_v0[j] - STOP_DECEL * (t - self.stop_t0));
            let fast = v.abs() > STOP_SPEED_MARGIN * profile + STOP_SPEED_SLACK;
            if away && fast && (tau - s.hold[j]) * v > lsb {
                // What holds the joint, reached within the slew limit.
                tau = self.last_tau[m] + (s.hold[j] - self.last_tau[m]).clamp(-step, step);
                bounded = true;
            }
        }
        if bounded {
            let iq = rmd::current_within(mc.direction * tau, mc.kt, lim);
            f.data[4..6].copy_from_slice(&iq.to_le_bytes());
            tau = mc.direction * rmd::torque_for_current(iq, mc.kt);
            self.bound |= 1 << j;
        }
        self.last_tau[m] = tau;
        self.last_t[m] = t;
        Ok(())
    }
}

/// The current (0.01 A) of a 0xA1 frame.
pub fn current_of(f: &Frame) -> i16 {
    i16::from_le_bytes([f.data[4], f.data[5]])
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

    fn sent(f: &Frame) -> f64 {
        rmd::torque_for_current(current_of(f), 2.09)
    }

    #[test]
    fn good_frames_pass() {
        let mut g = guard();
        for k in 0..20 {
            let t = k as f64 * 0.004;
            let mut frames = [
                torque(0, 0.7 * k as f64 * 0.5),
                torque(1, -0.1 * k as f64),
                rmd::request(0, 1, rmd::CMD_MULTI_TURN_ANGLE),
            ];
            let before = frames;
            g.check(t, &mut frames, None).unwrap();
            assert_eq!(frames, before);
            assert_eq!(g.bound_bits(), 0);
        }
        // Shutdown, brake lock and reads always pass, even after the shutdown.
        let mut off = [
            rmd::request(0, 1, rmd::CMD_BRAKE_LOCK),
            rmd::request(0, 1, rmd::CMD_SHUTDOWN),
            rmd::request(0, 2, rmd::CMD_SHUTDOWN),
        ];
        g.check(1.0, &mut off, None).unwrap();
        g.check(1.004, &mut off, None).unwrap();
        assert!(g.is_off());
    }

    #[test]
    fn bad_frames_are_refused() {
        // Torque after the shutdown.
        let mut g = guard();
        g.check(0.0, &mut [rmd::request(0, 2, rmd::CMD_SHUTDOWN)], None)
            .unwrap();
        assert_eq!(
            g.check(0.004, &mut [torque(0, 0.0)], None),
            Err((0, GuardKind::AfterOff))
        );
        // To a motor whose 0xB3 was not confirmed (torque or brake release).
        let motors: Vec<_> = (0..2).map(MotorConfig::x8_v2).collect();
        let mut g = OutputGuard::new(motors, vec![9.0; 2], vec![180.0; 2], 0.26, 0.004);
        g.confirm(0);
        g.check(0.0, &mut [torque(0, 0.1)], None).unwrap();
        assert_eq!(
            g.check(0.0, &mut [torque(1, 0.0)], None),
            Err((1, GuardKind::Unconfirmed))
        );
        assert_eq!(
            g.check(0.0, &mut [rmd::request(0, 2, rmd::CMD_BRAKE_RELEASE)], None),
            Err((1, GuardKind::Unconfirmed))
        );
        // Over the joint's limit (joint 2: 4 N·m), after rounding: 4.0 N·m rounds to 191 LSB,
        // 3.992 N·m, but 4.01 rounds to 192, 4.013 N·m.
        let mut slow = guard();
        let mut tau: f64 = 0.0;
        let mut k = 0;
        while tau < 4.0 {
            tau = (tau + 0.5).min(4.0);
            slow.check(k as f64 * 0.004, &mut [torque(1, tau)], None)
                .unwrap();
            k += 1;
        }
        assert_eq!(
            slow.check(k as f64 * 0.004, &mut [torque(1, 4.01)], None),
            Err((1, GuardKind::OverLimit))
        );
    }

    #[test]
    fn a_step_or_a_stop_too_fast_is_bounded_and_said_not_cut() {
        // A step: 0.72 N·m a tick passes, 2 N·m is moved by 0.72 N·m only.
        let mut g = guard();
        g.check(0.0, &mut [torque(0, 0.72)], None).unwrap();
        let mut f = [torque(0, 2.72)];
        g.check(0.004, &mut f, None).unwrap();
        assert!((sent(&f[0]) - 1.44).abs() < 0.03, "{}", sent(&f[0]));
        assert_eq!(g.bound_bits(), 1);
        // A stop: 0.3 rad/s at its start may decelerate; a torque beyond holding that drives a
        // joint away from rest faster than that is saturated to the hold; one that resists the
        // motion passes, and so does any torque of a limb falling toward rest.
        let mut g = guard();
        let (rest, hold) = ([0.0; 2], [0.0, -0.2]);
        let at = |q: [f64; 2], qd: [f64; 2]| (q, qd);
        let (q, qd) = at([1.0, 1.0], [0.3, 0.0]);
        let s = StopBound {
            q: &q,
            qd: &qd,
            rest: &rest,
            hold: &hold,
        };
        g.check(0.0, &mut [torque(1, -0.2)], Some(&s)).unwrap();
        let (q, qd) = at([1.0, 1.0], [0.0, 1.2]); // moving away from rest (up) at 1.2 rad/s
        let s = StopBound {
            q: &q,
            qd: &qd,
            ..s
        };
        let mut f = [torque(1, 0.3)];
        g.check(0.104, &mut f, Some(&s)).unwrap();
        assert!((sent(&f[0]) - (-0.2)).abs() < 0.03, "{}", sent(&f[0]));
        assert_eq!(g.bound_bits(), 2);
        let mut f = [torque(1, -0.5)];
        g.check(0.108, &mut f, Some(&s)).unwrap();
        assert_eq!((sent(&f[0]) * 100.0).round(), -50.0);
        assert_eq!(g.bound_bits(), 0);
        // Falling toward rest fast: any support passes.
        let (q, qd) = at([1.0, 1.0], [0.0, -1.5]);
        let s = StopBound {
            q: &q,
            qd: &qd,
            ..s
        };
        let mut f = [torque(1, 0.2)];
        g.check(0.112, &mut f, Some(&s)).unwrap();
        assert_eq!(g.bound_bits(), 0);
    }
}
