//! The safety supervisor: one state machine, checked inside every tick.
//!
//! ```text
//!  state     what the motors get                          leaves to
//!  Enable    the controller, following the lead-in move   Run (lead-in done), Stopping, Off
//!  Run       the controller                               Stopping, Off
//!  Stopping  the controlled stop (category 1), below      Off (at rest, torque ramped to 0),
//!                                                         Off (category 0)
//!  Off       0x78 to motors with a brake, 0x80 to every    —
//!            motor, then nothing
//!
//!  category 0 (Off at once)                 category 1 (the controlled stop)
//!  motor silent for watchdog_ms             end of the trajectory
//!  a motor error bit (0x9A)                 Ctrl-C or q (a second one: category 0)
//!  a joint beyond its hard position limit   SIGTERM, SIGHUP, SIGQUIT
//!  a non-finite torque or joint state       a joint past its soft position limit
//!  a following error beyond its bound,      a joint faster than its velocity limit
//!    away from the rest pose or past it     overrun_streak missed deadlines in a row
//!  an exception or internal error           the session log cannot be written
//!  the host stalled (no frame for           replies late overrun_streak ticks in a row
//!    comm_loss_ms minus a tick)             a following error beyond its bound toward
//!  no fine angle for the schedule's period    the rest pose (a sag: lowered, not dropped)
//!    plus the watchdog
//!  an angle frozen under a torque far
//!    beyond gravity
//!  0x92 and 0xA1 angles disagree by > 2°
//!  a brake locked while driving
//!  the controlled stop cannot be followed
//!    (away from the rest pose or past it)
//!    or overruns its time budget
//!  a frame the output guard refuses
//! ```
//!
//! **The controlled stop** never takes the support away from a raised limb:
//! 1. every joint's reference starts where the joint is, at its velocity, and decelerates at
//!    [`STOP_DECEL`] to rest;
//! 2. the reference then moves to the rig's rest pose (`[safety] rest_pose_deg`), no joint faster
//!    than `lower_speed_dps`, under a compliant position law with gravity compensation,
//!    `τ = g(q) + k_p (r − q) + k_d (ṙ − q̇) + I`, `İ = k_p (r − q)`, within the torque limits.
//!    `I` starts from the support the controller gave beyond `g(q)` (its torque's mean over
//!    [`TORQUE_MEAN_S`]: a bumpless switch, and the model's gravity error or the person's weight
//!    stays compensated), from at most [`SEED_SHARE`] of the torque limit (all of
//!    [`INTEGRAL_SHARE`] when the stop is for an arm heavier than the model: a sag or the
//!    excitation's torque), bounded to [`INTEGRAL_SHARE`];
//! 3. only with every joint within [`REST_TOLERANCE_DEG`] of the rest pose and at rest does the
//!    torque ramp to zero over `stop_ramp_s`; then Off. A joint moved more than
//!    [`RAMP_RELEASE_DEG`] from the rest pose meanwhile (the person moving the resting arm, which
//!    the fading law no longer holds) ends the ramp at once: Off, still category 1.
//!
//! A joint whose error from the stop's reference exceeds `max_following_error_deg` (unless it is
//! a sag ahead of the reference: toward the rest pose, or the way gravity pulls it), or a stop
//! that takes longer than its budget (the largest `distance / lower_speed` plus the time to
//! decelerate, plus `stop_ramp_s`, plus 2 s), becomes category 0. A stop asked for before any
//! torque was sent sends none: Off at once.
//!
//! In every state the torque changes by at most the slew limit, `rated_torque / torque_slew_s`
//! a second per joint, so no controller setting can step the torque; the log row says when it
//! binds. sEMG that cannot be trusted is not a stop: the controller gives full assistance.

use super::rmd::{error_names, Status1};
use super::MotorConfig;
use crate::model::Limits;

/// The controlled stop's deceleration of its reference, rad/s² (a joint at 60 °/s stops within
/// 6°).
pub const STOP_DECEL: f64 = 5.0;
/// The rest pose is reached within this, degrees.
pub const REST_TOLERANCE_DEG: f64 = 2.0;
/// At rest: every joint slower than this, degrees per second.
pub const REST_SPEED_DPS: f64 = 2.0;
/// A joint moved this far from the rest pose while the torque ramps out (the person moves the
/// resting arm) ends the ramp: the motors let go at once, the stop stays category 1.
pub const RAMP_RELEASE_DEG: f64 = 3.0;
/// The controlled stop's integral term is bounded to this share of the torque limit…
pub const INTEGRAL_SHARE: f64 = 0.3;
/// …and starts from at most this share (the controller's torque beyond gravity also drove the
/// motion being stopped, not only the support), but for a stop for a heavy arm
/// ([`Cause::Sagging`], [`Cause::ExcitationTorque`]), which starts from up to [`INTEGRAL_SHARE`].
pub const SEED_SHARE: f64 = 0.1;
/// A joint carries weight when the model's gravity torque on it exceeds this share of its torque
/// limit: a following error the way gravity pulls it is then a sag ([`Cause::Sagging`]).
pub const SAG_GRAVITY_SHARE: f64 = 0.05;
/// The controlled stop's time budget beyond moving and ramping, s.
pub const STOP_SLACK_S: f64 = 2.0;
/// The time constant of the commanded torque's running mean, s: the controlled stop's integral
/// starts from it, so the limb keeps the support it had (a chattering controller's mean, not
/// its last extreme).
pub const TORQUE_MEAN_S: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Enable = 0,
    Run = 1,
    Stopping = 2,
    Off = 3,
}

/// The phase of a controlled stop (0 when not stopping).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopPhase {
    None = 0,
    /// Decelerating, then moving to the rest pose.
    Lower = 1,
    /// At rest at the rest pose: the torque ramps to zero.
    Ramp = 2,
}

/// What the output guard refused ([`super::guard`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GuardKind {
    /// A control command to a motor whose 0xB3 echo was not confirmed.
    Unconfirmed = 1,
    /// A control command after the shutdown.
    AfterOff = 2,
    /// A current whose torque exceeds the joint's limit.
    OverLimit = 3,
    /// A torque step beyond the slew limit.
    Slew = 4,
    /// A joint moving faster than the controlled stop allows.
    StopSpeed = 5,
}

impl GuardKind {
    fn from_u8(k: u8) -> Option<GuardKind> {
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

    fn describe(self) -> &'static str {
        match self {
            GuardKind::Unconfirmed => "a torque command to a motor without a confirmed 0xB3",
            GuardKind::AfterOff => "a torque command after the shutdown",
            GuardKind::OverLimit => "a torque over the joint's limit",
            GuardKind::Slew => "a torque step over the slew limit",
            GuardKind::StopSpeed => "a joint faster than the controlled stop allows",
        }
    }
}

/// Why the session stops. The index is the 0-based motor or joint where one applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    None,
    // Category 1.
    EndOfTrajectory,
    UserStop,
    /// A termination signal: its number (SIGTERM 15, SIGHUP 1, SIGQUIT 3).
    Terminate(u8),
    SoftLimit(usize),
    VelocityLimit(usize),
    OverrunStreak,
    LogFailure,
    /// Some motor owed a reply at the start of this many ticks in a row: the feedback is older
    /// than the rate check assumed.
    LateReplies,
    /// During an excitation, joint `j` needed more than [`EXCITATION_TORQUE_SHARE`] of its
    /// torque limit: the arm is heavier than the design assumed; stopped before the limit.
    ExcitationTorque(usize),
    /// Joint `j`'s following error is beyond its bound and a sag (toward the rest pose, or the
    /// way gravity pulls it): the arm is heavier than the controller can hold, or the person
    /// pushes it down. Cutting the torque would drop it; it is lowered instead.
    Sagging(usize),
    // Category 0.
    LostFeedback(usize),
    MotorError(usize, u16),
    HardLimit(usize),
    NonFinite(usize),
    FollowingError(usize),
    Exception,
    SecondInterrupt,
    /// The host sent nothing for this many ms (the motors' comm-loss protection may have
    /// switched them off).
    HostStall(u32),
    /// Motor `m`'s 0x92 and 0xA1 angles disagree (a frozen or slipping encoder).
    EncoderMismatch(usize),
    /// Joint `j` cannot follow the controlled stop's reference.
    StopNotFollowing(usize),
    StopTimeout,
    /// The output guard refused a frame to motor `m`.
    Guard(usize, GuardKind),
    /// Motor `m`'s brake is locked while the runtime drives it.
    BrakeLocked(usize),
    /// Motor `m`'s angle did not change while it was given far more torque than gravity needs
    /// (a stuck encoder, a jammed joint).
    EncoderFrozen(usize),
    /// Motor `m` has sent no fine angle (0x92) for longer than the schedule and the watchdog
    /// allow, though it answers other requests.
    NoFineAngle(usize),
    /// Joint `j`'s first fine angle of the session is more than a few degrees from the pose
    /// the session started from (the arm moved after the last check).
    PoseMoved(usize),
}

/// During an excitation the controller may use this share of a joint's torque limit; more is a
/// category-1 stop ([`Cause::ExcitationTorque`]).
pub const EXCITATION_TORQUE_SHARE: f64 = 0.8;

pub const SIGHUP: u8 = 1;
pub const SIGQUIT: u8 = 3;
pub const SIGTERM: u8 = 15;

impl Cause {
    /// 0 or 1 (the IEC 60204-1 stop category); 255 for `None`.
    pub fn category(&self) -> u8 {
        use Cause::*;
        match self {
            None => 255,
            EndOfTrajectory | UserStop | Terminate(_) | SoftLimit(_) | VelocityLimit(_)
            | OverrunStreak | LogFailure | LateReplies | ExcitationTorque(_) | Sagging(_) => 1,
            _ => 0,
        }
    }

    /// A stable number for the log (`Cause::from_code` reads it back).
    pub fn code(&self) -> (u32, i64) {
        use Cause::*;
        match *self {
            None => (0, -1),
            EndOfTrajectory => (1, -1),
            UserStop => (2, -1),
            Terminate(sig) => (3, sig as i64),
            SoftLimit(j) => (4, j as i64),
            VelocityLimit(j) => (5, j as i64),
            OverrunStreak => (6, -1),
            LogFailure => (7, -1),
            LateReplies => (8, -1),
            ExcitationTorque(j) => (9, j as i64),
            LostFeedback(m) => (10, m as i64),
            MotorError(m, bits) => (11, ((bits as i64) << 8) | m as i64),
            HardLimit(j) => (12, j as i64),
            NonFinite(j) => (13, j as i64),
            FollowingError(j) => (14, j as i64),
            Exception => (15, -1),
            SecondInterrupt => (16, -1),
            HostStall(ms) => (17, ms as i64),
            EncoderMismatch(m) => (18, m as i64),
            StopNotFollowing(j) => (19, j as i64),
            StopTimeout => (20, -1),
            Guard(m, kind) => (21, ((kind as i64) << 8) | m as i64),
            BrakeLocked(m) => (22, m as i64),
            EncoderFrozen(m) => (23, m as i64),
            NoFineAngle(m) => (24, m as i64),
            PoseMoved(j) => (25, j as i64),
            Sagging(j) => (26, j as i64),
        }
    }

    pub fn from_code(code: u32, index: i64) -> Option<Cause> {
        use Cause::*;
        let i = index.max(0) as usize;
        Some(match code {
            0 => None,
            1 => EndOfTrajectory,
            2 => UserStop,
            3 => Terminate(if index < 0 { SIGTERM } else { index as u8 }),
            4 => SoftLimit(i),
            5 => VelocityLimit(i),
            6 => OverrunStreak,
            7 => LogFailure,
            8 => LateReplies,
            9 => ExcitationTorque(i),
            10 => LostFeedback(i),
            11 => MotorError(i & 0xFF, (index >> 8) as u16),
            12 => HardLimit(i),
            13 => NonFinite(i),
            14 => FollowingError(i),
            15 => Exception,
            16 => SecondInterrupt,
            17 => HostStall(i as u32),
            18 => EncoderMismatch(i),
            19 => StopNotFollowing(i),
            20 => StopTimeout,
            21 => Guard(i & 0xFF, GuardKind::from_u8((index >> 8) as u8)?),
            22 => BrakeLocked(i),
            23 => EncoderFrozen(i),
            24 => NoFineAngle(i),
            25 => PoseMoved(i),
            26 => Sagging(i),
            _ => return Option::None,
        })
    }

    /// One line for people (motors and joints 1-based). Allocates: for events, not per tick.
    pub fn describe(&self) -> String {
        use Cause::*;
        match *self {
            None => "none".into(),
            EndOfTrajectory => "end of the trajectory".into(),
            UserStop => "stop requested (Ctrl-C or q)".into(),
            Terminate(SIGHUP) => "SIGHUP (the terminal or SSH session closed)".into(),
            Terminate(SIGQUIT) => "SIGQUIT".into(),
            Terminate(_) => "SIGTERM".into(),
            SoftLimit(j) => format!("joint {} past its soft position limit", j + 1),
            VelocityLimit(j) => format!("joint {} faster than its velocity limit", j + 1),
            OverrunStreak => "the loop missed its deadline too many times in a row".into(),
            LogFailure => {
                "the session can no longer be recorded (the log cannot be written)".into()
            }
            ExcitationTorque(j) => format!(
                "joint {} needed more than {:.0} % of its torque limit during the excitation (the \
                 arm is heavier than designed for): stopped before the limit",
                j + 1,
                100.0 * EXCITATION_TORQUE_SHARE
            ),
            Sagging(j) => format!(
                "joint {} sagged beyond its following bound (the arm is heavier than the \
                 controller can hold, or pushed down): lowered",
                j + 1
            ),
            LostFeedback(m) => format!("motor {} silent (lost feedback)", m + 1),
            MotorError(m, bits) => format!(
                "motor {} reports an error: {}",
                m + 1,
                error_names(bits).join(", ")
            ),
            HardLimit(j) => format!("joint {} beyond its hard position limit", j + 1),
            NonFinite(j) => format!("non-finite torque or state on joint {}", j + 1),
            FollowingError(j) => format!("joint {} following error beyond its bound", j + 1),
            Exception => "an exception in the loop".into(),
            SecondInterrupt => "a second Ctrl-C during the controlled stop".into(),
            HostStall(ms) => format!(
                "host stalled {ms} ms: the motors' comm-loss protection may have switched them \
                 off; no torque sent after it"
            ),
            EncoderMismatch(m) => format!(
                "motor {}: its 0x92 and 0xA1 angles disagree by more than 2° (a frozen or \
                 slipping encoder)",
                m + 1
            ),
            StopNotFollowing(j) => format!("joint {} cannot follow the controlled stop", j + 1),
            StopTimeout => "the controlled stop overran its time budget".into(),
            Guard(m, kind) => format!("output guard: {} (motor {})", kind.describe(), m + 1),
            BrakeLocked(m) => format!("motor {}: its brake is locked while driving", m + 1),
            LateReplies => "the motors' replies came too late too many ticks in a row (the \
                            feedback is older than the controller's rate check assumed)"
                .into(),
            EncoderFrozen(m) => format!(
                "motor {}: its angle did not move while it was given far more torque than \
                 gravity needs (a stuck encoder or a jammed joint)",
                m + 1
            ),
            NoFineAngle(m) => format!(
                "motor {}: no fine angle (0x92) for longer than the schedule allows (lost \
                 feedback)",
                m + 1
            ),
            PoseMoved(j) => format!(
                "joint {} moved after the last check: its first angle is more than 3° from the \
                 start pose",
                j + 1
            ),
        }
    }
}

/// The rig's `[safety]` settings, resolved to SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyConfig {
    /// A motor that has not answered a request for this long is lost (s).
    pub watchdog_s: f64,
    /// Written to every motor with 0xB3 at start (ms).
    pub comm_loss_ms: u32,
    /// The controlled stop ramps the torque to zero over this time (s).
    pub stop_ramp_s: f64,
    /// The soft position limits sit this far inside the (hard) limits (rad).
    pub soft_margin: f64,
    /// A following error `|q − q_d|` beyond this is category 0 (rad).
    pub max_following_error: f64,
    /// This many missed deadlines in a row is category 1.
    pub overrun_streak: u32,
    /// Stiffness (N·m/rad) and damping (N·m·s/rad) of the controlled stop's position law.
    pub hold_kp: f64,
    pub hold_kd: f64,
    /// The controlled stop lowers the limb to this pose (rad, per joint; empty: the zero pose
    /// moved inside the soft limits).
    pub rest_pose: Vec<f64>,
    /// The controlled stop moves no joint faster than this (rad/s).
    pub lower_speed: f64,
    /// The slew limit takes this long from zero to the rated torque (s).
    pub torque_slew_s: f64,
}

impl SafetyConfig {
    /// The rig file's defaults (docs/runtime.md): a 20 ms watchdog, a 50 ms comm-loss timeout,
    /// a 1 s stop ramp, soft limits 5° inside, a 15° following-error bound, 25 misses in a row,
    /// the limb lowered at 15 °/s to the zero pose, 50 ms from zero to the rated torque.
    pub fn defaults() -> SafetyConfig {
        SafetyConfig {
            watchdog_s: 0.02,
            comm_loss_ms: 50,
            stop_ramp_s: 1.0,
            soft_margin: 5f64.to_radians(),
            max_following_error: 15f64.to_radians(),
            overrun_streak: 25,
            hold_kp: 20.0,
            hold_kd: 2.0,
            rest_pose: Vec::new(),
            lower_speed: 15f64.to_radians(),
            torque_slew_s: 0.05,
        }
    }

    /// The bounds that do not depend on the rate (the rig file's, checked again here).
    pub fn validate(&self) -> Result<(), String> {
        let within = |name: &str, v: f64, hi: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(format!(
                    "safety.{name}: must be in (0, {hi}] {unit}, got {v}"
                ))
            }
        };
        within("stop_ramp_s", self.stop_ramp_s, 5.0, "s")?;
        within(
            "max_following_error_deg",
            self.max_following_error.to_degrees(),
            45.0,
            "degrees",
        )?;
        within(
            "lower_speed_dps",
            self.lower_speed.to_degrees(),
            30.0,
            "°/s",
        )?;
        within("torque_slew_ms", self.torque_slew_s * 1e3, 1000.0, "ms")?;
        within("watchdog_ms", self.watchdog_s * 1e3, 200.0, "ms")?;
        if !(self.soft_margin.is_finite() && self.soft_margin >= 0.0) {
            return Err("safety.soft_margin_deg: must be >= 0".into());
        }
        if !(self.hold_kp >= 0.0 && self.hold_kd >= 0.0) {
            return Err("safety.hold_kp, hold_kd: must be >= 0".into());
        }
        if !(1..=200).contains(&self.comm_loss_ms) {
            return Err(format!(
                "safety.comm_loss_ms: must be 1..200 ms (0 would let a motor keep its torque when \
                 the host dies), got {}",
                self.comm_loss_ms
            ));
        }
        if self.watchdog_s * 1e3 >= self.comm_loss_ms as f64 {
            return Err(format!(
                "safety.watchdog_ms: must be below comm_loss_ms ({} ms), got {}",
                self.comm_loss_ms,
                self.watchdog_s * 1e3
            ));
        }
        if self.overrun_streak == 0 {
            return Err("safety.overrun_streak: must be at least 1".into());
        }
        if self.rest_pose.iter().any(|v| !v.is_finite()) {
            return Err("safety.rest_pose_deg: must be finite".into());
        }
        Ok(())
    }

    /// The bounds in ticks at `rate_hz`.
    pub fn validate_rate(&self, rate_hz: f64) -> Result<(), String> {
        let tick_ms = 1e3 / rate_hz;
        if (self.comm_loss_ms as f64) < 3.0 * tick_ms {
            return Err(format!(
                "safety.comm_loss_ms: must be at least 3 ticks ({:.1} ms at {rate_hz} Hz), got {}",
                3.0 * tick_ms,
                self.comm_loss_ms
            ));
        }
        if self.watchdog_s * 1e3 < 2.0 * tick_ms - 1e-9 {
            return Err(format!(
                "safety.watchdog_ms: must be at least 2 ticks ({:.1} ms at {rate_hz} Hz), got {}",
                2.0 * tick_ms,
                self.watchdog_s * 1e3
            ));
        }
        if self.torque_slew_s * 1e3 < 2.0 * tick_ms - 1e-9 {
            return Err(format!(
                "safety.torque_slew_ms: must be at least 2 ticks ({:.1} ms at {rate_hz} Hz)",
                2.0 * tick_ms
            ));
        }
        if self.overrun_streak as f64 > 0.5 * rate_hz {
            return Err(format!(
                "safety.overrun_streak: at most half a second of ticks ({} at {rate_hz} Hz), got {}",
                (0.5 * rate_hz).floor(),
                self.overrun_streak
            ));
        }
        Ok(())
    }
}

/// What one motor answered at start-up.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Probe {
    /// It answered on `0x140 + id` (the old protocol).
    pub old_protocol: bool,
    pub status: Option<Status1>,
    /// The 0x92 angle, 0.01°.
    pub angle: Option<i32>,
}

/// The problems that forbid a start, one line each (empty: the start may go on).
pub fn start_problems(motors: &[MotorConfig], limits: &[Limits], probes: &[Probe]) -> Vec<String> {
    let mut out = Vec::new();
    for (m, (cfg, p)) in motors.iter().zip(probes).enumerate() {
        let who = format!(
            "motor {} (joint {}, CAN id {})",
            m + 1,
            cfg.joint + 1,
            cfg.can_id
        );
        if p.old_protocol {
            out.push(format!(
                "{who}: speaks the old RMD protocol (V1.6x, replies on 0x{:03X}); aanexo needs \
                 the V3 protocol (MC-X driver board, replies on 0x{:03X})",
                0x140 + cfg.can_id as u16,
                0x240 + cfg.can_id as u16
            ));
            continue;
        }
        let (Some(s), Some(a)) = (p.status, p.angle) else {
            out.push(format!("{who}: does not answer (0x9A status, 0x92 angle)"));
            continue;
        };
        if s.errors != 0 {
            out.push(format!(
                "{who}: reports {}",
                error_names(s.errors).join(", ")
            ));
        }
        let q = cfg.joint_angle(a as f64 * 0.01);
        let l = &limits[cfg.joint];
        if !(l.lower..=l.upper).contains(&q) {
            out.push(format!(
                "{who}: reads {:.2}° at the joint, outside its limits [{:.1}°, {:.1}°] (check \
                 zero_deg and direction in the rig file)",
                q.to_degrees(),
                l.lower.to_degrees(),
                l.upper.to_degrees()
            ));
        }
    }
    out
}

/// What the supervisor needs to see each tick.
pub struct Observation<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub q_des: &'a [f64],
    /// The controller's torque (after its own limits).
    pub tau: &'a [f64],
    /// The controller model's gravity torque `g(q)` at the measured pose (the controlled
    /// stop's compensation, and which way a joint sags).
    pub gravity: &'a [f64],
    /// The torque each joint's motor reports it makes (its last reply's current, N·m): a sag
    /// is a load overpowering a motor that pushes back, not a motor that makes no torque.
    pub tau_meas: &'a [f64],
    /// Per motor: how long its oldest unanswered request has waited (s; 0 if none).
    pub silent_s: &'a [f64],
    /// Per motor: the latest errorState bits.
    pub errors: &'a [u16],
    /// This tick missed its deadline.
    pub late: bool,
    /// Some motor still owed a reply when this tick began.
    pub stale: bool,
    /// The trajectory is over.
    pub end: bool,
}

#[derive(Clone, Debug)]
pub struct Supervisor {
    pub cfg: SafetyConfig,
    state: State,
    cause: Cause,
    limits: Vec<Limits>,
    tau_limit: Vec<f64>,
    /// N·m/s per joint.
    slew: Vec<f64>,
    period: f64,
    overruns: u32,
    stale_ticks: u32,
    requested: Cause,
    user_stops: u32,
    torque_sent: bool,
    // The controlled stop.
    phase: StopPhase,
    stop_t0: f64,
    ramp_t0: f64,
    budget: f64,
    rest: Vec<f64>,
    r: Vec<f64>,
    rd: Vec<f64>,
    integral: Vec<f64>,
    seed_integral: bool,
    tau_mean: Vec<f64>,
    last_tau: Vec<f64>,
    last_t: f64,
    slew_bits: u32,
    excitation: bool,
}

impl Supervisor {
    /// `limits` and `tau_limit` per joint (the model's, the motors' and the subject's, the
    /// tightest of each), `slew` per joint (N·m/s), `period` the tick (s).
    pub fn new(
        cfg: SafetyConfig,
        limits: Vec<Limits>,
        tau_limit: Vec<f64>,
        slew: Vec<f64>,
        period: f64,
    ) -> Result<Supervisor, String> {
        cfg.validate()?;
        let n = limits.len();
        if tau_limit.len() != n || slew.len() != n {
            return Err(format!(
                "supervisor: expected {n} torque limits and slew rates"
            ));
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(format!("supervisor: the tick must be > 0 s, got {period}"));
        }
        let rest = if cfg.rest_pose.is_empty() {
            limits
                .iter()
                .map(|l| 0f64.clamp(l.lower + cfg.soft_margin, l.upper - cfg.soft_margin))
                .collect()
        } else if cfg.rest_pose.len() == n {
            cfg.rest_pose.clone()
        } else {
            return Err(format!(
                "safety.rest_pose_deg: expected {n} values (one per joint), got {}",
                cfg.rest_pose.len()
            ));
        };
        for (j, (&r, l)) in rest.iter().zip(&limits).enumerate() {
            let (lo, hi) = (l.lower + cfg.soft_margin, l.upper - cfg.soft_margin);
            if !(lo <= hi && (lo..=hi).contains(&r)) {
                return Err(format!(
                    "safety.rest_pose_deg: joint {}: {:.2}° is outside its soft limits [{:.2}°, {:.2}°]",
                    j + 1,
                    r.to_degrees(),
                    lo.to_degrees(),
                    hi.to_degrees()
                ));
            }
        }
        if slew.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err("supervisor: slew rates must be > 0".into());
        }
        Ok(Supervisor {
            cfg,
            state: State::Enable,
            cause: Cause::None,
            limits,
            tau_limit,
            slew,
            period,
            overruns: 0,
            stale_ticks: 0,
            requested: Cause::None,
            user_stops: 0,
            torque_sent: false,
            phase: StopPhase::None,
            stop_t0: 0.0,
            ramp_t0: 0.0,
            budget: 0.0,
            rest,
            r: vec![0.0; n],
            rd: vec![0.0; n],
            integral: vec![0.0; n],
            seed_integral: false,
            excitation: false,
            tau_mean: vec![0.0; n],
            last_tau: vec![0.0; n],
            last_t: f64::NAN,
            slew_bits: 0,
        })
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// The cause of the stop (`None` while running).
    pub fn cause(&self) -> Cause {
        self.cause
    }

    pub fn phase(&self) -> StopPhase {
        self.phase
    }

    /// The joint limits in force (the tightest of the model's and the subject's).
    pub fn limits(&self) -> &[Limits] {
        &self.limits
    }

    /// The torque limits in force, N·m per joint.
    pub fn torque_limits(&self) -> &[f64] {
        &self.tau_limit
    }

    /// The rest pose the controlled stop lowers the limb to (rad).
    pub fn rest_pose(&self) -> &[f64] {
        &self.rest
    }

    /// The controlled stop's reference (rad), while stopping.
    pub fn stop_reference(&self) -> &[f64] {
        &self.r
    }

    /// The joints whose torque the slew limit held back this tick (bit `j`).
    pub fn slew_bits(&self) -> u32 {
        self.slew_bits
    }

    /// The runtime has sent torque commands: from now on a stop is a controlled one.
    pub fn torque_sent(&mut self) {
        self.torque_sent = true;
    }

    pub fn has_sent_torque(&self) -> bool {
        self.torque_sent
    }

    /// The lead-in is done: the scenario's trajectory runs.
    pub fn enabled(&mut self) {
        if self.state == State::Enable {
            self.state = State::Run;
        }
    }

    /// A stop from outside the tick (a signal, a key, an exception); acted on at the next tick.
    /// A second user stop makes the controlled stop category 0; a first one during a stop that
    /// had another cause lets that stop go on.
    pub fn request(&mut self, cause: Cause) {
        let cause = if cause == Cause::UserStop && self.user_stops > 0 {
            Cause::SecondInterrupt
        } else {
            if cause == Cause::UserStop {
                self.user_stops += 1;
            }
            cause
        };
        // A first Ctrl-C while another controlled stop lowers the arm changes nothing: the stop
        // goes on (a second one cuts the torque).
        if cause == Cause::UserStop && self.state == State::Stopping {
            return;
        }
        if self.requested == Cause::None || cause.category() < self.requested.category() {
            self.requested = cause;
        }
    }

    /// Category 0 now, from a check outside the supervisor (the host stall, the encoders, the
    /// output guard); the first cause stays.
    pub fn fault(&mut self, cause: Cause) {
        if self.state != State::Off {
            self.state = State::Off;
            self.cause = cause;
            self.phase = StopPhase::None;
        }
    }

    /// Stop now, with this cause (category 0, or any stop before torque was sent: at once).
    fn trip(&mut self, cause: Cause, o: &Observation) {
        if cause.category() == 0 || !self.torque_sent {
            self.fault(cause);
        } else if matches!(self.state, State::Enable | State::Run) {
            self.state = State::Stopping;
            self.cause = cause;
            self.begin_stop(o);
        }
    }

    fn begin_stop(&mut self, o: &Observation) {
        self.phase = StopPhase::Lower;
        self.stop_t0 = o.t;
        self.seed_integral = true;
        let mut longest: f64 = 0.0;
        for j in 0..self.r.len() {
            self.r[j] = o.q[j];
            self.rd[j] = if o.qd[j].is_finite() { o.qd[j] } else { 0.0 };
            self.integral[j] = 0.0;
            let v = self.rd[j].abs();
            // Decelerate, come back over the distance covered, then move at the lowering speed.
            let brake = v / STOP_DECEL;
            let overshoot = v * v / (2.0 * STOP_DECEL);
            let d = (self.rest[j] - o.q[j]).abs() + 2.0 * overshoot;
            longest =
                longest.max(brake + d / self.cfg.lower_speed + self.cfg.lower_speed / STOP_DECEL);
        }
        self.budget = longest + self.cfg.stop_ramp_s + STOP_SLACK_S;
    }

    /// The category-0 condition of this tick, if any.
    fn category0(&self, o: &Observation) -> Option<Cause> {
        for (m, &s) in o.silent_s.iter().enumerate() {
            if s > self.cfg.watchdog_s {
                return Some(Cause::LostFeedback(m));
            }
        }
        for (m, &e) in o.errors.iter().enumerate() {
            if e != 0 {
                return Some(Cause::MotorError(m, e));
            }
        }
        let stopping = self.state == State::Stopping;
        for j in 0..o.q.len() {
            if !(o.q[j].is_finite() && o.qd[j].is_finite() && o.tau[j].is_finite()) {
                return Some(Cause::NonFinite(j));
            }
            if o.q[j] < self.limits[j].lower || o.q[j] > self.limits[j].upper {
                return Some(Cause::HardLimit(j));
            }
            // Beyond the bound toward the rest pose is a sag: lowered (category 1), not dropped.
            if stopping {
                let off = (o.q[j] - self.r[j]).abs() > self.cfg.max_following_error;
                // While the stop's reference still moves away from the rest pose (it started
                // at the joint's estimated velocity), a joint behind it is not sagging: a jumped
                // encoder or a joint that does not follow, not an arm to be driven after it.
                let receding = self.rd[j] * (self.rest[j] - self.r[j]) < 0.0;
                if off && (receding || !self.sagging(j, o, self.r[j])) {
                    return Some(Cause::StopNotFollowing(j));
                }
            } else if (o.q[j] - o.q_des[j]).abs() > self.cfg.max_following_error
                && !self.sagging(j, o, o.q_des[j])
            {
                return Some(Cause::FollowingError(j));
            }
        }
        if stopping && o.t - self.stop_t0 > self.budget {
            return Some(Cause::StopTimeout);
        }
        None
    }

    /// The trajectory is an excitation for identification: the controller's torque must stay
    /// within [`EXCITATION_TORQUE_SHARE`] of each joint's limit.
    pub fn set_excitation(&mut self, on: bool) {
        self.excitation = on;
    }

    /// Whether joint `j`'s deviation from its reference `r` is a sag: it lies between `r` and
    /// the rest pose, or it went the way the model's gravity pulls it on a joint that carries
    /// weight ([`SAG_GRAVITY_SHARE`]), and its motor reports a torque pushing it back toward
    /// `r`. A joint held or jammed (the reference leaves it toward rest), pushed up, driven away
    /// from the rest pose against gravity, or whose motor makes no torque (switched off, or
    /// failed) is not sagging.
    fn sagging(&self, j: usize, o: &Observation, r: f64) -> bool {
        let (q, rest, g) = (o.q[j], self.rest[j], o.gravity[j]);
        let toward_rest = (q - r) * (rest - r) > 0.0 && (q - rest) * (r - rest) >= 0.0;
        let weighted = g.abs() > SAG_GRAVITY_SHARE * self.tau_limit[j];
        let resisted = o.tau_meas[j] * (r - q) > 0.0;
        resisted && (toward_rest || (weighted && (q - r) * g < 0.0))
    }

    /// The category-1 condition of this tick, if any.
    fn category1(&mut self, o: &Observation) -> Option<Cause> {
        self.overruns = if o.late { self.overruns + 1 } else { 0 };
        if self.overruns >= self.cfg.overrun_streak {
            return Some(Cause::OverrunStreak);
        }
        self.stale_ticks = if o.stale { self.stale_ticks + 1 } else { 0 };
        if self.stale_ticks >= self.cfg.overrun_streak {
            return Some(Cause::LateReplies);
        }
        for j in 0..o.q.len() {
            let l = &self.limits[j];
            let m = self.cfg.soft_margin;
            if o.q[j] < l.lower + m || o.q[j] > l.upper - m {
                return Some(Cause::SoftLimit(j));
            }
            if o.qd[j].abs() > l.velocity {
                return Some(Cause::VelocityLimit(j));
            }
            if self.excitation && o.tau[j].abs() > EXCITATION_TORQUE_SHARE * self.tau_limit[j] {
                return Some(Cause::ExcitationTorque(j));
            }
            if (o.q[j] - o.q_des[j]).abs() > self.cfg.max_following_error {
                return Some(Cause::Sagging(j)); // a sag (category 0 otherwise)
            }
        }
        o.end.then_some(Cause::EndOfTrajectory)
    }

    /// Check this tick and write the torque the motors get into `out`.
    pub fn step(&mut self, o: &Observation, out: &mut [f64]) -> State {
        self.update(o);
        self.command(o, out)
    }

    /// The state transitions of this tick (the first half of [`Supervisor::step`]).
    pub fn update(&mut self, o: &Observation) -> State {
        if self.state != State::Off {
            let requested = std::mem::replace(&mut self.requested, Cause::None);
            if requested != Cause::None {
                self.trip(requested, o);
            }
        }
        if self.state != State::Off {
            if let Some(c) = self.category0(o) {
                self.trip(c, o);
            }
        }
        if matches!(self.state, State::Enable | State::Run) {
            if let Some(c) = self.category1(o) {
                self.trip(c, o);
            }
        }
        self.state
    }

    /// Move the stop's reference one tick toward the rest pose: bounded deceleration and
    /// speed. Returns whether every joint's reference has arrived.
    fn advance_reference(&mut self, dt: f64) -> bool {
        let v_max = self.cfg.lower_speed;
        let dv = STOP_DECEL * dt;
        let mut arrived = true;
        for j in 0..self.r.len() {
            let d = self.rest[j] - self.r[j];
            if d.abs() <= (self.rd[j].abs() * dt).max(1e-9) && self.rd[j].abs() <= 2.0 * dv {
                self.r[j] = self.rest[j];
                self.rd[j] = 0.0;
                continue;
            }
            arrived = false;
            let goal = d.signum() * v_max.min((2.0 * STOP_DECEL * d.abs()).sqrt());
            self.rd[j] += (goal - self.rd[j]).clamp(-dv, dv);
            self.r[j] += self.rd[j] * dt;
            // Never beyond the joint's range, whatever speed the stop began at.
            let (lo, hi) = (self.limits[j].lower, self.limits[j].upper);
            if self.r[j] < lo || self.r[j] > hi {
                self.r[j] = self.r[j].clamp(lo, hi);
                self.rd[j] = 0.0;
            }
        }
        arrived
    }

    /// The torque the motors get in the present state (the second half of
    /// [`Supervisor::step`]).
    pub fn command(&mut self, o: &Observation, out: &mut [f64]) -> State {
        let gravity = o.gravity;
        let n = out.len();
        let dt = if self.last_t.is_finite() {
            (o.t - self.last_t).max(0.0)
        } else {
            self.period
        };
        self.last_t = o.t;
        match self.state {
            State::Enable | State::Run => {
                for j in 0..n {
                    out[j] = o.tau[j].clamp(-self.tau_limit[j], self.tau_limit[j]);
                }
            }
            State::Stopping => {
                if self.phase == StopPhase::Lower {
                    let arrived = self.advance_reference(dt);
                    let tol = REST_TOLERANCE_DEG.to_radians();
                    let still = REST_SPEED_DPS.to_radians();
                    let at_rest = (0..n)
                        .all(|j| (o.q[j] - self.rest[j]).abs() <= tol && o.qd[j].abs() <= still);
                    if arrived && at_rest {
                        self.phase = StopPhase::Ramp;
                        self.ramp_t0 = o.t;
                    }
                }
                let s = match self.phase {
                    StopPhase::Ramp => {
                        (1.0 - (o.t - self.ramp_t0) / self.cfg.stop_ramp_s).clamp(0.0, 1.0)
                    }
                    _ => 1.0,
                };
                let (kp, kd) = (self.cfg.hold_kp, self.cfg.hold_kd);
                let seed = std::mem::take(&mut self.seed_integral);
                // A stop for an arm heavier than the model starts from all the support the
                // integral may give: what the controller gave was needed, not spent on motion.
                let heavy = matches!(self.cause, Cause::Sagging(_) | Cause::ExcitationTorque(_));
                let share = if heavy { INTEGRAL_SHARE } else { SEED_SHARE };
                for j in 0..n {
                    let lim = self.tau_limit[j];
                    let e = self.r[j] - o.q[j];
                    let cap = INTEGRAL_SHARE * lim;
                    if seed {
                        // Bumpless: the support the controller gave beyond the model's gravity
                        // (the model's error, a disturbance, the person) carries on.
                        let pd = kp * e + kd * (self.rd[j] - o.qd[j]);
                        let seed = share * lim;
                        self.integral[j] = (self.tau_mean[j] - gravity[j] - pd).clamp(-seed, seed);
                    }
                    if self.phase == StopPhase::Lower {
                        self.integral[j] = (self.integral[j] + kp * e * dt).clamp(-cap, cap);
                    }
                    let law = gravity[j] + kp * e + kd * (self.rd[j] - o.qd[j]) + self.integral[j];
                    out[j] = s * law.clamp(-lim, lim);
                }
            }
            State::Off => out.fill(0.0),
        }
        self.slew_bits = 0;
        let moved = RAMP_RELEASE_DEG.to_radians();
        if self.phase == StopPhase::Ramp && (0..n).any(|j| (o.q[j] - self.rest[j]).abs() > moved) {
            self.state = State::Off;
            self.phase = StopPhase::None;
        }
        if self.state != State::Off {
            for j in 0..n {
                let step = self.slew[j] * dt;
                let prev = self.last_tau[j];
                let want = out[j];
                out[j] = prev + (want - prev).clamp(-step, step);
                if (want - out[j]).abs() > 1e-12 {
                    self.slew_bits |= 1 << j;
                }
            }
            if self.state == State::Stopping
                && self.phase == StopPhase::Ramp
                && (o.t - self.ramp_t0) >= self.cfg.stop_ramp_s
                && out.iter().all(|&v| v == 0.0)
            {
                self.state = State::Off;
                self.phase = StopPhase::None;
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            let j = out.iter().position(|v| !v.is_finite()).unwrap_or(0);
            self.fault(Cause::NonFinite(j));
            out.fill(0.0);
        }
        if self.state == State::Off {
            out.fill(0.0);
        }
        let a = dt / (TORQUE_MEAN_S + dt);
        for (m, &v) in self.tau_mean.iter_mut().zip(out.iter()) {
            *m += a * (v - *m);
        }
        self.last_tau.copy_from_slice(out);
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.004;

    fn lim() -> Limits {
        Limits {
            lower: -1.0,
            upper: 2.0,
            velocity: 1.0,
            effort: 9.0,
        }
    }

    fn sup() -> Supervisor {
        let cfg = SafetyConfig {
            soft_margin: 0.1,
            max_following_error: 0.3,
            overrun_streak: 3,
            ..SafetyConfig::defaults()
        };
        let mut s = Supervisor::new(cfg, vec![lim(); 2], vec![9.0; 2], vec![180.0; 2], DT).unwrap();
        s.torque_sent();
        s
    }

    struct Obs {
        q: [f64; 2],
        qd: [f64; 2],
        tau: [f64; 2],
        silent: [f64; 2],
        errors: [u16; 2],
        late: bool,
        end: bool,
    }

    type Fault = fn(&mut Obs);

    fn obs() -> Obs {
        Obs {
            q: [0.5, 0.5],
            qd: [0.0; 2],
            tau: [0.5, 0.6],
            silent: [0.0; 2],
            errors: [0; 2],
            late: false,
            end: false,
        }
    }

    fn step_g(s: &mut Supervisor, t: f64, o: &Obs, g: [f64; 2]) -> ([f64; 2], State) {
        let mut out = [0.0; 2];
        let ob = Observation {
            t,
            q: &o.q,
            qd: &o.qd,
            q_des: &o.q,
            tau: &o.tau,
            gravity: &g,
            tau_meas: &o.tau,
            silent_s: &o.silent,
            errors: &o.errors,
            late: o.late,
            stale: false,
            end: o.end,
        };
        let st = s.step(&ob, &mut out);
        (out, st)
    }

    fn step(s: &mut Supervisor, t: f64, o: &Obs) -> ([f64; 2], State) {
        step_g(s, t, o, [0.0; 2])
    }

    #[test]
    fn an_excitation_stops_before_the_torque_limit() {
        // 7.5 N·m on a 9 N·m joint: fine in a session, a controlled stop in an excitation.
        let o = Obs {
            tau: [0.5, 7.5],
            ..obs()
        };
        let mut plain = sup();
        assert_eq!(step(&mut plain, 0.0, &o).1, State::Enable);
        let mut exc = sup();
        exc.set_excitation(true);
        assert_eq!(step(&mut exc, 0.0, &obs()).1, State::Enable); // 0.6 N·m: fine
        assert_eq!(step(&mut exc, DT, &o).1, State::Stopping);
        assert_eq!(exc.cause(), Cause::ExcitationTorque(1));
        assert_eq!(exc.cause().category(), 1);
        let (code, index) = exc.cause().code();
        assert_eq!(
            Cause::from_code(code, index),
            Some(Cause::ExcitationTorque(1))
        );
        assert!(exc
            .cause()
            .describe()
            .contains("joint 2 needed more than 80 %"));
    }

    #[test]
    fn category0_cuts_torque_at_once() {
        let cases: [(Fault, Cause); 5] = [
            (|o| o.silent[1] = 0.021, Cause::LostFeedback(1)),
            (|o| o.errors[0] = 0x0010, Cause::MotorError(0, 0x0010)),
            (|o| o.q[1] = 2.01, Cause::HardLimit(1)),
            (|o| o.tau[0] = f64::NAN, Cause::NonFinite(0)),
            (|o| o.qd[0] = f64::INFINITY, Cause::NonFinite(0)),
        ];
        for (fault, cause) in cases {
            let mut s = sup();
            s.enabled();
            let mut o = obs();
            assert_eq!(step(&mut s, 0.0, &o), ([0.5, 0.6], State::Run));
            fault(&mut o);
            assert_eq!(step(&mut s, DT, &o), ([0.0, 0.0], State::Off));
            assert_eq!(s.cause(), cause);
            assert_eq!(cause.category(), 0);
            let (c, i) = cause.code();
            assert_eq!(Cause::from_code(c, i), Some(cause));
        }
        // A reply late by less than the watchdog is not a lost motor.
        let mut s = sup();
        let mut o = obs();
        o.silent = [0.019, 0.019];
        assert_eq!(step(&mut s, 0.0, &o).1, State::Enable);
        // Every cause reads back from its code.
        for c in [
            Cause::Terminate(SIGHUP),
            Cause::LogFailure,
            Cause::HostStall(153),
            Cause::EncoderMismatch(3),
            Cause::StopNotFollowing(2),
            Cause::StopTimeout,
            Cause::Guard(1, GuardKind::Slew),
            Cause::BrakeLocked(0),
            Cause::LateReplies,
            Cause::EncoderFrozen(2),
            Cause::NoFineAngle(1),
            Cause::PoseMoved(3),
            Cause::Sagging(2),
        ] {
            let (code, i) = c.code();
            assert_eq!(Cause::from_code(code, i), Some(c));
            assert!(!c.describe().is_empty());
        }
    }

    #[test]
    fn the_slew_limit_binds_in_every_state_and_says_so() {
        let mut s = sup();
        let mut o = obs();
        o.tau = [9.0, 0.1];
        // From zero torque: 180 N·m/s is 0.72 N·m a tick.
        let (tau, _) = step(&mut s, 0.0, &o);
        assert!((tau[0] - 0.72).abs() < 1e-12 && tau[1] == 0.1, "{tau:?}");
        assert_eq!(s.slew_bits(), 1);
        o.tau = [-9.0, 0.1];
        let (tau2, _) = step(&mut s, DT, &o);
        assert!((tau2[0] - 0.0).abs() < 1e-12, "{tau2:?}");
        assert_eq!(s.slew_bits(), 1);
        o.tau = [tau2[0], 0.1];
        step(&mut s, 2.0 * DT, &o);
        assert_eq!(s.slew_bits(), 0);
    }

    /// One tick of [`lower_arm`]: t, q, qd, τ, state, phase.
    type ArmRow = (f64, [f64; 2], [f64; 2], [f64; 2], State, StopPhase);

    /// A raised arm on two joints: `I q̈ = τ − G sin q − b q̇`, the supervisor's gravity off by
    /// `model_error` (×). Returns per tick (t, q, qd, τ, state, phase).
    fn lower_arm(
        s: &mut Supervisor,
        q0: [f64; 2],
        qd0: [f64; 2],
        model_error: f64,
        chatter: bool,
        stop_at: f64,
    ) -> Vec<ArmRow> {
        let (inertia, big_g, b) = (0.06, 3.0, 0.05);
        let mut q = q0;
        let mut qd = qd0;
        let mut rows = Vec::new();
        let mut k = 0;
        loop {
            let t = k as f64 * DT;
            let g = [big_g * q[0].sin(), big_g * q[1].sin()];
            let mut o = obs();
            o.q = q;
            o.qd = qd;
            // The tracking controller: gravity and, with `chatter`, ±4 N·m a tick just before
            // the stop (it starts from a chattering extreme).
            let chattering = chatter && t >= stop_at - 2.5 * DT;
            let c = if chattering && k % 2 == 0 {
                4.0
            } else if chattering {
                -4.0
            } else {
                0.0
            };
            o.tau = [g[0] + c, g[1] - c];
            o.end = t >= stop_at;
            let (tau, st) = step_g(s, t, &o, [model_error * g[0], model_error * g[1]]);
            rows.push((t, q, qd, tau, st, s.phase()));
            if st == State::Off {
                break;
            }
            for _ in 0..8 {
                let h = DT / 8.0;
                for j in 0..2 {
                    let acc = (tau[j] - big_g * q[j].sin() - b * qd[j]) / inertia;
                    qd[j] += h * acc;
                    q[j] += h * qd[j];
                }
            }
            k += 1;
            assert!(k < 20_000, "the stop never ended");
        }
        rows
    }

    #[test]
    fn the_controlled_stop_lowers_a_raised_arm_before_it_lets_go() {
        for (model_error, chatter) in [(1.0, false), (1.2, true), (0.7, true)] {
            let mut s = sup();
            s.enabled();
            let rows = lower_arm(&mut s, [1.3, -0.6], [0.2, -0.1], model_error, chatter, 0.5);
            assert_eq!(s.cause(), Cause::EndOfTrajectory, "{model_error}");
            let rest = s.rest_pose().to_vec();
            assert_eq!(rest, vec![0.0, 0.0]);
            let first_stop = rows.iter().position(|r| r.4 == State::Stopping).unwrap();
            let slow = 15f64.to_radians();
            for (k, (t, q, qd, tau, _, phase)) in rows.iter().enumerate().skip(first_stop) {
                for j in 0..2 {
                    // Never faster than the lowering speed once the first deceleration is done
                    // (the arm starts at 0.2 rad/s, under it), with a margin for the law's lag.
                    // Right after the switch the law takes up the chattering torque and, with
                    // the model's gravity 30 % off, the limb sags until the integral has it.
                    let bound = if *t < rows[first_stop].0 + 0.5 {
                        2.0 * slow
                    } else {
                        1.3 * slow + 0.02
                    };
                    assert!(
                        qd[j].abs() <= bound,
                        "{model_error}: joint {j} at {t}: {}",
                        qd[j]
                    );
                    // The torque only falls away at the rest pose.
                    if *phase != StopPhase::Ramp && k > first_stop + 50 {
                        assert!(tau[j].abs() > 0.0 || q[j].abs() < 0.05);
                    }
                    if *phase == StopPhase::Ramp {
                        assert!(
                            (q[j] - rest[j]).abs() <= 2.5f64.to_radians(),
                            "{model_error}: {q:?}"
                        );
                    }
                }
            }
            // Each step within the slew limit, and the last torque is zero, at rest.
            for w in rows.windows(2) {
                for j in 0..2 {
                    assert!((w[1].3[j] - w[0].3[j]).abs() <= 180.0 * DT + 1e-9);
                }
            }
            let last = rows.last().unwrap();
            assert_eq!(last.3, [0.0, 0.0]);
            assert!(
                last.1
                    .iter()
                    .all(|q| q.abs() <= REST_TOLERANCE_DEG.to_radians() + 0.01),
                "{:?}",
                last.1
            );
            // Within the budget: 1.4 rad at 15°/s is 5.3 s, plus the ramp.
            let took = last.0 - rows[first_stop].0;
            assert!(took < 5.35 + 1.0 + 2.0, "{took}");
        }
    }

    /// One tracking tick of joint 0 at `q` against `q_des` (joint 1 on its reference), the
    /// model's gravity `g` on joint 0, its motor making `made` N·m toward `q_des`; the cause
    /// and state after it.
    fn track_making(q: f64, q_des: f64, g: f64, made: f64) -> (Cause, State) {
        let mut s = sup();
        s.enabled();
        let (q, q_des, z) = ([q, 0.5], [q_des, 0.5], [0.0; 2]);
        let tau = [2.0 * (q_des[0] - q[0]).signum(), 0.6];
        let meas = [made * (q_des[0] - q[0]).signum(), 0.6];
        let ob = Observation {
            t: 0.0,
            q: &q,
            qd: &z,
            q_des: &q_des,
            tau: &tau,
            gravity: &[g, 0.0],
            tau_meas: &meas,
            silent_s: &z,
            errors: &[0; 2],
            late: false,
            stale: false,
            end: false,
        };
        let st = s.step(&ob, &mut [0.0; 2]);
        (s.cause(), st)
    }

    fn track(q: f64, q_des: f64, g: f64) -> (Cause, State) {
        track_making(q, q_des, g, 2.0)
    }

    #[test]
    fn a_following_error_that_is_a_sag_is_lowered_not_dropped() {
        // The rest pose is 0 and the bound 0.3 rad. Below the reference, toward rest: a sag
        // (a category-1 stop lowers the arm), with or without the model's gravity.
        for g in [0.0, 2.0] {
            assert_eq!(track(0.5, 0.9, g), (Cause::Sagging(0), State::Stopping));
        }
        // Past the rest pose: a sag only the way the model's gravity pulls the joint (g > 0
        // holds it up, so gravity pulls q down), and only on a joint that carries weight.
        assert_eq!(track(-0.2, 0.2, 2.0), (Cause::Sagging(0), State::Stopping));
        assert_eq!(
            track(-0.2, 0.2, -2.0),
            (Cause::FollowingError(0), State::Off)
        );
        assert_eq!(
            track(-0.2, 0.2, 0.3),
            (Cause::FollowingError(0), State::Off)
        );
        // Above the reference, away from rest (pushed up, or driven away): category 0.
        assert_eq!(track(0.9, 0.5, 0.0), (Cause::FollowingError(0), State::Off));
        assert_eq!(track(0.9, 0.5, -2.0), (Cause::Sagging(0), State::Stopping));
        // A motor that makes no torque (switched itself off, failed) or pushes the wrong way
        // is no load overpowering it: category 0.
        for made in [0.0, -2.0] {
            assert_eq!(
                track_making(0.5, 0.9, 2.0, made),
                (Cause::FollowingError(0), State::Off)
            );
        }
        assert_eq!(Cause::Sagging(1).category(), 1);
    }

    #[test]
    fn a_stop_whose_arm_sags_ahead_of_its_reference_goes_on() {
        // The stop begins at 1.5 rad; the arm then falls 0.5 rad ahead of the reference, toward
        // rest: the stop goes on (it is lowering), where a held arm would be category 0.
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        o.q = [1.5, 0.0];
        step(&mut s, 0.0, &o);
        o.end = true;
        step(&mut s, DT, &o);
        assert_eq!(s.state(), State::Stopping);
        o.q = [1.0, 0.0];
        for k in 2..50 {
            step(&mut s, k as f64 * DT, &o);
        }
        assert_eq!(
            (s.state(), s.cause()),
            (State::Stopping, Cause::EndOfTrajectory)
        );
    }

    #[test]
    fn a_stop_that_cannot_be_followed_or_overruns_its_budget_is_category0() {
        // The joint does not move (held by the person, jammed): the reference leaves it.
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        o.q = [1.5, 0.0];
        step(&mut s, 0.0, &o);
        o.end = true;
        let mut k = 1;
        let st = loop {
            let (_, st) = step(&mut s, k as f64 * DT, &o);
            if st == State::Off {
                break st;
            }
            k += 1;
            assert!(k < 5000);
        };
        assert_eq!(st, State::Off);
        assert_eq!(s.cause(), Cause::StopNotFollowing(0));
        // With a wide following bound the budget runs out instead.
        let cfg = SafetyConfig {
            max_following_error: 45f64.to_radians(),
            ..SafetyConfig::defaults()
        };
        let mut s = Supervisor::new(cfg, vec![lim(); 2], vec![9.0; 2], vec![180.0; 2], DT).unwrap();
        s.torque_sent();
        s.enabled();
        let mut o = obs();
        o.q = [0.5, 0.0];
        o.end = true;
        let mut k = 0;
        while step(&mut s, k as f64 * DT, &o).1 != State::Off {
            k += 1;
            assert!(k < 10_000);
        }
        assert_eq!(s.cause(), Cause::StopTimeout);
        let t = k as f64 * DT;
        // 0.5 rad at 15°/s (1.9 s) + the ramp (1 s) + 2 s, and a little for the deceleration.
        assert!(t > 4.9 && t < 5.2, "{t}");
    }

    #[test]
    fn soft_limits_velocity_limits_and_overruns_are_controlled_stops() {
        let cases: [(Fault, Cause); 3] = [
            (|o| o.q[0] = 1.95, Cause::SoftLimit(0)),
            (|o| o.qd[1] = -1.5, Cause::VelocityLimit(1)),
            (|o| o.late = true, Cause::OverrunStreak),
        ];
        for (fault, cause) in cases {
            let mut s = sup();
            s.enabled();
            let mut o = obs();
            step(&mut s, 0.0, &o);
            fault(&mut o);
            let mut k = 1;
            while step(&mut s, k as f64 * DT, &o).1 != State::Stopping {
                k += 1;
                assert!(k < 10, "{cause:?}");
            }
            assert_eq!(s.cause(), cause);
            assert_eq!(cause.category(), 1);
        }
    }

    #[test]
    fn an_arm_moved_away_while_the_torque_ramps_out_is_let_go() {
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        o.q = [0.0, 0.0];
        o.end = true;
        let mut k = 0;
        while s.phase() != StopPhase::Ramp {
            step(&mut s, k as f64 * DT, &o);
            k += 1;
            assert!(k < 1000);
        }
        // Half-way through the ramp the person moves the resting forearm 6°.
        for _ in 0..125 {
            step(&mut s, k as f64 * DT, &o);
            k += 1;
        }
        o.q[1] = 6f64.to_radians();
        assert_eq!(step(&mut s, k as f64 * DT, &o), ([0.0, 0.0], State::Off));
        assert_eq!(s.cause(), Cause::EndOfTrajectory);
    }

    #[test]
    fn a_stop_before_any_torque_sends_none() {
        let cfg = SafetyConfig::defaults();
        let mut s = Supervisor::new(cfg, vec![lim(); 2], vec![9.0; 2], vec![180.0; 2], DT).unwrap();
        s.request(Cause::UserStop);
        let (tau, st) = step(&mut s, 0.0, &obs());
        assert_eq!((tau, st), ([0.0, 0.0], State::Off));
        assert_eq!(s.cause(), Cause::UserStop);
    }

    #[test]
    fn one_ctrl_c_during_another_stop_lets_it_go_on_a_second_cuts() {
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        step(&mut s, 0.0, &o);
        o.end = true;
        assert_eq!(step(&mut s, DT, &o).1, State::Stopping);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, 2.0 * DT, &o).1, State::Stopping);
        assert_eq!(s.cause(), Cause::EndOfTrajectory);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, 3.0 * DT, &o).1, State::Off);
        assert_eq!(s.cause(), Cause::SecondInterrupt);
    }

    #[test]
    fn a_second_interrupt_makes_the_stop_category0() {
        let mut s = sup();
        s.enabled();
        let o = obs();
        step(&mut s, 0.0, &o);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, DT, &o).1, State::Stopping);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, 2.0 * DT, &o), ([0.0, 0.0], State::Off));
        assert_eq!(s.cause(), Cause::SecondInterrupt);
        // An exception is category 0 from any state.
        let mut s = sup();
        s.request(Cause::Exception);
        assert_eq!(step(&mut s, 0.0, &o).1, State::Off);
    }

    #[test]
    fn settings_out_of_bounds_are_refused() {
        let d = SafetyConfig::defaults;
        for (bad, field) in [
            (
                SafetyConfig {
                    comm_loss_ms: 0,
                    ..d()
                },
                "comm_loss_ms",
            ),
            (
                SafetyConfig {
                    comm_loss_ms: u32::MAX,
                    ..d()
                },
                "comm_loss_ms",
            ),
            (
                SafetyConfig {
                    watchdog_s: 0.06,
                    ..d()
                },
                "watchdog_ms",
            ),
            (
                SafetyConfig {
                    stop_ramp_s: 1e9,
                    ..d()
                },
                "stop_ramp_s",
            ),
            (
                SafetyConfig {
                    max_following_error: 1e9,
                    ..d()
                },
                "max_following_error_deg",
            ),
            (
                SafetyConfig {
                    lower_speed: 1.0,
                    ..d()
                },
                "lower_speed_dps",
            ),
        ] {
            let e = bad.validate().unwrap_err();
            assert!(e.contains(field), "{e}");
        }
        assert!(d().validate_rate(250.0).is_ok());
        let e = SafetyConfig {
            comm_loss_ms: 10,
            watchdog_s: 0.009,
            ..d()
        }
        .validate_rate(250.0)
        .unwrap_err();
        assert!(e.contains("comm_loss_ms"), "{e}");
        let e = SafetyConfig {
            overrun_streak: 1_000_000,
            ..d()
        }
        .validate_rate(250.0)
        .unwrap_err();
        assert!(e.contains("overrun_streak"), "{e}");
        // A rest pose outside the soft limits.
        let cfg = SafetyConfig {
            rest_pose: vec![0.0, 1.98],
            soft_margin: 0.1,
            ..d()
        };
        let e = Supervisor::new(cfg, vec![lim(); 2], vec![9.0; 2], vec![180.0; 2], DT).unwrap_err();
        assert!(e.contains("joint 2"), "{e}");
    }

    #[test]
    fn start_problems_name_the_motor() {
        let lim = Limits {
            lower: -0.5,
            upper: 2.0,
            velocity: 1.0,
            effort: 9.0,
        };
        let motor = MotorConfig::x8_v2;
        let ok = Status1 {
            temperature: 30,
            brake_released: false,
            voltage: 480,
            errors: 0,
        };
        let motors = [motor(0), motor(1), motor(2), motor(3)];
        let probes = [
            Probe {
                status: Some(ok),
                angle: Some(1000),
                ..Probe::default()
            },
            Probe {
                old_protocol: true,
                ..Probe::default()
            },
            Probe::default(),
            Probe {
                status: Some(Status1 {
                    errors: 0x1000,
                    ..ok
                }),
                angle: Some(-9000),
                ..Probe::default()
            },
        ];
        let p = start_problems(&motors, &[lim; 4], &probes);
        assert_eq!(p.len(), 4, "{p:?}");
        assert!(p[0].contains("motor 2") && p[0].contains("old RMD protocol"));
        assert!(p[1].contains("motor 3") && p[1].contains("does not answer"));
        assert!(p[2].contains("over-temperature"));
        assert!(p[3].contains("-90.00°"));
        assert!(start_problems(&motors[..1], &[lim; 4], &probes[..1]).is_empty());
    }

    #[test]
    fn the_stop_reference_stays_within_the_joint_range() {
        // A velocity-limit stop at 1.8 rad and 3 rad/s toward the upper limit (2.0): braking at
        // 5 rad/s² would carry the reference to 2.7 rad. It stops at the limit instead.
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        o.q = [1.8, 0.5];
        o.qd = [3.0, 0.0];
        step(&mut s, 0.0, &o);
        assert_eq!(s.cause(), Cause::VelocityLimit(0));
        let mut top: f64 = 0.0;
        for k in 1..200 {
            o.q[0] = s.stop_reference()[0].min(1.85); // the joint follows it, short of the limit
            o.qd = [0.0; 2];
            step(&mut s, k as f64 * DT, &o);
            top = top.max(s.stop_reference()[0]);
        }
        assert!(top <= lim().upper, "the reference reached {top}");
    }

    #[test]
    fn a_joint_that_lags_a_stop_reference_running_away_from_rest_is_not_sagging() {
        // A velocity-limit stop at 1.0 rad with the joint's estimate at 2 rad/s away from the
        // rest pose (0): the stop's reference starts at that speed and runs on, 0.4 rad beyond.
        // The joint stays where it is (an encoder that jumped, a joint that does not follow): it
        // lags the reference on the far side from rest. It is not following, not sagging.
        let mut s = sup();
        s.enabled();
        let mut o = obs();
        o.q = [1.0, 0.5];
        step(&mut s, 0.0, &o);
        o.qd = [2.0, 0.0];
        step(&mut s, DT, &o);
        assert_eq!(
            (s.state(), s.cause()),
            (State::Stopping, Cause::VelocityLimit(0))
        );
        o.qd = [0.0, 0.0];
        let mut k = 2;
        let mut pushed: f64 = 0.0;
        while s.state() == State::Stopping && k < 100 {
            let (out, _) = step(&mut s, k as f64 * DT, &o);
            pushed = pushed.max(out[0]);
            k += 1;
        }
        assert_eq!(
            s.cause(),
            Cause::StopNotFollowing(0),
            "after {k} ticks: the stop's reference at {:.2} rad, the joint at 1.0, pushed away from rest with up to {pushed:.1} N·m",
            s.stop_reference()[0]
        );
    }
}
