//! Simulated RMD-X8 motors that speak the V3 frames, driven by the engine's plant.
//!
//! Each request is handled at the time it arrives: the plant is first integrated up to then
//! (RK4, steps of at most 0.5 ms) under the torque of the currents the motors hold, so a torque
//! command takes effect when its frame arrives. Replies carry the real quantisation: 1° and 1 dps
//! in the 0xA1/0x9C feedback, 0.01° from 0x92, 0.01 A. The comm-loss timeout (0xB3) turns a
//! motor off when no frame has reached it for that long. Faults can be injected per motor: from
//! a time on it goes silent (no reply, commands lost), reports error bits (and stops executing
//! 0xA1, as a faulted motor does), its encoder sticks at the angle it had (every angle it
//! reports), or only its 0x92 angle freezes.
//!
//! They call themselves `X8-sim` (0xB5). Not modelled: the holding brake's mechanics (0x77/0x78 change only the reported state), 0x81's
//! speed loop (it is acknowledged and holds zero current), temperature and voltage (constant).

use super::rmd::{self, Feedback, Reply, Status1};
use super::{Frame, MotorConfig};
use crate::control::{ControlLaw, Controller};
use crate::sim::integrate::Rk4;
use crate::sim::{Person, Plant};

/// Faults of one simulated motor, each from a time on (`f64::INFINITY`: never).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorFault {
    pub silent_at: f64,
    pub error_at: f64,
    pub error_bits: u16,
    pub stuck_at: f64,
    /// From then on the 0x92 multi-turn angle stays where it was (the 0xA1 angle goes on).
    pub frozen_at: f64,
}

/// A person's push on one joint: `torque` N·m from `t0` for `duration` s, rising and falling
/// over [`PUSH_RISE_S`] each (a raised cosine: a hand takes that long to press and to let go).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    pub joint: usize,
    pub torque: f64,
    pub t0: f64,
    pub duration: f64,
}

/// How long a push takes to build up and to fall away, s.
pub const PUSH_RISE_S: f64 = 0.05;

impl Push {
    /// The push's torque at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        let s = t - self.t0;
        if !(0.0..=self.duration).contains(&s) {
            return 0.0;
        }
        let edge = s.min(self.duration - s);
        let w = if edge >= PUSH_RISE_S {
            1.0
        } else {
            0.5 - 0.5 * (std::f64::consts::PI * edge / PUSH_RISE_S).cos()
        };
        self.torque * w
    }
}

impl Default for MotorFault {
    fn default() -> Self {
        MotorFault {
            silent_at: f64::INFINITY,
            error_at: f64::INFINITY,
            error_bits: 0,
            stuck_at: f64::INFINITY,
            frozen_at: f64::INFINITY,
        }
    }
}

#[derive(Clone, Debug)]
struct Motor {
    cfg: MotorConfig,
    iq: i16,
    on: bool,
    comm_loss_ms: u32,
    last_frame: f64,
    brake_released: bool,
    fault: MotorFault,
    stuck_deg: Option<f64>,
    frozen_deg: Option<f64>,
    comm_loss_tripped: bool,
}

#[derive(Clone, Debug)]
pub struct SimMotors {
    plant: Plant,
    rk: Rk4,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    t: f64,
    /// Viscous joint friction, N·m·s/rad.
    pub friction: f64,
    motors: Vec<Motor>,
    /// The effort driving each of the plant's human torques ([`SimMotors::set_human_effort`]).
    human_alpha: Vec<f64>,
    /// Per human torque, the adapted joint whose effort drives it (found at the first
    /// [`SimMotors::follow_efforts`]).
    human_units: Option<Vec<Option<usize>>>,
    /// The person's pushes ([`SimMotors::push`]).
    pushes: Vec<Push>,
    /// The simulated person in the exoskeleton ([`SimMotors::with_person`]) and their torque,
    /// held between their decisions.
    person: Option<Person>,
    person_tau: Vec<f64>,
}

const H_MAX: f64 = 5e-4;
const TEMPERATURE: i8 = 35;
const VOLTAGE: u16 = 480;

impl SimMotors {
    /// Motors on a plant starting at rest at `q0`, at time 0.
    pub fn new(plant: Plant, motors: Vec<MotorConfig>, q0: &[f64]) -> Result<SimMotors, String> {
        let n = plant.model().dof();
        if q0.len() != n || motors.len() != n {
            return Err(format!("simulated motors: expected {n} joints and motors"));
        }
        for (m, mc) in motors.iter().enumerate() {
            mc.validate(&format!("motors[{m}]"))?;
            if mc.joint >= n {
                return Err(format!("motors[{m}].joint: out of range"));
            }
        }
        Ok(SimMotors {
            human_alpha: vec![0.0; plant.human.len()],
            human_units: None,
            pushes: Vec::new(),
            person: None,
            person_tau: vec![0.0; n],
            plant,
            rk: Rk4::new(n),
            q: q0.to_vec(),
            qd: vec![0.0; n],
            tau: vec![0.0; n],
            t: 0.0,
            friction: 0.05,
            motors: motors
                .into_iter()
                .map(|cfg| Motor {
                    cfg,
                    iq: 0,
                    on: false,
                    comm_loss_ms: 0,
                    last_frame: 0.0,
                    brake_released: false,
                    fault: MotorFault::default(),
                    stuck_deg: None,
                    frozen_deg: None,
                    comm_loss_tripped: false,
                })
                .collect(),
        })
    }

    /// The person's effort from now on, one value per human torque of the plant
    /// ([`crate::sim::HumanTorque`]: `gain · α` on its joint), so a session on these motors has a
    /// known human torque, as the offline simulation does.
    pub fn set_human_effort(&mut self, alpha: &[f64]) {
        self.human_alpha.copy_from_slice(alpha);
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The simulated person pushes as the offline loop's does: each human torque follows the
    /// effort `ctrl` estimated at its last tick (its adapted joint's, else channel 0's).
    pub fn follow_efforts<L: ControlLaw>(&mut self, ctrl: &Controller<L>) {
        if self.human_alpha.is_empty() {
            return;
        }
        let units = self
            .human_units
            .get_or_insert_with(|| self.plant.human_units(&ctrl.adapted_joints()));
        Plant::human_efforts(units, ctrl.effort(), &mut self.human_alpha);
    }

    /// The simulated person in the exoskeleton (docs/persons.md): they decide once a control
    /// tick ([`SimMotors::follow_person`]) and their muscles give the sEMG
    /// ([`SimMotors::person_emg`]).
    pub fn with_person(mut self, person: Person) -> Result<SimMotors, String> {
        if person.torque().len() != self.q.len() {
            return Err(format!(
                "person: {} joints, the motors move {}",
                person.torque().len(),
                self.q.len()
            ));
        }
        self.person = Some(person);
        Ok(self)
    }

    pub fn person(&self) -> Option<&Person> {
        self.person.as_ref()
    }

    /// The person decides their torque for the next tick toward the reference `ctrl` follows
    /// now, from the arm's true state.
    pub fn follow_person<L: ControlLaw>(&mut self, ctrl: &Controller<L>) {
        let Some(p) = self.person.as_mut() else {
            return;
        };
        let out = &ctrl.out;
        if out.q_des.len() != self.q.len() {
            return;
        }
        let trial_tick = p.trial_tick(ctrl.trajectory(), ctrl.last_time());
        let reference = [&out.q_des[..], &out.qd_des[..], &out.qdd_des[..]];
        let tau = p.step(&self.q, &self.qd, reference, trial_tick);
        self.person_tau.copy_from_slice(tau);
    }

    /// Append `samples` sEMG samples of the person's muscles (row-major, the muscles a
    /// sample) for their last decision; nothing without a person.
    pub fn person_emg(&mut self, samples: usize, out: &mut Vec<f64>) {
        if let Some(p) = self.person.as_mut() {
            p.emg(samples, out);
        }
    }

    /// How many human torques the plant has.
    pub fn human_count(&self) -> usize {
        self.human_alpha.len()
    }

    /// The human torque now, per joint: `[human]`'s and the simulated person's.
    pub fn human_torque(&self, out: &mut [f64]) {
        out.fill(0.0);
        self.plant.add_human(&self.human_alpha, out);
        for (o, p) in out.iter_mut().zip(&self.person_tau) {
            *o += p;
        }
    }

    /// The person pushes: `push.torque` on `push.joint` over its time (added to the other
    /// pushes).
    pub fn push(&mut self, push: Push) -> Result<(), String> {
        let ok = push.joint < self.q.len()
            && push.torque.is_finite()
            && push.t0.is_finite()
            && push.duration.is_finite()
            && push.duration >= 0.0;
        if !ok {
            return Err(format!("push: bad joint, torque or time: {push:?}"));
        }
        self.pushes.push(push);
        Ok(())
    }

    /// The person's push torque on the joints at the present time.
    pub fn push_torque(&self, out: &mut [f64]) {
        out.fill(0.0);
        for p in &self.pushes {
            out[p.joint] += p.at(self.t);
        }
    }

    pub fn set_fault(&mut self, motor: usize, fault: MotorFault) {
        self.motors[motor].fault = fault;
    }

    pub fn time(&self) -> f64 {
        self.t
    }

    /// Move the arm (the person moves it, tests): the joint state from now on.
    pub fn set_state(&mut self, q: &[f64], qd: &[f64]) {
        self.q.copy_from_slice(q);
        self.qd.copy_from_slice(qd);
    }

    /// The true joint state.
    pub fn state(&self) -> (&[f64], &[f64]) {
        (&self.q, &self.qd)
    }

    /// Per motor: is it producing torque; did its comm-loss protection turn it off.
    pub fn motor_on(&self, m: usize) -> (bool, bool) {
        (self.motors[m].on, self.motors[m].comm_loss_tripped)
    }

    /// The joint torque the motors apply now.
    pub fn torque(&self) -> &[f64] {
        &self.tau
    }

    fn update_torque(&mut self) {
        self.tau.fill(0.0);
        for mo in &self.motors {
            if mo.on {
                self.tau[mo.cfg.joint] +=
                    mo.cfg.direction * rmd::torque_for_current(mo.iq, mo.cfg.kt);
            }
        }
        for j in 0..self.tau.len() {
            self.tau[j] -= self.friction * self.qd[j];
        }
        for p in &self.pushes {
            self.tau[p.joint] += p.at(self.t);
        }
        for (t, p) in self.tau.iter_mut().zip(&self.person_tau) {
            *t += p;
        }
    }

    /// Integrate the plant up to time `t` (a time in the past is ignored).
    pub fn advance(&mut self, t: f64) {
        while self.t < t {
            for mo in self.motors.iter_mut() {
                let limit = mo.comm_loss_ms as f64 * 1e-3;
                if mo.on && mo.comm_loss_ms > 0 && self.t - mo.last_frame > limit {
                    mo.on = false;
                    mo.iq = 0;
                    mo.brake_released = false;
                    mo.comm_loss_tripped = true;
                }
            }
            let h = (t - self.t).min(H_MAX);
            self.update_torque();
            let tau = std::mem::take(&mut self.tau);
            self.rk.step(
                &mut self.plant,
                self.t,
                h,
                &mut self.q,
                &mut self.qd,
                &tau,
                &self.human_alpha,
            );
            self.tau = tau;
            self.t += h;
        }
    }

    fn feedback(&self, m: usize, cmd: u8) -> Reply {
        let mo = &self.motors[m];
        let (deg, dps) = self.reading(m);
        Reply::Feedback(
            cmd,
            Feedback {
                temperature: TEMPERATURE,
                iq: if mo.on { mo.iq } else { 0 },
                speed: dps.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16,
                // The field wraps like the motor's 16-bit counter.
                angle: (deg.round() as i64) as i16,
            },
        )
    }

    /// What the encoder says: motor angle (degrees) and speed (dps).
    fn reading(&self, m: usize) -> (f64, f64) {
        let mo = &self.motors[m];
        if let Some(d) = mo.stuck_deg {
            return (d, 0.0);
        }
        let j = mo.cfg.joint;
        (
            mo.cfg.motor_angle(self.q[j]),
            mo.cfg.direction * self.qd[j].to_degrees(),
        )
    }

    /// A frame reaches the motors at time `t`: the reply, if the addressed motor gives one.
    pub fn handle(&mut self, t: f64, frame: &Frame) -> Option<Frame> {
        self.advance(t);
        let rmd::Protocol::Old(id) = rmd::protocol_of(frame.id) else {
            return None;
        };
        let m = self
            .motors
            .iter()
            .position(|mo| mo.cfg.can_id == id && mo.cfg.bus == frame.bus)?;
        let now = self.t;
        // Faults that have begun.
        {
            let (deg, _) = self.reading(m);
            let mo = &mut self.motors[m];
            if now >= mo.fault.silent_at {
                return None;
            }
            if now >= mo.fault.stuck_at && mo.stuck_deg.is_none() {
                mo.stuck_deg = Some(deg);
            }
            if now >= mo.fault.frozen_at && mo.frozen_deg.is_none() {
                mo.frozen_deg = Some(deg);
            }
            if now >= mo.fault.error_at {
                mo.on = false;
                mo.iq = 0;
            }
        }
        let errors = if now >= self.motors[m].fault.error_at {
            self.motors[m].fault.error_bits
        } else {
            0
        };
        self.motors[m].last_frame = now;
        let d = &frame.data;
        let cmd = d[0];
        let reply = match cmd {
            rmd::CMD_TORQUE => {
                if errors == 0 {
                    let mo = &mut self.motors[m];
                    mo.iq = i16::from_le_bytes([d[4], d[5]]);
                    mo.on = true;
                }
                self.feedback(m, cmd)
            }
            rmd::CMD_STATUS2 => self.feedback(m, cmd),
            rmd::CMD_MULTI_TURN_ANGLE => {
                let deg = match self.motors[m].frozen_deg {
                    Some(d) => d,
                    None => self.reading(m).0,
                };
                Reply::MultiTurnAngle((deg / rmd::FINE_ANGLE_LSB_DEG).round() as i32)
            }
            rmd::CMD_STATUS1 => Reply::Status1(Status1 {
                temperature: TEMPERATURE,
                brake_released: self.motors[m].brake_released,
                voltage: VOLTAGE,
                errors,
            }),
            rmd::CMD_SHUTDOWN | rmd::CMD_STOP => {
                let mo = &mut self.motors[m];
                mo.on = false;
                mo.iq = 0;
                Reply::Echo(cmd)
            }
            rmd::CMD_BRAKE_RELEASE | rmd::CMD_BRAKE_LOCK => {
                self.motors[m].brake_released = cmd == rmd::CMD_BRAKE_RELEASE;
                Reply::Echo(cmd)
            }
            rmd::CMD_COMM_LOSS => {
                self.motors[m].comm_loss_ms = rmd::comm_loss_of(d);
                Reply::CommLoss(self.motors[m].comm_loss_ms)
            }
            rmd::CMD_MODEL => Reply::Model(*b"X8-sim\0"),
            // 0x76 (reset) has no reply.
            0x76 => return None,
            c => Reply::Echo(c),
        };
        self.update_torque();
        Some(rmd::encode_reply(frame.bus, id, &reply))
    }
}
