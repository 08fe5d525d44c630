//! The runtime against simulated motors in lock-step, as fast as the machine goes: the same
//! [`Runtime::tick`] and the same frames as on a bus, with a fixed reply latency and no wall
//! clock. What a session on real motors would do, reproducible to the bit, for checking a
//! scenario at the runtime's rate before a person is in the exoskeleton.

use super::runtime::Runtime;
use super::sim_motor::SimMotors;
use super::supervisor::State;
use super::Frame;
use crate::control::ControlLaw;

/// Write the comm-loss timeout to the simulated motors at time 0 and confirm their echoes, as a
/// session does before its first tick; the motors still unconfirmed (empty: all are).
pub fn arm<L: ControlLaw>(rt: &mut Runtime<L>, sim: &mut SimMotors) -> Vec<String> {
    let echoes: Vec<Frame> = rt
        .arm(0.0)
        .iter()
        .filter_map(|f| sim.handle(0.0, f))
        .collect();
    rt.confirm_comm_loss(&echoes)
}

/// Run ticks at the schedule's rate until the supervisor is off or `max_ticks` have run. Each
/// tick's requests reach the motors `latency` s after the tick; their replies are read at the
/// next tick (a reply later than a whole tick is read at the tick after). `emg` is the sEMG at
/// `emg_fs` (row-major, the controller's channels a sample), handed over as it would have
/// arrived; with a simulated person whose muscles give the sEMG (and no `emg`), theirs, recorded
/// tick by tick after they decide. Returns the log rows, one after another.
pub fn run<L: ControlLaw>(
    rt: &mut Runtime<L>,
    sim: &mut SimMotors,
    emg: &[f64],
    emg_fs: f64,
    latency: f64,
    max_ticks: usize,
) -> Vec<f64> {
    let dt = 1.0 / rt.config().schedule.rate_hz;
    let width = rt.row().len();
    let width_emg = rt.emg_channels();
    let mut rows = Vec::with_capacity(width * max_ticks.min(1 << 22));
    let mut inbox: Vec<(f64, Frame)> = Vec::new();
    let mut rx: Vec<Frame> = Vec::new();
    let mut emg_pos = 0;
    let muscles = sim.person().map_or(0, |p| p.muscles());
    let own = emg.is_empty() && muscles > 0 && width_emg == muscles;
    let mut recorded: Vec<f64> = Vec::new();
    arm(rt, sim);
    for k in 0..max_ticks {
        let t = k as f64 * dt;
        // The person decides toward the reference of the last tick; their muscles fire.
        sim.follow_person(rt.controller());
        if own {
            let upto = (t * emg_fs + 1e-9).floor() as usize + 1;
            sim.person_emg(upto.saturating_sub(recorded.len() / muscles), &mut recorded);
        }
        let emg = if own { &recorded[..] } else { emg };
        rx.clear();
        inbox.retain(|(arrival, f)| {
            if *arrival <= t {
                rx.push(*f);
                false
            } else {
                true
            }
        });
        let upto = if emg.is_empty() {
            0
        } else {
            ((t * emg_fs + 1e-9).floor() as usize + 1).min(emg.len() / width_emg)
        };
        let from = emg_pos.min(upto);
        emg_pos = upto;
        let tx = rt
            .tick(t, &rx, &emg[from * width_emg..upto * width_emg], &[], false)
            .to_vec();
        sim.follow_efforts(rt.controller());
        let arrive = t + latency;
        for f in &tx {
            if let Some(r) = sim.handle(arrive, f) {
                inbox.push((arrive + latency, r));
            }
        }
        rows.extend_from_slice(rt.row());
        if rt.state() == State::Off {
            // The motors keep moving after the last tick: let the caller see them stop.
            sim.advance(t + dt);
            break;
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::super::runtime::{RuntimeConfig, ROW_SCALARS};
    use super::super::sim_motor::MotorFault;
    use super::super::supervisor::Cause;
    use super::super::MotorConfig;
    use super::*;
    use crate::control::{AanController, AanFuzzySmc, SlidingMode, SmcParams, Trajectory};
    use crate::model::Model;
    use crate::sim::{Disturbance, Plant};
    use crate::PAPER_MODEL_TOML;
    use std::f64::consts::PI;

    fn motors() -> Vec<MotorConfig> {
        (0..4)
            .map(|j| MotorConfig {
                direction: if j % 2 == 0 { 1.0 } else { -1.0 },
                zero_deg: 10.0 * j as f64,
                ..MotorConfig::x8_v2(j)
            })
            .collect()
    }

    pub(crate) fn rig(theta: f64) -> (Runtime<AanFuzzySmc>, SimMotors) {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let z = |q4: f64| vec![0.0, 0.0, 0.0, q4];
        let tr = Trajectory::new(
            &[z(0.0), z(2.0 * PI / 3.0), z(0.0)],
            &[0.24; 4],
            &[1.0; 4],
            0.0,
            5,
        )
        .unwrap();
        let params = SmcParams {
            theta: vec![theta; 4],
            ..SmcParams::paper()
        };
        let smc = SlidingMode::new(model.clone(), params).unwrap();
        let ctrl = AanController::new(smc, tr, vec![], vec![], vec![15.0; 4], 0.05).unwrap();
        let cfg = RuntimeConfig {
            motors: motors(),
            ..RuntimeConfig::paper()
        };
        let mut rt = Runtime::new(ctrl, cfg).unwrap();
        let f = [1.0 / 1.2; 4];
        let plant_model = model.scaled(&f, &f).unwrap();
        let d = Disturbance {
            joint: 3,
            amplitude: 0.5,
            period: 2.0,
            phase: 0.0,
        };
        let plant = Plant::new(plant_model, vec![d], vec![]).unwrap();
        let q0 = [0.0, 0.0, 0.0, 0.1];
        let sim = SimMotors::new(plant, motors(), &q0).unwrap();
        rt.start(&q0, &[0.24; 4], &[1.0; 4], 20.0).unwrap();
        (rt, sim)
    }

    /// An excitation of the elbow on a plant carrying `extra` kg at the wrist (a person's
    /// forearm the design knew nothing of).
    fn excitation_rig(extra: f64) -> (Runtime<AanFuzzySmc>, SimMotors) {
        use crate::control::trajectory::Fourier;
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let z = vec![0.0; 3];
        let f = Fourier {
            offset: vec![0.0, 0.0, 0.0, 1.2],
            a: vec![z.clone(), z.clone(), z.clone(), vec![0.4, 0.2, 0.0]],
            b: vec![z.clone(), z.clone(), z, vec![0.0, 0.1, 0.1]],
            period: 8.0,
            periods: 4,
            ramp: 1,
        };
        let tr = Trajectory::fourier(f).unwrap();
        let params = SmcParams {
            theta: vec![2.0; 4],
            ..SmcParams::paper()
        };
        let smc = SlidingMode::new(model.clone(), params).unwrap();
        let ctrl = AanController::new(smc, tr, vec![], vec![], vec![15.0; 4], 0.05).unwrap();
        let mut rt = Runtime::new(ctrl, RuntimeConfig::paper()).unwrap();
        let plant_model = model.with_point_mass(3, extra, [0.0, 0.0, 0.0]).unwrap();
        let plant = Plant::new(plant_model, vec![], vec![]).unwrap();
        let q0 = [0.0, 0.0, 0.0, 1.2];
        let sim = SimMotors::new(plant, RuntimeConfig::paper().motors, &q0).unwrap();
        rt.start(&q0, &[0.24; 4], &[1.0; 4], 32.0).unwrap();
        (rt, sim)
    }

    #[test]
    fn a_person_heavier_than_the_model_holding_still_is_no_frozen_encoder() {
        // 1.5 kg at the wrist the controller's model does not know (a person's forearm): at the
        // excitation's end the elbow holds still at 69° with a steady torque 4 N·m beyond the
        // model's gravity. That is a held arm, not a stuck encoder: the session ends normally.
        let (mut rt, mut sim) = excitation_rig(1.5);
        run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        assert_eq!(
            rt.cause(),
            Cause::EndOfTrajectory,
            "{}",
            rt.cause().describe()
        );
        assert_eq!(rt.state(), State::Off);
    }

    #[test]
    fn an_arm_heavier_than_the_controller_can_hold_is_lowered_not_dropped() {
        // 2 kg and 2.5 kg at the wrist the model does not know: the sliding mode cannot hold
        // the raised forearm and it sags past the following bound (during the excitation, and
        // at once from the start). That is a sag, not a runaway: a category-1 stop lowers the
        // arm to rest with the support it had; the torque never falls away before the rest pose.
        for extra in [2.0, 2.5] {
            let (mut rt, mut sim) = excitation_rig(extra);
            let width = rt.row().len();
            let rows = run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
            assert_eq!(
                rt.cause(),
                Cause::Sagging(3),
                "{extra} kg: {}",
                rt.cause().describe()
            );
            assert_eq!((rt.cause().category(), rt.state()), (1, State::Off));
            let (n, base) = (4, ROW_SCALARS.len());
            let state = col(&rows, width, 3);
            let phase = col(&rows, width, 4);
            let stop = state.iter().position(|&s| s == 2.0).unwrap();
            let ramp = phase
                .iter()
                .position(|&p| p == 2.0)
                .expect("the torque ramp");
            let q4 = col(&rows, width, base + 3);
            let tau4 = col(&rows, width, base + 4 * n + 3);
            assert!(
                q4[stop] > 0.5,
                "{extra} kg: the stop began raised: {}",
                q4[stop]
            );
            let raised = 20f64.to_radians();
            assert!(
                (stop..ramp).all(|k| q4[k] < raised || tau4[k] > 1.0),
                "{extra} kg: the raised elbow's support fell away"
            );
            assert!(q4[ramp..].iter().all(|q| q.abs() < 3f64.to_radians()));
            assert_eq!(*tau4.last().unwrap(), 0.0);
            let fastest = col(&rows, width, base + n + 3)[stop..]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                fastest < 1.6,
                "{extra} kg: lowered at up to {fastest} rad/s"
            );
        }
    }

    fn col(rows: &[f64], width: usize, k: usize) -> Vec<f64> {
        rows.chunks(width).map(|r| r[k]).collect()
    }

    #[test]
    fn tracks_on_simulated_motors_and_ends_with_a_controlled_stop() {
        let (mut rt, mut sim) = rig(2.0);
        let width = rt.row().len();
        let rows = run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        let base = ROW_SCALARS.len();
        let n = 4;
        let (q, qdes) = (
            col(&rows, width, base + 3),
            col(&rows, width, base + 2 * n + 3),
        );
        let worst = q
            .iter()
            .zip(&qdes)
            .take((20.0 * 250.0) as usize)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "joint-4 error {worst}");
        assert_eq!(rt.cause(), Cause::EndOfTrajectory);
        assert_eq!(rt.state(), State::Off);
        // The stop: no torque step beyond the slew limit (9 N·m in 50 ms), and the torque
        // falls away only at the rest pose (the zero pose: the arm hanging).
        let tau = col(&rows, width, base + 4 * n + 3);
        let phase = col(&rows, width, 4);
        let worst = tau
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 9.0 / 0.05 / 250.0 + 1e-9, "step {worst}");
        assert_eq!(*tau.last().unwrap(), 0.0);
        let ramp = phase
            .iter()
            .position(|&p| p == 2.0)
            .expect("the torque ramp");
        let lowering = phase.iter().position(|&p| p == 1.0).unwrap();
        assert!(
            q[lowering] > 0.3,
            "the stop began with the forearm raised: {}",
            q[lowering]
        );
        assert!(q[ramp].abs() <= 2f64.to_radians(), "ramp from {}", q[ramp]);
    }

    #[test]
    fn a_frozen_fine_angle_is_caught_by_the_coarse_one() {
        let (mut rt, mut sim) = rig(2.0);
        let width = rt.row().len();
        // At 4 s the elbow moves at 0.24 rad/s (14 °/s): 2° of disagreement in 0.15 s.
        sim.set_fault(
            3,
            MotorFault {
                frozen_at: 4.0,
                ..MotorFault::default()
            },
        );
        let rows = run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        assert_eq!(rt.cause(), Cause::EncoderMismatch(3));
        let t_off = *col(&rows, width, 0).last().unwrap();
        assert!(t_off > 4.0 && t_off < 4.3, "{t_off}");
    }

    #[test]
    fn no_torque_without_a_confirmed_comm_loss_timeout() {
        let (mut rt, mut sim) = rig(2.0);
        // The runtime's 0xB3 frames reach motors 1-3 only: motor 4 is not confirmed.
        let echoes: Vec<Frame> = rt
            .arm(0.0)
            .iter()
            .take(3)
            .filter_map(|f| sim.handle(0.0, f))
            .collect();
        let problems = rt.confirm_comm_loss(&echoes);
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].contains("motor 4") && problems[0].contains("0xB3"));
        // A tick anyway: the guard refuses, nothing but the shutdown goes out.
        let tx = rt.tick(0.0, &[], &[], &[], false).to_vec();
        assert!(tx.iter().all(|f| f.data[0] == 0x80), "{tx:?}");
        assert_eq!(
            rt.cause(),
            Cause::Guard(3, crate::hw::guard::GuardKind::Unconfirmed)
        );
        // And an echo with another value does not confirm either.
        let (mut rt, _) = rig(2.0);
        let mut f = crate::hw::rmd::encode_reply(0, 1, &crate::hw::rmd::Reply::CommLoss(0));
        f.bus = 0;
        rt.arm(0.0);
        let p = rt.confirm_comm_loss(&[f]);
        assert_eq!(p.len(), 4);
        assert!(p[0].contains("0 ms, not the 50 ms"), "{p:?}");
    }

    #[test]
    fn a_brake_locked_while_driving_is_category0() {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let (rt0, _) = rig(2.0);
        let mut cfg = rt0.config().clone();
        cfg.motors[3].brake = true;
        let ctrl = rt0.controller().clone();
        let mut rt = Runtime::new(ctrl, cfg.clone()).unwrap();
        rt.start(&[0.0; 4], &[0.24; 4], &[1.0; 4], 20.0).unwrap();
        let plant = Plant::new(model, vec![], vec![]).unwrap();
        let mut sim = SimMotors::new(plant, cfg.motors.clone(), &[0.0; 4]).unwrap();
        assert!(arm(&mut rt, &mut sim).is_empty());
        let mut rx: Vec<Frame> = Vec::new();
        for k in 0..500 {
            let t = k as f64 / 250.0;
            if k == 250 {
                // The brake locks (its comm-loss protection, a fault) while the session drives.
                sim.handle(t, &crate::hw::rmd::request(0, 4, 0x78));
            }
            let tx = rt.tick(t, &rx, &[], &[], false).to_vec();
            rx.clear();
            for f in &tx {
                rx.extend(sim.handle(t + 3e-4, f));
            }
            if k < 250 {
                assert_ne!(rt.state(), State::Off, "{k}: {:?}", rt.cause());
            }
        }
        assert_eq!(rt.cause(), Cause::BrakeLocked(3));
    }

    #[test]
    fn a_stalled_host_sends_no_torque_after_it() {
        let (mut rt, mut sim) = rig(2.0);
        assert!(arm(&mut rt, &mut sim).is_empty());
        let dt = 0.004;
        let mut rx: Vec<Frame> = Vec::new();
        for k in 0..500 {
            let t = k as f64 * dt;
            // The host stops for 150 ms after 1 s; the replies queued meanwhile arrive at once.
            let now = if k >= 250 { t + 0.15 } else { t };
            let tx = rt.tick_at(t, now, &rx, &[], &[], false).to_vec();
            rx.clear();
            for f in &tx {
                rx.extend(sim.handle(now + 3e-4, f));
            }
            if k == 250 {
                assert!(tx.iter().all(|f| f.data[0] == 0x80), "{tx:?}");
                assert_eq!(rt.cause(), Cause::HostStall(154));
                assert_eq!(rt.state(), State::Off);
            }
        }
        // A stall just under comm_loss_ms minus a tick is not one.
        let (mut rt, mut sim) = rig(2.0);
        assert!(arm(&mut rt, &mut sim).is_empty());
        let mut tick = |t: f64, now: f64| {
            let tx = rt.tick_at(t, now, &[], &[], &[], false).to_vec();
            // Answered at once (the next tick reads nothing: the watchdog is not the point).
            for f in &tx {
                sim.handle(now, f);
            }
            (rt.state(), rt.cause())
        };
        assert_ne!(tick(0.0, 0.0).0, State::Off);
        assert_ne!(tick(0.004, 0.0159).0, State::Off);
        let (state, cause) = tick(0.008, 0.0159 + 0.0465);
        assert_eq!((state, cause), (State::Off, Cause::HostStall(47)));
    }

    #[test]
    fn a_silent_motor_is_category0_within_the_watchdog_and_a_tick() {
        let (mut rt, mut sim) = rig(2.0);
        let width = rt.row().len();
        sim.set_fault(
            2,
            MotorFault {
                silent_at: 5.0,
                ..MotorFault::default()
            },
        );
        let rows = run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        assert_eq!(rt.cause(), Cause::LostFeedback(2));
        let t_off = *col(&rows, width, 0).last().unwrap();
        assert!(t_off > 5.02 && t_off <= 5.0 + 0.02 + 2.0 / 250.0, "{t_off}");
        // The silent motor never got the shutdown; its comm-loss protection turned it off.
        sim.advance(t_off + 0.1);
        assert_eq!(sim.motor_on(2), (false, true));
        assert_eq!(sim.motor_on(0), (false, false));
    }

    #[test]
    fn error_bits_and_stuck_encoders_are_category0() {
        let (mut rt, mut sim) = rig(2.0);
        sim.set_fault(
            1,
            MotorFault {
                error_at: 3.0,
                error_bits: 0x0010,
                ..MotorFault::default()
            },
        );
        run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        assert_eq!(rt.cause(), Cause::MotorError(1, 0x0010));
        let (mut rt, mut sim) = rig(2.0);
        sim.set_fault(
            3,
            MotorFault {
                stuck_at: 3.0,
                ..MotorFault::default()
            },
        );
        let width = rt.row().len();
        let rows = run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        // Both angles stick, so they agree; the controller pushes on a joint that does not
        // move: caught 40 ms after its torque passes gravity's by a quarter of the limit, before
        // the following error (which took 0.5 s at up to 9 N·m).
        assert_eq!(rt.cause(), Cause::EncoderFrozen(3));
        let t_off = *col(&rows, width, 0).last().unwrap();
        assert!(t_off > 3.0 && t_off < 3.3, "{t_off}");
        let (q, _) = sim.state();
        assert!(q[3].to_degrees() < 150.0, "{}", q[3].to_degrees());
    }

    /// Run ticks by hand, the replies passing through `keep(t, reply)`.
    fn run_filtered(
        rt: &mut Runtime<AanFuzzySmc>,
        sim: &mut SimMotors,
        ticks: usize,
        keep: impl Fn(f64, &Frame) -> bool,
    ) -> f64 {
        assert!(arm(rt, sim).is_empty());
        let mut rx: Vec<Frame> = Vec::new();
        for k in 0..ticks {
            let t = k as f64 / 250.0;
            let tx = rt.tick(t, &rx, &[], &[], false).to_vec();
            rx.clear();
            for f in &tx {
                if let Some(r) = sim.handle(t + 3e-4, f) {
                    if keep(t, &r) {
                        rx.push(r);
                    }
                }
            }
            if rt.state() == State::Off {
                return t;
            }
        }
        f64::INFINITY
    }

    #[test]
    fn a_motor_that_answers_everything_but_0x92_is_lost() {
        let (mut rt, mut sim) = rig(2.0);
        let t_off = run_filtered(&mut rt, &mut sim, 5000, |t, r| {
            !(t > 2.0 && r.id == 0x244 && r.data[0] == 0x92)
        });
        assert_eq!(rt.cause(), Cause::NoFineAngle(3));
        // One fine angle a tick, the watchdog's 20 ms and a tick.
        assert!(
            t_off > 2.0 && t_off <= 2.0 + 0.02 + 2.0 / 250.0 + 1e-9,
            "{t_off}"
        );
    }

    #[test]
    fn a_coarse_angle_that_wraps_at_its_i16_is_no_mismatch() {
        // Motor 4's multi-turn zero far out, where the 1° field (an i16) wraps: 32760°.
        let (rt0, _) = rig(2.0);
        let mut cfg = rt0.config().clone();
        cfg.motors[3].zero_deg = 32760.0;
        let mut rt = Runtime::new(rt0.controller().clone(), cfg.clone()).unwrap();
        rt.start(&[0.0, 0.0, 0.0, 0.1], &[0.24; 4], &[1.0; 4], 4.0)
            .unwrap();
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let plant = Plant::new(model, vec![], vec![]).unwrap();
        let mut sim = SimMotors::new(plant, cfg.motors.clone(), &[0.0, 0.0, 0.0, 0.1]).unwrap();
        run_filtered(&mut rt, &mut sim, 5000, |_, _| true);
        assert_eq!(rt.cause(), Cause::EndOfTrajectory);
    }

    #[test]
    fn replies_late_tick_after_tick_are_a_controlled_stop() {
        // Every reply 5 ms after its request: read two ticks later, not one.
        let (mut rt, mut sim) = rig(2.0);
        let rows = run(&mut rt, &mut sim, &[], 0.0, 2.5e-3, 100_000);
        assert_eq!(rt.cause(), Cause::LateReplies);
        let width = rt.row().len();
        let t = col(&rows, width, 0);
        let stop = col(&rows, width, 3).iter().position(|&s| s == 2.0).unwrap();
        assert!(t[stop] < 0.2, "{}", t[stop]);
    }

    /// Up to 10 s at 250 Hz until the runtime is off: each request answered by
    /// `exchange(t, frame, sim)` (the motors with a fault on the bus or in a motor), then
    /// `watch(t, sim)`.
    fn drive(
        rt: &mut Runtime<AanFuzzySmc>,
        sim: &mut SimMotors,
        mut exchange: impl FnMut(f64, &Frame, &mut SimMotors) -> Option<Frame>,
        mut watch: impl FnMut(f64, &SimMotors),
    ) {
        assert!(arm(rt, sim).is_empty());
        let mut rx: Vec<Frame> = Vec::new();
        for k in 0..2500 {
            let t = k as f64 / 250.0;
            let tx = rt.tick(t, &rx, &[], &[], false).to_vec();
            rx.clear();
            for f in &tx {
                rx.extend(exchange(t, f, sim));
            }
            watch(t, sim);
            if rt.state() == State::Off {
                break;
            }
        }
    }

    #[test]
    fn a_motor_that_makes_no_torque_is_no_sag_but_a_fault() {
        // From 4 s the elbow motor answers every request but makes no torque (a protection
        // state, a failed driver): its replies say 0 A. The forearm falls toward rest, the way a
        // heavy arm sags, but nothing resists it: the motor's fault, category 0, not a stop that
        // goes on lowering with a motor that is not there.
        let (mut rt, mut sim) = rig(2.0);
        let dead = |t: f64, f: &Frame, sim: &mut SimMotors| {
            let torque = t >= 4.0 && f.id == 0x144 && f.data[0] == crate::hw::rmd::CMD_TORQUE;
            let f = if torque {
                crate::hw::rmd::torque_request(f.bus, 4, 0)
            } else {
                *f
            };
            sim.handle(t + 3e-4, &f)
        };
        let mut off_at = f64::NAN;
        drive(&mut rt, &mut sim, dead, |t, _| off_at = t);
        assert_eq!(
            rt.cause(),
            Cause::MotorTorque(3),
            "{}",
            rt.cause().describe()
        );
        assert!(off_at > 4.0 && off_at < 5.0, "found at {off_at}");
    }

    #[test]
    fn an_encoder_that_jumps_away_from_rest_is_no_sag_to_chase() {
        use crate::hw::rmd::{self, Reply};
        // At 4 s, the elbow rising through 44°, its encoder jumps 20° away from the rest pose
        // (both angles: one sensor; motor 4 turns against the joint in this rig). A stop that
        // began at the spiked velocity and followed the wrong pose would drive the arm; the
        // jump is an encoder fault, and the elbow is not driven.
        let (mut rt, mut sim) = rig(2.0);
        let jump = |t: f64, f: Frame| -> Frame {
            if t < 4.0 || f.id != 0x244 {
                return f;
            }
            match rmd::decode(&f) {
                Some((id, Reply::MultiTurnAngle(a))) => {
                    rmd::encode_reply(f.bus, id, &Reply::MultiTurnAngle(a - 2000))
                }
                Some((id, Reply::Feedback(c, mut fb))) => {
                    fb.angle -= 20;
                    rmd::encode_reply(f.bus, id, &Reply::Feedback(c, fb))
                }
                _ => f,
            }
        };
        let (mut fastest, mut highest) = (0.0f64, 0.0f64);
        let exchange =
            |t: f64, f: &Frame, sim: &mut SimMotors| sim.handle(t + 3e-4, f).map(|r| jump(t, r));
        drive(&mut rt, &mut sim, exchange, |t, sim| {
            let (q, qd) = sim.state();
            if t >= 4.0 {
                fastest = fastest.max(qd[3].abs());
                highest = highest.max(q[3]);
            }
        });
        let (v, q) = (fastest.to_degrees(), highest.to_degrees());
        assert!(
            v < 120.0 && q < 70.0,
            "{:?}: the elbow driven to {q:.0}° at {v:.0} °/s",
            rt.cause()
        );
        // 20° in one reading is no arm's motion: the pose is no longer known.
        assert_eq!(rt.cause(), Cause::EncoderJump(3));
    }

    #[test]
    fn a_reversed_motor_is_found_before_it_drives_the_joint_far() {
        // The elbow's motor turns its torque the wrong way while its encoder reads right (its
        // phases swapped, a wiring fault): the controller's positive feedback drives the joint,
        // and any stop's law would too. The arm pushing back with more than the motor can give
        // is no person: category 0, within about 0.1 s of the reversal (the observer's lag and
        // six ticks), the light forearm driven some 40° by then.
        let (mut rt, mut sim) = rig(2.0);
        let reversed = |t: f64, f: &Frame, sim: &mut SimMotors| {
            let torque = t >= 4.0 && f.id == 0x144 && f.data[0] == crate::hw::rmd::CMD_TORQUE;
            let f = if torque {
                let iq = i16::from_le_bytes([f.data[4], f.data[5]]);
                crate::hw::rmd::torque_request(f.bus, 4, -iq)
            } else {
                *f
            };
            // Its current sensing agrees with the command: the reply says what was asked.
            sim.handle(t + 3e-4, &f).map(|mut r| {
                if torque {
                    let iq = -i16::from_le_bytes([r.data[2], r.data[3]]);
                    r.data[2..4].copy_from_slice(&iq.to_le_bytes());
                }
                r
            })
        };
        let (mut at4, mut fastest) = (f64::NAN, 0.0f64);
        drive(&mut rt, &mut sim, reversed, |t, sim| {
            let (q, qd) = sim.state();
            if t < 4.0 {
                at4 = q[3];
            } else {
                fastest = fastest.max(qd[3].abs());
            }
        });
        // Driven this far by the time the torque was cut.
        let farthest = (sim.state().0[3] - at4).abs();
        assert_eq!(
            rt.cause(),
            Cause::MotorAgainst(3),
            "{}",
            rt.cause().describe()
        );
        assert!(
            farthest.to_degrees() < 45.0,
            "driven {:.0}° at up to {:.0} °/s",
            farthest.to_degrees(),
            fastest.to_degrees()
        );
    }
}
