//! The MyActuator RMD-X "V3" CAN protocol (Control Protocol V3.6, `../shared/HARDWARE.md`), as
//! pure functions: requests to `0x140 + id`, replies from `0x240 + id`, standard 11-bit ids, DLC 8,
//! byte 0 the command (echoed in the reply), every multi-byte field little endian.
//!
//! Only what a torque-controlled exoskeleton needs: torque (0xA1) and its feedback, the fine
//! multi-turn angle (0x92), the two status reads (0x9A, 0x9C), shutdown (0x80) and stop (0x81),
//! brake release and lock (0x77, 0x78), the communication-loss timeout (0xB3) and the model
//! string (0xB5). A motor that
//! answers a request on `0x140 + id` speaks the old protocol (V1.6x) and is refused.

use super::Frame;

/// Requests go to `REQUEST_BASE + id`.
pub const REQUEST_BASE: u16 = 0x140;
/// V3 replies come from `REPLY_BASE + id`.
pub const REPLY_BASE: u16 = 0x240;
/// Motor ids are 1..=32.
pub const MAX_ID: u8 = 32;

pub const CMD_TORQUE: u8 = 0xA1;
pub const CMD_MULTI_TURN_ANGLE: u8 = 0x92;
pub const CMD_STATUS1: u8 = 0x9A;
pub const CMD_STATUS2: u8 = 0x9C;
pub const CMD_SHUTDOWN: u8 = 0x80;
pub const CMD_STOP: u8 = 0x81;
pub const CMD_BRAKE_RELEASE: u8 = 0x77;
pub const CMD_BRAKE_LOCK: u8 = 0x78;
pub const CMD_COMM_LOSS: u8 = 0xB3;
pub const CMD_MODEL: u8 = 0xB5;

/// Current resolution of 0xA1 and its feedback, A per LSB.
pub const CURRENT_LSB_A: f64 = 0.01;
/// Angle resolution of the 0xA1/0x9C feedback, degrees per LSB (output shaft).
pub const COARSE_ANGLE_LSB_DEG: f64 = 1.0;
/// Speed resolution of the 0xA1/0x9C feedback, degrees per second per LSB (output shaft).
pub const SPEED_LSB_DPS: f64 = 1.0;
/// Angle resolution of 0x92, degrees per LSB (output shaft).
pub const FINE_ANGLE_LSB_DEG: f64 = 0.01;
/// Bus voltage resolution of 0x9A, volts per LSB.
pub const VOLTAGE_LSB_V: f64 = 0.1;

/// The errorState bits of 0x9A (M3 §2.12.3), with their names.
pub const ERROR_BITS: [(u16, &str); 8] = [
    (0x0002, "stall"),
    (0x0004, "low voltage"),
    (0x0008, "over-voltage"),
    (0x0010, "over-current"),
    (0x0040, "power overrun"),
    (0x0100, "speeding"),
    (0x1000, "over-temperature"),
    (0x2000, "encoder calibration error"),
];

/// The names of the bits set in an errorState word; unknown bits as `0x....`.
pub fn error_names(bits: u16) -> Vec<String> {
    let mut out = Vec::new();
    let mut known = 0u16;
    for (b, name) in ERROR_BITS {
        known |= b;
        if bits & b != 0 {
            out.push(name.to_string());
        }
    }
    if bits & !known != 0 {
        out.push(format!("unknown bits 0x{:04X}", bits & !known));
    }
    out
}

/// A request with no argument (0x92, 0x9A, 0x9C, 0x80, 0x81, 0x77, 0x78).
pub fn request(bus: u8, id: u8, cmd: u8) -> Frame {
    let mut data = [0u8; 8];
    data[0] = cmd;
    Frame {
        bus,
        id: REQUEST_BASE + id as u16,
        dlc: 8,
        data,
    }
}

/// 0xA1: torque closed loop with `iq` in 0.01 A.
pub fn torque_request(bus: u8, id: u8, iq: i16) -> Frame {
    let mut f = request(bus, id, CMD_TORQUE);
    f.data[4..6].copy_from_slice(&iq.to_le_bytes());
    f
}

/// 0xB3: the communication-loss timeout in ms (0 = off).
pub fn comm_loss_request(bus: u8, id: u8, timeout_ms: u32) -> Frame {
    let mut f = request(bus, id, CMD_COMM_LOSS);
    f.data[4..8].copy_from_slice(&timeout_ms.to_le_bytes());
    f
}

/// The 0xA1 / 0x9C reply: temperature, torque current, speed and coarse angle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Feedback {
    /// °C.
    pub temperature: i8,
    /// 0.01 A.
    pub iq: i16,
    /// Output-shaft speed, 1 dps.
    pub speed: i16,
    /// Output-shaft angle, 1°.
    pub angle: i16,
}

/// The 0x9A reply.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status1 {
    /// °C.
    pub temperature: i8,
    /// The holding brake is released (1) or locked (0).
    pub brake_released: bool,
    /// 0.1 V.
    pub voltage: u16,
    /// errorState bits ([`ERROR_BITS`]).
    pub errors: u16,
}

/// A decoded V3 reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reply {
    /// 0xA1 or 0x9C (the command byte says which).
    Feedback(u8, Feedback),
    /// 0x92: output-shaft multi-turn angle, 0.01°.
    MultiTurnAngle(i32),
    Status1(Status1),
    /// 0xB5: the motor's model, ASCII in DATA[1..7].
    Model([u8; 7]),
    /// 0xB3's echo: the comm-loss timeout the motor took, ms (the manual's reply repeats the
    /// request's data).
    CommLoss(u32),
    /// 0x80, 0x81, 0x77, 0x78 and anything else the runtime only needs acknowledged.
    Echo(u8),
}

/// Which protocol a frame's id belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Protocol {
    /// A V3 reply from motor `id`.
    V3(u8),
    /// A frame on `0x140 + id`: a request, or an old-protocol (V1.6x) motor's reply.
    Old(u8),
    Other,
}

pub fn protocol_of(can_id: u16) -> Protocol {
    let in_range = |base: u16| {
        (base + 1..=base + MAX_ID as u16)
            .contains(&can_id)
            .then(|| (can_id - base) as u8)
    };
    if let Some(id) = in_range(REPLY_BASE) {
        Protocol::V3(id)
    } else if let Some(id) = in_range(REQUEST_BASE) {
        Protocol::Old(id)
    } else {
        Protocol::Other
    }
}

#[inline]
fn i16_at(d: &[u8; 8], k: usize) -> i16 {
    i16::from_le_bytes([d[k], d[k + 1]])
}

/// Decode a V3 reply: `None` unless the frame comes from `0x240 + id` with all 8 data bytes (a
/// shorter frame's missing bytes would read as zeros: an angle of 0°, no error bits).
pub fn decode(frame: &Frame) -> Option<(u8, Reply)> {
    let Protocol::V3(id) = protocol_of(frame.id) else {
        return None;
    };
    if frame.dlc != 8 {
        return None;
    }
    let d = &frame.data;
    let reply = match d[0] {
        CMD_TORQUE | CMD_STATUS2 => Reply::Feedback(
            d[0],
            Feedback {
                temperature: d[1] as i8,
                iq: i16_at(d, 2),
                speed: i16_at(d, 4),
                angle: i16_at(d, 6),
            },
        ),
        CMD_MULTI_TURN_ANGLE => Reply::MultiTurnAngle(i32::from_le_bytes([d[4], d[5], d[6], d[7]])),
        CMD_STATUS1 => Reply::Status1(Status1 {
            temperature: d[1] as i8,
            brake_released: d[3] == 1,
            voltage: u16::from_le_bytes([d[4], d[5]]),
            errors: u16::from_le_bytes([d[6], d[7]]),
        }),
        CMD_COMM_LOSS => Reply::CommLoss(comm_loss_of(d)),
        CMD_MODEL => {
            let mut m = [0u8; 7];
            m.copy_from_slice(&d[1..8]);
            Reply::Model(m)
        }
        c => Reply::Echo(c),
    };
    Some((id, reply))
}

/// Encode a reply (what a motor sends; used by the simulated motors and the tests).
pub fn encode_reply(bus: u8, id: u8, reply: &Reply) -> Frame {
    let mut data = [0u8; 8];
    match *reply {
        Reply::Feedback(cmd, fb) => {
            data[0] = cmd;
            data[1] = fb.temperature as u8;
            data[2..4].copy_from_slice(&fb.iq.to_le_bytes());
            data[4..6].copy_from_slice(&fb.speed.to_le_bytes());
            data[6..8].copy_from_slice(&fb.angle.to_le_bytes());
        }
        Reply::MultiTurnAngle(a) => {
            data[0] = CMD_MULTI_TURN_ANGLE;
            data[4..8].copy_from_slice(&a.to_le_bytes());
        }
        Reply::Status1(s) => {
            data[0] = CMD_STATUS1;
            data[1] = s.temperature as u8;
            data[3] = s.brake_released as u8;
            data[4..6].copy_from_slice(&s.voltage.to_le_bytes());
            data[6..8].copy_from_slice(&s.errors.to_le_bytes());
        }
        Reply::Model(m) => {
            data[0] = CMD_MODEL;
            data[1..8].copy_from_slice(&m);
        }
        Reply::CommLoss(ms) => {
            data[0] = CMD_COMM_LOSS;
            data[4..8].copy_from_slice(&ms.to_le_bytes());
        }
        Reply::Echo(c) => data[0] = c,
    }
    Frame {
        bus,
        id: REPLY_BASE + id as u16,
        dlc: 8,
        data,
    }
}

/// The 0xA1 current for a motor-side torque `torque` (N·m, output shaft) with the output-side
/// torque constant `kt` (N·m/A): rounded to 0.01 A and saturated to the i16 range.
pub fn current_for_torque(torque: f64, kt: f64) -> i16 {
    let raw = (torque / kt / CURRENT_LSB_A).round();
    if raw.is_nan() {
        0
    } else {
        raw.clamp(i16::MIN as f64, i16::MAX as f64) as i16
    }
}

/// [`current_for_torque`] that never exceeds `limit` (N·m) in magnitude: a torque at the limit
/// whose current rounds up is rounded toward zero instead.
pub fn current_within(torque: f64, kt: f64, limit: f64) -> i16 {
    let iq = current_for_torque(torque, kt);
    if torque_for_current(iq, kt).abs() <= limit {
        iq
    } else {
        let cap = (limit / kt / CURRENT_LSB_A)
            .floor()
            .clamp(0.0, i16::MAX as f64) as i16;
        if iq < 0 {
            -cap
        } else {
            cap
        }
    }
}

/// The data bytes of 0xB3's echo carry the timeout that the motor took (ms).
pub fn comm_loss_of(data: &[u8; 8]) -> u32 {
    u32::from_le_bytes([data[4], data[5], data[6], data[7]])
}

/// The output torque of a 0xA1 current (0.01 A) through `kt`.
pub fn torque_for_current(iq: i16, kt: f64) -> f64 {
    iq as f64 * CURRENT_LSB_A * kt
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u16, data: [u8; 8]) -> Frame {
        Frame {
            bus: 0,
            id,
            dlc: 8,
            data,
        }
    }

    #[test]
    fn torque_request_and_feedback_match_the_manual() {
        // M3 §2.17: 1 A is iq = 100 = 0x0064 in DATA[4..5].
        let f = torque_request(0, 1, 100);
        assert_eq!(f.id, 0x141);
        assert_eq!(f.data, [0xA1, 0, 0, 0, 0x64, 0, 0, 0]);
        // Reply A1 32 64 00 F4 01 2D 00: 50 °C, 1 A, 500 dps, 45°.
        let r = frame(0x241, [0xA1, 0x32, 0x64, 0x00, 0xF4, 0x01, 0x2D, 0x00]);
        let want = Feedback {
            temperature: 50,
            iq: 100,
            speed: 500,
            angle: 45,
        };
        assert_eq!(decode(&r), Some((1, Reply::Feedback(0xA1, want))));
        assert_eq!(encode_reply(0, 1, &Reply::Feedback(0xA1, want)), r);
        // Negative values are two's complement, little endian.
        let f = torque_request(0, 2, -100);
        assert_eq!(f.data, [0xA1, 0, 0, 0, 0x9C, 0xFF, 0, 0]);
        // 0x9C has the same layout.
        let r = frame(0x241, [0x9C, 0x32, 0x64, 0x00, 0xF4, 0x01, 0x2D, 0x00]);
        assert_eq!(decode(&r), Some((1, Reply::Feedback(0x9C, want))));
    }

    #[test]
    fn multi_turn_angle_and_status_match_the_manual() {
        assert_eq!(request(0, 1, 0x92).data, [0x92, 0, 0, 0, 0, 0, 0, 0]);
        // M3 §2.11: 92 00 00 00 A0 8C 00 00 = 36000 × 0.01° = 360°.
        let r = frame(0x241, [0x92, 0, 0, 0, 0xA0, 0x8C, 0, 0]);
        assert_eq!(decode(&r), Some((1, Reply::MultiTurnAngle(36000))));
        let r = frame(0x241, [0x92, 0, 0, 0, 0x60, 0x73, 0xFF, 0xFF]);
        assert_eq!(decode(&r), Some((1, Reply::MultiTurnAngle(-36000))));
        // M3 §2.12: 9A 32 00 01 E5 01 04 00 = 50 °C, brake released, 48.5 V, low voltage.
        let r = frame(0x241, [0x9A, 0x32, 0x00, 0x01, 0xE5, 0x01, 0x04, 0x00]);
        let s = Status1 {
            temperature: 50,
            brake_released: true,
            voltage: 485,
            errors: 0x0004,
        };
        assert_eq!(decode(&r), Some((1, Reply::Status1(s))));
        assert_eq!(encode_reply(0, 1, &Reply::Status1(s)), r);
        assert_eq!(error_names(0x0004), vec!["low voltage"]);
    }

    #[test]
    fn every_error_bit_is_named() {
        let all = ERROR_BITS.iter().fold(0, |a, (b, _)| a | b);
        assert_eq!(error_names(all).len(), 8);
        assert_eq!(error_names(0x315E).len(), 8);
        assert_eq!(error_names(0), Vec::<String>::new());
        assert_eq!(error_names(0x0001), vec!["unknown bits 0x0001"]);
    }

    #[test]
    fn the_other_commands() {
        for (cmd, b) in [(0x80u8, 0x80u8), (0x81, 0x81), (0x77, 0x77), (0x78, 0x78)] {
            assert_eq!(request(0, 3, cmd).data, [b, 0, 0, 0, 0, 0, 0, 0]);
            assert_eq!(request(0, 3, cmd).id, 0x143);
            let echo = frame(0x243, [b, 0, 0, 0, 0, 0, 0, 0]);
            assert_eq!(decode(&echo), Some((3, Reply::Echo(b))));
        }
        // 0xB5: the model string.
        let r = frame(0x241, [0xB5, b'X', b'8', b'-', b'V', b'2', 0, 0]);
        assert_eq!(decode(&r), Some((1, Reply::Model(*b"X8-V2\0\0"))));
        assert_eq!(encode_reply(0, 1, &Reply::Model(*b"X8-V2\0\0")), r);
        // 0xB3 with 50 ms: the u32 in DATA[4..7].
        assert_eq!(
            comm_loss_request(0, 1, 50).data,
            [0xB3, 0, 0, 0, 0x32, 0, 0, 0]
        );
        assert_eq!(comm_loss_request(0, 1, 0x01020304).data[4..], [4, 3, 2, 1]);
        // Its echo carries the value the motor took.
        let echo = frame(0x241, [0xB3, 0, 0, 0, 0x32, 0, 0, 0]);
        assert_eq!(decode(&echo), Some((1, Reply::CommLoss(50))));
        assert_eq!(encode_reply(0, 1, &Reply::CommLoss(50)), echo);
    }

    #[test]
    fn protocols_are_told_apart_by_the_reply_id() {
        assert_eq!(protocol_of(0x241), Protocol::V3(1));
        assert_eq!(protocol_of(0x260), Protocol::V3(32));
        assert_eq!(protocol_of(0x141), Protocol::Old(1));
        assert_eq!(protocol_of(0x240), Protocol::Other);
        assert_eq!(protocol_of(0x261), Protocol::Other);
        assert_eq!(protocol_of(0x280), Protocol::Other);
        // An old-protocol motor's reply is not decoded as V3.
        assert_eq!(decode(&frame(0x141, [0x9A, 0, 0, 0, 0, 0, 0, 0])), None);
    }

    #[test]
    fn current_quantisation() {
        // X8 1:9 V2: Kt 2.09 N·m/A, so one LSB is 0.0209 N·m at the joint.
        let kt = 2.09;
        assert_eq!(current_for_torque(2.09, kt), 100);
        assert_eq!(current_for_torque(0.0104, kt), 0);
        assert_eq!(current_for_torque(0.0105, kt), 1);
        assert_eq!(current_for_torque(-9.0, kt), -431);
        assert_eq!(current_for_torque(1e9, kt), i16::MAX);
        assert_eq!(current_for_torque(f64::NAN, kt), 0);
        assert!((torque_for_current(431, kt) - 9.0079).abs() < 1e-12);
        // 9 N·m rounds to 431 LSB = 9.0079 N·m: over a 9 N·m limit. Within it, 430.
        assert_eq!(current_within(9.0, kt, 9.0), 430);
        assert_eq!(current_within(-9.0, kt, 9.0), -430);
        assert_eq!(current_within(-50.0, kt, 9.0), -430);
        assert_eq!(current_within(1.0, kt, 9.0), current_for_torque(1.0, kt));
        for k in 0..2000 {
            let tau = -10.0 + k as f64 * 0.01;
            let lim = 3.3;
            let iq = current_within(tau.clamp(-lim, lim), kt, lim);
            assert!(torque_for_current(iq, kt).abs() <= lim, "{tau}");
        }
    }

    #[test]
    fn a_short_frame_is_not_decoded() {
        let mut r = frame(0x241, [0x9A, 0x32, 0, 1, 0xE5, 0x01, 0x04, 0x00]);
        assert!(decode(&r).is_some());
        r.dlc = 6; // the error bits would be missing
        assert_eq!(decode(&r), None);
        r.dlc = 0;
        assert_eq!(decode(&r), None);
    }
}
