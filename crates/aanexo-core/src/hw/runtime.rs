//! One tick of the real-time runtime, everything numeric in one call:
//! reply frames ▸ joint state (direction, zero offset, unwrapping, α-β velocity) ▸ the
//! assist-as-needed controller ▸ the supervisor ▸ command frames ▸ one log row.
//!
//! The feedback a tick uses is the replies to the previous tick's requests: one tick of delay, as
//! on a real bus. The caller (Python) only moves frames and keeps time; nothing here allocates
//! after [`Runtime::new`].

use super::joint_state::{unwrap, JointEstimator};
use super::rmd::{self, Reply};
use super::schedule::Schedule;
use super::supervisor::{Cause, Observation, SafetyConfig, State, Supervisor};
use super::{Frame, MotorConfig};
use crate::control::AanController;
use crate::dynamics::{gravity, Data};
use crate::model::Model;

/// Everything the runtime needs besides the controller (the rig, resolved).
#[derive(Clone, Debug)]
pub struct RuntimeConfig {
    /// One motor per joint.
    pub motors: Vec<MotorConfig>,
    pub n_buses: usize,
    pub safety: SafetyConfig,
    pub schedule: Schedule,
    /// Bandwidth of the joint-state filter, Hz ([`JointEstimator`]).
    pub velocity_bandwidth_hz: f64,
}

impl RuntimeConfig {
    /// The paper's four RMD-X8 1:9 V2 on one bus at the default 250 Hz, fine angles every tick,
    /// one status read every 4 ticks, the rig file's safety defaults.
    pub fn paper() -> RuntimeConfig {
        RuntimeConfig {
            motors: (0..4).map(MotorConfig::x8_v2).collect(),
            n_buses: 1,
            safety: SafetyConfig::defaults(),
            schedule: Schedule {
                rate_hz: 250.0,
                fine_every: 1,
                status_every: 4,
            },
            velocity_bandwidth_hz: 25.0,
        }
    }
}

/// The per-tick scalars of the log row; then, per joint, [`ROW_JOINT`].
pub const ROW_SCALARS: [&str; 15] = [
    "t",
    "tick",
    "state",
    "cause",
    "cause_index",
    "lambda",
    "alpha",
    "beta",
    "assist",
    "emg_quality",
    "fis_flags",
    "calibrating",
    "late",
    "late_replies",
    "rx_frames",
];
/// Per joint: estimated angle and velocity, reference, torque sent, current sent and measured.
pub const ROW_JOINT: [&str; 7] = ["q", "qd", "q_d", "qd_d", "tau", "current", "current_meas"];
/// Then, per adapted joint `J` (1-based, in the controller's order): its `λ`, its combined
/// effort and why it used full assistance — `lambda_jJ`, `alpha_jJ`, `assist_jJ`.
pub const ROW_UNIT: [&str; 3] = ["lambda_j", "alpha_j", "assist_j"];

/// The log row's column names for `n` joints and the adapted joints (0-based).
pub fn row_names(n: usize, adapted: &[usize]) -> Vec<String> {
    let mut v: Vec<String> = ROW_SCALARS.iter().map(|s| s.to_string()).collect();
    for c in ROW_JOINT {
        for j in 0..n {
            v.push(format!("{c}{}", j + 1));
        }
    }
    for &j in adapted {
        for c in ROW_UNIT {
            v.push(format!("{c}{}", j + 1));
        }
    }
    v
}

const MAX_BUSES: usize = 8;

#[derive(Clone, Debug)]
pub struct Runtime {
    ctrl: AanController,
    cfg: RuntimeConfig,
    lookup: Vec<[i8; 33]>,
    motor_of_joint: Vec<usize>,
    est: Vec<JointEstimator>,
    sup: Supervisor,
    model: Model,
    data: Data,
    fresh: Vec<Option<f64>>,
    coarse_deg: Vec<f64>,
    iq_meas: Vec<i16>,
    errors: Vec<u16>,
    pending_since: Vec<f64>,
    silent: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    iq_cmd: Vec<i16>,
    tick: u64,
    lead_in_s: f64,
    end_s: f64,
    tx: Vec<Frame>,
    row: Vec<f64>,
    off_sent: bool,
    tau_ctrl: Vec<f64>,
    nan_at: f64,
}

impl Runtime {
    pub fn new(ctrl: AanController, cfg: RuntimeConfig) -> Result<Runtime, String> {
        let n = ctrl.dof();
        let units = ctrl.adapted_joints().len();
        let model = ctrl.smc().model().clone();
        if cfg.motors.len() != n {
            return Err(format!(
                "motors: the model has {n} joints, the rig {} motors (one per joint)",
                cfg.motors.len()
            ));
        }
        if cfg.n_buses == 0 || cfg.n_buses > MAX_BUSES {
            return Err(format!(
                "buses: between 1 and {MAX_BUSES}, got {}",
                cfg.n_buses
            ));
        }
        cfg.schedule.validate()?;
        let mut lookup = vec![[-1i8; 33]; cfg.n_buses];
        let mut motor_of_joint = vec![usize::MAX; n];
        for (m, mc) in cfg.motors.iter().enumerate() {
            let what = format!("motors[{m}]");
            mc.validate(&what)?;
            if mc.joint >= n {
                return Err(format!(
                    "{what}.joint: the model has joints 1..{n}, got {}",
                    mc.joint + 1
                ));
            }
            if motor_of_joint[mc.joint] != usize::MAX {
                return Err(format!(
                    "{what}.joint: joint {} has two motors",
                    mc.joint + 1
                ));
            }
            motor_of_joint[mc.joint] = m;
            let bus = mc.bus as usize;
            if bus >= cfg.n_buses {
                return Err(format!("{what}.bus: there are {} buses", cfg.n_buses));
            }
            let slot = &mut lookup[bus][mc.can_id as usize];
            if *slot >= 0 {
                return Err(format!(
                    "{what}.can_id: {} is already motor {} on this bus",
                    mc.can_id,
                    *slot + 1
                ));
            }
            *slot = m as i8;
        }
        let dt = 1.0 / cfg.schedule.rate_hz;
        let est = (0..n)
            .map(|_| JointEstimator::new(dt, cfg.velocity_bandwidth_hz))
            .collect::<Result<Vec<_>, _>>()?;
        let limits: Vec<_> = model.links.iter().map(|l| l.limits).collect();
        let mut tau_limit = vec![0.0; n];
        for mc in &cfg.motors {
            tau_limit[mc.joint] = limits[mc.joint].effort.min(mc.rated_torque);
        }
        let sup = Supervisor::new(cfg.safety.clone(), limits, tau_limit)?;
        let data = Data::new(&model);
        Ok(Runtime {
            ctrl,
            lookup,
            motor_of_joint,
            est,
            sup,
            model,
            data,
            fresh: vec![None; n],
            coarse_deg: vec![f64::NAN; n],
            iq_meas: vec![0; n],
            errors: vec![0; n],
            pending_since: vec![f64::NAN; n],
            silent: vec![0.0; n],
            q: vec![0.0; n],
            qd: vec![0.0; n],
            tau: vec![0.0; n],
            iq_cmd: vec![0; n],
            tick: 0,
            lead_in_s: 0.0,
            end_s: f64::INFINITY,
            tx: Vec::with_capacity(4 * n + 8),
            row: vec![0.0; ROW_SCALARS.len() + ROW_JOINT.len() * n + ROW_UNIT.len() * units],
            off_sent: false,
            tau_ctrl: vec![0.0; n],
            nan_at: f64::INFINITY,
            cfg,
        })
    }

    pub fn dof(&self) -> usize {
        self.q.len()
    }

    pub fn config(&self) -> &RuntimeConfig {
        &self.cfg
    }

    /// Begin at the measured pose `q0` (per joint): the estimators start there and the reference
    /// joins the controller's trajectory by a lead-in move within `v_max`, `a_max`. The session
    /// ends `duration` s after the lead-in. Returns the lead-in's length, s.
    pub fn start(
        &mut self,
        q0: &[f64],
        v_max: &[f64],
        a_max: &[f64],
        duration: f64,
    ) -> Result<f64, String> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(format!("duration: must be > 0 s, got {duration}"));
        }
        let (tr, lead) = self.ctrl.trajectory().lead_in(q0, v_max, a_max)?;
        self.ctrl.set_trajectory(tr)?;
        for m in 0..self.dof() {
            let j = self.cfg.motors[m].joint;
            self.est[m].reset(q0[j]);
        }
        self.lead_in_s = lead;
        self.end_s = lead + duration;
        Ok(lead)
    }

    /// The joint pose (rad, per joint) of the motors' angles (degrees, per motor).
    pub fn joint_pose(&self, motor_deg: &[f64]) -> Vec<f64> {
        let mut q = vec![0.0; self.dof()];
        for (mc, d) in self.cfg.motors.iter().zip(motor_deg) {
            q[mc.joint] = mc.joint_angle(*d);
        }
        q
    }

    /// Fault injection, for checking the supervisor end to end: from time `t` on, the
    /// controller's torque on the first joint is replaced by NaN.
    pub fn inject_nan_torque_at(&mut self, t: f64) {
        self.nan_at = t;
    }

    /// When the session's trajectory ends (lead-in included), s.
    pub fn end_time(&self) -> f64 {
        self.end_s
    }

    pub fn state(&self) -> State {
        self.sup.state()
    }

    pub fn cause(&self) -> Cause {
        self.sup.cause()
    }

    /// Stop at the next tick (a signal, a key, an exception).
    pub fn request_stop(&mut self, cause: Cause) {
        self.sup.request(cause);
    }

    /// The sEMG values a sample the controller takes (one per channel).
    pub fn emg_channels(&self) -> usize {
        self.ctrl.channels()
    }

    /// The names of [`Runtime::row`]'s columns ([`row_names`]).
    pub fn row_names(&self) -> Vec<String> {
        row_names(self.dof(), &self.ctrl.adapted_joints())
    }

    pub fn row(&self) -> &[f64] {
        &self.row
    }

    pub fn controller(&self) -> &AanController {
        &self.ctrl
    }

    /// The frames that switch every motor off: 0x80, then 0x78 for motors with a brake.
    pub fn shutdown_frames(&self) -> Vec<Frame> {
        let mut v: Vec<Frame> = self
            .cfg
            .motors
            .iter()
            .map(|m| rmd::request(m.bus, m.can_id, rmd::CMD_SHUTDOWN))
            .collect();
        v.extend(
            self.cfg
                .motors
                .iter()
                .filter(|m| m.brake)
                .map(|m| rmd::request(m.bus, m.can_id, rmd::CMD_BRAKE_LOCK)),
        );
        v
    }

    /// The frames sent once before the first tick: the comm-loss timeout (0xB3) to every motor.
    pub fn start_frames(&self) -> Vec<Frame> {
        self.cfg
            .motors
            .iter()
            .map(|m| rmd::comm_loss_request(m.bus, m.can_id, self.cfg.safety.comm_loss_ms))
            .collect()
    }

    fn decode(&mut self, rx: &[Frame]) {
        self.fresh.fill(None);
        for f in rx {
            let Some((id, reply)) = rmd::decode(f) else {
                continue;
            };
            let Some(table) = self.lookup.get(f.bus as usize) else {
                continue;
            };
            let m = table[id as usize];
            if m < 0 {
                continue;
            }
            let m = m as usize;
            self.pending_since[m] = f64::NAN;
            let mc = &self.cfg.motors[m];
            match reply {
                Reply::Feedback(_, fb) => {
                    self.iq_meas[m] = fb.iq;
                    let prev = self.coarse_deg[m];
                    let raw = fb.angle as f64 * rmd::COARSE_ANGLE_LSB_DEG;
                    self.coarse_deg[m] = if prev.is_finite() {
                        unwrap(prev, raw, 65536.0 * rmd::COARSE_ANGLE_LSB_DEG)
                    } else {
                        raw
                    };
                }
                Reply::MultiTurnAngle(a) => {
                    self.fresh[m] = Some(mc.joint_angle(a as f64 * rmd::FINE_ANGLE_LSB_DEG));
                }
                Reply::Status1(s) => self.errors[m] = s.errors,
                Reply::Model(_) | Reply::Echo(_) => {}
            }
        }
    }

    /// One tick at session time `t` with the frames received since the last one, the sEMG
    /// samples that arrived (with their time stamps in `emg_t`, or none), and whether this tick
    /// missed its deadline. Returns the frames to send now; [`Runtime::row`] holds the log row.
    pub fn tick(
        &mut self,
        t: f64,
        rx: &[Frame],
        emg: &[f64],
        emg_t: &[f64],
        late: bool,
    ) -> &[Frame] {
        self.tx.clear();
        self.decode(rx);
        let n = self.dof();
        let mut late_replies = 0;
        for m in 0..n {
            let p = self.pending_since[m];
            self.silent[m] = if p.is_nan() { 0.0 } else { t - p };
            late_replies += !p.is_nan() as u32;
            let (q, v) = self.est[m].step(self.fresh[m]);
            let j = self.cfg.motors[m].joint;
            self.q[j] = q;
            self.qd[j] = v;
        }
        let out = self.ctrl.tick_timed(t, &self.q, &self.qd, emg, emg_t);
        self.tau_ctrl.copy_from_slice(&out.tau);
        if t >= self.nan_at {
            self.tau_ctrl[0] = f64::NAN;
        }
        if t >= self.lead_in_s {
            self.sup.enabled();
        }
        let obs = Observation {
            t,
            q: &self.q,
            qd: &self.qd,
            q_des: &out.q_des,
            tau: &self.tau_ctrl,
            silent_s: &self.silent,
            errors: &self.errors,
            late,
            end: t >= self.end_s,
        };
        // The hold of a controlled stop needs g(q); the rest of the time it is not computed.
        let g: &[f64] = if self.sup.update(&obs) == State::Stopping {
            gravity(&self.model, &mut self.data, &self.q, None)
        } else {
            &[]
        };
        let state = self.sup.command(&obs, g, &mut self.tau);
        if state == State::Off {
            self.iq_cmd.fill(0);
            if !self.off_sent {
                self.off_sent = true;
                for mc in &self.cfg.motors {
                    self.tx
                        .push(rmd::request(mc.bus, mc.can_id, rmd::CMD_SHUTDOWN));
                }
                for mc in self.cfg.motors.iter().filter(|m| m.brake) {
                    self.tx
                        .push(rmd::request(mc.bus, mc.can_id, rmd::CMD_BRAKE_LOCK));
                }
            }
        } else {
            let sched = self.cfg.schedule;
            for (m, mc) in self.cfg.motors.iter().enumerate() {
                let iq = rmd::current_for_torque(mc.direction * self.tau[mc.joint], mc.kt);
                self.iq_cmd[mc.joint] = iq;
                self.tx.push(rmd::torque_request(mc.bus, mc.can_id, iq));
                if sched.fine(self.tick, m, n) {
                    self.tx
                        .push(rmd::request(mc.bus, mc.can_id, rmd::CMD_MULTI_TURN_ANGLE));
                }
                if sched.status(self.tick, m, n) {
                    self.tx
                        .push(rmd::request(mc.bus, mc.can_id, rmd::CMD_STATUS1));
                }
                // A brake is released once holding torque has been commanded.
                if mc.brake && self.tick == 1 {
                    self.tx
                        .push(rmd::request(mc.bus, mc.can_id, rmd::CMD_BRAKE_RELEASE));
                }
                if self.pending_since[m].is_nan() {
                    self.pending_since[m] = t;
                }
            }
        }
        let (cause, index) = self.sup.cause().code();
        let out = &self.ctrl.out;
        // The row's quality word: every sample of this tick's bits (a gap flags one sample).
        let (alpha, beta, quality, cal) = match out.effort {
            Some(s) => (
                s.alpha,
                s.beta,
                (s.quality | out.emg_quality_seen) as f64,
                s.calibrating as u8 as f64,
            ),
            None => (f64::NAN, f64::NAN, 0.0, 0.0),
        };
        let r = &mut self.row;
        r[..ROW_SCALARS.len()].copy_from_slice(&[
            t,
            self.tick as f64,
            state as u8 as f64,
            cause as f64,
            index as f64,
            out.lambda,
            alpha,
            beta,
            out.assist as f64,
            quality,
            out.fis_flags as f64,
            cal,
            late as u8 as f64,
            late_replies as f64,
            rx.len() as f64,
        ]);
        let base = ROW_SCALARS.len();
        for j in 0..n {
            let m = self.motor_of_joint[j];
            let dir = self.cfg.motors[m].direction;
            let cols = [
                self.q[j],
                self.qd[j],
                out.q_des[j],
                out.qd_des[j],
                self.tau[j],
                dir * self.iq_cmd[j] as f64 * rmd::CURRENT_LSB_A,
                dir * self.iq_meas[m] as f64 * rmd::CURRENT_LSB_A,
            ];
            for (k, v) in cols.iter().enumerate() {
                r[base + k * n + j] = *v;
            }
        }
        let base = base + ROW_JOINT.len() * n;
        for k in 0..out.lambdas.len() {
            let at = base + ROW_UNIT.len() * k;
            r[at] = out.lambdas[k];
            r[at + 1] = out.alphas[k];
            r[at + 2] = out.assists[k] as f64;
        }
        self.tick += 1;
        &self.tx
    }
}
