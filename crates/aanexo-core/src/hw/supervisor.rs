//! The safety supervisor: one state machine, checked inside every tick.
//!
//! ```text
//!  state     what the motors get                          leaves to
//!  Enable    the controller, following the lead-in move   Run (lead-in done), Stopping, Off
//!  Run       the controller                               Stopping, Off
//!  Stopping  hold the pose (gravity + spring + damping),  Off (torque reached 0), Off (category 0)
//!            the torque ramped to 0 over stop_ramp_s,
//!            starting from the last torque, changing by
//!            at most twice the ramp's slope a second
//!  Off       0x80 to every motor once, then nothing       —
//!
//!  category 0 (Off at once)                 category 1 (Stopping)
//!  motor silent for watchdog_ms             end of the trajectory
//!  a motor error bit (0x9A)                 Ctrl-C or q (a second one: category 0)
//!  a joint beyond its hard position limit   SIGTERM
//!  a non-finite torque or joint state       a joint past its soft position limit
//!  a following error beyond its bound       a joint faster than its velocity limit
//!  an exception or internal error           overrun_streak missed deadlines in a row
//! ```
//!
//! sEMG that cannot be trusted is not a stop: the controller gives full assistance.

use super::rmd::{error_names, Status1};
use super::MotorConfig;
use crate::model::Limits;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Enable = 0,
    Run = 1,
    Stopping = 2,
    Off = 3,
}

/// Why the session stops. The index is the 0-based motor or joint where one applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    None,
    // Category 1.
    EndOfTrajectory,
    UserStop,
    Terminate,
    SoftLimit(usize),
    VelocityLimit(usize),
    OverrunStreak,
    // Category 0.
    LostFeedback(usize),
    MotorError(usize, u16),
    HardLimit(usize),
    NonFinite(usize),
    FollowingError(usize),
    Exception,
    SecondInterrupt,
}

impl Cause {
    /// 0 or 1 (the IEC 60204-1 stop category); 255 for `None`.
    pub fn category(&self) -> u8 {
        use Cause::*;
        match self {
            None => 255,
            EndOfTrajectory | UserStop | Terminate | SoftLimit(_) | VelocityLimit(_)
            | OverrunStreak => 1,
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
            Terminate => (3, -1),
            SoftLimit(j) => (4, j as i64),
            VelocityLimit(j) => (5, j as i64),
            OverrunStreak => (6, -1),
            LostFeedback(m) => (10, m as i64),
            MotorError(m, bits) => (11, ((bits as i64) << 8) | m as i64),
            HardLimit(j) => (12, j as i64),
            NonFinite(j) => (13, j as i64),
            FollowingError(j) => (14, j as i64),
            Exception => (15, -1),
            SecondInterrupt => (16, -1),
        }
    }

    pub fn from_code(code: u32, index: i64) -> Option<Cause> {
        use Cause::*;
        let i = index.max(0) as usize;
        Some(match code {
            0 => None,
            1 => EndOfTrajectory,
            2 => UserStop,
            3 => Terminate,
            4 => SoftLimit(i),
            5 => VelocityLimit(i),
            6 => OverrunStreak,
            10 => LostFeedback(i),
            11 => MotorError(i & 0xFF, (index >> 8) as u16),
            12 => HardLimit(i),
            13 => NonFinite(i),
            14 => FollowingError(i),
            15 => Exception,
            16 => SecondInterrupt,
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
            Terminate => "SIGTERM".into(),
            SoftLimit(j) => format!("joint {} past its soft position limit", j + 1),
            VelocityLimit(j) => format!("joint {} faster than its velocity limit", j + 1),
            OverrunStreak => "the loop missed its deadline too many times in a row".into(),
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
    /// The soft position limits sit this far inside the model's (hard) limits (rad).
    pub soft_margin: f64,
    /// A following error `|q − q_d|` beyond this is category 0 (rad).
    pub max_following_error: f64,
    /// This many missed deadlines in a row is category 1.
    pub overrun_streak: u32,
    /// Hold stiffness (N·m/rad) and damping (N·m·s/rad) of the controlled stop.
    pub hold_kp: f64,
    pub hold_kd: f64,
}

impl SafetyConfig {
    /// The rig file's defaults (docs/runtime.md): a 20 ms watchdog, a 50 ms comm-loss timeout,
    /// a 1 s stop ramp, soft limits 5° inside, a 15° following-error bound, 25 misses in a row.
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
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("safety.{name}: must be > 0, got {v}"))
            }
        };
        pos("watchdog_ms", self.watchdog_s)?;
        pos("stop_ramp_s", self.stop_ramp_s)?;
        pos("max_following_error_deg", self.max_following_error)?;
        if !(self.soft_margin.is_finite() && self.soft_margin >= 0.0) {
            return Err("safety.soft_margin_deg: must be >= 0".into());
        }
        if !(self.hold_kp >= 0.0 && self.hold_kd >= 0.0) {
            return Err("safety.hold_kp, hold_kd: must be >= 0".into());
        }
        if self.comm_loss_ms == 0 {
            return Err("safety.comm_loss_ms: must be > 0 (0 would let a motor keep its torque when the host dies)".into());
        }
        if self.overrun_streak == 0 {
            return Err("safety.overrun_streak: must be at least 1".into());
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
    /// Per motor: how long its oldest unanswered request has waited (s; 0 if none).
    pub silent_s: &'a [f64],
    /// Per motor: the latest errorState bits.
    pub errors: &'a [u16],
    /// This tick missed its deadline.
    pub late: bool,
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
    overruns: u32,
    requested: Cause,
    stop_t0: f64,
    q_hold: Vec<f64>,
    last_tau: Vec<f64>,
    last_t: f64,
    offset: Vec<f64>,
    stop_fresh: bool,
}

impl Supervisor {
    pub fn new(
        cfg: SafetyConfig,
        limits: Vec<Limits>,
        tau_limit: Vec<f64>,
    ) -> Result<Supervisor, String> {
        cfg.validate()?;
        let n = limits.len();
        Ok(Supervisor {
            cfg,
            state: State::Enable,
            cause: Cause::None,
            limits,
            tau_limit,
            overruns: 0,
            requested: Cause::None,
            stop_t0: 0.0,
            q_hold: vec![0.0; n],
            last_tau: vec![0.0; n],
            last_t: f64::NAN,
            offset: vec![0.0; n],
            stop_fresh: false,
        })
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// The cause of the stop (`None` while running).
    pub fn cause(&self) -> Cause {
        self.cause
    }

    /// The lead-in is done: the scenario's trajectory runs.
    pub fn enabled(&mut self) {
        if self.state == State::Enable {
            self.state = State::Run;
        }
    }

    /// A stop from outside the tick (a signal, a key, an exception); acted on at the next tick.
    /// A second user stop during a controlled stop makes it category 0.
    pub fn request(&mut self, cause: Cause) {
        let cause = if self.state == State::Stopping && cause == Cause::UserStop {
            Cause::SecondInterrupt
        } else {
            cause
        };
        if self.requested == Cause::None || cause.category() < self.requested.category() {
            self.requested = cause;
        }
    }

    /// Stop now, with this cause (category 0: at once).
    fn trip(&mut self, cause: Cause, o: &Observation) {
        if cause.category() == 0 {
            self.state = State::Off;
            self.cause = cause;
        } else if matches!(self.state, State::Enable | State::Run) {
            self.state = State::Stopping;
            self.cause = cause;
            self.stop_t0 = o.t;
            self.stop_fresh = true;
            self.q_hold.copy_from_slice(o.q);
        }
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
        for j in 0..o.q.len() {
            if !(o.q[j].is_finite() && o.qd[j].is_finite() && o.tau[j].is_finite()) {
                return Some(Cause::NonFinite(j));
            }
            if o.q[j] < self.limits[j].lower || o.q[j] > self.limits[j].upper {
                return Some(Cause::HardLimit(j));
            }
            if self.state != State::Stopping
                && (o.q[j] - o.q_des[j]).abs() > self.cfg.max_following_error
            {
                return Some(Cause::FollowingError(j));
            }
        }
        None
    }

    /// The category-1 condition of this tick, if any.
    fn category1(&mut self, o: &Observation) -> Option<Cause> {
        self.overruns = if o.late { self.overruns + 1 } else { 0 };
        if self.overruns >= self.cfg.overrun_streak {
            return Some(Cause::OverrunStreak);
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
        }
        o.end.then_some(Cause::EndOfTrajectory)
    }

    /// Check this tick and write the torque the motors get into `out`. `gravity` is the
    /// controller model's `g(q)` (for the hold of a controlled stop).
    pub fn step(&mut self, o: &Observation, gravity: &[f64], out: &mut [f64]) -> State {
        self.update(o);
        self.command(o, gravity, out)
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

    /// The torque the motors get in the present state (the second half of
    /// [`Supervisor::step`]); `gravity` is used only while stopping.
    pub fn command(&mut self, o: &Observation, gravity: &[f64], out: &mut [f64]) -> State {
        let n = out.len();
        let dt = if self.last_t.is_finite() {
            (o.t - self.last_t).max(0.0)
        } else {
            0.0
        };
        self.last_t = o.t;
        match self.state {
            State::Enable | State::Run => {
                for j in 0..n {
                    out[j] = o.tau[j].clamp(-self.tau_limit[j], self.tau_limit[j]);
                }
            }
            State::Stopping => {
                let s = (1.0 - (o.t - self.stop_t0) / self.cfg.stop_ramp_s).clamp(0.0, 1.0);
                let fresh = self.stop_fresh;
                self.stop_fresh = false;
                let mut done = s == 0.0;
                for j in 0..n {
                    let lim = self.tau_limit[j];
                    let hold = self.cfg.hold_kp * (self.q_hold[j] - o.q[j])
                        - self.cfg.hold_kd * o.qd[j]
                        + gravity[j];
                    let target = (s * hold).clamp(-s * lim, s * lim);
                    // No step at the switch: start from the last torque sent, and let the
                    // difference fade at the ramp's own slope.
                    if fresh {
                        self.offset[j] = self.last_tau[j] - target;
                    }
                    let slew = lim * dt / self.cfg.stop_ramp_s;
                    self.offset[j] -= self.offset[j].clamp(-slew, slew);
                    // And no step larger than twice the ramp's slope, whatever the arm does.
                    let prev = self.last_tau[j];
                    out[j] = prev + (target + self.offset[j] - prev).clamp(-2.0 * slew, 2.0 * slew);
                    done &= self.offset[j] == 0.0 && out[j] == 0.0;
                }
                if done {
                    out.fill(0.0);
                    self.state = State::Off;
                }
            }
            State::Off => out.fill(0.0),
        }
        if out.iter().any(|v| !v.is_finite()) {
            self.state = State::Off;
            self.cause = Cause::NonFinite(out.iter().position(|v| !v.is_finite()).unwrap_or(0));
            out.fill(0.0);
        }
        self.last_tau.copy_from_slice(out);
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sup() -> Supervisor {
        let lim = Limits {
            lower: -1.0,
            upper: 2.0,
            velocity: 1.0,
            effort: 9.0,
        };
        let cfg = SafetyConfig {
            soft_margin: 0.1,
            max_following_error: 0.3,
            overrun_streak: 3,
            ..SafetyConfig::defaults()
        };
        Supervisor::new(cfg, vec![lim; 2], vec![9.0; 2]).unwrap()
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
            tau: [1.0, 2.0],
            silent: [0.0; 2],
            errors: [0; 2],
            late: false,
            end: false,
        }
    }

    fn step(s: &mut Supervisor, t: f64, o: &Obs) -> ([f64; 2], State) {
        let mut out = [0.0; 2];
        let ob = Observation {
            t,
            q: &o.q,
            qd: &o.qd,
            q_des: &o.q,
            tau: &o.tau,
            silent_s: &o.silent,
            errors: &o.errors,
            late: o.late,
            end: o.end,
        };
        let st = s.step(&ob, &[1.0, 2.0], &mut out);
        (out, st)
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
            assert_eq!(step(&mut s, 0.0, &o), ([1.0, 2.0], State::Run));
            fault(&mut o);
            assert_eq!(step(&mut s, 0.004, &o), ([0.0, 0.0], State::Off));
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
    }

    #[test]
    fn category1_holds_then_ramps_to_zero_without_steps() {
        let cases: [(Fault, Cause); 4] = [
            (|o| o.q[0] = 1.95, Cause::SoftLimit(0)),
            (|o| o.qd[1] = -1.5, Cause::VelocityLimit(1)),
            (|o| o.end = true, Cause::EndOfTrajectory),
            (|o| o.late = true, Cause::OverrunStreak),
        ];
        for (fault, cause) in cases {
            let mut s = sup();
            s.enabled();
            let mut o = obs();
            step(&mut s, 0.0, &o);
            fault(&mut o);
            let dt = 0.004;
            let mut prev = [1.0, 2.0];
            let mut k = 1;
            let mut tripped = 0;
            loop {
                let (tau, st) = step(&mut s, k as f64 * dt, &o);
                if st == State::Stopping && tripped == 0 {
                    tripped = k;
                }
                for j in 0..2 {
                    assert!(
                        (tau[j] - prev[j]).abs() <= 9.0 * dt + 1e-12,
                        "{cause:?}: step"
                    );
                }
                prev = tau;
                if st == State::Off {
                    break;
                }
                assert!(k < 1000, "{cause:?}: never reached zero");
                k += 1;
            }
            assert_eq!(prev, [0.0, 0.0]);
            assert_eq!(s.cause(), cause, "{k}");
            let took = (k - tripped) as f64 * dt;
            assert!(took <= 1.0 + dt, "{cause:?} took {took} s");
        }
    }

    #[test]
    fn a_second_interrupt_makes_the_stop_category0() {
        let mut s = sup();
        s.enabled();
        let o = obs();
        step(&mut s, 0.0, &o);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, 0.004, &o).1, State::Stopping);
        s.request(Cause::UserStop);
        assert_eq!(step(&mut s, 0.008, &o), ([0.0, 0.0], State::Off));
        assert_eq!(s.cause(), Cause::SecondInterrupt);
        // An exception is category 0 from any state.
        let mut s = sup();
        s.request(Cause::Exception);
        assert_eq!(step(&mut s, 0.0, &o).1, State::Off);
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
}
