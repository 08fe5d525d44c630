//! One control tick around any law (Figure 2's loop with the law as a plug-in): the reference ▸
//! the sEMG effort ▸ the model's `M`, `C`, `g` at the measured state ▸ the momentum observer ▸
//! the law ▸ the torque limits.
//!
//! The same controller drives the simulator, lock-step and the real-time runtime: it sees only
//! the time, the measured joint state and the sEMG samples that arrived since the last tick.
//! What is not the law's is computed here, once a tick, and handed to it ([`Tick`]): the law
//! cannot change the reference, the effort's safety rules, the model's terms (the controlled
//! stop's gravity and inertia come from them) or the limits.
//!
//! A law that returns a non-finite torque, reports a fault ([`ControlLaw::fault`]) or takes
//! longer than its budget ([`Controller::set_law_budget`]) is not called again: its torque is
//! NaN on every joint from then on, and [`Controller::law_fault`] says what it did. The runtime
//! answers with a controlled stop (category 1); the simulator with an error.

use super::effort::{EffortStage, ASSIST_FIS_FLAG};
use super::law::{ControlLaw, Tick};
use super::observer::MomentumObserver;
use super::trajectory::Trajectory;
use crate::dynamics::{controller_terms, Data};
use crate::emg::EffortSample;
use crate::model::Model;
use std::time::Instant;

/// The momentum observer's default gain (1/s): `τ_ext` through a 3.2 Hz first-order low-pass.
pub const OBSERVER_GAIN: f64 = 20.0;

/// A law over its budget on this many ticks in a row is ended ([`Controller::set_law_budget`]):
/// a slow law, not one tick the operating system preempted inside it.
pub const LAW_OVERRUNS: u32 = 3;
/// A law that takes this many times its budget in one tick is ended at once (a stall).
pub const LAW_STALL_FACTOR: f64 = 5.0;
/// A law's default budget on the runtime, as a share of the tick (`[runtime] law_budget_ms`
/// when the rig file gives none): the rest of the tick is the engine's, the bus's and the
/// host's.
pub const LAW_BUDGET_SHARE: f64 = 0.3;

/// What one tick decided.
#[derive(Clone, Debug, Default)]
pub struct TickOutput {
    /// The torque sent to the motors, after the limits.
    pub tau: Vec<f64>,
    /// The law's torque, before the limits.
    pub tau_law: Vec<f64>,
    pub q_des: Vec<f64>,
    pub qd_des: Vec<f64>,
    pub qdd_des: Vec<f64>,
    /// Per adapted joint (in the order of the effort stage's units): the law's `λ` on it (NaN
    /// for a law without one), why full assistance (the effort's `ASSIST_*` bits, and
    /// [`ASSIST_FIS_FLAG`] when the law's fuzzy system was flagged; 0: the fuzzy `λ`), and the
    /// fuzzy flags.
    pub lambdas: Vec<f64>,
    pub assists: Vec<u32>,
    pub unit_fis_flags: Vec<u32>,
    /// Per joint: the effort the law saw (NaN where untrusted) and why not.
    pub effort: Vec<f64>,
    pub effort_flags: Vec<u32>,
    /// The momentum observer's external torque per joint (N·m): the person's, and whatever
    /// the controller's model does not explain ([`MomentumObserver`]).
    pub tau_ext: Vec<f64>,
    /// The law's signals ([`ControlLaw::signal_names`]).
    pub signals: Vec<f64>,
}

/// The first adapted joint's decision at a tick, with channel 0's effort: the logs' summary
/// columns (`lambda`, `alpha`, `assist`, `fis_flags`), the paper's elbow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lead {
    /// Its `λ` (with no adapted joint: the law's `Λ` on the last joint; NaN without one).
    pub lambda: f64,
    /// Why it used full assistance (0: the fuzzy `λ`; 0 with no adapted joint).
    pub assist: u32,
    /// Its fuzzy flag word (0 if it was not evaluated).
    pub fis_flags: u32,
    /// Channel 0's latest effort sample (α in [0, 1]; quality bits; calibrating).
    pub effort: Option<EffortSample>,
}

/// What a law did that ended its use: at which tick, when, and what.
#[derive(Clone, Debug, PartialEq)]
pub struct LawFault {
    pub tick: u64,
    pub t: f64,
    pub what: String,
}

/// The law's own compute time per tick, when timed ([`Controller::time_law`]): a histogram of
/// 1 % bins from 0.1 µs, and the largest.
#[derive(Clone, Debug)]
pub struct LawTiming {
    bins: Vec<u32>,
    count: u64,
    max_s: f64,
}

const TIMING_FLOOR_S: f64 = 1e-7;
const TIMING_BINS: usize = 1700; // 1.01^1700 · 0.1 µs ≈ 2 s

impl LawTiming {
    fn new() -> LawTiming {
        LawTiming {
            bins: vec![0; TIMING_BINS],
            count: 0,
            max_s: 0.0,
        }
    }

    fn record(&mut self, s: f64) {
        let k = ((s / TIMING_FLOOR_S).max(1.0).ln() / 1.01f64.ln()) as usize;
        self.bins[k.min(TIMING_BINS - 1)] += 1;
        self.count += 1;
        self.max_s = self.max_s.max(s);
    }

    /// How many ticks were timed.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `p`-quantile (0 … 1) of the times, s, within 1 % (NaN before any tick).
    pub fn quantile(&self, p: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let want = (p.clamp(0.0, 1.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (k, &c) in self.bins.iter().enumerate() {
            seen += c as u64;
            if seen >= want {
                // The bin's upper edge, never past the largest time seen.
                return (TIMING_FLOOR_S * 1.01f64.powi(k as i32 + 1)).min(self.max_s);
            }
        }
        self.max_s
    }

    pub fn max_s(&self) -> f64 {
        self.max_s
    }
}

/// The controller: a law and what it is given each tick.
#[derive(Clone, Debug)]
pub struct Controller<L> {
    law: L,
    model: Model,
    data: Data,
    trajectory: Trajectory,
    effort: EffortStage,
    observer: MomentumObserver,
    limits: Vec<f64>,
    /// The torque applied since the last tick (the observer's input): the last tick's output,
    /// unless the caller says otherwise ([`Controller::set_applied`]).
    applied: Vec<f64>,
    /// The nominal period (s): the first tick's `dt`.
    period: f64,
    last_t: f64,
    ticks: u64,
    signal_names: Vec<String>,
    budget_s: Option<f64>,
    overruns: u32,
    timing: Option<LawTiming>,
    fault: Option<LawFault>,
    pub out: TickOutput,
}

impl<L: ControlLaw> Controller<L> {
    /// `law` on `model` (the controller's model: the terms each tick are its), following
    /// `trajectory`, with the effort of `effort`'s adapted joints.
    pub fn with_law(
        law: L,
        model: Model,
        trajectory: Trajectory,
        effort: EffortStage,
    ) -> Result<Controller<L>, String> {
        let n = model.dof();
        if trajectory.dof() != n {
            return Err(format!(
                "trajectory: has {} joints, the model {n}",
                trajectory.dof()
            ));
        }
        if let Some(u) = effort.units().iter().find(|u| u.joint >= n) {
            return Err(format!(
                "aan.joint: must be a joint of the model (1..{n}), got {}",
                u.joint + 1
            ));
        }
        let m = effort.units().len();
        let signal_names = law.signal_names();
        let out = TickOutput {
            tau: vec![0.0; n],
            tau_law: vec![0.0; n],
            q_des: vec![0.0; n],
            qd_des: vec![0.0; n],
            qdd_des: vec![0.0; n],
            lambdas: effort.units().iter().map(|u| law.lambda(u.joint)).collect(),
            assists: vec![0; m],
            unit_fis_flags: vec![0; m],
            effort: vec![f64::NAN; n],
            effort_flags: vec![0; n],
            tau_ext: vec![0.0; n],
            signals: vec![f64::NAN; signal_names.len()],
        };
        Ok(Controller {
            limits: model.effort_limits(),
            data: Data::new(&model),
            observer: MomentumObserver::new(vec![OBSERVER_GAIN; n])?,
            applied: vec![0.0; n],
            period: 1e-3,
            last_t: f64::NAN,
            ticks: 0,
            signal_names,
            budget_s: None,
            overruns: 0,
            timing: None,
            fault: None,
            out,
            law,
            model,
            trajectory,
            effort,
        })
    }

    pub fn dof(&self) -> usize {
        self.limits.len()
    }

    pub fn law(&self) -> &L {
        &self.law
    }

    pub fn law_mut(&mut self) -> &mut L {
        &mut self.law
    }

    /// The time of the last tick (NaN before the first).
    pub fn last_time(&self) -> f64 {
        self.last_t
    }

    /// The controller's model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The model's `M` (row-major), `C`, `g` and the friction at the last tick's measured state:
    /// the engine's own, whatever the law does with them.
    pub fn terms(&self) -> (&[f64], &[f64], &[f64], &[f64]) {
        (
            &self.data.m,
            &self.data.c,
            &self.data.g,
            &self.data.friction,
        )
    }

    /// The nominal control period (s), the law's `dt` at the first tick.
    pub fn set_period(&mut self, dt: f64) -> Result<(), String> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("the control period must be > 0 s, got {dt}"));
        }
        self.period = dt;
        Ok(())
    }

    /// The law's own compute time per tick must stay within `budget_s` (none: no budget): over
    /// it on [`LAW_OVERRUNS`] ticks in a row, or over [`LAW_STALL_FACTOR`] times it once, ends
    /// the law ([`Controller::law_fault`]). Budgets imply timing.
    pub fn set_law_budget(&mut self, budget_s: Option<f64>) -> Result<(), String> {
        if let Some(b) = budget_s {
            if !(b.is_finite() && b > 0.0) {
                return Err(format!("law_budget_ms: must be > 0, got {}", b * 1e3));
            }
            self.time_law(true);
        }
        self.budget_s = budget_s;
        Ok(())
    }

    /// Time the law at every tick ([`Controller::law_timing`]).
    pub fn time_law(&mut self, on: bool) {
        self.timing = on.then(|| self.timing.take().unwrap_or_else(LawTiming::new));
    }

    pub fn law_timing(&self) -> Option<&LawTiming> {
        self.timing.as_ref()
    }

    /// What ended the law, if anything did.
    pub fn law_fault(&self) -> Option<&LawFault> {
        self.fault.as_ref()
    }

    /// The names of the law's signals, in the order of [`TickOutput::signals`].
    pub fn signal_names(&self) -> &[String] {
        &self.signal_names
    }

    /// The momentum observer's gain, `K_O` per joint (1/s; [`OBSERVER_GAIN`] by default).
    pub fn set_observer_gain(&mut self, gain: Vec<f64>) -> Result<(), String> {
        if gain.len() != self.dof() {
            return Err(format!(
                "observer.gain: expected {} values, got {}",
                self.dof(),
                gain.len()
            ));
        }
        self.observer = MomentumObserver::new(gain)?;
        Ok(())
    }

    pub fn observer(&self) -> &MomentumObserver {
        &self.observer
    }

    /// The torque the joints actually got since the last tick, when it is not the controller's
    /// output (the runtime's: after the supervisor, the slew limit and the current's rounding).
    pub fn set_applied(&mut self, tau: &[f64]) {
        self.applied.copy_from_slice(tau);
    }

    /// The sEMG pipelines and the adapted joints' efforts.
    pub fn effort(&self) -> &EffortStage {
        &self.effort
    }

    /// The sEMG channels the controller takes per sample (at least 1).
    pub fn channels(&self) -> usize {
        self.effort.channels()
    }

    /// The adapted joints (0-based), in the order of [`TickOutput::lambdas`].
    pub fn adapted_joints(&self) -> Vec<usize> {
        self.effort.units().iter().map(|u| u.joint).collect()
    }

    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Follow another trajectory from now on (the runtime's lead-in from the measured pose).
    pub fn set_trajectory(&mut self, trajectory: Trajectory) -> Result<(), String> {
        if trajectory.dof() != self.dof() {
            return Err(format!(
                "trajectory: has {} joints, the model {}",
                trajectory.dof(),
                self.dof()
            ));
        }
        self.trajectory = trajectory;
        Ok(())
    }

    /// Before the first tick, at the measured pose: the law's [`ControlLaw::reset`].
    pub fn reset(&mut self, q0: &[f64]) {
        self.law.reset(q0);
    }

    /// One control tick at time `t` with the measured state and the sEMG samples received since
    /// the last tick: row-major, [`Controller::channels`] values a sample.
    pub fn tick(&mut self, t: f64, q: &[f64], qd: &[f64], emg: &[f64]) -> &TickOutput {
        self.tick_timed(t, q, qd, emg, &[])
    }

    /// As [`Controller::tick`], with each sEMG sample's time stamp (s, any clock) in `emg_t`
    /// when it has one per sample: steps between them larger than the pipeline's gap factor
    /// over its rate, or backwards, are flagged (a live stream that dropped samples).
    pub fn tick_timed(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        emg: &[f64],
        emg_t: &[f64],
    ) -> &TickOutput {
        let n = self.dof();
        let out = &mut self.out;
        self.trajectory
            .sample(t, &mut out.q_des, &mut out.qd_des, &mut out.qdd_des);
        self.effort.tick(t, emg, emg_t, &out.qd_des);
        self.effort
            .per_joint(&mut out.effort, &mut out.effort_flags);
        controller_terms(&self.model, &mut self.data, q, qd);
        let d = &self.data;
        let r = self
            .observer
            .update(t, qd, &d.m, &d.c, &d.g, &d.friction, &self.applied);
        out.tau_ext.copy_from_slice(r);
        let dt = if self.last_t.is_nan() {
            self.period
        } else {
            t - self.last_t
        };
        self.last_t = t;
        if self.fault.is_none() {
            let (trial, trial_t) = self.trajectory.trial_at(t);
            let tick = Tick {
                t,
                dt,
                q,
                qd,
                q_des: &out.q_des,
                qd_des: &out.qd_des,
                qdd_des: &out.qdd_des,
                effort: &out.effort,
                effort_flags: &out.effort_flags,
                tau_ext: &out.tau_ext,
                m: &d.m,
                c: &d.c,
                g: &d.g,
                friction: &d.friction,
                trial,
                trial_t,
            };
            let started = self.timing.as_ref().map(|_| Instant::now());
            self.law.torque(&tick, &mut out.tau_law);
            let spent = started.map(|s| s.elapsed().as_secs_f64());
            if let (Some(s), Some(timing)) = (spent, self.timing.as_mut()) {
                timing.record(s);
            }
            let over = match (spent, self.budget_s) {
                (Some(s), Some(b)) if s > b => {
                    self.overruns += 1;
                    (self.overruns >= LAW_OVERRUNS || s > LAW_STALL_FACTOR * b).then_some((s, b))
                }
                _ => {
                    self.overruns = 0;
                    None
                }
            };
            let what = match (self.law.fault(), over) {
                (Some(f), _) => Some(f.to_string()),
                (None, Some((s, b))) => Some(format!(
                    "took {:.3} ms, over its budget of {:.3} ms ({} ticks in a row)",
                    s * 1e3,
                    b * 1e3,
                    self.overruns
                )),
                _ => out
                    .tau_law
                    .iter()
                    .position(|x| !x.is_finite())
                    .map(|j| format!("returned {} on joint {}", out.tau_law[j], j + 1)),
            };
            if let Some(what) = what {
                self.fault = Some(LawFault {
                    tick: self.ticks,
                    t,
                    what,
                });
            } else if !self.signal_names.is_empty() {
                self.law.signals(&mut out.signals);
            }
        }
        if self.fault.is_some() {
            out.tau_law.fill(f64::NAN);
        }
        for i in 0..n {
            let lim = self.limits[i];
            out.tau[i] = out.tau_law[i].clamp(-lim, lim);
        }
        for (k, u) in self.effort.units().iter().enumerate() {
            let (fell_back, flags) = self.law.fis_flags(k);
            out.lambdas[k] = self.law.lambda(u.joint);
            out.assists[k] = self.effort.untrusted[k] | if fell_back { ASSIST_FIS_FLAG } else { 0 };
            out.unit_fis_flags[k] = flags;
        }
        self.applied.copy_from_slice(&out.tau);
        self.ticks += 1;
        &self.out
    }

    /// The last tick's [`Lead`]: the first adapted joint's decision and channel 0's effort.
    pub fn lead(&self) -> Lead {
        let effort = self.effort.channel_effort.first().copied().flatten();
        if self.effort.units().is_empty() {
            return Lead {
                lambda: self.law.lambda(self.dof() - 1),
                assist: 0,
                fis_flags: 0,
                effort,
            };
        }
        Lead {
            lambda: self.out.lambdas[0],
            assist: self.out.assists[0],
            fis_flags: self.out.unit_fis_flags[0],
            effort,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::effort::EffortStage;
    use crate::PAPER_MODEL_TOML;

    /// A law that pushes a constant torque, returns NaN on joint 2 from tick `nan_at`, sleeps
    /// `sleep_s` a call, and logs how often it was called and the tick's trial.
    #[derive(Clone, Debug)]
    struct Probe {
        calls: usize,
        nan_at: usize,
        sleep_s: f64,
        trial: usize,
        reset_at: Option<Vec<f64>>,
    }

    impl ControlLaw for Probe {
        fn name(&self) -> &str {
            "probe"
        }
        fn reset(&mut self, q0: &[f64]) {
            self.reset_at = Some(q0.to_vec());
        }
        fn torque(&mut self, x: &Tick, tau: &mut [f64]) {
            if self.sleep_s > 0.0 {
                std::thread::sleep(std::time::Duration::from_secs_f64(self.sleep_s));
            }
            tau.fill(20.0);
            if self.calls >= self.nan_at {
                tau[1] = f64::NAN;
            }
            self.trial = x.trial;
            self.calls += 1;
        }
        fn signal_names(&self) -> Vec<String> {
            vec!["calls".into(), "trial".into()]
        }
        fn signals(&self, out: &mut [f64]) {
            out[0] = self.calls as f64;
            out[1] = self.trial as f64;
        }
    }

    fn controller(nan_at: usize, sleep_s: f64) -> Controller<Probe> {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let z = vec![0.0; 4];
        let up = vec![0.0, 0.0, 0.0, 0.2];
        let traj = Trajectory::new(&[z.clone(), up, z], &[1.0; 4], &[4.0; 4], 0.0, 3).unwrap();
        let probe = Probe {
            calls: 0,
            nan_at,
            sleep_s,
            trial: 0,
            reset_at: None,
        };
        let effort = EffortStage::new(vec![], vec![], 4, 0.05).unwrap();
        Controller::with_law(probe, model, traj, effort).unwrap()
    }

    #[test]
    fn the_law_is_limited_logged_and_ended_by_a_non_finite_torque() {
        let mut c = controller(5, 0.0);
        c.reset(&[0.0; 4]);
        assert_eq!(c.law().reset_at.as_deref(), Some(&[0.0; 4][..]));
        assert_eq!(c.signal_names(), ["calls", "trial"]);
        let z = [0.0; 4];
        let mut trials = Vec::new();
        for k in 0..5 {
            let out = c.tick(k as f64 * 0.5, &z, &z, &[]);
            // 20 N·m asked, 9 N·m (the model's limit) sent; the law's own value kept.
            assert_eq!(out.tau, [9.0; 4]);
            assert_eq!(out.tau_law, [20.0; 4]);
            assert_eq!(out.signals[0], (k + 1) as f64);
            trials.push(out.signals[1]);
        }
        assert!(
            trials.windows(2).all(|w| w[0] <= w[1]) && trials[4] >= 1.0,
            "{trials:?}"
        );
        assert!(c.law_fault().is_none());
        c.tick(2.5, &z, &z, &[]);
        let f = c.law_fault().unwrap().clone();
        assert_eq!((f.tick, f.what.as_str()), (5, "returned NaN on joint 2"));
        // Never called again: every joint's torque is NaN from then on.
        for k in 6..10 {
            let out = c.tick(k as f64 * 0.5, &z, &z, &[]);
            assert!(out.tau.iter().all(|x| x.is_nan()));
        }
        assert_eq!(c.law().calls, 6);
        assert_eq!(c.law_fault(), Some(&f));
    }

    #[test]
    fn a_law_over_its_budget_tick_after_tick_is_ended_and_its_time_is_measured() {
        // A 2 ms law on a 1 ms budget: twice over, well under the 5× that ends it at once (a
        // loaded machine oversleeps by milliseconds).
        let mut c = controller(usize::MAX, 2e-3);
        c.set_law_budget(Some(1e-3)).unwrap();
        let z = [0.0; 4];
        for k in 0..LAW_OVERRUNS as usize - 1 {
            c.tick(k as f64 * 1e-3, &z, &z, &[]);
            assert!(
                c.law_fault().is_none(),
                "one slow tick is not yet a slow law"
            );
        }
        c.tick(0.01, &z, &z, &[]);
        let f = c.law_fault().expect("ended");
        assert!(f.what.contains("over its budget of 1.000 ms"), "{}", f.what);
        let timing = c.law_timing().unwrap();
        assert_eq!(timing.count(), LAW_OVERRUNS as u64);
        assert!(timing.quantile(0.5) >= 2e-3 && timing.quantile(0.5) <= timing.max_s());
        assert!(c.set_law_budget(Some(-1.0)).is_err());
        // A fast law keeps its budget: resets the count each tick.
        let mut fast = controller(usize::MAX, 0.0);
        fast.set_law_budget(Some(0.5)).unwrap();
        for k in 0..100 {
            fast.tick(k as f64 * 1e-3, &z, &z, &[]);
        }
        assert!(fast.law_fault().is_none());
        let t = fast.law_timing().unwrap();
        assert_eq!(t.count(), 100);
        assert!(t.quantile(0.5) <= t.quantile(0.99) && t.quantile(0.99) <= t.max_s());
    }
}
