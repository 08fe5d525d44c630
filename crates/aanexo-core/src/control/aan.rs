//! The assist-as-needed controller of Figure 2, one tick at a time: trajectory ▸ sEMG effort ▸
//! fuzzy `λ(e, α)` ▸ `Λ_jj = λ` ▸ sliding-mode law ▸ torque limits.
//!
//! The same controller drives the simulator and (later) the real-time runtime: it sees only the
//! time, the measured joint state and the sEMG samples that arrived since the last tick.
//!
//! Safety: `Λ_jj` is the full-assistance value (the paper's 15) whenever the effort cannot be
//! trusted — no sEMG at all, the calibration, any signal-quality flag, a stream that has sent
//! nothing for `stale_s`, or any flag from the fuzzy system. A fault never leads to less
//! assistance.

use super::smc::SlidingMode;
use super::trajectory::Trajectory;
use crate::emg::{EffortSample, MuscleEffort};
use crate::fuzzy::FuzzySystem;
use crate::fuzzy::Workspace;

/// Why a tick used full assistance (bits of [`TickOutput::assist`]).
pub const ASSIST_NO_EMG: u32 = 1;
pub const ASSIST_CALIBRATING: u32 = 2;
pub const ASSIST_EMG_FAULT: u32 = 4;
pub const ASSIST_FIS_FLAG: u32 = 8;

/// How the fuzzy layer is attached.
#[derive(Clone, Debug)]
pub struct AanConfig {
    /// `Λ` when the fuzzy layer is off or cannot be trusted (the paper: 15 on every joint).
    pub lambda: Vec<f64>,
    /// The joint whose `Λ` entry the fuzzy system sets (0-based; the paper: the elbow, 3).
    pub joint: usize,
    /// Which fuzzy output is `λ`, and the inputs: the fuzzy system takes `(e_joint, 100·α)`.
    pub output: usize,
    /// The effort counts as lost (full assistance) when no sEMG sample has arrived for this
    /// long, s.
    pub stale_s: f64,
}

impl AanConfig {
    /// The paper's layout (SPEC §3, §7): Λ = 15·I, the fuzzy system's first output sets the
    /// elbow's entry, and the sEMG counts as lost after 50 ms of silence.
    pub fn paper() -> AanConfig {
        AanConfig {
            lambda: vec![15.0; 4],
            joint: 3,
            output: 0,
            stale_s: 0.05,
        }
    }
}

/// What one tick decided.
#[derive(Clone, Debug, Default)]
pub struct TickOutput {
    /// The torque sent to the motors, after the limits.
    pub tau: Vec<f64>,
    pub q_des: Vec<f64>,
    pub qd_des: Vec<f64>,
    pub qdd_des: Vec<f64>,
    /// `λ` used on the fuzzy joint.
    pub lambda: f64,
    /// The latest effort sample (α in [0, 1]; quality bits; calibrating).
    pub effort: Option<EffortSample>,
    /// The fuzzy system's flag word at this tick (0 if it was not evaluated).
    pub fis_flags: u32,
    /// Why full assistance was used (0 if the fuzzy `λ` was).
    pub assist: u32,
    /// The quality bits of every sEMG sample of this tick, or-ed (`effort.quality` is the
    /// last sample's only).
    pub emg_quality_seen: u32,
}

/// The controller.
#[derive(Clone, Debug)]
pub struct AanController {
    smc: SlidingMode,
    trajectory: Trajectory,
    fis: Option<(FuzzySystem, Workspace, Vec<f64>)>,
    effort: Option<MuscleEffort>,
    cfg: AanConfig,
    limits: Vec<f64>,
    lambda_now: Vec<f64>,
    last_emg_t: f64,
    /// Filtered sEMG of the samples pushed in the last tick.
    pub emg_filtered: Vec<f64>,
    pub out: TickOutput,
}

impl AanController {
    /// `fis = None` is the plain sliding-mode controller (Section 5.1); `effort = None` means no
    /// sEMG, hence full assistance throughout.
    pub fn new(
        smc: SlidingMode,
        trajectory: Trajectory,
        fis: Option<FuzzySystem>,
        effort: Option<MuscleEffort>,
        cfg: AanConfig,
    ) -> Result<AanController, String> {
        let n = smc.model().dof();
        if trajectory.dof() != n {
            return Err(format!(
                "trajectory: has {} joints, the model {n}",
                trajectory.dof()
            ));
        }
        if cfg.lambda.len() != n || cfg.lambda.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(format!(
                "controller.lambda: expected {n} positive values, got {:?}",
                cfg.lambda
            ));
        }
        if cfg.joint >= n {
            return Err(format!("aan.joint: must be a joint of the model (1..{n})"));
        }
        let fis = match fis {
            Some(f) => {
                if f.n_inputs() != 2 || cfg.output >= f.n_outputs() {
                    return Err(format!(
                        "aan.fis: needs 2 inputs (error, effort %) and output {}, has {} and {}",
                        cfg.output + 1,
                        f.n_inputs(),
                        f.n_outputs()
                    ));
                }
                let ws = f.workspace();
                let out = vec![0.0; f.n_outputs()];
                Some((f, ws, out))
            }
            None => None,
        };
        let limits = smc.model().effort_limits();
        if !(cfg.stale_s.is_finite() && cfg.stale_s > 0.0) {
            return Err(format!(
                "aan: the sEMG timeout must be > 0 s, got {}",
                cfg.stale_s
            ));
        }
        Ok(AanController {
            lambda_now: cfg.lambda.clone(),
            last_emg_t: f64::NEG_INFINITY,
            out: TickOutput {
                tau: vec![0.0; n],
                q_des: vec![0.0; n],
                qd_des: vec![0.0; n],
                qdd_des: vec![0.0; n],
                ..TickOutput::default()
            },
            smc,
            trajectory,
            fis,
            effort,
            cfg,
            limits,
            emg_filtered: Vec::new(),
        })
    }

    pub fn dof(&self) -> usize {
        self.limits.len()
    }

    pub fn has_fis(&self) -> bool {
        self.fis.is_some()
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
    /// the last tick. Returns the decision; `emg_filtered` holds the filtered samples.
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
        let timed = emg_t.len() == emg.len();
        self.trajectory.sample(
            t,
            &mut self.out.q_des,
            &mut self.out.qd_des,
            &mut self.out.qdd_des,
        );
        self.emg_filtered.clear();
        self.out.emg_quality_seen = 0;
        if let Some(est) = self.effort.as_mut() {
            for (i, &x) in emg.iter().enumerate() {
                let s = est.push(x, if timed { Some(emg_t[i]) } else { None });
                self.emg_filtered.push(s.filtered);
                self.out.emg_quality_seen |= s.quality;
                self.out.effort = Some(s);
            }
            if !emg.is_empty() {
                self.last_emg_t = t;
            }
        }
        let j = self.cfg.joint;
        let full = self.cfg.lambda[j];
        let mut assist = 0;
        let mut fis_flags = 0;
        let mut lam = full;
        if let Some((fis, ws, y)) = self.fis.as_mut() {
            match (&self.effort, self.out.effort) {
                (None, _) | (_, None) => assist |= ASSIST_NO_EMG,
                (Some(_), Some(s)) => {
                    if s.calibrating {
                        assist |= ASSIST_CALIBRATING;
                    }
                    // A flagged sample, or a stream that stopped, is a fault.
                    if s.quality != 0 || t - self.last_emg_t > self.cfg.stale_s {
                        assist |= ASSIST_EMG_FAULT;
                    }
                    if assist == 0 {
                        let e = q[j] - self.out.q_des[j];
                        fis_flags = fis.evaluate(&[e, 100.0 * s.alpha], y, ws);
                        if fis_flags != 0 || !y[self.cfg.output].is_finite() {
                            assist |= ASSIST_FIS_FLAG;
                        } else {
                            lam = y[self.cfg.output];
                        }
                    }
                }
            }
        }
        self.lambda_now[j] = lam;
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
        self.out.lambda = lam;
        self.out.fis_flags = fis_flags;
        self.out.assist = assist;
        &self.out
    }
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
        let mut cfg = EffortConfig::new(1000.0);
        cfg.calibration = 500;
        cfg.window = 50;
        cfg.holdoff = 60;
        let effort = MuscleEffort::new(cfg, &[[1.0, -1.0, 0.0, 1.0, -0.9, 0.0]]).unwrap();
        let aan = AanConfig::paper();
        let fis = FuzzySystem::from_fis_str(PAPER_FIS).unwrap();
        AanController::new(
            SlidingMode::new(model, params).unwrap(),
            traj,
            Some(fis),
            Some(effort),
            aan,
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
        (c.out.lambda, c.out.assist)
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
        assert_eq!((c.out.lambda, c.out.assist), (15.0, ASSIST_EMG_FAULT));
    }

    #[test]
    fn torque_is_clipped_to_the_limits() {
        let mut c = controller();
        // Far from the target: the law asks for more than 9 N·m.
        c.tick(0.0, &[0.0, 0.0, 0.0, 1.5], &[0.0, 0.0, 0.0, 30.0], &[0.1]);
        assert!(c.smc().tau[3].abs() > 9.0);
        assert_eq!(c.out.tau[3].abs(), 9.0);
    }
}
