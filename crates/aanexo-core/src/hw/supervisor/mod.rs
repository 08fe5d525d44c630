//! The safety supervisor: one state machine, checked inside every tick.
//!
//! Its modes are [`Mode`]: the lead-in (`Enable`), the control law (`Run`), the controlled stop
//! (`Stopping`, in one of its [`StopPhase`]s) and `Off`. [`TRANSITIONS`] is its one table of
//! modes, events and transitions, and `Supervisor::fire` the only writer of the mode; the
//! table below is that table, rendered ([`transition_table`]; a test keeps the two the same).
//!
//! <!-- transitions -->
//! | from | event | to | what the motors do |
//! | --- | --- | --- | --- |
//! | enable | lead-in done | run | the control law follows the scenario's trajectory |
//! | enable, run | stop | stopping (lower) | a category-1 cause: the stop's own law decelerates every joint and lowers the limb to the rest pose, with the support the arm needs |
//! | enable, run | stop before torque | off | a stop before any torque went out: nothing but the shutdown is sent |
//! | any but off | cut | off | a category-0 cause: 0x78 and 0x80 to every motor at once |
//! | stopping (lower) | at rest | stopping (ramp) | every joint within 2° of the rest pose and still: the torque fades out over `stop_ramp_s` |
//! | stopping (lower) | slower | stopping (lower) | a joint cannot follow the stop's reference, or the stop overran its budget: half the lowering speed, from where the limb is, with more support and a new budget |
//! | stopping (lower) | cannot lower | stopping (hold) | slowed down 3 times and still not at rest: the limb is held where it is; the operator lowers it (`l`) or releases it (`r`, confirmed) |
//! | stopping (hold) | operator lowers | stopping (lower) | lowered again, from where the limb is |
//! | stopping (hold) | at rest | stopping (ramp) | the limb is at the rest pose: the torque fades out |
//! | stopping (hold) | hold timeout | stopping (release) | held `hold_max_s` without a decision: the torque fades out where the limb is |
//! | stopping (lower, hold) | operator releases | stopping (release) | the operator's confirmed release: the torque fades out where the limb is |
//! | stopping (ramp) | moved | stopping (lower) | a joint that carries weight at the rest pose moved more than 3° off it while the torque faded: lowered again from there |
//! | stopping (ramp) | let go | off | a joint that carries no weight there moved more than 3° (the person moves the resting arm): the motors let go |
//! | stopping (ramp, release) | faded | off | the torque is zero: 0x78 and 0x80 |
//! <!-- /transitions -->
//!
//! Each tick ([`Supervisor::update`], then [`Supervisor::command`]): a stop asked for from
//! outside (a signal, a key, the log); the category-0 checks ([`hazards::category0`]); while the
//! control law runs, the category-1 checks ([`hazards::category1`]); while stopping, the stop's
//! own monitor (at rest, following, budget, hold). Every check is a pure function of one
//! [`Observation`]; the category of each [`Cause`] is [`Cause::category`], the one closed list.
//!
//! **The controlled stop** never takes the support away from a raised limb and never drops it
//! for anything about the limb's motion: its law ([`stop_law`]) holds the real arm (the load
//! beyond the model's gravity learned from the observer), yields to a push and lowers from where
//! the limb is; a stop that cannot follow or overruns its budget slows down, adds support and
//! extends its budget ([`Notice`]), and a limb that cannot be lowered at all is held for the
//! operator, at most `hold_max_s`, then its torque fades out. A stop asked for before any torque
//! was sent sends none.
//!
//! In every state the torque changes by at most the slew limit ([`slew`]); the output guard
//! ([`super::guard`]) checks every frame after it. sEMG that cannot be trusted is not a stop:
//! the controller gives full assistance.

pub mod cause;
pub mod config;
pub mod hazards;
pub mod shield;
pub mod slew;
pub mod start;
pub mod stop_law;

pub use cause::{exit_status, Cause, Notice, EXCITATION_TORQUE_SHARE, SIGHUP, SIGQUIT, SIGTERM};
pub use config::{SafetyConfig, Setting, SETTINGS};
pub use hazards::{Bounds, Observation};
pub use start::{start_problems, Probe};
pub use stop_law::STOP_DECEL;

use crate::model::Limits;
use slew::SlewLimit;
use stop_law::{Gains, JointIn, JointStop, Load, RunLoad};

/// The rest pose is reached within this, degrees.
pub const REST_TOLERANCE_DEG: f64 = 2.0;
/// At rest: every joint slower than this, degrees per second.
pub const REST_SPEED_DPS: f64 = 2.0;
/// A joint moved this far from the rest pose while the torque fades out (the person moves the
/// resting arm, which the fading law no longer holds) is lowered again from there if it carries
/// weight there (more than [`hazards::SAG_GRAVITY_SHARE`] of its limit), else let go.
pub const RAMP_RELEASE_DEG: f64 = 3.0;
/// The controlled stop's time budget beyond moving and ramping, s.
pub const STOP_SLACK_S: f64 = 2.0;
/// A stop slows down at most this many times (each halving the lowering speed) before it holds
/// the limb for the operator.
pub const MAX_SLOWER: u32 = 3;
/// The slowest a stop lowers, degrees per second.
pub const MIN_LOWER_SPEED_DPS: f64 = 1.0;

/// The supervisor's state, as the log numbers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Enable = 0,
    Run = 1,
    Stopping = 2,
    Off = 3,
}

/// The phase of a controlled stop, as the log numbers it (0 when not stopping).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopPhase {
    /// Decelerating, then lowering to the rest pose.
    Lower = 1,
    /// At rest at the rest pose: the torque fades out.
    Ramp = 2,
    /// The limb cannot be lowered: held where it is, for the operator.
    Hold = 3,
    /// Released (the operator, or the hold's time bound): the torque fades out where the limb is.
    Release = 4,
}

/// The supervisor's mode: a stop's phase exists only while stopping.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Enable,
    Run,
    Stopping(StopPhase),
    Off,
}

impl Mode {
    pub fn state(&self) -> State {
        match self {
            Mode::Enable => State::Enable,
            Mode::Run => State::Run,
            Mode::Stopping(_) => State::Stopping,
            Mode::Off => State::Off,
        }
    }

    pub fn phase(&self) -> Option<StopPhase> {
        match self {
            Mode::Stopping(p) => Some(*p),
            _ => None,
        }
    }

    fn name(&self) -> String {
        match self {
            Mode::Enable => "enable".into(),
            Mode::Run => "run".into(),
            Mode::Stopping(p) => format!("stopping ({})", p.name()),
            Mode::Off => "off".into(),
        }
    }
}

impl StopPhase {
    pub fn name(&self) -> &'static str {
        match self {
            StopPhase::Lower => "lower",
            StopPhase::Ramp => "ramp",
            StopPhase::Hold => "hold",
            StopPhase::Release => "release",
        }
    }
}

/// What happens to the supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    LeadInDone,
    /// A category-1 cause, with torque sent.
    Stop,
    /// A stop before any torque went out.
    StopUnarmed,
    /// A category-0 cause.
    Cut,
    AtRest,
    Slower,
    CannotLower,
    OperatorLowers,
    OperatorReleases,
    HoldTimeout,
    Moved,
    LetGo,
    Faded,
}

impl Event {
    fn name(&self) -> &'static str {
        match self {
            Event::LeadInDone => "lead-in done",
            Event::Stop => "stop",
            Event::StopUnarmed => "stop before torque",
            Event::Cut => "cut",
            Event::AtRest => "at rest",
            Event::Slower => "slower",
            Event::CannotLower => "cannot lower",
            Event::OperatorLowers => "operator lowers",
            Event::OperatorReleases => "operator releases",
            Event::HoldTimeout => "hold timeout",
            Event::Moved => "moved",
            Event::LetGo => "let go",
            Event::Faded => "faded",
        }
    }
}

/// The modes a transition leaves from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    One(Mode),
    /// `Enable` or `Run`: the control law drives.
    Tracking,
    /// Any mode but `Off`.
    Live,
    /// Stopping, in either of two phases.
    Phases(StopPhase, StopPhase),
}

impl Origin {
    fn matches(&self, m: Mode) -> bool {
        match *self {
            Origin::One(x) => x == m,
            Origin::Tracking => matches!(m, Mode::Enable | Mode::Run),
            Origin::Live => m != Mode::Off,
            Origin::Phases(a, b) => m == Mode::Stopping(a) || m == Mode::Stopping(b),
        }
    }

    fn name(&self) -> String {
        match *self {
            Origin::One(m) => m.name(),
            Origin::Tracking => "enable, run".into(),
            Origin::Live => "any but off".into(),
            Origin::Phases(a, b) => format!("stopping ({}, {})", a.name(), b.name()),
        }
    }
}

/// One row of the table: from, event, to, and what the motors do then.
#[derive(Clone, Copy, Debug)]
pub struct Transition {
    pub from: Origin,
    pub event: Event,
    pub to: Mode,
    pub does: &'static str,
}

const fn row(from: Origin, event: Event, to: Mode, does: &'static str) -> Transition {
    Transition {
        from,
        event,
        to,
        does,
    }
}

use StopPhase::{Hold, Lower, Ramp, Release};

/// The supervisor's modes, events and transitions: the only ones there are.
pub const TRANSITIONS: [Transition; 14] = [
    row(
        Origin::One(Mode::Enable),
        Event::LeadInDone,
        Mode::Run,
        "the control law follows the scenario's trajectory",
    ),
    row(
        Origin::Tracking,
        Event::Stop,
        Mode::Stopping(Lower),
        "a category-1 cause: the stop's own law decelerates every joint and lowers the limb to \
         the rest pose, with the support the arm needs",
    ),
    row(
        Origin::Tracking,
        Event::StopUnarmed,
        Mode::Off,
        "a stop before any torque went out: nothing but the shutdown is sent",
    ),
    row(
        Origin::Live,
        Event::Cut,
        Mode::Off,
        "a category-0 cause: 0x78 and 0x80 to every motor at once",
    ),
    row(
        Origin::One(Mode::Stopping(Lower)),
        Event::AtRest,
        Mode::Stopping(Ramp),
        "every joint within 2° of the rest pose and still: the torque fades out over \
         `stop_ramp_s`",
    ),
    row(
        Origin::One(Mode::Stopping(Lower)),
        Event::Slower,
        Mode::Stopping(Lower),
        "a joint cannot follow the stop's reference, or the stop overran its budget: half the \
         lowering speed, from where the limb is, with more support and a new budget",
    ),
    row(
        Origin::One(Mode::Stopping(Lower)),
        Event::CannotLower,
        Mode::Stopping(Hold),
        "slowed down 3 times and still not at rest: the limb is held where it is; the operator \
         lowers it (`l`) or releases it (`r`, confirmed)",
    ),
    row(
        Origin::One(Mode::Stopping(Hold)),
        Event::OperatorLowers,
        Mode::Stopping(Lower),
        "lowered again, from where the limb is",
    ),
    row(
        Origin::One(Mode::Stopping(Hold)),
        Event::AtRest,
        Mode::Stopping(Ramp),
        "the limb is at the rest pose: the torque fades out",
    ),
    row(
        Origin::One(Mode::Stopping(Hold)),
        Event::HoldTimeout,
        Mode::Stopping(Release),
        "held `hold_max_s` without a decision: the torque fades out where the limb is",
    ),
    row(
        Origin::Phases(Lower, Hold),
        Event::OperatorReleases,
        Mode::Stopping(Release),
        "the operator's confirmed release: the torque fades out where the limb is",
    ),
    row(
        Origin::One(Mode::Stopping(Ramp)),
        Event::Moved,
        Mode::Stopping(Lower),
        "a joint that carries weight at the rest pose moved more than 3° off it while the \
         torque faded: lowered again from there",
    ),
    row(
        Origin::One(Mode::Stopping(Ramp)),
        Event::LetGo,
        Mode::Off,
        "a joint that carries no weight there moved more than 3° (the person moves the resting \
         arm): the motors let go",
    ),
    row(
        Origin::Phases(Ramp, Release),
        Event::Faded,
        Mode::Off,
        "the torque is zero: 0x78 and 0x80",
    ),
];

/// [`TRANSITIONS`] as the Markdown table of this module's documentation and of docs/safety.md.
pub fn transition_table() -> String {
    let mut s =
        String::from("| from | event | to | what the motors do |\n| --- | --- | --- | --- |\n");
    for t in &TRANSITIONS {
        let does: String = t.does.split_whitespace().collect::<Vec<_>>().join(" ");
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            t.from.name(),
            t.event.name(),
            t.to.name(),
            does
        ));
    }
    s
}

/// A command of the operator's during a stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Operator {
    Lower,
    Release,
}

/// The controlled stop's own state.
#[derive(Clone, Debug)]
struct Stop {
    joints: Vec<JointStop>,
    /// The stop law starts at the next tick.
    begin: bool,
    /// The joints go on from where the limb is at the next tick (their load as it was).
    restart: bool,
    /// When the stop has to be at rest, s; times slowed down so far.
    budget_end: f64,
    slower: u32,
}

#[derive(Clone, Debug)]
pub struct Supervisor {
    pub cfg: SafetyConfig,
    bounds: Bounds,
    mode: Mode,
    /// When the mode was entered.
    since: f64,
    cause: Cause,
    period: f64,
    requested: Cause,
    operator: Option<Operator>,
    /// A stop was asked for again during the stop (told at the next tick).
    repeat_stop: bool,
    torque_sent: bool,
    stop: Stop,
    loads: Vec<RunLoad>,
    slew: SlewLimit,
    /// The joints the limit shield bounded at the last command (bit `j`).
    shield_bits: u32,
    notice: Notice,
    last_t: f64,
    now: f64,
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
        let rest: Vec<f64> = if cfg.rest_pose.is_empty() {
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
        let slew = SlewLimit::new(slew)?;
        let loads = tau_limit.iter().map(|&l| RunLoad::new(l)).collect();
        let bounds = Bounds {
            watchdog_s: cfg.watchdog_s,
            stall_s: cfg.comm_loss_ms as f64 * 1e-3 - period,
            fine_s: f64::INFINITY,
            limits,
            tau_limit,
            soft_margin: cfg.soft_margin,
            react_s: cfg.torque_slew_s + period,
            max_following_error: cfg.max_following_error,
            overrun_streak: cfg.overrun_streak,
            rest,
            excitation: false,
        };
        Ok(Supervisor {
            cfg,
            bounds,
            mode: Mode::Enable,
            since: 0.0,
            cause: Cause::None,
            period,
            requested: Cause::None,
            operator: None,
            repeat_stop: false,
            torque_sent: false,
            stop: Stop {
                joints: vec![JointStop::default(); n],
                begin: false,
                restart: false,
                budget_end: f64::INFINITY,
                slower: 0,
            },
            loads,
            slew,
            shield_bits: 0,
            notice: Notice::None,
            last_t: f64::NAN,
            now: 0.0,
        })
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn state(&self) -> State {
        self.mode.state()
    }

    /// The cause of the stop (`None` while running).
    pub fn cause(&self) -> Cause {
        self.cause
    }

    pub fn phase(&self) -> Option<StopPhase> {
        self.mode.phase()
    }

    /// The joint limits in force (the tightest of the model's and the subject's).
    pub fn limits(&self) -> &[Limits] {
        &self.bounds.limits
    }

    /// The torque limits in force, N·m per joint.
    pub fn torque_limits(&self) -> &[f64] {
        &self.bounds.tau_limit
    }

    /// The rest pose the controlled stop lowers the limb to (rad).
    pub fn rest_pose(&self) -> &[f64] {
        &self.bounds.rest
    }

    /// Joint `j`'s controlled stop: its reference, the arm's load, whether it yields.
    pub fn stop_joint(&self, j: usize) -> &JointStop {
        &self.stop.joints[j]
    }

    /// The load each joint's arm carries beyond the model's gravity, as learned so far.
    pub fn load(&self, j: usize) -> Load {
        match self.mode {
            Mode::Stopping(_) => self.stop.joints[j].load,
            _ => self.loads[j].load,
        }
    }

    /// The torque that holds joint `j` now: the model's gravity at `g` plus the support the
    /// stop gives beyond it (the output guard bounds a stop's torque to it).
    pub fn hold_torque(&self, j: usize, g: f64) -> f64 {
        let lim = self.bounds.tau_limit[j];
        (g + self.load(j).at(g).clamp(-lim, lim)).clamp(-lim, lim)
    }

    /// The lowering speed in force (rad/s): `lower_speed`, halved each time the stop slowed.
    pub fn lower_speed(&self) -> f64 {
        let slowest = MIN_LOWER_SPEED_DPS.to_radians();
        (self.cfg.lower_speed * 0.5f64.powi(self.stop.slower as i32)).max(slowest)
    }

    /// How many times the stop has slowed down.
    pub fn slowed(&self) -> u32 {
        self.stop.slower
    }

    /// The joints whose torque the slew limit held back this tick (bit `j`).
    pub fn slew_bits(&self) -> u32 {
        self.slew.bits()
    }

    /// The joints the limit shield bounded at the last command (bit `j`; [`shield`]).
    pub fn shield_bits(&self) -> u32 {
        self.shield_bits
    }

    /// The joints that yield to a push (bit `j`).
    pub fn yield_bits(&self) -> u32 {
        if self.mode.state() != State::Stopping {
            return 0;
        }
        self.stop
            .joints
            .iter()
            .enumerate()
            .fold(0, |b, (j, s)| b | ((s.yielding() as u32) << j))
    }

    /// What the stop told the operator at this tick ([`Notice::None`] most ticks).
    pub fn notice(&self) -> Notice {
        self.notice
    }

    /// The notice in words, with the numbers in force (allocates: for events, not per tick).
    pub fn describe_notice(&self, n: Notice) -> String {
        let deg = |j: usize| self.stop.joints[j].r.to_degrees();
        let speed = self.lower_speed().to_degrees();
        match n {
            Notice::None => "none".into(),
            Notice::Yielding(j) => format!("joint {}: yields to a push", j + 1),
            Notice::YieldOver(j) => format!(
                "joint {}: the push is over: lowering from where it is ({:.0}°)",
                j + 1,
                deg(j)
            ),
            Notice::NotFollowing(j) => format!(
                "joint {} cannot follow the stop: lowering slower ({speed:.1} °/s), from where it \
                 is ({:.0}°), with more support",
                j + 1,
                deg(j)
            ),
            Notice::OverBudget => format!(
                "the stop overran its time budget: lowering slower ({speed:.1} °/s), the budget \
                 extended by {:.0} s",
                (self.stop.budget_end - self.now).max(0.0)
            ),
            Notice::Held(j) => format!(
                "the arm cannot be lowered (joint {} at {:.0}°): held; press l to lower it again \
                 or r to release it (asks to confirm); it is held at most {:.0} s, then its torque \
                 fades out",
                j + 1,
                deg(j),
                self.cfg.hold_max_s
            ),
            Notice::OperatorLower => format!("lowering again ({speed:.1} °/s), as asked"),
            Notice::OperatorRelease => format!(
                "released, as confirmed: the torque fades out over {:.1} s",
                self.cfg.stop_ramp_s
            ),
            Notice::HoldTimeout => format!(
                "held {:.0} s without a decision: the torque fades out over {:.1} s",
                self.cfg.hold_max_s, self.cfg.stop_ramp_s
            ),
            Notice::Relower(j) => format!(
                "joint {} moved off the rest pose while the torque faded: lowered again from there",
                j + 1
            ),
            Notice::AlreadyStopping => "already stopping: the arm is being lowered (a held limb: \
                                        r then y releases it; the emergency stop cuts)"
                .into(),
        }
    }

    /// The runtime has sent torque commands: from now on a stop is a controlled one.
    pub fn torque_sent(&mut self) {
        self.torque_sent = true;
    }

    pub fn has_sent_torque(&self) -> bool {
        self.torque_sent
    }

    /// The trajectory is an excitation for identification: the control law's torque must stay
    /// within [`EXCITATION_TORQUE_SHARE`] of each joint's limit.
    pub fn set_excitation(&mut self, on: bool) {
        self.bounds.excitation = on;
    }

    /// A motor without a fine angle for `s` seconds is lost (the schedule's period for it plus
    /// the watchdog).
    pub fn set_fine_bound(&mut self, s: f64) {
        self.bounds.fine_s = s;
    }

    /// The transition of `event` from the present mode, if [`TRANSITIONS`] has one: the only
    /// writer of the mode. Returns whether it applied.
    fn fire(&mut self, event: Event) -> bool {
        let Some(t) = TRANSITIONS
            .iter()
            .find(|t| t.event == event && t.from.matches(self.mode))
        else {
            return false;
        };
        self.mode = t.to;
        self.since = self.now;
        true
    }

    /// The lead-in is done: the scenario's trajectory runs.
    pub fn enabled(&mut self) {
        self.fire(Event::LeadInDone);
    }

    /// A stop from outside the tick (a signal, a key, an exception); acted on at the next tick.
    /// A stop asked for again during the controlled stop (a second Ctrl-C, `q` after Ctrl-C)
    /// lets it go on and says so ([`Notice::AlreadyStopping`]): the operator's panic is no
    /// reason to drop the arm (a held limb is released with `r` + `y`; the hardware emergency
    /// stop cuts). A first user stop during a stop that had another cause lets that stop go on.
    pub fn request(&mut self, cause: Cause) {
        if self.state() == State::Stopping && cause.category() != 0 {
            self.repeat_stop = true;
            return;
        }
        if self.requested == Cause::None || cause.category() < self.requested.category() {
            self.requested = cause;
        }
    }

    /// The operator asks to lower the held limb again (acted on at the next tick).
    pub fn operator_lower(&mut self) {
        self.operator = Some(Operator::Lower);
    }

    /// The operator releases the limb, confirmed: its torque fades out where it is (next tick).
    pub fn operator_release(&mut self) {
        self.operator = Some(Operator::Release);
    }

    /// Category 0 now, from a check outside the tick (the host stalled while it ran); the
    /// first cause stays.
    pub fn fault(&mut self, cause: Cause) {
        self.cut(cause);
    }

    fn cut(&mut self, cause: Cause) {
        if self.fire(Event::Cut) {
            self.cause = cause;
        }
    }

    /// Stop for `cause`: category 0 cuts; a stop before any torque sends none; a stop while the
    /// control law runs begins the controlled stop; during a stop, nothing changes.
    fn stop_for(&mut self, cause: Cause, o: &Observation) {
        if cause.category() == 0 {
            self.cut(cause);
        } else if !self.torque_sent {
            if self.fire(Event::StopUnarmed) {
                self.cause = cause;
            }
        } else if self.fire(Event::Stop) {
            self.cause = cause;
            self.stop.begin = true;
            self.stop.slower = 0;
            self.stop.budget_end = o.t + self.budget(o.q, o.qd, self.cfg.lower_speed);
        }
    }

    /// The time a stop from `q` at `qd` should take at `speed`: decelerate, come back over the
    /// distance covered, move to the rest pose, ramp out, and [`STOP_SLACK_S`].
    fn budget(&self, q: &[f64], qd: &[f64], speed: f64) -> f64 {
        let mut longest: f64 = 0.0;
        for j in 0..q.len() {
            let v = if qd[j].is_finite() { qd[j].abs() } else { 0.0 };
            let overshoot = v * v / (2.0 * STOP_DECEL);
            let d = (self.bounds.rest[j] - q[j]).abs() + 2.0 * overshoot;
            longest = longest.max(v / STOP_DECEL + d / speed + speed / STOP_DECEL);
        }
        longest + self.cfg.stop_ramp_s + STOP_SLACK_S
    }

    /// Check this tick and write the torque the motors get into `out`.
    pub fn step(&mut self, o: &Observation, out: &mut [f64]) -> State {
        self.update(o);
        self.command(o, out)
    }

    /// The state transitions of this tick (the first half of [`Supervisor::step`]).
    pub fn update(&mut self, o: &Observation) -> State {
        self.now = o.t;
        self.notice = if std::mem::take(&mut self.repeat_stop) {
            Notice::AlreadyStopping
        } else {
            Notice::None
        };
        let requested = std::mem::replace(&mut self.requested, Cause::None);
        if requested != Cause::None {
            self.stop_for(requested, o);
        }
        if let Some(op) = self.operator.take() {
            let event = match op {
                Operator::Lower => Event::OperatorLowers,
                Operator::Release => Event::OperatorReleases,
            };
            if self.fire(event) {
                self.notice = match op {
                    Operator::Lower => Notice::OperatorLower,
                    Operator::Release => Notice::OperatorRelease,
                };
                if op == Operator::Lower {
                    self.stop.restart = true;
                    self.stop.budget_end = o.t + self.budget(o.q, o.qd, self.lower_speed());
                }
            }
        }
        if self.mode != Mode::Off {
            match hazards::category0(o, &self.bounds) {
                Some(Cause::EncoderFrozen(_))
                    if !hazards::frozen_matters(self.state() == State::Stopping) => {}
                Some(c) => self.cut(c),
                None => {}
            }
        }
        if matches!(self.mode, Mode::Enable | Mode::Run) {
            if let Some(c) = hazards::category1(o, &self.bounds) {
                self.stop_for(c, o);
            }
        }
        self.state()
    }

    /// The torque the motors get in the present mode (the second half of
    /// [`Supervisor::step`]).
    pub fn command(&mut self, o: &Observation, out: &mut [f64]) -> State {
        let dt = if self.last_t.is_finite() {
            (o.t - self.last_t).max(0.0)
        } else {
            self.period
        };
        self.last_t = o.t;
        self.now = o.t;
        match self.mode {
            Mode::Enable | Mode::Run => {
                for j in 0..out.len() {
                    let lim = self.bounds.tau_limit[j];
                    out[j] = o.tau[j].clamp(-lim, lim);
                    let ext = o.tau_ext[j].clamp(-lim, lim);
                    self.loads[j].learn(o.t, dt, o.gravity[j], ext, lim);
                }
            }
            Mode::Stopping(phase) => self.stop_torque(o, phase, dt, out),
            Mode::Off => out.fill(0.0),
        }
        self.shield_bits = 0;
        if self.mode == Mode::Off {
            out.fill(0.0);
            self.slew.clear_bits();
        } else {
            self.slew.apply(out, dt);
            if matches!(self.mode, Mode::Enable | Mode::Run) {
                self.shield(o, out);
            }
            if let Some(j) = out.iter().position(|v| !v.is_finite()) {
                self.cut(Cause::NonFinite(j));
                out.fill(0.0);
            }
        }
        self.slew.sent(out);
        self.state()
    }

    /// The limit shield on the control law's torque `out` ([`shield`]): no joint driven toward
    /// a limit faster than a stop could still end short of it.
    fn shield(&mut self, o: &Observation, out: &mut [f64]) {
        for (j, tau) in out.iter_mut().enumerate() {
            let g = o.gravity[j];
            let x = shield::JointNow {
                q: o.q[j],
                qd: o.qd[j],
                hold: g + self.loads[j].load.at(g),
                m_jj: o.inertia[j],
                tau_limit: self.bounds.tau_limit[j],
            };
            let l = &self.bounds.limits[j];
            let margin = self.cfg.soft_margin;
            let (bounded, hit) = shield::bound(*tau, &x, l, margin, self.bounds.react_s);
            if hit && tau.is_finite() {
                *tau = bounded;
                self.shield_bits |= 1 << j;
            }
        }
    }

    fn joint_in(&self, o: &Observation, j: usize) -> JointIn {
        let l = &self.bounds.limits[j];
        JointIn {
            q: o.q[j],
            qd: o.qd[j],
            g: o.gravity[j],
            m: o.inertia[j],
            // No person and no load the motor can hold is beyond its limit: a transient of the
            // observer (a velocity estimate that spiked) is not learned as one.
            tau_ext: if o.tau_ext[j].is_finite() {
                o.tau_ext[j].clamp(-self.bounds.tau_limit[j], self.bounds.tau_limit[j])
            } else {
                0.0
            },
            limit: self.bounds.tau_limit[j],
            rest: self.bounds.rest[j],
            lo: l.lower,
            hi: l.upper,
        }
    }

    /// The controlled stop's torque, and its own monitor: at rest, following, the budget, the
    /// hold's bound, a limb moved while the torque fades.
    fn stop_torque(&mut self, o: &Observation, phase: StopPhase, dt: f64, out: &mut [f64]) {
        let n = out.len();
        let (begin, restart) = (
            std::mem::take(&mut self.stop.begin),
            std::mem::take(&mut self.stop.restart),
        );
        // Late feedback: replies owed as many ticks in a row as make a stop for late replies
        // (or any, in that stop). Not latched: a reply late now and then on a loaded host (1–4 %
        // of ticks) leaves the stop its full gains, which a heavier arm needs.
        let streak = o.stale_streak;
        let late = streak >= self.bounds.overrun_streak
            || (self.cause == Cause::LateReplies && streak > 0);
        let k = Gains {
            kp: self.cfg.hold_kp,
            kd: self.cfg.hold_kd,
            lower_speed: self.lower_speed(),
            late,
        };
        let fade = match phase {
            Ramp | Release => (1.0 - (o.t - self.since) / self.cfg.stop_ramp_s).clamp(0.0, 1.0),
            Lower | Hold => 1.0,
        };
        let hold = matches!(phase, Hold | Release);
        let mut arrived = true;
        for j in 0..n {
            let x = self.joint_in(o, j);
            if begin {
                self.stop.joints[j] = JointStop::begin_from(&x, &self.loads[j]);
            } else if restart {
                self.stop.joints[j].restart(&x);
            }
            let r = self.stop.joints[j].step(o.t, dt, &x, &k, hold);
            arrived &= r.arrived;
            match r.yield_change {
                Some(true) => self.notice = Notice::Yielding(j),
                Some(false) => self.notice = Notice::YieldOver(j),
                None => {}
            }
            out[j] = fade * r.tau;
        }
        let tol = REST_TOLERANCE_DEG.to_radians();
        let still = REST_SPEED_DPS.to_radians();
        let rest = &self.bounds.rest;
        let at_rest = (0..n).all(|j| (o.q[j] - rest[j]).abs() <= tol && o.qd[j].abs() <= still);
        match phase {
            Lower if arrived && at_rest => {
                self.fire(Event::AtRest);
            }
            Lower => self.monitor(o),
            Hold if at_rest => {
                self.fire(Event::AtRest);
            }
            Hold if o.t - self.since > self.cfg.hold_max_s => {
                self.fire(Event::HoldTimeout);
                self.notice = Notice::HoldTimeout;
            }
            Ramp => {
                let moved = RAMP_RELEASE_DEG.to_radians();
                let limits = &self.bounds.tau_limit;
                let weighted =
                    |j: usize| o.gravity[j].abs() > hazards::SAG_GRAVITY_SHARE * limits[j];
                match (0..n).find(|&j| (o.q[j] - rest[j]).abs() > moved) {
                    Some(j) if (0..n).any(weighted) => {
                        self.fire(Event::Moved);
                        self.notice = Notice::Relower(j);
                        self.stop.restart = true;
                        // Lowered again from where it was moved to: a budget of its own.
                        self.stop.budget_end = o.t + self.budget(o.q, o.qd, self.lower_speed());
                    }
                    Some(_) => {
                        self.fire(Event::LetGo);
                    }
                    None if fade == 0.0 => {
                        self.fire(Event::Faded);
                    }
                    None => {}
                }
            }
            Release if fade == 0.0 => {
                self.fire(Event::Faded);
            }
            Hold | Release => {}
        }
    }

    /// While lowering: a joint that cannot follow its reference, or a stop over its budget,
    /// slows the stop down (from where the limb is, with more support for a joint that sags);
    /// slowed down [`MAX_SLOWER`] times, the limb is held.
    fn monitor(&mut self, o: &Observation) {
        let bound = self.cfg.max_following_error;
        let behind = (0..o.q.len()).find(|&j| {
            let s = &self.stop.joints[j];
            !s.yielding() && (o.q[j] - s.r).abs() > bound
        });
        let over = o.t > self.stop.budget_end;
        if behind.is_none() && !over {
            return;
        }
        if self.stop.slower >= MAX_SLOWER {
            let j = behind.unwrap_or_else(|| self.farthest_from_rest(o.q));
            self.fire(Event::CannotLower);
            self.notice = Notice::Held(j);
            self.stop.restart = true;
            return;
        }
        self.stop.slower += 1;
        self.fire(Event::Slower);
        if let Some(j) = behind {
            let x = self.joint_in(o, j);
            let s = &mut self.stop.joints[j];
            // Ahead of its reference toward rest: the arm is heavier than the support.
            if (o.q[j] - s.r) * (self.bounds.rest[j] - s.r) > 0.0 {
                s.relearn(&x);
            }
            self.notice = Notice::NotFollowing(j);
        } else {
            self.notice = Notice::OverBudget;
        }
        self.stop.restart = true;
        self.stop.budget_end = o.t + self.budget(o.q, o.qd, self.lower_speed());
    }

    fn farthest_from_rest(&self, q: &[f64]) -> usize {
        let rest = &self.bounds.rest;
        (0..q.len())
            .max_by(|&a, &b| (q[a] - rest[a]).abs().total_cmp(&(q[b] - rest[b]).abs()))
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests;
