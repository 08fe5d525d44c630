//! The closed loop of Figure 2, simulated: at every control tick the controller sees the plant's
//! state and the sEMG samples recorded since the last tick, and its torque is held (zero-order
//! hold) while the plant is integrated to the next tick with RK4 (`substeps` per tick).

use super::integrate::Rk4;
use super::person::Person;
use super::plant::Plant;
use crate::control::{ControlLaw, Controller};

/// Everything recorded, one row per control tick (and one per sEMG sample for the sEMG).
#[derive(Clone, Debug, Default)]
pub struct Log {
    pub t: Vec<f64>,
    /// Row-major `ticks × n`.
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub q_des: Vec<f64>,
    pub qd_des: Vec<f64>,
    pub tau: Vec<f64>,
    pub lambda: Vec<f64>,
    pub alpha: Vec<f64>,
    pub emg_quality: Vec<u32>,
    pub calibrating: Vec<bool>,
    pub assist: Vec<u32>,
    pub fis_flags: Vec<u32>,
    pub emg_filtered: Vec<f64>,
    /// Row-major `ticks × units`: each adapted joint's `λ`, assist bits and combined effort.
    pub lambdas: Vec<f64>,
    pub assists: Vec<u32>,
    pub alphas: Vec<f64>,
    /// Row-major `ticks × n`: the human's torque (held over the tick, as its effort is): the
    /// simulated person's and `[human]`'s.
    pub tau_human: Vec<f64>,
    /// Row-major `ticks × n`: the momentum observer's external torque, from the state at the
    /// tick and the torque applied up to it (so it trails `tau_human` by its filter and a tick).
    pub tau_ext: Vec<f64>,
    /// Row-major `ticks × signals`: the law's signals ([`Controller::signal_names`]).
    pub signals: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct ClosedLoop<L> {
    pub controller: Controller<L>,
    pub plant: Plant,
    rk: Rk4,
    q: Vec<f64>,
    qd: Vec<f64>,
    dt: f64,
    substeps: usize,
    tick: usize,
    n_ticks: usize,
    emg: Vec<f64>,
    emg_fs: f64,
    emg_pos: usize,
    /// Per human torque: the adapted joint (position in the units) whose effort drives it, or
    /// None for channel 0's effort.
    human_unit: Vec<Option<usize>>,
    human_alpha: Vec<f64>,
    tau_human: Vec<f64>,
    /// The simulated person, if any, and the torque on the plant (the motors' and theirs).
    person: Option<Person>,
    tau_total: Vec<f64>,
    reference: [Vec<f64>; 3],
    pub log: Log,
}

impl<L: ControlLaw> ClosedLoop<L> {
    /// Start at the trajectory's first point, at rest. `emg` is the sEMG to replay at `emg_fs`,
    /// row-major, one value per controller channel a sample. A human torque on an adapted joint
    /// follows that joint's combined effort; elsewhere, channel 0's.
    pub fn new(
        mut controller: Controller<L>,
        plant: Plant,
        dt: f64,
        substeps: usize,
        duration: f64,
        emg: Vec<f64>,
        emg_fs: f64,
    ) -> Result<ClosedLoop<L>, String> {
        let n = controller.dof();
        if plant.model().dof() != n {
            return Err(format!(
                "model: the plant has {} joints, the controller {n}",
                plant.model().dof()
            ));
        }
        if !(dt.is_finite() && dt > 0.0) || substeps == 0 {
            return Err("the control period must be > 0 and substeps >= 1".into());
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(format!("duration: must be > 0 s, got {duration}"));
        }
        let rate_ok = emg_fs.is_finite() && emg_fs > 0.0;
        if !emg.is_empty() && !rate_ok {
            return Err("emg: the sampling rate must be > 0".into());
        }
        let width = controller.channels();
        if emg.len() % width != 0 {
            return Err(format!(
                "emg: {} values are not whole samples of {width} channels",
                emg.len()
            ));
        }
        let joints = controller.adapted_joints();
        let human_unit = plant.human_units(&joints);
        let m = joints.len();
        let n_ticks = (duration / dt).round() as usize;
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        controller
            .trajectory()
            .sample(0.0, &mut q, &mut qd, &mut qdd);
        controller.set_period(dt)?;
        controller.reset(&q);
        let signals = controller.signal_names().len();
        let log = Log {
            t: Vec::with_capacity(n_ticks),
            q: Vec::with_capacity(n_ticks * n),
            qd: Vec::with_capacity(n_ticks * n),
            q_des: Vec::with_capacity(n_ticks * n),
            qd_des: Vec::with_capacity(n_ticks * n),
            tau: Vec::with_capacity(n_ticks * n),
            lambda: Vec::with_capacity(n_ticks),
            alpha: Vec::with_capacity(n_ticks),
            emg_quality: Vec::with_capacity(n_ticks),
            calibrating: Vec::with_capacity(n_ticks),
            assist: Vec::with_capacity(n_ticks),
            fis_flags: Vec::with_capacity(n_ticks),
            emg_filtered: Vec::with_capacity(emg.len() / width),
            lambdas: Vec::with_capacity(n_ticks * m),
            assists: Vec::with_capacity(n_ticks * m),
            alphas: Vec::with_capacity(n_ticks * m),
            tau_human: Vec::with_capacity(n_ticks * n),
            tau_ext: Vec::with_capacity(n_ticks * n),
            signals: Vec::with_capacity(n_ticks * signals),
        };
        let humans = plant.human.len();
        Ok(ClosedLoop {
            controller,
            plant,
            rk: Rk4::new(n),
            q,
            qd: vec![0.0; n],
            dt,
            substeps,
            tick: 0,
            n_ticks,
            emg,
            emg_fs,
            emg_pos: 0,
            human_unit,
            human_alpha: vec![0.0; humans],
            tau_human: vec![0.0; n],
            person: None,
            tau_total: vec![0.0; n],
            reference: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            log,
        })
    }

    /// The simulated person in the exoskeleton. A person with muscles records the sEMG the
    /// controller sees at `emg_fs` (one channel per muscle, in the controller's channel order):
    /// then the loop must have been given no sEMG to replay.
    pub fn with_person(mut self, person: Person) -> Result<ClosedLoop<L>, String> {
        let n = self.controller.dof();
        if person.torque().len() != n {
            return Err(format!(
                "person: {} joints, the controller has {n}",
                person.torque().len()
            ));
        }
        if (person.dt() - self.dt).abs() > 1e-9 * self.dt {
            return Err(format!(
                "person: decides every {} s, the loop ticks every {} s",
                person.dt(),
                self.dt
            ));
        }
        if person.muscles() > 0 {
            if !self.emg.is_empty() {
                return Err("person: the person's muscles give the sEMG; no recording too".into());
            }
            if person.muscles() != self.controller.channels() {
                return Err(format!(
                    "person: {} muscles for the controller's {} sEMG channels",
                    person.muscles(),
                    self.controller.channels()
                ));
            }
            if !(self.emg_fs.is_finite() && self.emg_fs > 0.0) {
                return Err("person: the sEMG rate must be > 0".into());
            }
            let samples = (self.n_ticks as f64 * self.dt * self.emg_fs) as usize + 2;
            self.emg.reserve(samples * person.muscles());
        }
        self.person = Some(person);
        Ok(self)
    }

    /// The sEMG replayed or recorded from the person's muscles (row-major, the controller's
    /// channels a sample).
    pub fn emg(&self) -> &[f64] {
        &self.emg
    }

    pub fn person(&self) -> Option<&Person> {
        self.person.as_ref()
    }

    /// The person decides their torque for the tick at `t` and, with muscles, records the sEMG
    /// up to `t`.
    fn person_step(&mut self, t: f64) {
        let Some(p) = self.person.as_mut() else {
            return;
        };
        let traj = self.controller.trajectory();
        let [q_ref, qd_ref, qdd_ref] = &mut self.reference;
        traj.sample(t, q_ref, qd_ref, qdd_ref);
        let trial_tick = p.trial_tick(traj, t);
        p.step(&self.q, &self.qd, [q_ref, qd_ref, qdd_ref], trial_tick);
        if let Some(have) = self.emg.len().checked_div(p.muscles()) {
            let upto = (t * self.emg_fs + 1e-9).floor() as usize + 1;
            p.emg(upto.saturating_sub(have), &mut self.emg);
        }
    }

    pub fn ticks(&self) -> usize {
        self.n_ticks
    }

    pub fn done(&self) -> usize {
        self.tick
    }

    pub fn state(&self) -> (&[f64], &[f64]) {
        (&self.q, &self.qd)
    }

    /// Run up to `ticks` more control ticks; returns how many ran, or what the law did that
    /// ended the run ([`Controller::law_fault`]; the tick it happened at is logged).
    pub fn advance(&mut self, ticks: usize) -> Result<usize, String> {
        let end = (self.tick + ticks).min(self.n_ticks);
        let start = self.tick;
        while self.tick < end {
            let t = self.tick as f64 * self.dt;
            self.person_step(t);
            // The sEMG samples recorded up to now.
            let width = self.controller.channels();
            let samples = self.emg.len() / width;
            let upto = if self.emg.is_empty() {
                0
            } else {
                ((t * self.emg_fs + 1e-9).floor() as usize + 1).min(samples)
            };
            let from = self.emg_pos.min(upto);
            self.emg_pos = upto;
            self.controller
                .tick(t, &self.q, &self.qd, &self.emg[from * width..upto * width]);
            let (out, lead) = (&self.controller.out, self.controller.lead());
            let log = &mut self.log;
            log.t.push(t);
            log.q.extend_from_slice(&self.q);
            log.qd.extend_from_slice(&self.qd);
            log.q_des.extend_from_slice(&out.q_des);
            log.qd_des.extend_from_slice(&out.qd_des);
            log.tau.extend_from_slice(&out.tau);
            log.tau_ext.extend_from_slice(&out.tau_ext);
            log.lambda.push(lead.lambda);
            let (alpha, quality, cal) = match lead.effort {
                Some(s) => (s.alpha, s.quality, s.calibrating),
                None => (f64::NAN, 0, false),
            };
            log.alpha.push(alpha);
            log.emg_quality.push(quality);
            log.calibrating.push(cal);
            log.assist.push(lead.assist);
            log.fis_flags.push(lead.fis_flags);
            log.lambdas.extend_from_slice(&out.lambdas);
            log.assists.extend_from_slice(&out.assists);
            let effort = self.controller.effort();
            log.alphas.extend_from_slice(&effort.alphas);
            log.signals.extend_from_slice(&out.signals);
            Plant::human_efforts(&self.human_unit, effort, &mut self.human_alpha);
            log.emg_filtered.extend_from_slice(&effort.filtered);
            if let Some(f) = self.controller.law_fault() {
                self.tick += 1;
                self.n_ticks = self.tick;
                return Err(format!(
                    "law {} at tick {} (t = {:.3} s): {}",
                    self.controller.law().name(),
                    f.tick,
                    f.t,
                    f.what
                ));
            }
            self.tau_human.fill(0.0);
            self.plant.add_human(&self.human_alpha, &mut self.tau_human);
            self.tau_total.copy_from_slice(&self.controller.out.tau);
            if let Some(p) = &self.person {
                for ((h, o), v) in self
                    .tau_human
                    .iter_mut()
                    .zip(&mut self.tau_total)
                    .zip(p.torque())
                {
                    *h += v;
                    *o += v;
                }
            }
            log.tau_human.extend_from_slice(&self.tau_human);
            let h = self.dt / self.substeps as f64;
            for s in 0..self.substeps {
                self.rk.step(
                    &mut self.plant,
                    t + s as f64 * h,
                    h,
                    &mut self.q,
                    &mut self.qd,
                    &self.tau_total,
                    &self.human_alpha,
                );
            }
            self.tick += 1;
        }
        Ok(end - start)
    }
}
