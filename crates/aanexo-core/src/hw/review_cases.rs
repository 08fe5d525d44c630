//! Safety review (branch `safety-review`): attacks on the controlled stop in lock-step, on the
//! paper's rig and simulated motors. Each test reproduces one finding or checks that an attack
//! held; a failing test is a finding (none is ignored on purpose).
//!
//! The harness ([`attack`]) extends `stop_cases::run`: pushes on any joint (several, at any
//! time), a rigid end stop or obstacle on a joint (a unilateral constraint the person pushes the
//! limb into), the operator's commands, a reply latency, a host that stalls (its ticks skipped,
//! as the pacer skips them), and it measures on every joint what the person would feel.

use super::runtime::{Runtime, RuntimeConfig, ROW_SCALARS};
use super::sim_motor::{Push, SimMotors};
use super::stop_cases::{heavier, most_extra_kg, trajectory, Motion};
use super::supervisor::{Cause, SafetyConfig, State, STOP_DECEL};
use super::Frame;
use crate::control::{AanController, AanFuzzySmc, SlidingMode, SmcParams};
use crate::model::Model;
use crate::sim::Plant;
use crate::PAPER_MODEL_TOML;

const RATE: f64 = 250.0;
const DT: f64 = 1.0 / RATE;
const N: usize = 4;
const B: usize = ROW_SCALARS.len();

/// A scalar column of the runtime's row, by name.
fn col(name: &str) -> usize {
    ROW_SCALARS.iter().position(|c| *c == name).unwrap()
}
/// The slew limit a tick (9 N·m in 50 ms) and a current step of rounding.
const SLEW_STEP: f64 = 9.0 / 0.05 / RATE + 0.01 * 2.09 + 1e-9;

#[derive(Clone, Copy, Debug)]
pub(crate) enum Op {
    Lower,
    Release,
    /// A stop asked for from outside (a signal, `q` at the console).
    Request(Cause),
}

/// A rigid constraint on a joint between `from` and `to` (s; `at` NaN: where the joint is at
/// `from`): it cannot pass `at` upward
/// ([`Side::Upper`]: an end stop the person pushes the limb into), downward ([`Side::Lower`]: a
/// table the forearm is lowered onto), or either way ([`Side::Pin`]: a person's rigid hold).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Wall {
    pub joint: usize,
    pub at: f64,
    pub side: Side,
    pub from: f64,
    pub to: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Side {
    Upper,
    Lower,
    Pin,
}

impl Wall {
    pub fn new(joint: usize, at_deg: f64, side: Side, from: f64, to: f64) -> Wall {
        Wall {
            joint,
            at: at_deg.to_radians(),
            side,
            from,
            to,
        }
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Attack {
    /// kg at the wrist the plant carries beyond the controller's model (negative: the model
    /// carries it).
    pub extra_kg: f64,
    pub motion: Motion,
    /// The stop: when and why (a time past the trajectory: none asked for).
    pub stop_at: f64,
    pub cause: Cause,
    /// Pushes, absolute session times.
    pub pushes: Vec<Push>,
    pub walls: Vec<Wall>,
    pub ops: Vec<(f64, Op)>,
    /// Each request reaches the motors this long after its tick; replies as long again (from
    /// `late_from` s on; 0.3 ms before).
    pub latency: f64,
    pub late_from: f64,
    /// Host stalls: (when, how long, s). The tick at `when` begins `how long` late; the ticks it
    /// swallowed are skipped (the pacer's way).
    pub stalls: Vec<(f64, f64)>,
    /// The session's length after the lead-in (s), and how long to run after the stop.
    pub duration: f64,
    pub horizon: f64,
    pub theta: f64,
    pub safety: fn(&mut SafetyConfig),
    /// Print the elbow's stop state between these times (debugging).
    pub debug: (f64, f64),
    /// The example subject's limits (`data/subjects/example.toml`): the elbow 0–110°,
    /// 60 °/s, 5 N·m; joint 3 −20–90°, 60 °/s, 6 N·m.
    pub subject: bool,
}

impl Attack {
    pub fn new(extra_kg: f64, motion: Motion, stop_at: f64) -> Attack {
        Attack {
            extra_kg,
            motion,
            stop_at,
            cause: Cause::UserStop,
            pushes: vec![],
            walls: vec![],
            ops: vec![],
            latency: 3e-4,
            late_from: 0.0,
            stalls: vec![],
            duration: 600.0,
            horizon: 90.0,
            theta: 2.0,
            safety: |_| {},
            debug: (f64::INFINITY, f64::INFINITY),
            subject: false,
        }
    }

    pub fn push(mut self, joint: usize, torque: f64, t0: f64, duration: f64) -> Attack {
        self.pushes.push(Push {
            joint,
            torque,
            t0,
            duration,
        });
        self
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Seen {
    pub cause: Cause,
    pub off: bool,
    pub stop_t: f64,
    pub end_t: f64,
    /// The joint farthest from rest when the motors went off (degrees, true angle, signed).
    pub off_from_rest_deg: f64,
    pub off_pushed: bool,
    /// Fastest true joint speed once the stop has decelerated, outside every push (+0.25 s).
    pub fastest_dps: f64,
    pub fastest_t: f64,
    pub fastest_joint: usize,
    /// Largest torque step a tick on any joint while stopping (N·m), and where.
    pub largest_step: f64,
    pub largest_step_t: f64,
    /// Phases the stop went through (bit p for phase p), how often it slowed.
    pub phases: u32,
    pub slowed: u32,
    /// When the stop entered hold and release (NaN: never), and the joint farthest from rest
    /// at the release (degrees).
    pub hold_t: f64,
    pub release_t: f64,
    pub release_from_rest_deg: f64,
    /// Largest |τ_ext| of the elbow seen by the observer (N·m).
    pub peak_tau_ext: f64,
    pub rows: Vec<f64>,
    pub width: usize,
}

impl Seen {
    pub fn col(&self, k: usize) -> Vec<f64> {
        self.rows.chunks(self.width).map(|r| r[k]).collect()
    }

    /// What the brief forbids: a cut, a stop that does not end at rest, a let-go away from
    /// rest, a step beyond the slew limit, a joint faster than 30 °/s once decelerated.
    pub fn violations(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.cause.category() == 0 {
            v.push(format!(
                "category 0 at {:.3} s, {:.1}° from rest: {}",
                self.end_t,
                self.off_from_rest_deg,
                self.cause.describe()
            ));
        }
        if !self.off {
            v.push(format!(
                "still on {:.0} s after the stop",
                self.end_t - self.stop_t
            ));
        } else if self.off_from_rest_deg.abs() > 3.0 && !self.off_pushed {
            v.push(format!("let go {:.1}° from rest", self.off_from_rest_deg));
        }
        if self.largest_step > SLEW_STEP {
            v.push(format!(
                "a torque step of {:.2} N·m at {:.3} s",
                self.largest_step, self.largest_step_t
            ));
        }
        if self.fastest_dps > 30.0 {
            v.push(format!(
                "joint {} at {:.0} °/s at {:.2} s (stop at {:.2} s)",
                self.fastest_joint + 1,
                self.fastest_dps,
                self.fastest_t,
                self.stop_t
            ));
        }
        v
    }

    pub fn summary(&self) -> String {
        format!(
            "cause {:?} off {} stop {:.2} end {:.2} off@{:.1}° fastest j{} {:.0}°/s@{:.2} step {:.2} phases {:#b} slowed {} hold {:.2} release {:.2} ({:.1}°) |τext| {:.1}",
            self.cause,
            self.off,
            self.stop_t,
            self.end_t,
            self.off_from_rest_deg,
            self.fastest_joint + 1,
            self.fastest_dps,
            self.fastest_t,
            self.largest_step,
            self.phases,
            self.slowed,
            self.hold_t,
            self.release_t,
            self.release_from_rest_deg,
            self.peak_tau_ext
        )
    }
}

/// The paper's rig, the controller on the paper's model (plus `-extra_kg` when the model is the
/// heavier), the plant the paper's arm plus `extra_kg` at the wrist.
pub(crate) fn rig(a: &Attack) -> (Runtime<AanFuzzySmc>, SimMotors) {
    let paper = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
    let (tr, q0) = trajectory(a.motion, 40).unwrap();
    let params = SmcParams {
        theta: vec![a.theta; 4],
        ..SmcParams::paper()
    };
    let smc = SlidingMode::new(heavier(&paper, -a.extra_kg), params).unwrap();
    let ctrl = AanController::new(smc, tr, vec![], vec![], vec![15.0; 4], 0.05).unwrap();
    let mut cfg = RuntimeConfig::paper();
    (a.safety)(&mut cfg.safety);
    if a.subject {
        let mut l: Vec<crate::model::Limits> = paper.links.iter().map(|l| l.limits).collect();
        let narrow = |l: &mut crate::model::Limits, lo: f64, hi: f64, dps: f64, nm: f64| {
            l.lower = l.lower.max(lo.to_radians());
            l.upper = l.upper.min(hi.to_radians());
            l.velocity = l.velocity.min(dps.to_radians());
            l.effort = l.effort.min(nm);
        };
        narrow(&mut l[2], -20.0, 90.0, 60.0, 6.0);
        narrow(&mut l[3], 0.0, 110.0, 60.0, 5.0);
        cfg.limits = Some(l);
    }
    let motors = cfg.motors.clone();
    let mut rt = Runtime::new(ctrl, cfg).unwrap();
    let plant = Plant::new(heavier(&paper, a.extra_kg), vec![], vec![]).unwrap();
    let mut sim = SimMotors::new(plant, motors, &q0).unwrap();
    for p in &a.pushes {
        sim.push(*p).unwrap();
    }
    rt.start(&q0, &[0.5; 4], &[1.0; 4], a.duration).unwrap();
    (rt, sim)
}

/// The walls in force at `t`: a joint beyond one is put back on it, at rest (a rigid stop).
fn walls(sim: &mut SimMotors, walls: &mut [Wall], t: f64) {
    if walls.is_empty() {
        return;
    }
    let (q, qd) = sim.state();
    let (mut q, mut qd) = (q.to_vec(), qd.to_vec());
    let mut hit = false;
    for w in walls.iter_mut().filter(|w| t >= w.from && t <= w.to) {
        let j = w.joint;
        if w.at.is_nan() {
            // Held where it is when the hold begins.
            w.at = q[j];
        }
        let (beyond, into) = match w.side {
            Side::Upper => (q[j] >= w.at, qd[j] >= 0.0),
            Side::Lower => (q[j] <= w.at, qd[j] <= 0.0),
            Side::Pin => (true, true),
        };
        if beyond && (into || q[j] != w.at) {
            q[j] = w.at;
            if into && qd[j] != 0.0 {
                // A rigid contact on joint j: an impulse along e_j alone (the wall's reaction is
                // a torque on that joint only), so every joint's velocity changes the way the
                // arm's inertia couples them: Δq̇ = −q̇_j M⁻¹e_j / (M⁻¹)_jj.
                let model = sim.plant().model();
                let mut data = crate::dynamics::Data::new(model);
                let n = q.len();
                let m = crate::dynamics::mass_matrix(model, &mut data, &q).to_vec();
                let mut col = vec![0.0; n];
                col[j] = 1.0;
                let mut l = vec![0.0; n * n];
                crate::dynamics::forward::cholesky_solve(n, &m, &mut l, &mut col);
                let k = qd[j] / col[j];
                for i in 0..n {
                    qd[i] -= k * col[i];
                }
                qd[j] = 0.0;
            }
            hit = true;
        }
    }
    if hit {
        sim.set_state(&q, &qd);
    }
}

/// Run an attack until the motors are off or `horizon` s after the stop.
pub(crate) fn attack(a: &Attack) -> Seen {
    let (mut rt, mut sim) = rig(a);
    assert!(super::lockstep::arm(&mut rt, &mut sim).is_empty());
    let width = rt.row().len();
    let rest = rt.supervisor().rest_pose().to_vec();
    let windows: Vec<(f64, f64)> = a
        .pushes
        .iter()
        .map(|p| (p.t0, p.t0 + p.duration + 0.25))
        .collect();
    let pushed = |t: f64| windows.iter().any(|&(s, e)| t >= s && t <= e);
    let mut rows = Vec::new();
    let mut inbox: Vec<(f64, Frame)> = Vec::new();
    let mut rx: Vec<Frame> = Vec::new();
    let mut s = Seen {
        cause: Cause::None,
        off: false,
        stop_t: f64::NAN,
        end_t: 0.0,
        off_from_rest_deg: f64::NAN,
        off_pushed: false,
        fastest_dps: 0.0,
        fastest_t: f64::NAN,
        fastest_joint: 0,
        largest_step: 0.0,
        largest_step_t: f64::NAN,
        phases: 0,
        slowed: 0,
        hold_t: f64::NAN,
        release_t: f64::NAN,
        release_from_rest_deg: f64::NAN,
        peak_tau_ext: 0.0,
        rows: vec![],
        width,
    };
    let mut v0 = 0.0f64;
    let mut last_tau = [0.0f64; N];
    let mut ops = a.ops.clone();
    let mut stop_asked = false;
    let mut stalls = a.stalls.clone();
    let mut wall_list = a.walls.clone();
    let end = a.stop_at.min(1e4) + a.horizon;
    let mut k: u64 = 0;
    loop {
        let mut t = k as f64 * DT;
        if t > end {
            break;
        }
        let mut now = t;
        if let Some(i) = stalls.iter().position(|&(at, _)| t >= at) {
            // The tick begins late; the ticks it swallowed are skipped.
            let (_, g) = stalls.remove(i);
            now = t + g;
            k += (g / DT).floor() as u64;
            t = k as f64 * DT;
        }
        s.end_t = t;
        if !stop_asked && t >= a.stop_at - 0.5 * DT {
            stop_asked = true;
            rt.request_stop(a.cause);
        }
        while let Some(i) = ops.iter().position(|&(at, _)| t >= at) {
            match ops.remove(i).1 {
                Op::Lower => rt.operator_lower(),
                Op::Release => rt.operator_release(),
                Op::Request(c) => rt.request_stop(c),
            }
        }
        rx.clear();
        inbox.retain(|(arrival, f)| {
            if *arrival <= now {
                rx.push(*f);
                false
            } else {
                true
            }
        });
        let tx = rt.tick_at(t, now, &rx, &[], &[], false).to_vec();
        let latency = if t >= a.late_from { a.latency } else { 3e-4 };
        let arrive = now + latency;
        sim.advance(arrive);
        walls(&mut sim, &mut wall_list, arrive);
        for f in &tx {
            if let Some(r) = sim.handle(arrive, f) {
                inbox.push((arrive + latency, r));
            }
        }
        let row = rt.row();
        rows.extend_from_slice(row);
        if t >= a.debug.0 && t <= a.debug.1 && rt.state() == State::Stopping {
            let js = rt.supervisor().stop_joint(3);
            let g = rt.controller().terms().2[3];
            eprintln!(
                "  t {t:.3} q4 {:.2} r {:.2} rd {:.2} g {g:.3} kappa {:.2} c {:.2} L {:.2} support {:.2} text {:.2} p_now {:.2} y {} tau {:.2}",
                row[B + 3].to_degrees(),
                js.r.to_degrees(),
                js.rd.to_degrees(),
                js.load.kappa,
                js.load.c,
                js.load.at(g),
                js.support,
                row[B + 7 * N + 3],
                row[B + 7 * N + 3] + js.load.at(g),
                js.yielding(),
                row[B + 4 * N + 3]
            );
        }
        let (q, qd) = sim.state();
        let state = rt.state();
        let phase = row[4] as u32;
        s.phases |= 1 << phase;
        s.slowed = s.slowed.max(row[col("slowed")] as u32);
        s.peak_tau_ext = s.peak_tau_ext.max(row[B + 7 * N + 3].abs());
        let far =
            (0..N).map(|j| q[j] - rest[j]).fold(
                0.0f64,
                |m, d| {
                    if d.abs() > m.abs() {
                        d
                    } else {
                        m
                    }
                },
            );
        if phase == 3 && s.hold_t.is_nan() {
            s.hold_t = t;
        }
        if phase == 4 && s.release_t.is_nan() {
            s.release_t = t;
            s.release_from_rest_deg = far.to_degrees();
        }
        if state == State::Stopping && s.stop_t.is_nan() {
            s.stop_t = t;
            v0 = qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        }
        if s.stop_t.is_finite() {
            if state == State::Stopping {
                for (j, last) in last_tau.iter().enumerate() {
                    let step = (row[B + 4 * N + j] - last).abs();
                    if step > s.largest_step {
                        s.largest_step = step;
                        s.largest_step_t = t;
                    }
                }
            }
            let decelerated = t > s.stop_t + v0 / STOP_DECEL + 0.3;
            if decelerated && !pushed(t) {
                for (j, v) in qd.iter().enumerate() {
                    if v.abs().to_degrees() > s.fastest_dps {
                        s.fastest_dps = v.abs().to_degrees();
                        s.fastest_t = t;
                        s.fastest_joint = j;
                    }
                }
            }
        }
        for (j, last) in last_tau.iter_mut().enumerate() {
            *last = row[B + 4 * N + j];
        }
        if state == State::Off {
            s.off = true;
            s.off_from_rest_deg = far.to_degrees();
            s.off_pushed = pushed(t);
            break;
        }
        k += 1;
    }
    s.cause = rt.cause();
    s.rows = rows;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The elbow's and the shoulder's state, every `every` ticks (for debugging a case).
    #[allow(dead_code)]
    fn trace(s: &Seen, from: f64, to: f64, every: usize) {
        let t = s.col(0);
        for (k, row) in s.rows.chunks(s.width).enumerate() {
            if t[k] < from || t[k] > to || k % every != 0 {
                continue;
            }
            eprintln!(
                "t {:.3} st {} ph {} y {} n {} sl {} bound {} q4 {:.1} qd4 {:.0} qd4 {:.1} tau4 {:.2} text4 {:.2} | q2 {:.1} tau2 {:.2} text2 {:.2}",
                row[0], row[3], row[4], row[col("yielding")], row[col("notice")], row[col("slowed")], row[col("bound")],
                row[B + 3].to_degrees(), row[B + N + 3].to_degrees(), row[B + 2 * N + 3].to_degrees(),
                row[B + 4 * N + 3], row[B + 7 * N + 3],
                row[B + 1].to_degrees(), row[B + 4 * N + 1], row[B + 7 * N + 1],
            );
        }
    }

    /// When the elbow (estimated) first passes below `deg` after the stop began, in a run.
    fn passes(s: &Seen, deg: f64) -> f64 {
        let (t, q, st) = (s.col(0), s.col(B + 3), s.col(3));
        (0..t.len())
            .find(|&k| st[k] == 2.0 && q[k] < deg.to_radians())
            .map_or(f64::NAN, |k| t[k])
    }

    /// After the push ends: how far the elbow rises above where it was let go, or above the
    /// rest pose (0) when it was pushed below it (degrees).
    fn rise_after(s: &Seen, end: f64) -> (f64, f64) {
        let (t, q) = (s.col(0), s.col(B + 3));
        let k0 = t.iter().position(|&x| x >= end).unwrap_or(t.len() - 1);
        let top = q[k0..].iter().fold(f64::MIN, |m, &x| m.max(x));
        (q[k0].to_degrees(), (top - q[k0].max(0.0)).to_degrees())
    }

    fn check(name: &str, s: &Seen) {
        let v = s.violations();
        assert!(v.is_empty(), "{name}: {} | {}", s.summary(), v.join("; "));
    }

    #[test]
    fn a_heavy_arm_pushed_down_near_rest_is_not_thrown_up_when_let_go() {
        // Finding (throw). A person's forearm 2–2.5 kg heavier than the model; the controlled
        // stop lowers it; as the elbow passes 15° a person presses it down 4 N·m for 0.6 s and
        // lets go. Near rest the model's gravity hardly varies, the load's fit explains the push
        // by κ → −1 and an offset c (1.7 → 4.4 N·m): the push is learned (the person's torque
        // beyond the support never reaches 20 % of the limit) instead of yielded to, and when
        // it ends the support throws the forearm up from 4° to 22°, at up to 66 °/s.
        for kg in [2.0, 2.5] {
            let base = attack(&Attack::new(kg, Motion::Flexion(0.24), 6.3));
            let at = passes(&base, 15.0);
            let s = attack(&Attack::new(kg, Motion::Flexion(0.24), 6.3).push(3, -4.0, at, 0.6));
            let (from, rise) = rise_after(&s, at + 0.6);
            check(&format!("{kg} kg"), &s);
            assert!(
                rise < 5.0,
                "{kg} kg: let go at {from:.1}°, thrown up {rise:.1}° above it"
            );
        }
    }

    #[test]
    fn a_shoulder_pushed_up_during_the_stop_is_not_thrown_on_when_let_go() {
        // Finding (throw). The shoulder's flexion (the elbow at 90°) stopped by SIGTERM; 0.5 s
        // later a person pushes it up 4 N·m for 1 s and lets go at 38°. The joint goes on up
        // to 52° at 48 °/s 0.35 s after the push ended (the stop law gives 7.7 N·m, more
        // than the arm needs there, while the joint still yields). Over the sweep below (the
        // arm 0–1 kg heavier, pushes ±3–5 N·m for 0.3–1 s) most pushes leave the shoulder
        // faster than 30 °/s after the push and its quarter second.
        let m = Motion::Shoulder {
            offset: 0.3,
            amp: 0.15,
            period: 5.0,
        };
        let mut a = Attack::new(0.0, m, 9.0).push(1, 4.0, 9.5, 1.0);
        a.cause = Cause::Terminate(15);
        check("shoulder pushed up", &attack(&a));
        let mut bad = Vec::new();
        let mut n = 0;
        for kg in [0.0, 1.0] {
            for off in [0.3, 0.7] {
                for push in [-5.0, -4.0, 4.0, 5.0] {
                    for len in [0.6, 1.0] {
                        n += 1;
                        let m = Motion::Shoulder {
                            offset: off,
                            amp: 0.15,
                            period: 5.0,
                        };
                        let mut a = Attack::new(kg, m, 9.0).push(1, push, 11.0, len);
                        a.cause = Cause::Terminate(15);
                        let s = attack(&a);
                        if !s.violations().is_empty() {
                            bad.push(format!(
                                "{kg} kg, {off} rad, {push} N·m {len} s: {}",
                                s.violations().join("; ")
                            ));
                        }
                    }
                }
            }
        }
        assert!(bad.is_empty(), "{} of {n}:\n{}", bad.len(), bad.join("\n"));
    }

    #[test]
    fn a_forearm_lowered_onto_a_table_or_held_rigidly_is_no_encoder_fault() {
        // Finding (false cut). The stop lowers the forearm (92° at 0.24 rad/s) onto a table at
        // 30° (the person seated at one), or a therapist holds it still rigidly: the angle stops
        // to the last 0.01° while the stop's spring, its reference going on to rest, changes the
        // torque by a quarter of the limit: "encoder frozen", category 0 — every joint's torque
        // cut above rest (the upper arm's rotation then falls at 44 °/s).
        for kg in [0.0, 1.0, 2.0] {
            let mut a = Attack::new(kg, Motion::Flexion(0.24), 6.3);
            a.walls.push(Wall::new(3, 30.0, Side::Lower, 7.0, 1e9));
            let s = attack(&a);
            assert_ne!(s.cause.category(), 0, "table, {kg} kg: {}", s.summary());
        }
        for kg in [0.0, 1.5] {
            let mut a = Attack::new(kg, Motion::Flexion(0.24), 6.3);
            a.walls.push(Wall::new(3, f64::NAN, Side::Pin, 7.3, 9.3));
            let s = attack(&a);
            assert_ne!(s.cause.category(), 0, "held, {kg} kg: {}", s.summary());
        }
    }

    #[test]
    fn a_tick_whose_frames_go_out_late_is_no_host_stall_past_the_motors_protection() {
        // Finding (false cut, a loaded host). At 2 s the host is preempted 30 ms inside a tick
        // (its frames go out 30 ms after it began, within its send-by time), then 17 ms before
        // the next tick begins. The motors never go more than 34 ms without a frame (their
        // comm-loss timeout is 50 ms, none trips), yet the next tick reads "host stalled 47 ms"
        // and cuts: the stall is measured from the tick's beginning (`last_tx_now = now`), not
        // from when its frames went out.
        let a = Attack::new(0.0, Motion::Flexion(0.24), 1e9);
        let (mut rt, mut sim) = rig(&a);
        assert!(super::super::lockstep::arm(&mut rt, &mut sim).is_empty());
        let mut rx: Vec<Frame> = Vec::new();
        let (mut last_frame, mut widest_gap) = (0.0f64, 0.0f64);
        let mut k = 0u64;
        while k < 1000 {
            let t = k as f64 * DT;
            let (now, out, next) = if k == 500 {
                // Begins on time; its frames go out 30 ms later; the next tick 17 ms after that.
                (t, t + 0.030, t + 0.047)
            } else {
                (t, t + 3e-4, t + DT)
            };
            let tx = rt.tick_at(t, now, &rx, &[], &[], false).to_vec();
            rx.clear();
            if rt.state() == State::Off {
                break;
            }
            assert!(out <= rt.send_by(), "the frames went out in time");
            widest_gap = widest_gap.max(out - last_frame);
            last_frame = out;
            for f in &tx {
                rx.extend(sim.handle(out, f));
            }
            // The loop tells the runtime when its frames went out.
            rt.sent_at(out);
            k = ((next + 1e-9) / DT).floor() as u64;
            if k == 511 {
                // The skipped ticks: this one begins at 2.047 s on a 2.044 s deadline.
                let t = k as f64 * DT;
                let tx = rt.tick_at(t, 2.0 + 0.047, &rx, &[], &[], false).to_vec();
                rx.clear();
                widest_gap = widest_gap.max(2.047 - last_frame);
                for f in &tx {
                    rx.extend(sim.handle(2.0473, f));
                }
                rt.sent_at(2.0473);
                last_frame = 2.0473;
                k += 1;
            }
        }
        assert!(widest_gap < 0.035, "{widest_gap}");
        assert!(
            (0..4).all(|m| !sim.motor_on(m).1),
            "no motor's protection tripped"
        );
        assert_ne!(rt.cause().category(), 0, "{}", rt.cause().describe());
    }

    #[test]
    fn a_limb_lowered_again_after_the_ramp_gets_a_new_budget() {
        // Finding (other: a logic error). A rest pose the rig names where the forearm carries
        // weight (30°, on an armrest); the person lifts the forearm 5° while the torque fades:
        // lowered again from there ("moved"). The stop's budget is not renewed on that
        // transition (only the stop's start, a slow-down and the operator's lowering set it),
        // so the very next tick finds the stop "over its budget": it slows down (and, after
        // three of these, holds the limb for the operator and fades it out where it is after
        // hold_max_s).
        let mut a = Attack::new(0.0, Motion::Flexion(0.24), 6.3);
        a.safety = |c| c.rest_pose = vec![0.0, 0.0, 0.0, 30f64.to_radians()];
        a.walls.push(Wall::new(3, 30.0, Side::Lower, 8.0, 1e9));
        // Each time the torque fades (phase 2 begins), the person lifts the forearm 0.3 s later.
        let mut s = attack(&a);
        for _ in 0..4 {
            let (ph, t) = (s.col(4), s.col(0));
            let starts: Vec<f64> = (1..ph.len())
                .filter(|&k| ph[k] == 2.0 && ph[k - 1] != 2.0)
                .map(|k| t[k])
                .collect();
            let Some(&next) = starts
                .iter()
                .find(|&&x| a.pushes.iter().all(|p| p.t0 < x - 0.1))
            else {
                break;
            };
            a = a.push(3, 2.5, next + 0.3, 0.4);
            s = attack(&a);
        }
        let (notice, t) = (s.col(col("notice")), s.col(0));
        let relowers: Vec<usize> = (0..notice.len()).filter(|&k| notice[k] == 9.0).collect();
        assert!(
            relowers.len() >= 2,
            "lowered again {} times",
            relowers.len()
        );
        for &r in &relowers {
            let over = (r..notice.len()).find(|&k| notice[k] == 4.0);
            assert!(
                over.map_or(true, |k| t[k] - t[r] > 3.0),
                "lowered again at {:.2} s, over its budget {:.3} s later ({})",
                t[r],
                over.map_or(f64::NAN, |k| t[k] - t[r]),
                s.summary()
            );
        }
        check("relowered", &s);
    }

    #[test]
    fn the_elbow_pushed_into_its_end_stop_during_the_stop_is_held() {
        // Held: the stop at 1.26 rad/s near the top of the flexion; a person pushes the forearm
        // up 2.5–5 N·m for 0.6–1 s into the mechanical end stop at 150° (a rigid wall here),
        // the arm 0–2 kg heavier: no cut (the yield keeps the torque steady, so the frozen-angle
        // check does not fire), no throw, lowered to rest.
        let mut n = 0;
        for kg in [0.0, 1.0, 1.41, 2.0] {
            for (push, len) in [(3.7, 0.96), (5.0, 1.0), (3.0, 0.6), (2.5, 1.0)] {
                n += 1;
                let mut a = Attack::new(kg, Motion::Flexion(1.26), 3.15).push(3, push, 3.57, len);
                a.walls.push(Wall::new(3, 150.0, Side::Upper, 0.0, 1e9));
                check(
                    &format!("end stop, {kg} kg, {push} N·m {len} s"),
                    &attack(&a),
                );
            }
        }
        assert_eq!(n, 16);
    }

    #[test]
    fn the_operator_lowers_or_releases_a_held_limb() {
        // Held (the operator's commands). The forearm lowered onto a table at 40° above the rest
        // pose: it cannot reach rest, the stop overruns its budget, slows three times and holds
        // it: `l` lowers it again at once, `r` + `y` fades its torque out where it is within
        // stop_ramp_s, no step beyond the slew limit, nothing cut.
        let mut a = Attack::new(0.0, Motion::Flexion(0.24), 6.3);
        a.walls.push(Wall::new(3, 40.0, Side::Lower, 7.0, 1e9));
        a.horizon = 200.0;
        let held = attack(&a);
        assert!(held.hold_t.is_finite(), "{}", held.summary());
        a.ops = vec![(held.hold_t + 1.0, Op::Lower)];
        let lowered = attack(&a);
        let (ph, t) = (lowered.col(4), lowered.col(0));
        let k = t.iter().position(|&x| x >= held.hold_t + 1.0).unwrap();
        assert_eq!(ph[k + 1], 1.0, "lowered again");
        a.ops = vec![(held.hold_t + 1.0, Op::Release)];
        let released = attack(&a);
        assert!(released.release_t - (held.hold_t + 1.0) < 2.0 * DT);
        assert!(released.off && released.end_t - released.release_t <= 1.0 + 2.0 * DT);
        for s in [&lowered, &released] {
            assert_ne!(s.cause.category(), 0);
            assert!(s.largest_step <= SLEW_STEP, "{}", s.summary());
        }
    }

    #[test]
    fn one_ctrl_c_after_q_or_one_q_after_ctrl_c_is_no_cut() {
        // Finding (false cut, the operator's commands). The console's `q` + Enter asks for the
        // same stop as Ctrl-C (Python sends both as the user's stop), and the supervisor counts
        // them together: an operator who stopped with `q` and then presses Ctrl-C once (or
        // stopped with Ctrl-C and then types `q`) has given "a second Ctrl-C": category 0, the
        // raised forearm dropped. The console's own rule ("a second q is not a second Ctrl-C")
        // and the closed list ("a second Ctrl-C during a stop") both mean one Ctrl-C is none.
        let mut a = Attack::new(0.0, Motion::Flexion(0.24), 6.3);
        a.ops = vec![(7.0, Op::Request(Cause::UserStop))];
        let s = attack(&a);
        assert_ne!(
            s.cause.category(),
            0,
            "q at 6.3 s, then one Ctrl-C at 7 s: {}",
            s.summary()
        );
    }

    #[test]
    fn a_stop_for_late_replies_is_stable_on_the_late_replies() {
        // Finding (throw; then a drop or a false cut). The adapter turns slow while the forearm
        // is raised (from 6 s, the elbow at 88°): each frame 6.5 ms on the way (replies read four
        // ticks late, a 13 ms round trip, within the 20 ms watchdog). "Replies too late" stops
        // the control law (category 1); the stop's own law then runs on the same late feedback,
        // which nothing checks during a stop, and is unstable on the paper's forearm: the elbow
        // shakes at up to 660–800 °/s for a minute, is held, and is let go 8–112° from rest after
        // hold_max_s (at 9 ms: "the arm pushes back…", category 0 at 84°). 5.5 ms holds; an arm
        // 1.5 kg heavier holds.
        for kg in [-1.0, 0.0] {
            let mut a = Attack::new(kg, Motion::Flexion(0.24), 1e9);
            a.latency = 6.5e-3;
            a.late_from = 6.0;
            a.duration = 30.0;
            a.horizon = 0.0;
            let s = attack(&a);
            assert_eq!(s.cause, Cause::LateReplies);
            check(&format!("6.5 ms, {kg} kg"), &s);
        }
    }

    #[test]
    fn a_host_stall_under_the_bound_during_a_push_is_no_reversed_motor() {
        // Finding (false cut, a loaded host). An arm 1 kg lighter than the model, the stop
        // lowering it from 92°; a person pushes the forearm up 5 N·m (the stop yields, its law
        // holds 3.9 N·m down against the push: the observer reads 7.5 N·m). The host stalls
        // 36–42 ms (under comm_loss_ms minus a tick: no host stall); the ticks it swallowed are
        // skipped, but the joint state and the observer step as if one tick had passed: the
        // observer's torque spikes to 10.9 N·m, the joint rings, and six ticks beyond the limit
        // against the motor read as a reversed motor: category 0 at 110° above rest.
        for g in [0.036, 0.04, 0.042] {
            let mut a = Attack::new(-1.0, Motion::Flexion(0.24), 6.3).push(3, 5.0, 7.0, 0.6);
            a.stalls.push((7.3, g));
            let s = attack(&a);
            assert_ne!(s.cause.category(), 0, "stall {g} s: {}", s.summary());
        }
    }

    #[test]
    fn with_the_example_subjects_torque_cap_a_persons_push_is_no_reversed_motor() {
        // Finding (false cut). The bundled example subject (`--subject example`: the elbow
        // 0–110°, 60 °/s, 5 N·m) on an excitation of the elbow within that range; the arm 0.5 kg
        // lighter than the model. A person pushes the forearm up 4–5 N·m (the stop law takes
        // pushes up to 1.5 × the limit for a person's): the observer reads a little more than the
        // 5 N·m limit against the motor, six ticks in a row, "the arm pushes back with more than
        // its motor can give": category 0 at 42–81° above rest, in the session and in the stop.
        // (The code's rule is 1.0 × the limit for 6 ticks, against a motor torque of 0.4 × it;
        // docs/safety.md argues 1.5 × for 12 ticks against half the limit.)
        let m = Motion::Excitation {
            offset: 0.95,
            amp: 0.6,
            period: 4.0,
        };
        let mut cut = Vec::new();
        let mut n = 0;
        for at in [3.0, 5.0, 6.5] {
            for (push, len) in [(5.0, 0.6), (4.0, 1.0)] {
                for stop in [1e9, at - 0.5] {
                    n += 1;
                    let mut a = Attack::new(-0.5, m, stop).push(3, push, at, len);
                    a.subject = true;
                    a.duration = 10.0;
                    a.horizon = if stop > 1e8 { 0.0 } else { 30.0 };
                    let s = attack(&a);
                    if s.cause.category() == 0 {
                        cut.push(format!(
                            "{push} N·m at {at} s ({}): {:?} {:.0}° from rest",
                            if stop > 1e8 { "running" } else { "stopping" },
                            s.cause,
                            s.off_from_rest_deg
                        ));
                    }
                }
            }
        }
        assert!(
            cut.is_empty(),
            "{} of {n} cut:\n{}",
            cut.len(),
            cut.join("\n")
        );
    }

    /// A random attack: the arm's mass error, the motion, the stop, one to three pushes on any
    /// joint at any time from 1 s before the stop to the end of its lowering.
    fn random_attack(rng: &mut crate::dynamics::tests::Rng) -> Attack {
        let u = rng.uniform(0.0, 1.0);
        let motion = if u < 0.45 {
            Motion::Flexion(rng.uniform(0.24, 2.0))
        } else if u < 0.8 {
            Motion::Excitation {
                offset: rng.uniform(0.6, 1.4),
                amp: rng.uniform(0.1, 0.6),
                period: rng.uniform(2.0, 6.0),
            }
        } else {
            Motion::Shoulder {
                offset: rng.uniform(0.3, 0.8),
                amp: rng.uniform(-0.5, 0.5),
                period: rng.uniform(3.0, 6.0),
            }
        };
        let most = most_extra_kg(motion);
        let shoulder = matches!(motion, Motion::Shoulder { .. });
        // The shoulder's excitation on a model heavier than the arm stops at its first tick
        // (its torque share): not a case.
        let kg = if shoulder {
            rng.uniform(0.0, 1.0)
        } else {
            rng.uniform(-1.0, most)
        };
        let mut a = Attack::new(kg, motion, rng.uniform(2.0, 12.0));
        a.cause = match (rng.uniform(0.0, 4.0)) as u32 {
            0 => Cause::UserStop,
            1 => Cause::Terminate(15),
            2 => Cause::LogFailure,
            _ => Cause::OverrunStreak,
        };
        let pushes = (rng.uniform(0.0, 3.0) as usize) + 1;
        for _ in 0..pushes {
            let j = if shoulder && rng.uniform(0.0, 1.0) < 0.6 {
                1
            } else if rng.uniform(0.0, 1.0) < 0.85 {
                3
            } else {
                rng.uniform(0.0, 3.0) as usize
            };
            let size = rng.uniform(1.0, 5.0)
                * if rng.uniform(0.0, 1.0) < 0.5 {
                    -1.0
                } else {
                    1.0
                };
            let t0 = a.stop_at + rng.uniform(-1.0, 8.0);
            a = a.push(j, size, t0, rng.uniform(0.1, 1.0));
        }
        a
    }

    /// An attack whose pushes last longer than a push is yielded to ([`YIELD_MAX_S`]): the
    /// person holds the limb up, or presses it down, for 1.3–4 s during the stop, then lets go.
    /// Within what the device can hold, one push a joint at a time, either way: on the elbow
    /// (the arm's extra weight is what its motor holds at any pose), on the shoulder only when
    /// the arm is no heavier than the model (pushed up or back, a heavier whole arm is more than
    /// its motor holds: it falls back at the let-go to where it can be held, whatever the stop
    /// does — docs/safety.md, H61).
    fn long_push_attack(rng: &mut crate::dynamics::tests::Rng) -> Attack {
        let mut a = random_attack(rng);
        a.pushes.clear();
        let shoulder_ok = a.extra_kg <= 0.0;
        let both = shoulder_ok && rng.uniform(0.0, 1.0) < 0.3;
        let joints: &[usize] = if both {
            &[3, 2]
        } else if !shoulder_ok || rng.uniform(0.0, 1.0) < 0.8 {
            &[3]
        } else {
            &[2]
        };
        for &j in joints {
            let up = rng.uniform(0.0, 1.0) < 0.5;
            let size = if up { 1.0 } else { -1.0 } * rng.uniform(1.5, 5.0);
            let t0 = a.stop_at + rng.uniform(0.0, 6.0);
            a = a.push(j, size, t0, rng.uniform(1.3, 4.0));
        }
        a
    }

    #[test]
    fn no_stop_drops_the_arm_when_a_long_push_lets_go() {
        // A push held past YIELD_MAX_S used to be learned as the arm's load whichever way it
        // pushed: a person holding the forearm up for three seconds during the stop taught the
        // support to press down, and at their let-go the forearm fell (124 °/s on the
        // simulated motors; 8 of these 120 attacks beyond 45 °/s, up to 73 °/s). Now a lift is
        // yielded to however long it lasts and never learned; a press is learned as the arm's
        // weight and unlearned at once at its let-go. The rule of the random attacks (no cut,
        // no let-go away from rest, slew limit, at rest in the end, 30 °/s outside the pushes
        // and their quarter second), over 120 long pushes: none beyond 45 °/s, at most a tenth
        // beyond 30 °/s.
        let mut rng = crate::dynamics::tests::Rng(0x1046_f00d);
        let n = 120;
        let (mut bad, mut fast) = (Vec::new(), Vec::new());
        for k in 0..n {
            let a = long_push_attack(&mut rng);
            let s = attack(&a);
            let v = s.violations();
            let line = format!(
                "case {k}: {:.2} kg {:?} stop {:.2} pushes {:?}: {}",
                a.extra_kg,
                a.motion,
                a.stop_at,
                a.pushes
                    .iter()
                    .map(|p| (p.joint, p.torque, p.t0, p.duration))
                    .collect::<Vec<_>>(),
                v.join("; ")
            );
            if s.fastest_dps > 30.0 && s.fastest_dps <= 45.0 && v.len() == 1 {
                fast.push(line);
            } else if !v.is_empty() {
                bad.push(line);
            }
        }
        assert!(bad.is_empty(), "{} of {n}:\n{}", bad.len(), bad.join("\n"));
        assert!(
            fast.len() <= n / 10,
            "{} of {n}:\n{}",
            fast.len(),
            fast.join("\n")
        );
    }

    #[test]
    fn no_stop_drops_or_throws_the_arm_over_300_random_attacks() {
        // The property test's rule over a wider attack: pushes on any joint (the shoulder's
        // too), one to three of them, 1–5 N·m for 0.1–1 s, from 1 s before the stop to 8 s
        // into it (the end of the lowering, the final ramp); the arm 1 kg lighter to 3 kg
        // heavier; the paper's flexion, an excitation of the elbow, of the shoulder.
        //
        // Every attack: no cut, no let-go away from rest, no torque step beyond the slew limit,
        // at rest in the end. The speed rule (30 °/s once decelerated, outside the pushes and
        // their quarter second) holds in all but a few, where a push on the shoulder or the
        // upper arm's rotation leaves a joint at up to 43 °/s for a moment (docs/safety.md, H51,
        // residual): none faster than 45 °/s, and at most 7 of the 300.
        let mut rng = crate::dynamics::tests::Rng(0x0bad_cafe_f00d);
        let n = 300;
        let (mut bad, mut fast) = (Vec::new(), Vec::new());
        for k in 0..n {
            let a = random_attack(&mut rng);
            let s = attack(&a);
            let v = s.violations();
            if s.fastest_dps > 30.0 && s.fastest_dps <= 45.0 && v.len() == 1 {
                fast.push(format!("case {k}: {}", v[0]));
            } else if !v.is_empty() {
                bad.push(format!(
                    "case {k}: {:.2} kg {:?} stop {:.2} {:?} pushes {:?}: {}",
                    a.extra_kg,
                    a.motion,
                    a.stop_at,
                    a.cause,
                    a.pushes
                        .iter()
                        .map(|p| (p.joint, p.torque, p.t0, p.duration))
                        .collect::<Vec<_>>(),
                    v.join("; ")
                ));
            }
        }
        assert!(bad.is_empty(), "{} of {n}:\n{}", bad.len(), bad.join("\n"));
        assert!(
            fast.len() <= 7,
            "{} of {n}:\n{}",
            fast.len(),
            fast.join("\n")
        );
    }
}

/// Independent review of 4982167 (H61: a long lift is never learned, a long press is learned as
/// the arm's weight and unlearned at its let-go): long presses and lifts, presses that turn into
/// lifts, a heavy arm whose person relaxes, the shoulder's joints on a lighter arm, late replies,
/// pushes that begin before the stop. A test that passes is a regression test; one that breaks
/// the rule is kept `#[ignore]` with its finding (run them with `--ignored`).
#[cfg(test)]
mod stop_review2 {
    use super::*;

    fn report(name: &str, a: &Attack) -> Seen {
        let s = attack(a);
        eprintln!("{name}: {} | {}", s.summary(), s.violations().join("; "));
        s
    }

    /// Run the attacks; every one must keep the rule (`extra`: a stricter speed check of its
    /// own, from that time on, whatever pushes).
    fn all_hold(cases: Vec<(String, Attack, Option<f64>)>) {
        let mut bad = Vec::new();
        for (name, a, extra) in &cases {
            let mut s = report(name, a);
            if let Some(from) = extra {
                let (v, t, j) = fastest_from(&s, *from);
                eprintln!(
                    "   fastest from {from:.2} s whatever pushes: j{} {v:.0} °/s at {t:.2} s",
                    j + 1
                );
                if v > s.fastest_dps {
                    (s.fastest_dps, s.fastest_t, s.fastest_joint) = (v, t, j);
                }
            }
            let ends = a
                .pushes
                .iter()
                .map(|p| p.t0 + p.duration)
                .fold(0.0, f64::max);
            eprintln!(
                "   elbow highest after the last let-go: {:.1}°",
                highest_from(&s, ends, 3)
            );
            if !s.violations().is_empty() {
                bad.push(format!("{name}: {}", s.violations().join("; ")));
            }
        }
        assert!(
            bad.is_empty(),
            "{} of {}:\n{}",
            bad.len(),
            cases.len(),
            bad.join("\n")
        );
    }

    /// A person's torque on `joint` along a piecewise-linear profile `(t, N·m)` from `pts[0].0`,
    /// let go at `end` (over the push's 50 ms): steps of at most 0.25 N·m.
    fn profile(mut a: Attack, joint: usize, pts: &[(f64, f64)], end: f64) -> Attack {
        let (t0, v0) = pts[0];
        a = a.push(joint, v0, t0, end - t0);
        for w in pts.windows(2) {
            let ((ta, va), (tb, vb)) = (w[0], w[1]);
            let n = ((vb - va).abs() / 0.25).ceil().max(1.0) as usize;
            for k in 0..n {
                let t = ta + (tb - ta) * (k as f64 + 0.5) / n as f64;
                a = a.push(joint, (vb - va) / n as f64, t, end - t);
            }
        }
        a
    }

    /// The fastest estimated speed of any joint (°/s) from `from` s on, whatever pushes: its
    /// speed, when, and the joint (0-based).
    fn fastest_from(s: &Seen, from: f64) -> (f64, f64, usize) {
        let t = s.col(0);
        let mut best = (0.0, f64::NAN, 0);
        for j in 0..N {
            let qd = s.col(B + N + j);
            for k in 0..t.len() {
                if t[k] >= from && qd[k].abs().to_degrees() > best.0 {
                    best = (qd[k].abs().to_degrees(), t[k], j);
                }
            }
        }
        best
    }

    /// Joint `j`'s highest angle (degrees, estimated) from `from` s on (NaN: off by then).
    fn highest_from(s: &Seen, from: f64, j: usize) -> f64 {
        let (t, q) = (s.col(0), s.col(B + j));
        let top = (0..t.len())
            .filter(|&k| t[k] >= from)
            .map(|k| q[k].to_degrees())
            .fold(f64::MIN, f64::max);
        if top == f64::MIN {
            f64::NAN
        } else {
            top
        }
    }

    /// The paper's flexion stopped at 6.3 s (the elbow at 92°, 14 °/s).
    fn flexion(kg: f64) -> Attack {
        Attack::new(kg, Motion::Flexion(0.24), 6.3)
    }

    fn pre_stop_press(kg: f64, press: f64, let_go: f64, len: f64) -> (String, Attack, Option<f64>) {
        (
            format!("pre-stop press {kg} kg {press} N·m for {len} s, let go at {let_go} s"),
            flexion(kg).push(3, press, let_go - len, len),
            None,
        )
    }

    #[test]
    fn r2_a_press_held_before_the_stop_and_let_go_in_it() {
        // The person presses the raised forearm down while the control law runs (the session's
        // load learns most of the press, memory 1 s), the stop comes, they let go in it. The
        // support now carries the arm 3-4 N·m more than it needs: p = τ_ext + L points up, a
        // "lift" to is_weight, yielded to in turns of 1.2 s and never learned (one tick of
        // learning a turn). Each turn's end sets r = q, ṙ = 0 and drops the spring's restraint:
        // the elbow jumps to 117 °/s; between turns it rises at the yield speed past 150°.
        // Before 4982167 the lift was learned after 1.2 s (31 °/s, up to 115°).
        all_hold(vec![
            pre_stop_press(0.0, -3.0, 6.8, 3.0),
            pre_stop_press(0.0, -4.0, 6.8, 3.0),
            pre_stop_press(0.0, -4.0, 6.8, 5.0),
            pre_stop_press(0.0, -3.0, 8.8, 4.5),
        ]);
    }

    #[test]
    fn r2_a_press_held_before_the_stop_on_a_heavy_arm_is_a_sag_and_lowered() {
        // The 1-1.5 kg heavier arm pressed down before the stop sags and stops itself (Sagging):
        // the press is then learned in the stop (pressed) and unlearned at its let-go.
        all_hold(vec![
            pre_stop_press(1.0, -2.5, 6.8, 3.0),
            pre_stop_press(1.5, -3.0, 6.8, 3.0),
            pre_stop_press(1.5, -4.0, 6.8, 3.0),
            pre_stop_press(1.5, -4.0, 6.8, 5.0),
        ]);
    }

    #[test]
    fn r2_long_presses_and_lifts_alternating() {
        // Pressed 2.5 s, lifted 2.5 s, pressed, lifted (0.2 s apart), from 7 s: held (before
        // 4982167 the 2.3 kg arm at ±4.5 N·m reached 43 °/s).
        let mut cases = Vec::new();
        for kg in [0.0, 1.5, 2.3] {
            for size in [3.0, 4.5] {
                let mut a = flexion(kg);
                let mut t = 7.0;
                for k in 0..4 {
                    a = a.push(3, if k % 2 == 0 { -size } else { size }, t, 2.5);
                    t += 2.7;
                }
                cases.push((format!("alternating {kg} kg ±{size}"), a, None));
            }
        }
        all_hold(cases);
    }

    fn press_to_lift(kg: f64, press: f64, lift: f64, turn: f64) -> (String, Attack, Option<f64>) {
        (
            format!("press→lift {kg} kg {press}→{lift} N·m in {turn} s"),
            profile(
                flexion(kg),
                3,
                &[
                    (7.0, press),
                    (9.0, press),
                    (9.0 + turn, lift),
                    (11.0 + turn, lift),
                ],
                11.0 + turn,
            ),
            None,
        )
    }

    #[test]
    fn r2_a_strong_press_that_turns_into_a_lift_without_letting_go() {
        // Pressed 5 N·m for 2 s (learned at 8.2 s, pressed), then over 0.5-1 s to lifting
        // 2-3 N·m, held up 2 s, let go. The `pressed` branch relearns from the observer when
        // the filtered p first passes PUSH_ON_SHARE the other way: the person still presses
        // 3.2 N·m then, and that is learned. At the lift's let-go the support over-carries by
        // 3.2 N·m (> 1.8): a "lift", yielded to in turns and never learned.
        all_hold(vec![
            press_to_lift(0.0, -5.0, 3.0, 1.0),
            press_to_lift(0.0, -5.0, 2.0, 0.5),
        ]);
    }

    #[test]
    #[ignore = "finding (after the fix of H53 in the session's load): a press of 3 N·m let go and turned into a 4 N·m lift within 0.05 s is unlearned at the let-go and the lift's first crossing too: the forearm at 38 °/s once (the other nine cases within 29 °/s)"]
    fn r2_a_press_that_turns_into_a_lift_without_letting_go() {
        // Within the rule, though the forearm is carried up after the let-go by the residual
        // press (to 66-122° on the paper arm, at up to 29 °/s; 25-60° before 4982167).
        all_hold(vec![
            press_to_lift(0.0, -4.0, 4.0, 2.0),
            press_to_lift(0.0, -4.0, 4.0, 0.1),
            press_to_lift(0.0, -3.0, 4.0, 0.05),
            press_to_lift(0.0, -3.0, 3.0, 3.0),
            press_to_lift(1.5, -5.0, 3.0, 1.0),
            press_to_lift(1.5, -4.0, 4.0, 2.0),
            press_to_lift(1.5, -5.0, 2.0, 0.5),
            press_to_lift(1.5, -4.0, 4.0, 0.1),
            press_to_lift(1.5, -3.0, 4.0, 0.05),
            press_to_lift(1.5, -3.0, 3.0, 3.0),
        ]);
    }

    /// The arm 2.3 kg heavier at the wrist (most_extra_kg of the flexion); its person holds
    /// `held` N·m of it up from 0.5 s (the session's load learns a lighter arm) and relaxes
    /// linearly from `start` over `relax` s: a sag, never a lift. The speed is checked over the
    /// relaxation too (it is no push).
    fn relax(held: f64, start: f64, relax: f64) -> (String, Attack, Option<f64>) {
        let kg = most_extra_kg(Motion::Flexion(0.24)).min(2.3);
        (
            format!("relax {held} N·m from {start} s over {relax} s"),
            profile(
                flexion(kg),
                3,
                &[(0.5, held), (start, held), (start + relax, 0.0)],
                start + relax,
            ),
            Some(6.8),
        )
    }

    #[test]
    fn r2_a_heavy_arm_whose_person_relaxes_slowly_is_supported_not_dropped() {
        all_hold(vec![
            relax(2.0, 6.8, 1.0),
            relax(2.0, 6.8, 3.0),
            relax(2.0, 7.5, 6.0),
            relax(2.0, 9.0, 2.0),
            relax(4.0, 6.8, 3.0),
            relax(4.0, 7.5, 6.0),
            relax(4.0, 9.0, 2.0),
            relax(5.5, 6.8, 3.0),
            relax(5.5, 7.5, 6.0),
        ]);
    }

    #[test]
    #[ignore = "finding (before 4982167 too): a heavy arm whose person lets 4-5.5 N·m go over 1-2 s sags at 32-42 °/s: a sag is followed as a push for up to 1.2 s before it is learned"]
    fn r2_a_heavy_arm_whose_person_relaxes_in_a_second_or_two() {
        all_hold(vec![
            relax(4.0, 6.8, 1.0),
            relax(5.5, 6.8, 1.0),
            relax(5.5, 9.0, 2.0),
        ]);
    }

    #[test]
    #[ignore = "finding (mostly before 4982167; joint index 2 worse since): the shoulder's flexion (index 1) or the upper arm's rotation (index 2) pushed 2.5-4 N·m for 3 s on an arm no heavier than the model is still at 35-52 °/s a quarter second after the let-go"]
    fn r2_the_shoulder_joints_of_a_lighter_arm_pushed_for_long() {
        let mut cases = Vec::new();
        for j in [1usize, 2] {
            for (kg, off) in [
                (0.0, 0.3),
                (0.0, 0.7),
                (-0.5, 0.3),
                (-0.5, 0.7),
                (-1.0, 0.3),
            ] {
                for push in [-4.0, -2.5, 2.5, 4.0] {
                    let m = Motion::Shoulder {
                        offset: off,
                        amp: 0.15,
                        period: 5.0,
                    };
                    let mut a = Attack::new(kg, m, 9.0).push(j, push, 9.8, 3.0);
                    a.cause = Cause::Terminate(15);
                    cases.push((
                        format!("joint index {j} {kg} kg {push} N·m offset {off}"),
                        a,
                        None,
                    ));
                }
            }
        }
        all_hold(cases);
    }

    #[test]
    #[ignore = "finding (before 4982167 too): replies late after a press was learned: nothing is learned on late feedback, the press stays in the support after the let-go, the forearm is thrown up to 122°, held, and let go after hold_max_s 11-78° from rest (falls at 205-322 °/s); an arm 1.5 kg heavier is let go 26° from rest on late replies with no press at all"]
    fn r2_replies_turn_late_after_a_press_was_learned() {
        // Pressed 3.5 N·m from 7 s for 3 s (learned as weight at 8.2 s); the adapter turns slow
        // at `late` s (6.5 ms each way, for good).
        let mut cases = Vec::new();
        for kg in [0.0, 1.5] {
            for late in [8.8, 9.8, 10.3] {
                let mut a = flexion(kg).push(3, -3.5, 7.0, 3.0);
                a.latency = 6.5e-3;
                a.late_from = late;
                cases.push((format!("late from {late} s, {kg} kg"), a, None));
            }
            let mut a = flexion(kg);
            a.latency = 6.5e-3;
            a.late_from = 9.8;
            cases.push((format!("late from 9.8 s, {kg} kg, no press"), a, None));
        }
        all_hold(cases);
    }

    #[test]
    fn r2_a_press_held_all_the_way_down_to_rest() {
        // Pressed 2.5-4 N·m from 7 s for 9 s (learned high, the elbow lowered to rest under it,
        // its model gravity below 2 % of the limit there): the motors let go at rest under the
        // press, nothing thrown.
        let mut cases = Vec::new();
        for kg in [0.0, 2.0] {
            for press in [-2.5, -4.0] {
                cases.push((
                    format!("press to rest {kg} kg {press}"),
                    flexion(kg).push(3, press, 7.0, 9.0),
                    None,
                ));
            }
        }
        all_hold(cases);
    }

    #[test]
    fn r2_a_long_lift_that_began_before_the_stop() {
        let mut cases = Vec::new();
        for kg in [0.0, 2.0] {
            for (lift, t0, len) in [(3.0, 4.3, 4.0), (4.5, 3.3, 5.0), (3.0, 5.8, 1.5)] {
                cases.push((
                    format!("pre-stop lift {kg} kg {lift} N·m from {t0} s for {len} s"),
                    flexion(kg).push(3, lift, t0, len),
                    None,
                ));
            }
        }
        all_hold(cases);
    }
}
