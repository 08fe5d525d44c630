//! The start checks: what each motor answered to the probe (0x9A, 0x92), and the problems
//! that forbid a start, one line each naming the motor.

use super::super::rmd::{error_names, Status1};
use super::super::MotorConfig;
use crate::model::Limits;

/// What one motor answered at start-up.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Probe {
    /// It answered on `0x140 + id` (the old protocol).
    pub old_protocol: bool,
    pub status: Option<Status1>,
    /// The 0x92 angle, 0.01°.
    pub angle: Option<i32>,
}

/// The problems that forbid a start, one line each (empty: the start may go on).
pub fn start_problems(motors: &[MotorConfig], limits: &[Limits], probes: &[Probe]) -> Vec<String> {
    let mut out = Vec::new();
    for (m, (cfg, p)) in motors.iter().zip(probes).enumerate() {
        let who = format!(
            "motor {} (joint {}, CAN id {})",
            m + 1,
            cfg.joint + 1,
            cfg.can_id
        );
        if p.old_protocol {
            out.push(format!(
                "{who}: speaks the old RMD protocol (V1.6x, replies on 0x{:03X}); aanexo needs \
                 the V3 protocol (MC-X driver board, replies on 0x{:03X})",
                0x140 + cfg.can_id as u16,
                0x240 + cfg.can_id as u16
            ));
            continue;
        }
        let (Some(s), Some(a)) = (p.status, p.angle) else {
            out.push(format!("{who}: does not answer (0x9A status, 0x92 angle)"));
            continue;
        };
        if s.errors != 0 {
            out.push(format!(
                "{who}: reports {}",
                error_names(s.errors).join(", ")
            ));
        }
        let q = cfg.joint_angle(a as f64 * 0.01);
        let l = &limits[cfg.joint];
        if !(l.lower..=l.upper).contains(&q) {
            out.push(format!(
                "{who}: reads {:.2}° at the joint, outside its limits [{:.1}°, {:.1}°] (check \
                 zero_deg and direction in the rig file)",
                q.to_degrees(),
                l.lower.to_degrees(),
                l.upper.to_degrees()
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_problems_name_the_motor() {
        let lim = Limits {
            lower: -0.5,
            upper: 2.0,
            velocity: 1.0,
            effort: 9.0,
        };
        let motor = MotorConfig::x8_v2;
        let ok = Status1 {
            temperature: 30,
            brake_released: false,
            voltage: 480,
            errors: 0,
        };
        let motors = [motor(0), motor(1), motor(2), motor(3)];
        let probes = [
            Probe {
                status: Some(ok),
                angle: Some(1000),
                ..Probe::default()
            },
            Probe {
                old_protocol: true,
                ..Probe::default()
            },
            Probe::default(),
            Probe {
                status: Some(Status1 {
                    errors: 0x1000,
                    ..ok
                }),
                angle: Some(-9000),
                ..Probe::default()
            },
        ];
        let p = start_problems(&motors, &[lim; 4], &probes);
        assert_eq!(p.len(), 4, "{p:?}");
        assert!(p[0].contains("motor 2") && p[0].contains("old RMD protocol"));
        assert!(p[1].contains("motor 3") && p[1].contains("does not answer"));
        assert!(p[2].contains("over-temperature"));
        assert!(p[3].contains("-90.00°"));
        assert!(start_problems(&motors[..1], &[lim; 4], &probes[..1]).is_empty());
    }
}
