//! Which requests go on the bus at each tick, and what that costs.
//!
//! Every tick each motor gets its torque command (0xA1, whose reply carries the current, the 1 dps
//! speed and the 1° angle). The fine angle (0x92, 0.01°) is polled every `fine_every` ticks per
//! motor, spread round-robin over the motors; the status (0x9A, the error bits) of one motor every
//! `status_every` ticks, round-robin, as a request of its own: a status read never takes a fine
//! poll's place (a schedule where it did left some motors without a fine angle for good, their
//! joint state only predicting). [`Schedule::prove`] checks, over the whole repeating pattern,
//! that every motor gets a fine angle at least every `fine_every` ticks and a status read at
//! least every `status_every · motors` ticks; a schedule that fails is refused. Each request has
//! one reply.
//!
//! A standard frame with 8 data bytes is 111 bits on the wire with its interframe space, and up to
//! 135 with worst-case bit stuffing (HARDWARE.md). The load of a bus is the bits of its busiest
//! tick (requests and replies) over the bits the bitrate carries in one tick; a schedule whose
//! worst case exceeds [`MAX_LOAD`] is refused.

/// Bits of a standard (11-bit id) data frame with `dlc` bytes, with the 3-bit interframe space:
/// `(nominal, worst case with stuffing)`.
pub fn frame_bits(dlc: usize) -> (usize, usize) {
    let nominal = 47 + 8 * dlc;
    // Stuffing applies to the 34 + 8·dlc bits from SOF to the CRC: at most one bit per 4 after
    // the first.
    let stuff = (34 + 8 * dlc - 1) / 4;
    (nominal, nominal + stuff)
}

/// The highest load the runtime accepts, as a fraction of the bitrate.
pub const MAX_LOAD: f64 = 0.8;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub rate_hz: f64,
    /// Poll each motor's fine angle every this many ticks (1 = every tick).
    pub fine_every: usize,
    /// Read one motor's status every this many ticks (round-robin over all motors).
    pub status_every: usize,
}

/// The load of one bus under a schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BusLoad {
    pub motors: usize,
    /// Frames (requests and replies) in the busiest tick.
    pub peak_frames: usize,
    /// Frames per second on average.
    pub frames_per_s: f64,
    /// Busiest tick's bits over the tick's capacity: nominal and worst-case stuffing.
    pub nominal: f64,
    pub worst: f64,
}

impl Schedule {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(format!("rate: must be > 0 Hz, got {}", self.rate_hz));
        }
        if self.fine_every == 0 || self.status_every == 0 {
            return Err("schedule: fine_every and status_every must be at least 1".into());
        }
        Ok(())
    }

    /// Poll motor `m`'s fine angle at tick `k`?
    #[inline]
    pub fn fine(&self, k: u64, m: usize, _n: usize) -> bool {
        (k + m as u64) % self.fine_every as u64 == 0
    }

    /// Read motor `m`'s status (of `n` motors) at tick `k`?
    #[inline]
    pub fn status(&self, k: u64, m: usize, n: usize) -> bool {
        let s = self.status_every as u64;
        k % s == 0 && (k / s) % n as u64 == m as u64
    }

    /// Requests to motor `m` at tick `k`, counting the torque command.
    fn requests(&self, k: u64, m: usize, n: usize) -> usize {
        1 + self.fine(k, m, n) as usize + self.status(k, m, n) as usize
    }

    /// The pattern repeats every lcm(fine_every, status_every · n) ticks.
    fn cycle(&self, n: usize) -> u64 {
        lcm(self.fine_every, self.status_every * n.max(1)).min(1 << 20) as u64
    }

    /// `Err` naming the motor unless, over two whole cycles of the pattern, every one of `n`
    /// motors gets a fine angle at least every `fine_every` ticks and a status read at least
    /// every `status_every · n` ticks.
    pub fn prove(&self, n: usize) -> Result<(), String> {
        self.validate()?;
        self.prove_rule(n, |k, m| self.fine(k, m, n), |k, m| self.status(k, m, n))
    }

    /// [`Schedule::prove`] for any polling rule (`fine(k, m)`, `status(k, m)`).
    fn prove_rule(
        &self,
        n: usize,
        fine: impl Fn(u64, usize) -> bool,
        status: impl Fn(u64, usize) -> bool,
    ) -> Result<(), String> {
        let cycle = self.cycle(n);
        let bounds = [
            self.fine_every as u64,
            (self.status_every * n.max(1)) as u64,
        ];
        let what = ["a fine angle (0x92)", "a status read (0x9A)"];
        for m in 0..n {
            for (kind, polled) in [&fine as &dyn Fn(u64, usize) -> bool, &status]
                .into_iter()
                .enumerate()
            {
                // The longest wait, counting from the start of the session.
                let (mut last, mut gap) = (0u64, 0u64);
                for k in 0..2 * cycle {
                    if polled(k, m) {
                        gap = gap.max(k - last);
                        last = k;
                    }
                }
                gap = gap.max(2 * cycle - last);
                if gap > bounds[kind] {
                    return Err(format!(
                        "schedule: motor {} would go {} without {} (fine_every = {}, \
                         status_every = {}: at most {} ticks allowed)",
                        m + 1,
                        if gap >= 2 * cycle {
                            "all session".to_string()
                        } else {
                            format!("{gap} ticks")
                        },
                        what[kind],
                        self.fine_every,
                        self.status_every,
                        bounds[kind]
                    ));
                }
            }
        }
        Ok(())
    }

    /// The load of each bus, for motors on the buses `bus_of[m]` and a bitrate per bus.
    pub fn load(&self, bus_of: &[u8], bitrates: &[f64]) -> Vec<BusLoad> {
        let n = bus_of.len();
        let cycle = self.cycle(n);
        let (nom, worst) = frame_bits(8);
        (0..bitrates.len())
            .map(|b| {
                let mine: Vec<usize> = (0..n).filter(|&m| bus_of[m] as usize == b).collect();
                let (mut peak, mut total) = (0, 0);
                for k in 0..cycle {
                    let f: usize = mine.iter().map(|&m| 2 * self.requests(k, m, n)).sum();
                    peak = peak.max(f);
                    total += f;
                }
                let capacity = bitrates[b] / self.rate_hz;
                BusLoad {
                    motors: mine.len(),
                    peak_frames: peak,
                    frames_per_s: total as f64 / cycle as f64 * self.rate_hz,
                    nominal: (peak * nom) as f64 / capacity,
                    worst: (peak * worst) as f64 / capacity,
                }
            })
            .collect()
    }

    /// `Err` naming the numbers when a bus's worst-case load exceeds [`MAX_LOAD`].
    pub fn check(&self, bus_of: &[u8], bitrates: &[f64]) -> Result<Vec<BusLoad>, String> {
        self.prove(bus_of.len())?;
        let loads = self.load(bus_of, bitrates);
        for (b, l) in loads.iter().enumerate() {
            if l.worst > MAX_LOAD {
                return Err(format!(
                    "bus {b}: {} motors at {} Hz need {} frames in a tick ({} requests and their \
                     replies), {:.0} % of {:.0} kbit/s with worst-case bit stuffing ({:.0} % \
                     nominal); the limit is {:.0} %: lower the rate, poll fine angles less often \
                     (fine_every), or split the motors over more buses",
                    l.motors,
                    self.rate_hz,
                    l.peak_frames,
                    l.peak_frames / 2,
                    100.0 * l.worst,
                    bitrates[b] / 1e3,
                    100.0 * l.nominal,
                    100.0 * MAX_LOAD
                ));
            }
        }
        Ok(loads)
    }
}

fn lcm(a: usize, b: usize) -> usize {
    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }
    a / gcd(a, b) * b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_bits_match_the_hardware_notes() {
        assert_eq!(frame_bits(8), (111, 135));
    }

    #[test]
    fn the_hardware_notes_arithmetic() {
        let four = [0u8; 4];
        let mbit = [1e6];
        // 4 × (0xA1 + reply) at 1 kHz: 89–108 %.
        let s = Schedule {
            rate_hz: 1000.0,
            fine_every: 100_000,
            status_every: 100_000,
        };
        let l = s.load(&four, &mbit)[0];
        assert!(l.frames_per_s > 7999.0 && l.frames_per_s < 8001.0);
        // At 500 Hz with 0x92 for every motor: the same 89–108 %; refused.
        let s = Schedule {
            rate_hz: 500.0,
            fine_every: 1,
            status_every: 100_000,
        };
        let l = s.load(&four, &mbit)[0];
        assert!((l.frames_per_s - 8000.0).abs() < 1.0, "{l:?}");
        assert!(s.check(&four, &mbit).is_err());
        // The default: 250 Hz, a fine angle for every motor every tick, one status read every
        // 4 ticks on top: 18 frames in the busiest tick, 61 % worst case.
        let d = Schedule {
            rate_hz: 250.0,
            fine_every: 1,
            status_every: 4,
        };
        let l = d.check(&four, &mbit).unwrap()[0];
        assert_eq!(l.peak_frames, 18);
        assert!((l.worst - 18.0 * 135.0 / 4000.0).abs() < 1e-12, "{l:?}");
        // Two buses: two motors each.
        let l = d.check(&[0, 0, 1, 1], &[1e6, 1e6]).unwrap();
        assert_eq!((l[0].peak_frames, l[1].peak_frames), (10, 10));
        // One motor a bus: 0xA1, 0x92 and now and then 0x9A, 6 frames in the busiest tick: 41 %
        // at 500 Hz, 81 % at 1 kHz (refused).
        let k = Schedule {
            rate_hz: 500.0,
            ..d
        };
        let l = k.check(&[0, 1, 2, 3], &[1e6; 4]).unwrap();
        assert!(l.iter().all(|b| b.peak_frames == 6));
        let k = Schedule {
            rate_hz: 1000.0,
            ..d
        };
        assert!(k.check(&[0, 1, 2, 3], &[1e6; 4]).is_err());
    }

    #[test]
    fn round_robin_covers_every_motor() {
        // status_every = 1, fine_every = 4: the schedule that used to leave motors 1 and 3
        // without a single fine angle (the status read took its place every time).
        for (fine_every, status_every) in [(4, 1), (4, 2), (1, 4), (2, 2), (3, 1), (1, 1)] {
            let s = Schedule {
                rate_hz: 250.0,
                fine_every,
                status_every,
            };
            s.prove(4).unwrap();
            for m in 0..4 {
                let fine: Vec<u64> = (0..400).filter(|&k| s.fine(k, m, 4)).collect();
                assert!(fine[0] < fine_every as u64, "motor {m}");
                assert!(fine.windows(2).all(|w| w[1] - w[0] <= fine_every as u64));
                let status = (0..400).filter(|&k| s.status(k, m, 4)).count();
                assert!(status >= 400 / (4 * status_every) - 1, "{m}: {status}");
            }
        }
    }

    #[test]
    fn a_schedule_that_starves_a_motor_is_refused() {
        // The old rule, where a status read displaced the fine poll, fails the proof.
        let s = Schedule {
            rate_hz: 250.0,
            fine_every: 4,
            status_every: 1,
        };
        let old = |k: u64, m: usize| (k + m as u64) % 4 == 0 && !s.status(k, m, 4);
        let e = s.prove_rule(4, old, |k, m| s.status(k, m, 4)).unwrap_err();
        assert!(
            e.contains("motor 1 would go all session without a fine angle"),
            "{e}"
        );
        let zero = Schedule {
            rate_hz: 250.0,
            fine_every: 0,
            status_every: 1,
        };
        assert!(zero.prove(4).is_err());
    }
}
