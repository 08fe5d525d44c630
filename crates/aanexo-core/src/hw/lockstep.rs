//! The runtime against simulated motors in lock-step, as fast as the machine goes: the same
//! [`Runtime::tick`] and the same frames as on a bus, with a fixed reply latency and no wall
//! clock. What a session on real motors would do, reproducible to the bit, for checking a
//! scenario at the runtime's rate before a person is in the exoskeleton.

use super::runtime::Runtime;
use super::sim_motor::SimMotors;
use super::supervisor::State;
use super::Frame;

/// Run ticks at the schedule's rate until the supervisor is off or `max_ticks` have run. Each
/// tick's requests reach the motors `latency` s after the tick; their replies are read at the
/// next tick (a reply later than a whole tick is read at the tick after). `emg` is the sEMG at
/// `emg_fs` (row-major, the controller's channels a sample), handed over as it would have
/// arrived. Returns the log rows, one after another.
pub fn run(
    rt: &mut Runtime,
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
    for f in rt.start_frames() {
        sim.handle(0.0, &f);
    }
    for k in 0..max_ticks {
        let t = k as f64 * dt;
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
        let tx = rt.tick(t, &rx, &emg[from * width_emg..upto * width_emg], &[], false);
        let arrive = t + latency;
        for f in tx {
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
    use crate::control::{AanConfig, AanController, SlidingMode, SmcParams, Trajectory};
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

    pub(crate) fn rig(theta: f64) -> (Runtime, SimMotors) {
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
        let ctrl = AanController::new(smc, tr, None, None, AanConfig::paper()).unwrap();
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
        // The stop: no torque step larger than twice the ramp's slope.
        let tau = col(&rows, width, base + 4 * n + 3);
        let stop_k = (rt.end_time() * 250.0) as usize;
        let worst = tau[stop_k - 1..]
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 2.0 * 9.0 / 250.0 + 1e-9, "step {worst}");
        assert_eq!(*tau.last().unwrap(), 0.0);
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
        run(&mut rt, &mut sim, &[], 0.0, 3e-4, 100_000);
        assert!(
            matches!(rt.cause(), Cause::FollowingError(_)),
            "{:?}",
            rt.cause()
        );
    }
}
