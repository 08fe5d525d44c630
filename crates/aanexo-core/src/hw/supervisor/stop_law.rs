//! The controlled stop's own law: it holds the real arm, lowers it to the rest pose, and yields
//! to the person. It needs nothing of the control law that ran before it: the model's gravity
//! `g(q)` and the momentum observer's external torque `τ_ext` come from the runtime's own model.
//!
//! Per joint, with a reference `(r, ṙ)`:
//! ```text
//! τ = g(q) + L(q) + k_p (r − q) + k_d (ṙ − q̇)        within the joint's torque limit
//! ```
//! - **Support from what the arm needs**, not only from the model: `L(q) = κ g(q) + c` is what
//!   the arm needs beyond the model's gravity, learned from the observer all session long
//!   ([`Load`]: what held the arm when the stop began, and the arm's weight as it is lowered, up
//!   to the torque limit). An arm heavier or lighter than the model is held and lowered.
//! - **A person's push is yielded to, never learned.** `p = τ_ext + L(q)` is the person's
//!   torque beyond what the support carries. Beyond [`PUSH_ON_SHARE`] of the limit the joint
//!   *yields*: `L` stops learning (a push is no load), and the reference follows the limb the way
//!   it is pushed at up to [`YIELD_SPEED_FACTOR`] × the lowering speed, never pulling it back:
//!   once the limb no longer outruns it, the reference is at the limb. When the push falls below
//!   [`PUSH_OFF_SHARE`], the lowering goes on from where the limb is. A push the way gravity
//!   pulls longer than [`YIELD_MAX_S`] is the arm's weight (its person relaxed): learned and
//!   held, and unlearned at once if it lets go; a push that lifts the limb, or on a joint
//!   gravity hardly loads, is yielded to however long it lasts and never learned (carried by
//!   the support, it would drop the limb at the let-go).
//! - **The reference** starts at the joint, at its velocity, decelerates at [`STOP_DECEL`] to
//!   rest, then moves to the rest pose no faster than the lowering speed, within the joint's
//!   range.

/// The controlled stop's deceleration of its reference, rad/s² (a joint at 60 °/s stops within
/// 6°).
pub const STOP_DECEL: f64 = 5.0;
/// The load's memory during the stop (s): slow beside a push (a hand pushes for tenths of a
/// second, and a push is yielded to, not learned), fast enough for an arm that grows heavier as
/// the person relaxes (a sag is learned at once, [`JointStop::relearn`])…
pub const STOP_LOAD_TAU_S: f64 = 2.0;
/// The memory of a load that has seen little of the arm yet (s).
pub const FAST_LOAD_TAU_S: f64 = 0.3;
/// …and while the control law runs (s): what the stop starts from.
pub const RUN_LOAD_TAU_S: f64 = 1.0;
/// The observer has settled once the load's fit holds this much of a memory's data (50 ms of
/// the session: the observer's own time constant).
pub const OBSERVER_SETTLED: f64 = 0.05;
/// A person's torque beyond this share of the joint's torque limit is a push: the joint yields…
pub const PUSH_ON_SHARE: f64 = 0.2;
/// …until it falls below this share, or below [`PUSH_OFF_PEAK`] of its peak: the push is over
/// (what is left is the load's error at a pose the fit never saw, not the person's).
pub const PUSH_OFF_SHARE: f64 = 0.08;
pub const PUSH_OFF_PEAK: f64 = 0.5;
/// The person's torque is judged through a first-order low-pass of this time constant (s): a
/// hand pushes for tenths of a second, a limb ringing at several hertz is no push.
pub const PUSH_FILTER_S: f64 = 0.08;
/// A "push" beyond this share of the limit is no person's (a transient of the observer): not
/// yielded to.
pub const PUSH_MAX_SHARE: f64 = 1.5;
/// A yield lasts at most this (s): then it goes on from where the limb is (and yields again
/// while the person still pushes); a push the way gravity pulls this long is the arm's weight.
pub const YIELD_MAX_S: f64 = 1.2;
/// While yielding, the reference follows the limb at up to this many times the lowering speed.
pub const YIELD_SPEED_FACTOR: f64 = 1.5;
/// While lowering, the reference leads a limb that is not moving away from rest by at most the
/// angle at which the spring gives this share of the joint's limit: a limb lowered onto a table,
/// held by a therapist or blocked is not pushed on ever harder, and a limb the support
/// overcarries is drawn down gently while the load unlearns the excess.
pub const LEAD_SHARE: f64 = 0.1;

/// Every joint's stop is damped at least this (the damping ratio of `k_p`, `k_d` on the model's
/// inertia `M_jj`): a joint that carries the whole arm is not left ringing by gains chosen for the
/// forearm, `k_d ≥ 2 ζ √(k_p M_jj)`.
pub const MIN_DAMPING_RATIO: f64 = 0.5;
/// The stop law's damping of a joint whose model inertia is `m`: `max(k_d, 2 ζ √(k_p m))`.
pub fn damping(kp: f64, kd: f64, m: f64) -> f64 {
    kd.max(2.0 * MIN_DAMPING_RATIO * (kp * m.max(0.0)).sqrt())
}
/// The ridge of [`Load`]'s fit on `κ`, as the torque at a tenth of the joint's limit: where the
/// model's gravity is smaller than that (a joint near its hanging pose) `κ` is hardly
/// determined and the offset `c` explains the data; and on `c` (a share of the fit's weight).
const RIDGE_KAPPA_SHARE: f64 = 0.1;
const RIDGE_C: f64 = 0.05;
/// `κ` stays within these: an arm with no weight at all, and one ten times the model's.
const KAPPA_RANGE: (f64, f64) = (-1.0, 10.0);

/// What a joint's arm needs beyond the model's gravity: `L(q) = κ g(q) + c`, an exponentially
/// weighted least-squares fit of the observer's `−τ_ext` on `[g(q), 1]`. A small ridge keeps
/// both at 0 (the model) until the data say otherwise and prefers `κ` where the joint carries
/// weight, so the estimate follows the pose as the arm is lowered: a push is what the pose does
/// not explain.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Load {
    /// The ridge on `κ`, (N·m)².
    ridge: f64,
    sgg: f64,
    sg1: f64,
    s11: f64,
    sgy: f64,
    s1y: f64,
    pub kappa: f64,
    pub c: f64,
}

impl Load {
    /// Nothing learned yet, for a joint whose torque limit is `limit` (N·m).
    pub fn new(limit: f64) -> Load {
        let t = RIDGE_KAPPA_SHARE * limit;
        Load {
            ridge: RIDGE_C * t * t,
            ..Load::default()
        }
    }

    /// Learn `y = −τ_ext` at gravity `g`, with the weight `a` (a tick over the memory).
    pub fn learn(&mut self, g: f64, y: f64, a: f64) {
        if !(g.is_finite() && y.is_finite()) {
            return;
        }
        self.sgg += a * (g * g - self.sgg);
        self.sg1 += a * (g - self.sg1);
        self.s11 += a * (1.0 - self.s11);
        self.sgy += a * (g * y - self.sgy);
        self.s1y += a * (y - self.s1y);
        let (p, q, r) = (self.sgg + self.ridge, self.sg1, self.s11 + RIDGE_C);
        let det = p * r - q * q;
        if det > 0.0 {
            let kappa = (r * self.sgy - q * self.s1y) / det;
            self.kappa = kappa.clamp(KAPPA_RANGE.0, KAPPA_RANGE.1);
            // The offset explains what the bounded κ does not.
            self.c = (self.s1y - q * self.kappa) / r;
        }
    }

    /// How much of a memory's worth of data the fit holds (0 … 1).
    pub fn weight(&self) -> f64 {
        self.s11
    }

    /// The torque the arm needs beyond the model's gravity `g`.
    pub fn at(&self, g: f64) -> f64 {
        self.kappa * g + self.c
    }
}

/// A joint slower than this (rad/s, 2 °/s) is still: its support is [`bounded_support`].
pub const STILL_SPEED: f64 = 0.035;

/// The support `L` the stop gives a still joint beyond the model's gravity `g`, within the
/// limit and never below an arm with no weight at all (`g + L` never pushes the limb the way
/// gravity pulls it): a limb resting on a table or held, whose observer reads the table's
/// reaction, is not pressed into it ever harder as the load unlearns the weight the table
/// carries.
pub fn bounded_support(load: f64, g: f64, limit: f64) -> f64 {
    let l = load.clamp(-limit, limit);
    if g >= 0.0 {
        l.max(-g)
    } else {
        l.min(-g)
    }
}

/// What the stop law needs of one joint at a tick.
#[derive(Clone, Copy, Debug)]
pub struct JointIn {
    pub q: f64,
    pub qd: f64,
    /// The model's gravity torque at `q`, and its inertia `M_jj` there.
    pub g: f64,
    pub m: f64,
    pub tau_ext: f64,
    pub limit: f64,
    pub rest: f64,
    /// The joint's range: the reference never leaves it.
    pub lo: f64,
    pub hi: f64,
}

/// The gains and speed in force.
#[derive(Clone, Copy, Debug)]
pub struct Gains {
    pub kp: f64,
    pub kd: f64,
    pub lower_speed: f64,
    /// The feedback is late (replies ticks behind): the observer's `τ_ext` is of an older
    /// state than the torque it is set against, so nothing is yielded to or learned from it; the
    /// support stays what was learned.
    pub late: bool,
}

/// On late feedback the stop's spring and damper are softened by these factors: a delay of a
/// few ticks in the loop leaves the paper's forearm ringing (and an arm lighter than the model
/// faster still) under the gains chosen for fresh replies.
pub const LATE_KP_FACTOR: f64 = 0.25;
pub const LATE_KD_FACTOR: f64 = 0.5;

impl Gains {
    /// The gains in force: softened on late feedback.
    pub fn in_force(&self) -> (f64, f64) {
        if self.late {
            (self.kp * LATE_KP_FACTOR, self.kd * LATE_KD_FACTOR)
        } else {
            (self.kp, self.kd)
        }
    }
}

/// Where the model's gravity on a joint is below this share of its limit, its sign says
/// nothing of which way the limb hangs (a joint at its hanging pose, or one gravity does not
/// load).
const GRAVITY_SIGN_SHARE: f64 = 0.02;

/// Whether a torque `p` beyond the support could be the arm's weight: it pulls the limb the way
/// gravity does (against the model's `g`, the torque that holds the limb up).
fn is_weight(p: f64, x: &JointIn) -> bool {
    weighs(p, x.g, x.limit)
}

fn weighs(p: f64, g: f64, limit: f64) -> bool {
    p * g < 0.0 && g.abs() > GRAVITY_SIGN_SHARE * limit
}

/// The arm's load as the session learns it while the control law runs ([`RUN_LOAD_TAU_S`]):
/// what the stop starts from. A push (the observer's torque beyond the load by
/// [`PUSH_ON_SHARE`] of the limit, filtered as in the stop) is not learned: a press the person
/// makes while the law runs would otherwise be carried by the stop's support and throw the limb
/// up when they let go during the stop. One the way gravity pulls that outlasts
/// [`YIELD_MAX_S`] is the arm's weight (its person relaxed): learned, and marked `pressed` so
/// that it is unlearned at once if it lets go (here, or in the stop); a lift is never learned.
#[derive(Clone, Copy, Debug)]
pub struct RunLoad {
    pub load: Load,
    push: f64,
    push_t0: f64,
    pub pressed: bool,
}

impl RunLoad {
    pub fn new(limit: f64) -> RunLoad {
        RunLoad {
            load: Load::new(limit),
            push: 0.0,
            push_t0: f64::NAN,
            pressed: false,
        }
    }

    /// One tick of `dt` at `t`: the observer's `tau_ext` at gravity `g`, the joint's torque
    /// `limit`.
    pub fn learn(&mut self, t: f64, dt: f64, g: f64, tau_ext: f64, limit: f64) {
        if !(g.is_finite() && tau_ext.is_finite()) {
            return;
        }
        let now = tau_ext + self.load.at(g);
        self.push += dt / (PUSH_FILTER_S + dt) * (now - self.push);
        let p = self.push;
        let settled = self.load.weight() >= 0.5;
        if !(settled && p.abs() > PUSH_ON_SHARE * limit) {
            self.push_t0 = f64::NAN;
            self.load.learn(g, -tau_ext, dt / (RUN_LOAD_TAU_S + dt));
            return;
        }
        if self.pressed && !weighs(p, g, limit) {
            // The press learned as weight let go: what the arm needs is what the observer reads.
            self.load.learn(g, -tau_ext, 1.0);
            self.pressed = false;
            self.push_t0 = f64::NAN;
            return;
        }
        if self.push_t0.is_nan() {
            self.push_t0 = t;
        } else if t - self.push_t0 > YIELD_MAX_S && weighs(p, g, limit) {
            self.load.learn(g, -tau_ext, 1.0);
            self.pressed = true;
            self.push_t0 = f64::NAN;
        }
    }
}

/// One joint of the controlled stop: its reference, the arm's load and whether it yields.
#[derive(Clone, Copy, Debug, Default)]
pub struct JointStop {
    pub r: f64,
    pub rd: f64,
    pub load: Load,
    /// The support beyond the model's gravity at the last tick (N·m).
    pub support: f64,
    /// Yielding to a push since this time (NaN: not yielding).
    yield_t0: f64,
    /// A push the way gravity pulls outlasted [`YIELD_MAX_S`]: it is learned as the arm's
    /// weight, not yielded to again until the support carries it…
    absorbing: bool,
    /// …and, if it was a person pressing, unlearned at once when they let go (a push the other
    /// way: the support lifting the limb).
    pressed: bool,
    /// The person's torque beyond the support, filtered ([`PUSH_FILTER_S`]).
    push: f64,
    /// The largest `|push|` of the present yield.
    push_peak: f64,
    /// The load's memory in this stop (s): [`FAST_LOAD_TAU_S`] for a load that had seen less
    /// than half a memory of the arm when the stop began (a stop in the session's first
    /// second), [`STOP_LOAD_TAU_S`] otherwise.
    memory: f64,
}

/// What a tick of the stop law did to one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointOut {
    pub tau: f64,
    /// Its reference is at the rest pose, at rest, and it does not yield.
    pub arrived: bool,
    /// It began (`Some(true)`) or ended (`Some(false)`) yielding to a push at this tick.
    pub yield_change: Option<bool>,
}

impl JointStop {
    /// Begin at the joint's state with the load learned so far: the reference there at its
    /// velocity. With less than half a memory's worth of data (a stop in the first second), the
    /// load is what the arm needs now, from the observer — once the observer has run for
    /// [`OBSERVER_SETTLED`] of a memory (its first ticks are its own start, not the arm's).
    /// Begin from the session's load ([`RunLoad`]): a press it learned as weight stays marked.
    pub fn begin_from(x: &JointIn, run: &RunLoad) -> JointStop {
        let mut s = JointStop::begin(x, run.load);
        s.pressed = run.pressed;
        s
    }

    pub fn begin(x: &JointIn, mut load: Load) -> JointStop {
        let unsettled = load.weight() < 0.5;
        if (OBSERVER_SETTLED..0.5).contains(&load.weight()) {
            load.learn(x.g, -x.tau_ext, 1.0 - load.weight());
        }
        JointStop {
            r: x.q.clamp(x.lo, x.hi),
            rd: if x.qd.is_finite() { x.qd } else { 0.0 },
            support: bounded_support(load.at(x.g), x.g, x.limit),
            push: x.tau_ext + load.at(x.g),
            load,
            yield_t0: f64::NAN,
            absorbing: false,
            pressed: false,
            push_peak: 0.0,
            memory: if unsettled {
                FAST_LOAD_TAU_S
            } else {
                STOP_LOAD_TAU_S
            },
        }
    }

    /// Go on from where the limb is, at rest, with the load as it was (a slower lowering, a
    /// limb moved off the rest pose, the operator's lowering).
    pub fn restart(&mut self, x: &JointIn) {
        self.r = x.q.clamp(x.lo, x.hi);
        self.rd = 0.0;
    }

    /// Learn the load now from the observer's torque (a sag: more support at once).
    pub fn relearn(&mut self, x: &JointIn) {
        self.load.learn(x.g, -x.tau_ext, 0.5);
    }

    pub fn yielding(&self) -> bool {
        self.yield_t0.is_finite()
    }

    /// One tick of `dt` at time `t`. With `hold`, the reference stays where it is (the limb is
    /// held, not lowered).
    pub fn step(&mut self, t: f64, dt: f64, x: &JointIn, k: &Gains, hold: bool) -> JointOut {
        let now = if k.late {
            0.0
        } else {
            x.tau_ext + self.load.at(x.g)
        };
        self.push += dt / (PUSH_FILTER_S + dt) * (now - self.push);
        let p = self.push;
        let mut yield_change = None;
        let mut over = p.abs() < PUSH_OFF_SHARE * x.limit;
        if self.yielding() {
            self.push_peak = self.push_peak.max(p.abs());
            over |= p.abs() < PUSH_OFF_PEAK * self.push_peak;
            // Only a push the way gravity pulls is ever a load (the arm grew heavier, its person
            // relaxed: more support). A push that lifts the limb, or one on a joint gravity
            // hardly loads, is the person's however long it lasts: learned, it would take the
            // support away, and the limb would fall the moment they let go (held up for 3 s,
            // the forearm fell at 124 °/s). Its yield ends after the same time, from where the
            // limb is, the support as it was, and begins again while the person pushes.
            let too_long = t - self.yield_t0 > YIELD_MAX_S;
            if over || too_long {
                let weight = too_long && !over && is_weight(p, x);
                self.yield_t0 = f64::NAN;
                self.absorbing = weight;
                self.pressed |= weight;
                if weight {
                    // What the spring held it with is a load, carried by the support from now
                    // on (so nothing falls away when the reference moves to the limb).
                    self.load.learn(x.g, -x.tau_ext, 1.0);
                }
                self.restart(x);
                yield_change = Some(false);
            }
        } else if over {
            self.absorbing = false;
        } else if self.pressed && !is_weight(p, x) && p.abs() > PUSH_ON_SHARE * x.limit {
            // The weight learned was a person pressing the limb, and they let go: the support
            // now lifts it. What the arm needs is what the observer reads now, learned at once
            // rather than forgotten over the load's memory while the limb is thrown up.
            // (Still marked: a press that turns into a lift without letting go crosses here
            // while part of it is still on, and is unlearned again as it goes.)
            self.load.learn(x.g, -x.tau_ext, 1.0);
            self.absorbing = false;
            self.restart(x);
        } else if p.abs() > PUSH_ON_SHARE * x.limit
            && p.abs() < PUSH_MAX_SHARE * x.limit
            && !self.absorbing
        {
            self.yield_t0 = t;
            self.push_peak = p.abs();
            yield_change = Some(true);
        }
        let arrived = if self.yielding() {
            self.follow(p.signum(), dt, x, k);
            false
        } else {
            if !k.late {
                self.load.learn(x.g, -x.tau_ext, dt / (self.memory + dt));
            }
            if hold {
                self.rd = 0.0;
                false
            } else {
                self.advance(dt, x, k)
            }
        };
        // (A load still learning the arm, a stop in the session's first second, is not bounded:
        // what the observer reads there is the arm, not a table.)
        self.support = if x.qd.abs() < STILL_SPEED && self.memory == STOP_LOAD_TAU_S {
            bounded_support(self.load.at(x.g), x.g, x.limit)
        } else {
            self.load.at(x.g).clamp(-x.limit, x.limit)
        };
        let (kp, kd) = k.in_force();
        let kd = damping(kp, kd, x.m);
        let law = x.g + self.support + kp * (self.r - x.q) + kd * (self.rd - x.qd);
        JointOut {
            tau: law.clamp(-x.limit, x.limit),
            arrived,
            yield_change,
        }
    }

    /// Yielding: the reference follows the limb the way it is pushed (`s`), at up to the yield
    /// speed, and never pulls it back: once the limb no longer outruns it, it is at the limb.
    fn follow(&mut self, s: f64, dt: f64, x: &JointIn, k: &Gains) {
        let v = YIELD_SPEED_FACTOR * k.lower_speed;
        let ahead = s * (x.q - self.r);
        if ahead <= 0.0 || s * x.qd < 0.5 * v {
            self.r = x.q;
            self.rd = 0.0;
        } else {
            self.r += s * (v * dt).min(ahead);
            self.rd = s * v;
        }
        if self.r < x.lo || self.r > x.hi {
            self.r = self.r.clamp(x.lo, x.hi);
            self.rd = 0.0;
        }
    }

    /// Move the reference one tick toward the rest pose: bounded deceleration and speed.
    /// Returns whether it has arrived.
    fn advance(&mut self, dt: f64, x: &JointIn, k: &Gains) -> bool {
        let v_max = k.lower_speed;
        let dv = STOP_DECEL * dt;
        let d = x.rest - self.r;
        if d.abs() <= (self.rd.abs() * dt).max(1e-9) && self.rd.abs() <= 2.0 * dv {
            self.r = x.rest;
            self.rd = 0.0;
            return true;
        }
        let goal = d.signum() * v_max.min((2.0 * STOP_DECEL * d.abs()).sqrt());
        self.rd += (goal - self.rd).clamp(-dv, dv);
        // Never faster away from the rest pose than the limb: the stop decelerates a joint, it
        // does not pull it on (a velocity estimate that spiked, a joint braked by the person).
        let away = -d.signum();
        if away * self.rd > (away * x.qd).max(0.0) {
            self.rd = away * (away * x.qd).max(0.0);
        }
        self.r += self.rd * dt;
        // On a leash: toward rest, never further ahead of a limb that is not moving away from
        // rest than the lead ([`LEAD_SHARE`]); it waits for the limb.
        let toward = d.signum();
        let lead = LEAD_SHARE * x.limit / k.in_force().0.max(1e-9);
        if toward * self.rd >= 0.0 && toward * x.qd >= 0.0 && toward * (self.r - x.q) > lead {
            self.r = x.q + toward * lead;
            self.rd = toward * (toward * x.qd).clamp(0.0, v_max);
        }
        if self.r < x.lo || self.r > x.hi {
            self.r = self.r.clamp(x.lo, x.hi);
            self.rd = 0.0;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_load_is_what_the_model_does_not_explain_and_follows_the_pose() {
        // An arm 40 % heavier than the model: −τ_ext = 0.4 g(q), seen over a moving elbow.
        let mut l = Load::new(9.0);
        assert_eq!(l.at(3.0), 0.0);
        // Near its hanging pose the model's gravity says little: an offset, never a huge κ.
        let mut near = Load::new(9.0);
        for k in 0..2000 {
            near.learn(0.02 * (k as f64 * 0.05).sin(), 0.3, 0.004 / 0.3);
        }
        assert!(
            near.kappa.abs() < 0.5 && (near.c - 0.3).abs() < 0.05,
            "{near:?}"
        );
        for k in 0..2000 {
            let g = 3.0 * (k as f64 * 0.004 * 5.0).sin();
            l.learn(g, 0.4 * g, 0.004 / 0.3);
        }
        assert!((l.kappa - 0.4).abs() < 0.02, "{l:?}");
        assert!(l.c.abs() < 0.02, "{l:?}");
        // At a pose it never saw, the load is where the pose puts it.
        assert!((l.at(2.5) - 1.0).abs() < 0.03);
        // A joint that carries no weight: an offset.
        let mut l = Load::new(9.0);
        for _ in 0..2000 {
            l.learn(0.0, -0.7, 0.004 / 0.3);
        }
        assert!((l.at(0.0) + 0.7).abs() < 0.05, "{l:?}");
        // Not a number learns nothing.
        let before = l;
        l.learn(f64::NAN, 1.0, 0.5);
        assert_eq!(l, before);
    }

    fn joint(q: f64, qd: f64, tau_ext: f64) -> JointIn {
        JointIn {
            q,
            qd,
            g: 2.0 * q.sin(),
            m: 0.06,
            tau_ext,
            limit: 9.0,
            rest: 0.0,
            lo: -0.2,
            hi: 2.6,
        }
    }

    /// A load that has seen a second of an arm the model explains.
    fn settled() -> Load {
        let mut l = Load::new(9.0);
        for _ in 0..250 {
            l.learn(2.0, 0.0, 0.004 / 0.304);
        }
        l
    }

    const K: Gains = Gains {
        kp: 20.0,
        kd: 2.0,
        lower_speed: 0.26,
        late: false,
    };

    #[test]
    fn a_push_is_yielded_to_and_the_lowering_goes_on_from_where_the_limb_is() {
        let mut s = JointStop::begin(&joint(1.5, 0.0, 0.0), settled());
        let out = s.step(0.0, 0.004, &joint(1.5, 0.0, 0.0), &K, false);
        assert_eq!(out.yield_change, None);
        assert!((out.tau - 2.0 * 1.5f64.sin()).abs() < 0.05, "{out:?}");
        // A person pushes 4 N·m down (at once: a hand takes longer): yielded to within a few
        // ticks, and hardly learned meanwhile.
        let load = s.load;
        let mut t = 0.004;
        let mut q = 1.5;
        while !s.yielding() {
            q -= 0.004;
            s.step(t, 0.004, &joint(q, -1.0, -4.0), &K, false);
            t += 0.004;
            assert!(t < 0.1, "not yielding after {t} s");
        }
        assert!(t < 0.07, "yields after {t} s");
        let learned = s.load;
        assert!((learned.at(2.0) - load.at(2.0)).abs() < 0.8, "{learned:?}");
        // The reference follows the limb down and never pulls it back up.
        for _ in 0..50 {
            q -= 0.02;
            let r0 = s.r;
            s.step(t, 0.004, &joint(q, -1.0, -4.0), &K, false);
            assert!(s.r >= q - 1e-12 && s.r <= r0 + 1e-12, "{} vs {q}", s.r);
            assert_eq!(s.load, learned);
            t += 0.004;
        }
        // Let go, the limb slowing: the reference is at the limb (it moves on by a tick's
        // lowering at most), and lowering goes on from there.
        let mut over = None;
        for _ in 0..100 {
            let out = s.step(t, 0.004, &joint(q, -0.1, 0.0), &K, false);
            t += 0.004;
            if out.yield_change == Some(false) {
                over = Some(s.r);
                break;
            }
        }
        let r = over.expect("the push ends");
        assert!(
            (r - q).abs() < 1e-3 && s.rd.abs() < 0.03,
            "{r} {q} {}",
            s.rd
        );
        let out = s.step(t, 0.004, &joint(q, -0.1, 0.0), &K, false);
        assert!(s.r < q && !out.arrived);
    }

    /// Hold the joint still under `tau_ext` for `secs` s from `t`: when its yields began and
    /// ended.
    fn press(s: &mut JointStop, t: &mut f64, secs: f64, tau_ext: f64) -> (Vec<f64>, Vec<f64>) {
        let (mut began, mut ended) = (Vec::new(), Vec::new());
        let end = *t + secs;
        while *t < end {
            let out = s.step(*t, 0.004, &joint(1.0, 0.0, tau_ext), &K, true);
            match out.yield_change {
                Some(true) => began.push(*t),
                Some(false) => ended.push(*t),
                None => {}
            }
            *t += 0.004;
        }
        (began, ended)
    }

    #[test]
    fn a_long_lift_is_never_learned_and_a_long_press_is_unlearned_at_the_let_go() {
        // Lifted 3 N·m for 3 s (with gravity's g > 0 here, τ_ext > 0 lifts): yielded to in
        // turns of YIELD_MAX_S, never learned — learned, the support would be 3 N·m short at
        // the let-go and the limb would fall.
        let mut s = JointStop::begin(&joint(1.0, 0.0, 0.0), settled());
        let before = s.support;
        let mut t = 0.0;
        let (began, ended) = press(&mut s, &mut t, 3.0, 3.0);
        assert!(began.len() >= 2 && !ended.is_empty(), "{began:?} {ended:?}");
        assert!(
            (ended[0] - began[0] - YIELD_MAX_S).abs() < 0.01,
            "{began:?} {ended:?}"
        );
        assert!(
            began[1] - ended[0] < 0.05,
            "yields again at once: {began:?} {ended:?}"
        );
        assert!(
            (s.support - before).abs() < 0.3,
            "{} from {before}",
            s.support
        );
        // Pressed down as long: the arm's weight as far as the stop can tell — learned…
        let mut s = JointStop::begin(&joint(1.0, 0.0, 0.0), settled());
        let mut t = 0.0;
        let (began, ended) = press(&mut s, &mut t, 3.0, -3.0);
        assert_eq!((began.len(), ended.len()), (1, 1), "{began:?} {ended:?}");
        assert!((s.support - 3.0).abs() < 0.2, "{}", s.support);
        assert!(!s.yielding());
        // …and when the person lets go (the observer reads nothing external: the model explains
        // the limb), the support would lift it by the 3 N·m it learned: unlearned at once, not
        // thrown up over the load's memory.
        press(&mut s, &mut t, 0.2, 0.0);
        assert!(s.support.abs() < 0.3, "{}", s.support);
    }

    #[test]
    fn the_damping_is_enough_for_the_joint() {
        // The forearm (0.06 kg·m²): the rig's k_d. The whole arm on the shoulder (0.5): at
        // least a damping ratio of 0.5.
        assert_eq!(damping(20.0, 2.0, 0.06), 2.0);
        assert!((damping(20.0, 2.0, 0.5) - 2.0 * 0.5 * 10f64.sqrt()).abs() < 1e-12);
    }
}
