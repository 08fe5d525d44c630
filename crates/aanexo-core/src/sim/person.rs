//! Virtual patients: a simulated person in the exoskeleton who does part of the work, so that
//! "assist *as needed*" can be measured (docs/persons.md).
//!
//! Once a control tick the person decides a torque on each joint, held over the tick as the
//! motors' is:
//! - `Passive`: no voluntary torque (their arm's weight is the plant's);
//! - `Tracking`: their own controller toward the same target — their arm's inverse dynamics
//!   along the target (an internal model: the feed-forward), their muscles' own impedance
//!   toward it (`stiffness`, `damping`: no delay, the equilibrium-point view of a muscle) and a
//!   voluntary PD (`kp`, `kd`) on the state they perceived `delay_s` ago, times `1 + noise·ξ`
//!   (signal-dependent motor noise, ξ a low-passed unit Gaussian), saturated at
//!   `capability × max_torque`;
//! - `Slacking`: Emken's learner — the feed-forward is not their arm's dynamics but a torque
//!   learnt trial to trial, `u_{i+1}(k) = f·u_i(k) + g·e_i(k)` (`forgetting` f < 1, `learning` g),
//!   starting from their arm's gravity: where the robot keeps the error small, the person does
//!   less and less.
//!
//! Optional, any kind: spasticity (a resistance `−k (|q̇| − v₀) sign q̇` above the speed `v₀`)
//! and fatigue (the capability falls as `c (1 − F)`, `Ḟ = r_f a (1 − F) − r_r F` with `a` the
//! activation). Each muscle's activation follows its joint's voluntary torque (the agonist by
//! its sign, the antagonist by `cocontraction` of it) and drives the synthetic sEMG the
//! controller sees: band-limited noise of `emg_mv` at full activation over a noise floor.

use super::noise::Gauss;
use crate::dynamics::{gravity, rnea, Data};
use crate::emg::SosFilter;
use crate::model::Model;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PersonKind {
    Passive,
    Tracking,
    Slacking,
}

impl PersonKind {
    pub fn parse(s: &str) -> Result<PersonKind, String> {
        match s {
            "passive" => Ok(PersonKind::Passive),
            "tracking" => Ok(PersonKind::Tracking),
            "slacking" => Ok(PersonKind::Slacking),
            _ => Err(format!(
                "person.kind: expected passive, tracking or slacking, got {s:?}"
            )),
        }
    }
}

/// A muscle recorded by one sEMG channel: the joint it moves and whether it flexes it (its
/// torque is positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Muscle {
    pub joint: usize,
    pub flexor: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PersonConfig {
    pub kind: PersonKind,
    /// Per joint, 0 (paralysed) … 1 (healthy).
    pub capability: Vec<f64>,
    /// Per joint, the healthy person's strongest torque, N·m.
    pub max_torque: Vec<f64>,
    /// Per joint, the muscles' impedance toward the target (no delay) and the voluntary PD's
    /// gains on the delayed state, N·m/rad and N·m·s/rad.
    pub stiffness: Vec<f64>,
    pub damping: Vec<f64>,
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    /// Reaction delay, s.
    pub delay_s: f64,
    /// Signal-dependent motor noise: the standard deviation as a fraction of the torque.
    pub noise: f64,
    /// Per joint, the spastic resistance, N·m·s/rad, above `spasticity_speed` rad/s.
    pub spasticity: Vec<f64>,
    pub spasticity_speed: f64,
    /// Fatigue's rate at full activation and recovery's rate, 1/s (0: no fatigue).
    pub fatigue_rate: f64,
    pub recovery_rate: f64,
    /// Slacking: the forgetting factor per trial and the learning gain, N·m/rad.
    pub forgetting: f64,
    pub learning: f64,
    /// The muscles of the sEMG channels, in the controller's channel order.
    pub muscles: Vec<Muscle>,
    pub cocontraction: f64,
    /// sEMG amplitude (standard deviation) at full activation and the noise floor's, mV.
    pub emg_mv: f64,
    pub emg_floor_mv: f64,
    pub seed: u64,
}

/// The noise's correlation time, s: motor noise varies over tens of milliseconds.
const NOISE_TAU_S: f64 = 0.05;

#[derive(Clone, Debug)]
pub struct Person {
    cfg: PersonConfig,
    /// The controller's model with the person's arm on it, and without: their difference is the
    /// arm's own dynamics, which the person compensates.
    with_arm: Model,
    bare: Model,
    data_with: Data,
    data_bare: Data,
    dt: f64,
    delay_ticks: usize,
    /// The last `delay_ticks + 1` states, oldest first: `q` then `q̇`, `2n` values each.
    history: Vec<f64>,
    filled: usize,
    rng: Gauss,
    noise: Vec<f64>,
    noise_a: f64,
    fatigue: Vec<f64>,
    /// Slacking: the learnt torque per tick of a trial (row-major ticks × n) and which ticks of
    /// it have been visited.
    learnt: Vec<f64>,
    visited: Vec<bool>,
    /// The torque now: voluntary (what the muscles produce) and in all (with spasticity).
    voluntary: Vec<f64>,
    tau: Vec<f64>,
    activation: Vec<f64>,
    carriers: Vec<SosFilter>,
    carrier_gain: f64,
    emg_rng: Gauss,
}

impl Person {
    /// A person deciding once every `dt` s, whose arm is what `with_arm` has beyond `bare` (the
    /// same robot). `carrier` is the band-pass of the sEMG's noise (second-order sections at the
    /// sEMG rate; empty without muscles).
    pub fn new(
        cfg: PersonConfig,
        with_arm: Model,
        bare: Model,
        dt: f64,
        carrier: &[[f64; 6]],
    ) -> Result<Person, String> {
        let n = bare.dof();
        if with_arm.dof() != n {
            return Err("person: the arm's model and the robot's differ in joints".into());
        }
        let per_joint = [
            ("capability", &cfg.capability),
            ("max_torque", &cfg.max_torque),
            ("stiffness", &cfg.stiffness),
            ("damping", &cfg.damping),
            ("kp", &cfg.kp),
            ("kd", &cfg.kd),
            ("spasticity", &cfg.spasticity),
        ];
        for (name, v) in per_joint {
            if v.len() != n {
                return Err(format!(
                    "person.{name}: expected {n} values (one per joint), got {}",
                    v.len()
                ));
            }
            if v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(format!("person.{name}: must be finite and >= 0, got {v:?}"));
            }
        }
        if cfg.capability.iter().any(|c| *c > 1.0) {
            return Err(format!(
                "person.capability: must lie in 0..1 (0 paralysed, 1 healthy), got {:?}",
                cfg.capability
            ));
        }
        let scalars = [
            ("delay_s", cfg.delay_s),
            ("noise", cfg.noise),
            ("spasticity_speed", cfg.spasticity_speed),
            ("fatigue_rate", cfg.fatigue_rate),
            ("recovery_rate", cfg.recovery_rate),
            ("learning", cfg.learning),
            ("emg_mv", cfg.emg_mv),
            ("emg_floor_mv", cfg.emg_floor_mv),
        ];
        for (name, x) in scalars {
            if !(x.is_finite() && x >= 0.0) {
                return Err(format!("person.{name}: must be finite and >= 0, got {x}"));
            }
        }
        if !(0.0..=1.0).contains(&cfg.forgetting) {
            return Err(format!(
                "person.forgetting: must lie in 0..1, got {}",
                cfg.forgetting
            ));
        }
        if !(0.0..=1.0).contains(&cfg.cocontraction) {
            return Err(format!(
                "person.cocontraction: must lie in 0..1, got {}",
                cfg.cocontraction
            ));
        }
        if let Some(m) = cfg.muscles.iter().find(|m| m.joint >= n) {
            return Err(format!(
                "person.muscles: joint {} out of range",
                m.joint + 1
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("person: the tick must be > 0 s, got {dt}"));
        }
        let carriers = if cfg.muscles.is_empty() {
            Vec::new()
        } else {
            let f = SosFilter::new(carrier).map_err(|e| format!("person: sEMG band: {e}"))?;
            vec![f; cfg.muscles.len()]
        };
        let carrier_gain = match carriers.first() {
            Some(f) => unit_gain(f),
            None => 1.0,
        };
        let delay_ticks = (cfg.delay_s / dt).round() as usize;
        let noise_a = (-dt / NOISE_TAU_S).exp();
        Ok(Person {
            data_with: Data::new(&with_arm),
            data_bare: Data::new(&bare),
            with_arm,
            bare,
            dt,
            delay_ticks,
            history: vec![0.0; 2 * n * (delay_ticks + 1)],
            filled: 0,
            rng: Gauss::new(cfg.seed),
            emg_rng: Gauss::new(cfg.seed.wrapping_add(0x5EED)),
            noise: vec![0.0; n],
            noise_a,
            fatigue: vec![0.0; n],
            learnt: Vec::new(),
            visited: Vec::new(),
            voluntary: vec![0.0; n],
            tau: vec![0.0; n],
            activation: vec![0.0; n],
            carriers,
            carrier_gain,
            cfg,
        })
    }

    /// The tick of the trial `trajectory` is in at `t` (None before the first trial or after
    /// the last), for a slacking person's memory.
    pub fn trial_tick(&self, trajectory: &crate::control::Trajectory, t: f64) -> Option<usize> {
        let (trial, into) = trajectory.trial_at(t);
        let inside = into >= 0.0 && trial < trajectory.trials().len();
        inside.then(|| (into / self.dt).round() as usize)
    }

    /// How often the person decides, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn config(&self) -> &PersonConfig {
        &self.cfg
    }

    /// How many sEMG channels the person's muscles give.
    pub fn muscles(&self) -> usize {
        self.cfg.muscles.len()
    }

    /// The person's torque now (voluntary and spastic), per joint.
    pub fn torque(&self) -> &[f64] {
        &self.tau
    }

    /// Per joint, the voluntary torque as a fraction of what the person can give now.
    pub fn activation(&self) -> &[f64] {
        &self.activation
    }

    /// Per joint, what the person can give now: `capability × max_torque × (1 − fatigue)`.
    pub fn strength(&self, j: usize) -> f64 {
        self.cfg.capability[j] * self.cfg.max_torque[j] * (1.0 - self.fatigue[j])
    }

    /// Per joint, the fatigue `F` (0 fresh … 1 exhausted).
    pub fn fatigue(&self) -> &[f64] {
        &self.fatigue
    }

    /// The person's arm's gravity torque at `q`, into `out`.
    fn arm_gravity(&mut self, q: &[f64], out: &mut [f64]) {
        let g = gravity(&self.with_arm, &mut self.data_with, q, None);
        out.copy_from_slice(g);
        let g0 = gravity(&self.bare, &mut self.data_bare, q, None);
        for (o, b) in out.iter_mut().zip(g0) {
            *o -= b;
        }
    }

    /// The torque the person's arm needs to follow the target `r` (position, velocity,
    /// acceleration): its inverse dynamics, into `out`.
    fn arm_dynamics(&mut self, r: [&[f64]; 3], out: &mut [f64]) {
        let t = rnea(&self.with_arm, &mut self.data_with, r[0], r[1], r[2], None);
        out.copy_from_slice(t);
        let t0 = rnea(&self.bare, &mut self.data_bare, r[0], r[1], r[2], None);
        for (o, b) in out.iter_mut().zip(t0) {
            *o -= b;
        }
    }

    /// One decision: the state now (`q`, `qd`), the target now (`reference`: position,
    /// velocity, acceleration) and, for a slacking person, the tick of the trial the target is
    /// at (`None` outside the trials). Returns the torque, held until the next call.
    pub fn step(
        &mut self,
        q: &[f64],
        qd: &[f64],
        reference: [&[f64]; 3],
        trial_tick: Option<usize>,
    ) -> &[f64] {
        let n = q.len();
        let [q_ref, qd_ref, _] = reference;
        // Remember the state; the perceived one is the oldest kept.
        let rows = self.delay_ticks + 1;
        if self.filled < rows {
            // Until the delay has passed the person perceives the first state.
            for r in self.filled..rows {
                self.history[2 * n * r..2 * n * r + n].copy_from_slice(q);
                self.history[2 * n * r + n..2 * n * (r + 1)].copy_from_slice(qd);
            }
            self.filled = rows;
        } else {
            self.history.copy_within(2 * n.., 0);
            let last = 2 * n * (rows - 1);
            self.history[last..last + n].copy_from_slice(q);
            self.history[last + n..].copy_from_slice(qd);
        }
        let mut ff = std::mem::take(&mut self.voluntary);
        match self.cfg.kind {
            PersonKind::Passive => ff.fill(0.0),
            PersonKind::Tracking => self.arm_dynamics(reference, &mut ff),
            PersonKind::Slacking => self.learnt_feedforward(q_ref, trial_tick, &mut ff),
        }
        for j in 0..n {
            let (qp, qdp) = (self.history[j], self.history[n + j]);
            let z = self.rng.normal();
            let scale = (1.0 - self.noise_a * self.noise_a).sqrt();
            self.noise[j] = self.noise_a * self.noise[j] + scale * z;
            let cap = self.strength(j);
            let v = if self.cfg.kind == PersonKind::Passive || cap <= 0.0 {
                0.0
            } else {
                let c = &self.cfg;
                let own = c.stiffness[j] * (q_ref[j] - q[j]) + c.damping[j] * (qd_ref[j] - qd[j]);
                let voluntary = c.kp[j] * (q_ref[j] - qp) + c.kd[j] * (qd_ref[j] - qdp);
                let raw = ff[j] + own + voluntary;
                (raw * (1.0 + self.cfg.noise * self.noise[j])).clamp(-cap, cap)
            };
            ff[j] = v;
            let a = if cap > 0.0 { v.abs() / cap } else { 0.0 };
            self.activation[j] = a;
            let f = self.fatigue[j];
            let df = self.cfg.fatigue_rate * a * (1.0 - f) - self.cfg.recovery_rate * f;
            self.fatigue[j] = (f + self.dt * df).clamp(0.0, 1.0);
            let excess = qd[j].abs() - self.cfg.spasticity_speed;
            let spastic = if excess > 0.0 {
                -self.cfg.spasticity[j] * excess * qd[j].signum()
            } else {
                0.0
            };
            self.tau[j] = v + spastic;
            // Slacking: this trial's error teaches the next trial's torque at this tick.
            if let (PersonKind::Slacking, Some(k)) = (self.cfg.kind, trial_tick) {
                let u = &mut self.learnt[k * n + j];
                *u = self.cfg.forgetting * *u + self.cfg.learning * (q_ref[j] - q[j]);
            }
        }
        self.voluntary = ff;
        &self.tau
    }

    /// The slacking person's feed-forward at a trial's tick: what they learnt, their arm's
    /// gravity at the target the first time they meet the tick, their arm's gravity outside
    /// the trials.
    fn learnt_feedforward(&mut self, q_ref: &[f64], trial_tick: Option<usize>, out: &mut [f64]) {
        let n = out.len();
        self.arm_gravity(q_ref, out);
        let Some(k) = trial_tick else { return };
        if k >= self.visited.len() {
            self.visited.resize(k + 1, false);
            self.learnt.resize((k + 1) * n, 0.0);
        }
        if !self.visited[k] {
            self.visited[k] = true;
            self.learnt[k * n..(k + 1) * n].copy_from_slice(out);
        }
        out.copy_from_slice(&self.learnt[k * n..(k + 1) * n]);
    }

    /// Append `samples` sEMG samples of every muscle (row-major, the muscles a sample, mV)
    /// for the activation decided at the last [`Person::step`].
    pub fn emg(&mut self, samples: usize, out: &mut Vec<f64>) {
        let c = self.cfg.cocontraction;
        for _ in 0..samples {
            for (m, muscle) in self.cfg.muscles.iter().enumerate() {
                let j = muscle.joint;
                let a = self.activation[j];
                let agonist = (self.voluntary[j] > 0.0) == muscle.flexor;
                let level = if agonist { a } else { c * a };
                let carrier = self.carriers[m].step(self.emg_rng.normal()) * self.carrier_gain;
                let floor = self.emg_rng.normal();
                out.push(self.cfg.emg_mv * level * carrier + self.cfg.emg_floor_mv * floor);
            }
        }
    }
}

/// The gain that makes the filter's response to unit white noise unit in standard deviation:
/// `1 / √Σ h²` over its impulse response.
fn unit_gain(f: &SosFilter) -> f64 {
    let mut g = f.clone();
    g.reset();
    let mut energy = 0.0;
    for k in 0..20_000 {
        let h = g.step(if k == 0 { 1.0 } else { 0.0 });
        energy += h * h;
    }
    if energy > 0.0 {
        1.0 / energy.sqrt()
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emg::butterworth_lowpass2;
    use crate::PAPER_MODEL_TOML;

    const ELBOW: usize = 3;

    fn config(kind: PersonKind) -> PersonConfig {
        PersonConfig {
            kind,
            capability: vec![0.5; 4],
            max_torque: vec![6.0; 4],
            stiffness: vec![10.0; 4],
            damping: vec![1.0; 4],
            kp: vec![2.0; 4],
            kd: vec![0.3; 4],
            delay_s: 0.15,
            noise: 0.0,
            spasticity: vec![0.0; 4],
            spasticity_speed: 1.0,
            fatigue_rate: 0.0,
            recovery_rate: 0.0,
            forgetting: 0.8,
            learning: 20.0,
            muscles: vec![
                Muscle {
                    joint: ELBOW,
                    flexor: true,
                },
                Muscle {
                    joint: ELBOW,
                    flexor: false,
                },
            ],
            cocontraction: 0.2,
            emg_mv: 0.5,
            emg_floor_mv: 0.0,
            seed: 3,
        }
    }

    fn person(cfg: PersonConfig) -> Person {
        let bare = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let arm = bare.with_point_mass(ELBOW, 1.2, [0.0; 3]).unwrap();
        let carrier = [butterworth_lowpass2(300.0, 2000.0).unwrap()];
        Person::new(cfg, arm, bare, 0.002, &carrier).unwrap()
    }

    /// The elbow flexed 90°, where the forearm's weight pulls hardest (at 0° it hangs).
    const LOADED: f64 = std::f64::consts::FRAC_PI_2;

    /// The person holds the elbow still at `q4`, their target.
    fn hold(p: &mut Person, ticks: usize, q4: f64) -> f64 {
        let q = [0.0, 0.0, 0.0, q4];
        let z = [0.0; 4];
        let mut last = 0.0;
        for _ in 0..ticks {
            last = p.step(&q, &z, [&q, &z, &z], None)[ELBOW];
        }
        last
    }

    #[test]
    fn a_tracking_person_holds_their_arm_up_to_their_strength_and_a_passive_one_not_at_all() {
        let bare = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let arm = bare.with_point_mass(ELBOW, 1.2, [0.0; 3]).unwrap();
        let need = {
            let mut d = Data::new(&arm);
            let mut d0 = Data::new(&bare);
            let q = [0.0, 0.0, 0.0, LOADED];
            gravity(&arm, &mut d, &q, None)[ELBOW] - gravity(&bare, &mut d0, &q, None)[ELBOW]
        };
        assert!(need.abs() > 1.0, "the arm weighs on the elbow: {need}");
        // Strong enough: exactly their arm's weight at the target (no error, no noise).
        let mut strong = person(PersonConfig {
            capability: vec![1.0; 4],
            ..config(PersonKind::Tracking)
        });
        let t = hold(&mut strong, 200, LOADED);
        assert!((t - need).abs() < 1e-9, "{t} vs {need}");
        // Too weak: saturated at capability × max torque, the activation full.
        let mut weak = person(PersonConfig {
            capability: vec![0.1; 4],
            ..config(PersonKind::Tracking)
        });
        let t = hold(&mut weak, 200, LOADED);
        assert!(
            (t.abs() - 0.6).abs() < 1e-12 && t.signum() == need.signum(),
            "{t}"
        );
        assert!((weak.activation()[ELBOW] - 1.0).abs() < 1e-12);
        let mut passive = person(config(PersonKind::Passive));
        assert_eq!(hold(&mut passive, 200, LOADED), 0.0);
        assert_eq!(passive.activation()[ELBOW], 0.0);
    }

    #[test]
    fn the_voluntary_correction_acts_on_the_state_perceived_a_reaction_time_ago() {
        let mut p = person(PersonConfig {
            stiffness: vec![0.0; 4],
            damping: vec![0.0; 4],
            capability: vec![1.0; 4],
            ..config(PersonKind::Tracking)
        });
        let z = [0.0; 4];
        let target = [0.0, 0.0, 0.0, 0.5];
        let base = hold(&mut p, 100, 0.5); // at the target: the arm's weight only
                                           // The arm drops 0.1 rad below the target: nothing changes for 0.15 s (75 ticks)...
        let low = [0.0, 0.0, 0.0, 0.4];
        let mut seen = Vec::new();
        for _ in 0..80 {
            seen.push(p.step(&low, &z, [&target, &z, &z], None)[ELBOW] - base);
        }
        assert!(
            seen[..75].iter().all(|d| d.abs() < 1e-9),
            "{:?}",
            &seen[..76]
        );
        // ...then the person pushes up by kp × 0.1.
        assert!((seen[76] - 0.2).abs() < 1e-9, "{}", seen[76]);
    }

    #[test]
    fn spasticity_resists_only_above_its_speed_whatever_the_kind() {
        let mut p = person(PersonConfig {
            spasticity: vec![2.0; 4],
            ..config(PersonKind::Passive)
        });
        let q = [0.0; 4];
        let slow = [0.0, 0.0, 0.0, 0.8];
        let fast = [0.0, 0.0, 0.0, 1.5];
        assert_eq!(p.step(&q, &slow, [&q, &slow, &q], None)[ELBOW], 0.0);
        let t = p.step(&q, &fast, [&q, &fast, &q], None)[ELBOW];
        assert!((t + 2.0 * 0.5).abs() < 1e-12, "{t}");
    }

    #[test]
    fn fatigue_takes_strength_with_effort_and_rest_gives_it_back() {
        let mut p = person(PersonConfig {
            capability: vec![0.1; 4],
            fatigue_rate: 0.5,
            recovery_rate: 0.1,
            ..config(PersonKind::Tracking)
        });
        let fresh = p.strength(ELBOW);
        hold(&mut p, 2500, LOADED); // 5 s at full activation
        let tired = p.strength(ELBOW);
        assert!(tired < 0.5 * fresh, "{tired} of {fresh}");
        // Near Ḟ = 0: r_f (1 − F) = r_r F, F = 0.5 / 0.6 at full activation.
        assert!(p.fatigue()[ELBOW] < 0.5 / 0.6 + 1e-9);
        // Resting recovers.
        let q = [0.0; 4];
        let z = [0.0; 4];
        let f0 = p.fatigue()[ELBOW];
        let mut rest = p.clone();
        rest.cfg.kind = PersonKind::Passive;
        for _ in 0..2500 {
            rest.step(&q, &z, [&q, &z, &z], None);
        }
        assert!(
            rest.fatigue()[ELBOW] < 0.7 * f0,
            "{} from {f0}",
            rest.fatigue()[ELBOW]
        );
    }

    #[test]
    fn a_slacking_person_forgets_what_the_robot_does_for_them() {
        let mut p = person(PersonConfig {
            capability: vec![1.0; 4],
            stiffness: vec![0.0; 4],
            damping: vec![0.0; 4],
            kp: vec![0.0; 4],
            kd: vec![0.0; 4],
            ..config(PersonKind::Slacking)
        });
        let q = [0.0; 4];
        let z = [0.0; 4];
        // The robot keeps the arm on target (no error): each trial the person does f times less.
        let mut per_trial = Vec::new();
        for _ in 0..5 {
            per_trial.push(p.step(&q, &z, [&q, &z, &z], Some(7))[ELBOW]);
        }
        for w in per_trial.windows(2) {
            assert!((w[1] / w[0] - 0.8).abs() < 1e-12, "{per_trial:?}");
        }
        // An error teaches: the arm below the target makes the next trial's torque larger.
        let below = [0.0, 0.0, 0.0, -0.1];
        let before = p.step(&below, &z, [&q, &z, &z], Some(7))[ELBOW];
        let after = p.step(&below, &z, [&q, &z, &z], Some(7))[ELBOW];
        assert!(after > 0.8 * before + 1.9, "{before} → {after}");
    }

    #[test]
    fn the_muscles_semg_follows_the_activation_agonist_by_the_torque_s_sign() {
        let mut p = person(PersonConfig {
            capability: vec![0.1; 4],
            ..config(PersonKind::Tracking)
        });
        hold(&mut p, 10, LOADED); // saturated: activation 1, torque of the arm's sign
        let flexing = p.torque()[ELBOW] > 0.0;
        let mut x = Vec::new();
        p.emg(20_000, &mut x);
        let rms = |m: usize| {
            let v: Vec<f64> = x.iter().skip(m).step_by(2).copied().collect();
            (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt()
        };
        let (agonist, antagonist) = if flexing {
            (rms(0), rms(1))
        } else {
            (rms(1), rms(0))
        };
        assert!((agonist - 0.5).abs() < 0.02, "{agonist}");
        assert!((antagonist - 0.2 * 0.5).abs() < 0.01, "{antagonist}");
        let mut passive = person(config(PersonKind::Passive));
        hold(&mut passive, 10, LOADED);
        let mut y = Vec::new();
        passive.emg(1000, &mut y);
        assert!(
            y.iter().all(|v| *v == 0.0),
            "no floor configured, no activation"
        );
    }

    #[test]
    fn bad_settings_are_refused_naming_them() {
        let bare = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let make = |cfg: PersonConfig| {
            Person::new(cfg, bare.clone(), bare.clone(), 0.002, &[]).map(|_| ())
        };
        let e = make(PersonConfig {
            capability: vec![1.5; 4],
            muscles: vec![],
            ..config(PersonKind::Tracking)
        })
        .unwrap_err();
        assert!(e.contains("person.capability"), "{e}");
        let e = make(PersonConfig {
            kp: vec![1.0; 3],
            muscles: vec![],
            ..config(PersonKind::Tracking)
        })
        .unwrap_err();
        assert!(e.contains("person.kp") && e.contains("expected 4"), "{e}");
        assert!(PersonKind::parse("lazy")
            .unwrap_err()
            .contains("passive, tracking or slacking"));
    }
}
