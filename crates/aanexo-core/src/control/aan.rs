//! The assist-as-needed controller of Figure 2, one tick at a time: trajectory ▸ sEMG effort ▸
//! fuzzy `λ(e, α)` ▸ `Λ_jj = λ` ▸ sliding-mode law ▸ torque limits.
//!
//! The same controller drives the simulator and the real-time runtime: it sees only the time,
//! the measured joint state and the sEMG samples that arrived since the last tick.
//!
//! Several joints may be adapted ([`AanUnit`], the paper's future work): each has its own fuzzy
//! system and its effort from one or more sEMG channels, each channel its own pipeline (its own
//! `β`), combined by a [`Combine`] rule. The paper's controller is one unit on the elbow fed by
//! one channel ([`AanUnit::one_channel`]); the plain sliding-mode controller has none.
//!
//! Safety, per adapted joint: `Λ_jj` is the full-assistance value (the paper's 15) whenever that
//! joint's effort cannot be trusted — no sEMG at all, the calibration, any signal-quality flag on
//! any channel that feeds it, a stream that has sent nothing for `stale_s`, or any flag from its
//! fuzzy system. A fault never leads to less assistance, and a fault on one channel touches only
//! the joints it feeds.

use super::observer::MomentumObserver;
use super::smc::SlidingMode;
use super::trajectory::Trajectory;
use crate::emg::{EffortSample, MuscleEffort};
use crate::fuzzy::FuzzySystem;
use crate::fuzzy::Workspace;

/// The momentum observer's default gain (1/s): `τ_ext` through a 3.2 Hz first-order low-pass.
pub const OBSERVER_GAIN: f64 = 20.0;

/// Why a tick used full assistance (bits of [`TickOutput::assists`] and [`Lead::assist`]).
pub const ASSIST_NO_EMG: u32 = 1;
pub const ASSIST_CALIBRATING: u32 = 2;
pub const ASSIST_EMG_FAULT: u32 = 4;
pub const ASSIST_FIS_FLAG: u32 = 8;

/// How an adapted joint's effort comes from its channels' efforts `α_c`.
#[derive(Clone, Debug, PartialEq)]
pub enum Combine {
    /// The largest `α_c` (with one channel: that channel).
    Max,
    /// The mean of the `α_c`.
    Mean,
    /// `Σ w_c α_c / Σ w_c`, one weight per channel of the unit.
    Weighted(Vec<f64>),
    /// The agonist's effort for the motion's current direction, the antagonist's for the other:
    /// `w · max(α_agonist) + (1 − w) · max(α_antagonist)` with `w = smoothstep(s)`,
    /// `s = (q̇_d / blend + 1) / 2` clamped to `[0, 1]`, `q̇_d` the joint's reference velocity.
    /// Positive `q̇_d` (flexion) is the agonist's; within `±blend` rad/s the two are blended, so
    /// the effort never steps at the switch. Indices are positions in the unit's channels.
    Direction {
        agonist: Vec<usize>,
        antagonist: Vec<usize>,
        blend: f64,
    },
}

impl Combine {
    /// The agonist's weight `w` at reference velocity `v` (1 when flexing, 0 when extending).
    pub fn direction_weight(v: f64, blend: f64) -> f64 {
        let s = (0.5 * (v / blend + 1.0)).clamp(0.0, 1.0);
        s * s * (3.0 - 2.0 * s)
    }
}

/// One adapted joint: its fuzzy system, which output is `λ`, and the channels it listens to.
#[derive(Clone, Debug)]
pub struct AanUnit {
    /// 0-based joint whose `Λ` entry this unit sets.
    pub joint: usize,
    /// Which fuzzy output is `λ`.
    pub output: usize,
    /// Indices of the controller's sEMG channels (its pipelines) that feed this joint.
    pub channels: Vec<usize>,
    pub combine: Combine,
    pub fis: FuzzySystem,
}

impl AanUnit {
    /// A joint fed by the controller's first sEMG channel alone (the paper's elbow: joint 3,
    /// output 0).
    pub fn one_channel(joint: usize, output: usize, fis: FuzzySystem) -> AanUnit {
        AanUnit {
            joint,
            output,
            channels: vec![0],
            combine: Combine::Max,
            fis,
        }
    }
}

#[derive(Clone, Debug)]
struct Unit {
    cfg: AanUnit,
    ws: Workspace,
    y: Vec<f64>,
}

/// What one tick decided.
#[derive(Clone, Debug, Default)]
pub struct TickOutput {
    /// The torque sent to the motors, after the limits.
    pub tau: Vec<f64>,
    pub q_des: Vec<f64>,
    pub qd_des: Vec<f64>,
    pub qdd_des: Vec<f64>,
    /// The quality bits of every sEMG sample of this tick, on every channel, or-ed
    /// (a sample's `quality` is its own only).
    pub emg_quality_seen: u32,
    /// Per adapted joint (in the order of the units): `λ`, why full assistance (0: the fuzzy
    /// `λ`), the fuzzy flags, and the combined effort `α` (NaN until every channel it uses has
    /// a sample).
    pub lambdas: Vec<f64>,
    pub assists: Vec<u32>,
    pub unit_fis_flags: Vec<u32>,
    pub alphas: Vec<f64>,
    /// Per channel, its latest effort sample.
    pub channel_effort: Vec<Option<EffortSample>>,
    /// Per channel, the quality bits of every one of its samples this tick, or-ed: a flagged
    /// sample among the tick's is a fault of the tick, whatever came after it.
    pub channel_quality_seen: Vec<u32>,
    /// The momentum observer's external torque per joint (N·m): the person's, and whatever
    /// the controller's model does not explain ([`MomentumObserver`]).
    pub tau_ext: Vec<f64>,
}

/// The first adapted joint's decision at a tick, with channel 0's effort: the logs' summary
/// columns (`lambda`, `alpha`, `assist`, `fis_flags`), the paper's elbow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lead {
    /// Its `λ` (with no adapted joint: `Λ` of the last joint).
    pub lambda: f64,
    /// Why it used full assistance (0: the fuzzy `λ`; 0 with no adapted joint).
    pub assist: u32,
    /// Its fuzzy flag word (0 if it was not evaluated).
    pub fis_flags: u32,
    /// Channel 0's latest effort sample (α in [0, 1]; quality bits; calibrating).
    pub effort: Option<EffortSample>,
}

/// The controller.
#[derive(Clone, Debug)]
pub struct AanController {
    smc: SlidingMode,
    trajectory: Trajectory,
    units: Vec<Unit>,
    efforts: Vec<MuscleEffort>,
    lambda: Vec<f64>,
    stale_s: f64,
    limits: Vec<f64>,
    lambda_now: Vec<f64>,
    last_emg_t: f64,
    observer: MomentumObserver,
    /// The torque applied since the last tick (the observer's input): the last tick's output,
    /// unless the caller says otherwise ([`AanController::set_applied`]).
    applied: Vec<f64>,
    /// Filtered sEMG of channel 0's samples pushed in the last tick.
    pub emg_filtered: Vec<f64>,
    pub out: TickOutput,
}

impl AanController {
    /// The adapted joints `units` (each joint at most once; none: the plain sliding-mode
    /// controller of Section 5.1) fed by the sEMG channels whose pipelines are `efforts`;
    /// `lambda` is `Λ` (also the full-assistance value). With no `efforts` every unit runs at
    /// full assistance ([`ASSIST_NO_EMG`]). The paper's controller is one unit
    /// ([`AanUnit::one_channel`]) on the elbow.
    pub fn new(
        smc: SlidingMode,
        trajectory: Trajectory,
        units: Vec<AanUnit>,
        efforts: Vec<MuscleEffort>,
        lambda: Vec<f64>,
        stale_s: f64,
    ) -> Result<AanController, String> {
        let n = smc.model().dof();
        if trajectory.dof() != n {
            return Err(format!(
                "trajectory: has {} joints, the model {n}",
                trajectory.dof()
            ));
        }
        if lambda.len() != n || lambda.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(format!(
                "controller.lambda: expected {n} positive values, got {lambda:?}"
            ));
        }
        if !(stale_s.is_finite() && stale_s > 0.0) {
            return Err(format!(
                "aan: the sEMG timeout must be > 0 s, got {stale_s}"
            ));
        }
        let mut seen = vec![false; n];
        let mut built = Vec::with_capacity(units.len());
        for (k, u) in units.into_iter().enumerate() {
            let at = format!("aan[{}]", k + 1);
            check_unit(&u, &at, n, efforts.len())?;
            if seen[u.joint] {
                return Err(format!(
                    "{at}.joint: joint {} is adapted twice",
                    u.joint + 1
                ));
            }
            seen[u.joint] = true;
            let ws = u.fis.workspace();
            let y = vec![0.0; u.fis.n_outputs()];
            built.push(Unit { cfg: u, ws, y });
        }
        let m = built.len();
        let limits = smc.model().effort_limits();
        Ok(AanController {
            lambda_now: lambda.clone(),
            last_emg_t: f64::NEG_INFINITY,
            observer: MomentumObserver::new(vec![OBSERVER_GAIN; n])?,
            applied: vec![0.0; n],
            out: TickOutput {
                tau: vec![0.0; n],
                q_des: vec![0.0; n],
                qd_des: vec![0.0; n],
                qdd_des: vec![0.0; n],
                lambdas: built.iter().map(|u| lambda[u.cfg.joint]).collect(),
                assists: vec![0; m],
                unit_fis_flags: vec![0; m],
                alphas: vec![f64::NAN; m],
                channel_effort: vec![None; efforts.len()],
                channel_quality_seen: vec![0; efforts.len()],
                tau_ext: vec![0.0; n],
                ..TickOutput::default()
            },
            smc,
            trajectory,
            units: built,
            efforts,
            lambda,
            stale_s,
            limits,
            emg_filtered: Vec::new(),
        })
    }

    pub fn dof(&self) -> usize {
        self.limits.len()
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

    pub fn has_fis(&self) -> bool {
        !self.units.is_empty()
    }

    /// The sEMG channels the controller takes per sample (at least 1).
    pub fn channels(&self) -> usize {
        self.efforts.len().max(1)
    }

    /// The adapted joints (0-based), in the order of [`TickOutput::lambdas`].
    pub fn adapted_joints(&self) -> Vec<usize> {
        self.units.iter().map(|u| u.cfg.joint).collect()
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

    /// The controller's sliding-mode law (its last surface and gain are there).
    pub fn smc(&self) -> &SlidingMode {
        &self.smc
    }

    /// One control tick at time `t` with the measured state and the sEMG samples received since
    /// the last tick: row-major, [`AanController::channels`] values a sample. Returns the
    /// decision; `emg_filtered` holds channel 0's filtered samples.
    pub fn tick(&mut self, t: f64, q: &[f64], qd: &[f64], emg: &[f64]) -> &TickOutput {
        self.tick_timed(t, q, qd, emg, &[])
    }

    /// As [`AanController::tick`], with each sEMG sample's time stamp (s, any clock) in
    /// `emg_t` when it has one per sample: steps between them larger than the pipeline's gap
    /// factor over its rate, or backwards, are flagged (a live stream that dropped samples).
    pub fn tick_timed(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        emg: &[f64],
        emg_t: &[f64],
    ) -> &TickOutput {
        let n = self.dof();
        self.trajectory.sample(
            t,
            &mut self.out.q_des,
            &mut self.out.qd_des,
            &mut self.out.qdd_des,
        );
        self.emg_filtered.clear();
        self.out.emg_quality_seen = 0;
        self.out.channel_quality_seen.fill(0);
        let width = self.channels();
        let rows = emg.len() / width;
        let timed = emg_t.len() == rows;
        if !self.efforts.is_empty() {
            for i in 0..rows {
                let stamp = if timed { Some(emg_t[i]) } else { None };
                for (c, est) in self.efforts.iter_mut().enumerate() {
                    let s = est.push(emg[i * width + c], stamp);
                    self.out.emg_quality_seen |= s.quality;
                    self.out.channel_quality_seen[c] |= s.quality;
                    self.out.channel_effort[c] = Some(s);
                    if c == 0 {
                        self.emg_filtered.push(s.filtered);
                    }
                }
            }
            if rows > 0 {
                self.last_emg_t = t;
            }
        }
        let emg = EmgNow {
            efforts: &self.out.channel_effort,
            seen: &self.out.channel_quality_seen,
            no_emg: self.efforts.is_empty(),
            stale: t - self.last_emg_t > self.stale_s,
        };
        for (k, unit) in self.units.iter_mut().enumerate() {
            let j = unit.cfg.joint;
            let (lam, assist, flags, alpha) = decide(
                unit,
                &emg,
                q[j] - self.out.q_des[j],
                self.out.qd_des[j],
                self.lambda[j],
            );
            self.lambda_now[j] = lam;
            self.out.lambdas[k] = lam;
            self.out.assists[k] = assist;
            self.out.unit_fis_flags[k] = flags;
            self.out.alphas[k] = alpha;
        }
        let tau = self.smc.torque(
            q,
            qd,
            &self.out.q_des,
            &self.out.qd_des,
            &self.out.qdd_des,
            &self.lambda_now,
        );
        for i in 0..n {
            let lim = self.limits[i];
            self.out.tau[i] = tau[i].clamp(-lim, lim);
        }
        let (m, c, friction) = self.smc.terms();
        let r = self
            .observer
            .update(t, qd, m, c, &self.smc.gravity, friction, &self.applied);
        self.out.tau_ext.copy_from_slice(r);
        self.applied.copy_from_slice(&self.out.tau);
        &self.out
    }

    /// The last tick's [`Lead`]: the first adapted joint's decision and channel 0's effort.
    pub fn lead(&self) -> Lead {
        let effort = self.out.channel_effort.first().copied().flatten();
        match self.units.first() {
            Some(u) => Lead {
                lambda: self.lambda_now[u.cfg.joint],
                assist: self.out.assists[0],
                fis_flags: self.out.unit_fis_flags[0],
                effort,
            },
            None => Lead {
                lambda: self.lambda_now[self.dof() - 1],
                assist: 0,
                fis_flags: 0,
                effort,
            },
        }
    }
}

fn check_unit(u: &AanUnit, at: &str, n: usize, channels: usize) -> Result<(), String> {
    if u.joint >= n {
        return Err(format!("{at}.joint: must be a joint of the model (1..{n})"));
    }
    if u.fis.n_inputs() != 2 || u.output >= u.fis.n_outputs() {
        return Err(format!(
            "{at}.fis: needs 2 inputs (error, effort %) and output {}, has {} and {}",
            u.output + 1,
            u.fis.n_inputs(),
            u.fis.n_outputs()
        ));
    }
    if u.channels.is_empty() {
        return Err(format!("{at}.channels: needs at least one sEMG channel"));
    }
    if channels > 0 {
        if let Some(c) = u.channels.iter().find(|&&c| c >= channels) {
            return Err(format!(
                "{at}.channels: channel {c} of {channels} (0-based)"
            ));
        }
    }
    let m = u.channels.len();
    match &u.combine {
        Combine::Max | Combine::Mean => {}
        Combine::Weighted(w) => {
            let ok = w.len() == m && w.iter().all(|x| x.is_finite() && *x >= 0.0);
            if !ok || w.iter().sum::<f64>() <= 0.0 {
                return Err(format!(
                    "{at}.weights: expected {m} weights >= 0 with a positive sum, got {w:?}"
                ));
            }
        }
        Combine::Direction {
            agonist,
            antagonist,
            blend,
        } => {
            let inside = |v: &Vec<usize>| !v.is_empty() && v.iter().all(|&i| i < m);
            if !inside(agonist) || !inside(antagonist) {
                return Err(format!(
                    "{at}: direction needs agonist and antagonist channels among its {m}"
                ));
            }
            if !(blend.is_finite() && *blend > 0.0) {
                return Err(format!("{at}.blend: must be > 0 rad/s, got {blend}"));
            }
        }
    }
    Ok(())
}

/// The largest value; NaN if any is (a NaN effort is never hidden by a larger one).
fn largest(values: impl Iterator<Item = f64>) -> f64 {
    let mut m = f64::NEG_INFINITY;
    for x in values {
        if x.is_nan() {
            return f64::NAN;
        }
        m = m.max(x);
    }
    m
}

/// The sEMG as a tick's decisions see it: per channel the latest effort sample and the quality
/// bits of all its samples this tick; whether there is no sEMG at all, and whether the stream
/// has sent nothing for `stale_s`.
struct EmgNow<'a> {
    efforts: &'a [Option<EffortSample>],
    seen: &'a [u32],
    no_emg: bool,
    stale: bool,
}

/// One adapted joint's decision: `(λ, assist bits, fuzzy flags, combined α)`.
fn decide(
    unit: &mut Unit,
    emg: &EmgNow<'_>,
    e: f64,
    qd_des: f64,
    full: f64,
) -> (f64, u32, u32, f64) {
    let EmgNow {
        efforts,
        seen,
        no_emg,
        stale,
    } = *emg;
    let mut assist = 0;
    let mut alpha = f64::NAN;
    let samples = || {
        unit.cfg
            .channels
            .iter()
            .map(|&c| efforts.get(c).copied().flatten())
    };
    if no_emg || samples().any(|s| s.is_none()) {
        return (full, ASSIST_NO_EMG, 0, alpha);
    }
    for s in samples().flatten() {
        if s.calibrating {
            assist |= ASSIST_CALIBRATING;
        }
    }
    // A flagged sample on any channel of this joint (the latest, or any of this tick's), or a
    // stream that stopped, is a fault.
    for &c in &unit.cfg.channels {
        if efforts[c].map_or(0, |s| s.quality) | seen[c] != 0 {
            assist |= ASSIST_EMG_FAULT;
        }
    }
    if stale {
        assist |= ASSIST_EMG_FAULT;
    }
    let a = |i: usize| efforts[unit.cfg.channels[i]].map_or(f64::NAN, |s| s.alpha);
    let m = unit.cfg.channels.len();
    alpha = match &unit.cfg.combine {
        Combine::Max => largest((0..m).map(a)),
        Combine::Mean => (0..m).map(a).sum::<f64>() / m as f64,
        Combine::Weighted(w) => (0..m).map(|i| w[i] * a(i)).sum::<f64>() / w.iter().sum::<f64>(),
        Combine::Direction {
            agonist,
            antagonist,
            blend,
        } => {
            let w = Combine::direction_weight(qd_des, *blend);
            let ag = largest(agonist.iter().map(|&i| a(i)));
            let an = largest(antagonist.iter().map(|&i| a(i)));
            w * ag + (1.0 - w) * an
        }
    };
    if assist != 0 {
        return (full, assist, 0, alpha);
    }
    let flags = unit
        .cfg
        .fis
        .evaluate(&[e, 100.0 * alpha], &mut unit.y, &mut unit.ws);
    let lam = unit.y[unit.cfg.output];
    if flags != 0 || !lam.is_finite() {
        return (full, ASSIST_FIS_FLAG, flags, alpha);
    }
    (lam, 0, flags, alpha)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SmcParams;
    use crate::emg::EffortConfig;
    use crate::fuzzy::PAPER_FIS;
    use crate::model::Model;
    use crate::PAPER_MODEL_TOML;

    fn controller() -> AanController {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let params = SmcParams::paper();
        let z = vec![0.0; 4];
        let traj = Trajectory::new(&[z.clone(), z], &[1.0; 4], &[1.0; 4], 0.0, 1).unwrap();
        let fis = FuzzySystem::from_fis_str(PAPER_FIS).unwrap();
        AanController::new(
            SlidingMode::new(model, params).unwrap(),
            traj,
            vec![AanUnit::one_channel(3, 0, fis)],
            vec![effort()],
            vec![15.0; 4],
            0.05,
        )
        .unwrap()
    }

    /// Ticks at 1 kHz with one sEMG sample each; returns (λ, assist) of the last tick.
    fn run(
        c: &mut AanController,
        from: usize,
        to: usize,
        sample: impl Fn(usize) -> f64,
    ) -> (f64, u32) {
        let z = [0.0; 4];
        for k in from..to {
            c.tick(k as f64 * 1e-3, &z, &z, &[sample(k)]);
        }
        let lead = c.lead();
        (lead.lambda, lead.assist)
    }

    fn noisy(k: usize) -> f64 {
        if k % 2 == 0 {
            0.5
        } else {
            -0.5
        }
    }

    #[test]
    fn full_assistance_unless_the_effort_can_be_trusted() {
        let mut c = controller();
        assert_eq!(run(&mut c, 0, 100, noisy), (15.0, ASSIST_CALIBRATING));
        let (lam, assist) = run(&mut c, 100, 1000, noisy);
        assert!(
            lam < 15.0 && assist == 0,
            "after calibration the fuzzy λ is used: {lam}"
        );
        let (lam, assist) = run(&mut c, 1000, 1010, |_| f64::NAN);
        assert_eq!((lam, assist & ASSIST_EMG_FAULT), (15.0, ASSIST_EMG_FAULT));
        // Still full assistance while the fault settles, then back to the fuzzy λ.
        assert_eq!(run(&mut c, 1010, 1040, noisy).0, 15.0);
        assert!(run(&mut c, 1040, 1200, noisy).0 < 15.0);
        // The stream stops: after 50 ms without samples, full assistance.
        let z = [0.0; 4];
        for k in 1200..1300 {
            c.tick(k as f64 * 1e-3, &z, &z, &[]);
        }
        assert_eq!((c.lead().lambda, c.lead().assist), (15.0, ASSIST_EMG_FAULT));
    }

    #[test]
    fn a_flagged_sample_among_a_ticks_samples_gives_the_tick_full_assistance() {
        // A live stream's tick takes several samples; the first after a hole in its stamps is
        // a GAP. The samples after it in the same tick are clean, but the tick saw the fault:
        // full assistance, and the fuzzy λ again at the next tick.
        let mut c = controller();
        let z = [0.0; 4];
        let mut stamp = 0.0;
        for k in 0..1000 {
            stamp = k as f64 / 2000.0;
            c.tick_timed(k as f64 * 1e-3, &z, &z, &[noisy(k)], &[stamp]);
        }
        assert!(c.lead().lambda < 15.0 && c.lead().assist == 0);
        // The hole, and more samples after it than the pipeline holds a fault for (a host
        // that fell behind hands them over at once).
        let n = c.efforts[0].config().holdoff + 20;
        let x: Vec<f64> = (0..n).map(|i| noisy(i + 1000)).collect();
        let t: Vec<f64> = (0..n).map(|i| stamp + 0.2 + i as f64 / 2000.0).collect();
        c.tick_timed(1.0, &z, &z, &x, &t);
        assert_eq!(
            c.out.channel_effort[0].unwrap().quality,
            0,
            "the latest sample is clean"
        );
        assert_eq!((c.lead().lambda, c.lead().assist), (15.0, ASSIST_EMG_FAULT));
        let next = t[n - 1] + 0.0005;
        c.tick_timed(1.001, &z, &z, &[noisy(n + 1000)], &[next]);
        assert!(c.lead().lambda < 15.0 && c.lead().assist == 0);
    }

    #[test]
    fn torque_is_clipped_to_the_limits() {
        let mut c = controller();
        // Far from the target: the law asks for more than 9 N·m.
        c.tick(0.0, &[0.0, 0.0, 0.0, 1.5], &[0.0, 0.0, 0.0, 30.0], &[0.1]);
        assert!(c.smc().tau[3].abs() > 9.0);
        assert_eq!(c.out.tau[3].abs(), 9.0);
    }

    /// A pipeline at 1 kHz with a short calibration (0.5 s) and window (50 ms).
    fn effort() -> MuscleEffort {
        let mut cfg = EffortConfig::new(1000.0);
        cfg.calibration = 500;
        cfg.window = 50;
        cfg.holdoff = 60;
        MuscleEffort::new(cfg, &[[1.0, -1.0, 0.0, 1.0, -0.9, 0.0]]).unwrap()
    }

    /// The shoulder (joint 3) from channels 0 and 1, the elbow (joint 4) from channel 2.
    fn two_joints(combine: Combine) -> AanController {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let z = vec![0.0; 4];
        let up = vec![0.0, 0.0, 0.5, 1.0];
        let traj = Trajectory::new(&[z.clone(), up, z], &[0.3; 4], &[1.0; 4], 0.0, 3).unwrap();
        let fis = FuzzySystem::from_fis_str(PAPER_FIS).unwrap();
        let units = vec![
            AanUnit {
                joint: 2,
                output: 0,
                channels: vec![0, 1],
                combine,
                fis: fis.clone(),
            },
            AanUnit {
                joint: 3,
                output: 0,
                channels: vec![2],
                combine: Combine::Max,
                fis,
            },
        ];
        let smc = SlidingMode::new(model, SmcParams::paper()).unwrap();
        AanController::new(
            smc,
            traj,
            units,
            vec![effort(), effort(), effort()],
            vec![15.0; 4],
            0.05,
        )
        .unwrap()
    }

    /// Three channels at 1 kHz, channel `c`'s amplitude `amp(k, c)`, square-wave noise.
    fn run3(c: &mut AanController, from: usize, to: usize, amp: impl Fn(usize, usize) -> f64) {
        let z = [0.0; 4];
        for k in from..to {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let row = [sign * amp(k, 0), sign * amp(k, 1), sign * amp(k, 2)];
            c.tick(k as f64 * 1e-3, &z, &z, &row);
        }
    }

    #[test]
    fn a_fault_on_one_channel_gives_full_assistance_on_its_joints_only() {
        let mut c = two_joints(Combine::Max);
        run3(&mut c, 0, 1000, |_, _| 0.5);
        assert_eq!(c.out.assists, vec![0, 0]);
        assert!(c.out.lambdas.iter().all(|&l| l < 15.0));
        // Channel 2 (the elbow's) goes NaN: the elbow to full assistance, the shoulder not.
        run3(
            &mut c,
            1000,
            1010,
            |_, ch| if ch == 2 { f64::NAN } else { 0.5 },
        );
        assert_eq!(c.out.assists[1] & ASSIST_EMG_FAULT, ASSIST_EMG_FAULT);
        assert_eq!(c.out.lambdas[1], 15.0);
        assert_eq!(c.out.assists[0], 0);
        assert!(c.out.lambdas[0] < 15.0);
        // Channel 1 (one of the shoulder's two) goes NaN: the shoulder too.
        run3(
            &mut c,
            1010,
            1020,
            |_, ch| if ch == 1 { f64::NAN } else { 0.5 },
        );
        assert_eq!(c.out.assists[0] & ASSIST_EMG_FAULT, ASSIST_EMG_FAULT);
        assert_eq!(c.out.lambdas[0], 15.0);
    }

    #[test]
    fn combination_rules() {
        // Channel 0 drops to half its calibration level (α ≈ 0.5), channel 1 stays (α ≈ 1).
        let amp = |k: usize, ch: usize| if ch == 0 && k > 600 { 0.25 } else { 0.5 };
        let mut mx = two_joints(Combine::Max);
        let mut mean = two_joints(Combine::Mean);
        let mut w = two_joints(Combine::Weighted(vec![3.0, 1.0]));
        for c in [&mut mx, &mut mean, &mut w] {
            run3(c, 0, 1000, amp);
        }
        let a0 = mx.out.channel_effort[0].unwrap().alpha;
        let a1 = mx.out.channel_effort[1].unwrap().alpha;
        assert!(a1 > 1.5 * a0, "{a0} {a1}");
        assert_eq!(mx.out.alphas[0], a1);
        assert!((mean.out.alphas[0] - 0.5 * (a0 + a1)).abs() < 1e-12);
        assert!((w.out.alphas[0] - (3.0 * a0 + a1) / 4.0).abs() < 1e-12);
    }

    #[test]
    fn direction_aware_effort_follows_the_agonist_and_blends_at_the_switch() {
        let blend = 0.05;
        let dir = Combine::Direction {
            agonist: vec![0],
            antagonist: vec![1],
            blend,
        };
        let mut c = two_joints(dir);
        let z = [0.0; 4];
        let mut steps = Vec::new();
        let mut prev: Option<(f64, f64)> = None;
        let (mut flexing, mut extending) = (0, 0);
        for k in 0..12_000 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            // The antagonist drops to a fifth of its calibration level: α ≈ 1 against ≈ 0.2.
            let an_amp = if k < 600 { 0.5 } else { 0.1 };
            let row = [sign * 0.5, sign * an_amp, sign * 0.3];
            let t = k as f64 * 1e-3;
            c.tick(t, &z, &z, &row);
            if k < 1000 {
                continue;
            }
            let v = c.out.qd_des[2];
            let (ag, an) = (
                c.out.channel_effort[0].unwrap().alpha,
                c.out.channel_effort[1].unwrap().alpha,
            );
            let a = c.out.alphas[0];
            if v > blend {
                assert_eq!(a, ag, "flexing: the agonist");
                flexing += 1;
            } else if v < -blend {
                assert_eq!(a, an, "extending: the antagonist");
                extending += 1;
            } else {
                let w = Combine::direction_weight(v, blend);
                assert!((a - (w * ag + (1.0 - w) * an)).abs() < 1e-12);
            }
            if let Some((pa, pv)) = prev {
                // The step in α is bounded by the blend's slope (0.75/blend per rad/s) times
                // the change of the reference velocity, plus the channels' own change.
                let bound = 0.75 / blend * (v - pv).abs() * (ag - an).abs() + 0.02;
                steps.push(((a - pa).abs(), bound));
            }
            prev = Some((a, v));
        }
        assert!(
            steps.iter().all(|(s, b)| s <= b),
            "{:?}",
            steps.iter().find(|(s, b)| s > b)
        );
        // And it did switch, with the two efforts far apart: both phases were seen.
        assert!(flexing > 1000 && extending > 1000, "{flexing} {extending}");
        let w = |v: f64| Combine::direction_weight(v, blend);
        assert_eq!((w(1.0), w(-1.0), w(0.0)), (1.0, 0.0, 0.5));
    }

    #[test]
    fn bad_units_are_refused() {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let z = vec![0.0; 4];
        let traj = Trajectory::new(&[z.clone(), z], &[1.0; 4], &[1.0; 4], 0.0, 1).unwrap();
        let fis = FuzzySystem::from_fis_str(PAPER_FIS).unwrap();
        let unit = |joint, channels: Vec<usize>, combine| AanUnit {
            joint,
            output: 0,
            channels,
            combine,
            fis: fis.clone(),
        };
        let try_units = |units| {
            let smc = SlidingMode::new(model.clone(), SmcParams::paper()).unwrap();
            AanController::new(
                smc,
                traj.clone(),
                units,
                vec![effort(), effort()],
                vec![15.0; 4],
                0.05,
            )
            .err()
            .unwrap_or_default()
        };
        assert!(try_units(vec![
            unit(3, vec![0], Combine::Max),
            unit(3, vec![1], Combine::Max)
        ])
        .contains("adapted twice"));
        assert!(try_units(vec![unit(3, vec![2], Combine::Max)]).contains("channel 2 of 2"));
        assert!(
            try_units(vec![unit(3, vec![0, 1], Combine::Weighted(vec![1.0]))]).contains("weights")
        );
        let d = Combine::Direction {
            agonist: vec![0],
            antagonist: vec![2],
            blend: 0.1,
        };
        assert!(try_units(vec![unit(3, vec![0, 1], d)]).contains("agonist and antagonist"));
    }
}
