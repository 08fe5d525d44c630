//! The rig's `[safety]` settings: their defaults and bounds, in one table ([`SETTINGS`]) that
//! the rig file's schema in Python is built from, and the bounds in ticks of the rate in use.

/// One `[safety]` setting as the rig file writes it: its name, unit, default and bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting {
    pub name: &'static str,
    pub unit: &'static str,
    pub default: f64,
    pub lo: f64,
    /// Whether `lo` itself is allowed (else the value must exceed it).
    pub lo_inclusive: bool,
    pub hi: f64,
    pub hi_inclusive: bool,
    /// A whole number (ticks, milliseconds).
    pub integer: bool,
    /// Also bounded in ticks of the rate in use ([`SafetyConfig::validate_rate`]).
    pub per_tick: bool,
    /// Why the bound is there, for the error message.
    pub why: &'static str,
}

const fn setting(
    name: &'static str,
    unit: &'static str,
    default: f64,
    (lo, lo_inclusive): (f64, bool),
    (hi, hi_inclusive): (f64, bool),
    integer: bool,
    why: &'static str,
) -> Setting {
    let per_tick = matches!(
        name.as_bytes(),
        b"watchdog_ms" | b"comm_loss_ms" | b"torque_slew_ms" | b"overrun_streak"
    );
    Setting {
        name,
        unit,
        default,
        lo,
        lo_inclusive,
        hi,
        hi_inclusive,
        integer,
        per_tick,
        why,
    }
}

/// Every numeric `[safety]` setting, its default and its bounds (docs/runtime.md §3), in the
/// rig file's units. The bounds that depend on the rate are [`SafetyConfig::validate_rate`]'s.
pub const SETTINGS: [Setting; 11] = [
    setting(
        "watchdog_ms",
        "ms",
        20.0,
        (0.0, false),
        (200.0, true),
        false,
        "a motor silent this long is lost",
    ),
    setting(
        "comm_loss_ms",
        "ms",
        50.0,
        (1.0, true),
        (200.0, true),
        true,
        "0 would let a motor keep its torque when the host dies",
    ),
    setting(
        "stop_ramp_s",
        "s",
        1.0,
        (0.0, false),
        (5.0, true),
        false,
        "the torque fades out over this at the rest pose",
    ),
    setting(
        "soft_margin_deg",
        "deg",
        5.0,
        (0.0, true),
        (45.0, false),
        false,
        "the soft limits sit this far inside the hard ones",
    ),
    setting(
        "max_following_error_deg",
        "deg",
        15.0,
        (0.0, false),
        (45.0, true),
        false,
        "a joint this far from its reference is stopped (lowered)",
    ),
    setting(
        "overrun_streak",
        "ticks",
        25.0,
        (1.0, true),
        (1e9, true),
        true,
        "this many missed deadlines in a row stop the session",
    ),
    setting(
        "hold_kp",
        "N*m/rad",
        20.0,
        (0.0, true),
        (500.0, true),
        false,
        "the controlled stop's stiffness",
    ),
    setting(
        "hold_kd",
        "N*m*s/rad",
        2.0,
        (0.0, true),
        (50.0, true),
        false,
        "the controlled stop's damping",
    ),
    setting(
        "lower_speed_dps",
        "deg/s",
        15.0,
        (1.0, true),
        (30.0, true),
        false,
        "below 1 deg/s a stop lasts hours; above 30 it is no slow lowering",
    ),
    setting(
        "torque_slew_ms",
        "ms",
        50.0,
        (0.0, false),
        (1000.0, true),
        false,
        "from zero to the rated torque takes at least this",
    ),
    setting(
        "hold_max_s",
        "s",
        60.0,
        (5.0, true),
        (600.0, true),
        false,
        "a limb that cannot be lowered is held this long for the operator, then released slowly",
    ),
];

impl Setting {
    pub fn by_name(name: &str) -> Option<&'static Setting> {
        SETTINGS.iter().find(|s| s.name == name)
    }

    /// The range in words: `(0, 30]`, `[1, 200]`, `>= 1`.
    pub fn range(&self) -> String {
        let open = if self.lo_inclusive { '[' } else { '(' };
        if self.hi >= 1e9 {
            return format!("{} {}", if self.lo_inclusive { ">=" } else { ">" }, self.lo);
        }
        let close = if self.hi_inclusive { ']' } else { ')' };
        format!("{open}{}, {}{close}", self.lo, self.hi)
    }

    /// `Ok` if `v` (in the rig file's unit) is within the bounds, else one line naming the
    /// setting, the range, its reason and the value.
    pub fn check(&self, v: f64) -> Result<(), String> {
        let above = if self.lo_inclusive {
            v >= self.lo
        } else {
            v > self.lo
        };
        let below = if self.hi_inclusive {
            v <= self.hi
        } else {
            v < self.hi
        };
        let whole = !self.integer || v.fract() == 0.0;
        if v.is_finite() && above && below && whole {
            return Ok(());
        }
        Err(format!(
            "safety.{}: must be {}{} {} ({}), got {v}",
            self.name,
            if self.integer {
                "a whole number in "
            } else {
                "in "
            },
            self.range(),
            self.unit,
            self.why
        ))
    }
}

fn default_of(name: &str) -> f64 {
    Setting::by_name(name).map_or(f64::NAN, |s| s.default)
}

/// The rig's `[safety]` settings, resolved to SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyConfig {
    /// A motor that has not answered a request for this long is lost (s).
    pub watchdog_s: f64,
    /// Written to every motor with 0xB3 at start (ms).
    pub comm_loss_ms: u32,
    /// The controlled stop ramps the torque to zero over this time (s).
    pub stop_ramp_s: f64,
    /// The soft position limits sit this far inside the (hard) limits (rad).
    pub soft_margin: f64,
    /// A following error `|q − q_d|` beyond this stops the session (rad).
    pub max_following_error: f64,
    /// This many missed deadlines in a row is category 1.
    pub overrun_streak: u32,
    /// Stiffness (N·m/rad) and damping (N·m·s/rad) of the controlled stop's position law.
    pub hold_kp: f64,
    pub hold_kd: f64,
    /// The controlled stop lowers the limb to this pose (rad, per joint; empty: the zero pose
    /// moved inside the soft limits).
    pub rest_pose: Vec<f64>,
    /// The controlled stop moves no joint faster than this (rad/s).
    pub lower_speed: f64,
    /// The slew limit takes this long from zero to the rated torque (s).
    pub torque_slew_s: f64,
    /// A limb that cannot be lowered is held this long (s) for the operator to decide, then
    /// its torque fades out.
    pub hold_max_s: f64,
}

impl SafetyConfig {
    /// The rig file's defaults ([`SETTINGS`]).
    pub fn defaults() -> SafetyConfig {
        SafetyConfig {
            watchdog_s: default_of("watchdog_ms") * 1e-3,
            comm_loss_ms: default_of("comm_loss_ms") as u32,
            stop_ramp_s: default_of("stop_ramp_s"),
            soft_margin: default_of("soft_margin_deg").to_radians(),
            max_following_error: default_of("max_following_error_deg").to_radians(),
            overrun_streak: default_of("overrun_streak") as u32,
            hold_kp: default_of("hold_kp"),
            hold_kd: default_of("hold_kd"),
            rest_pose: Vec::new(),
            lower_speed: default_of("lower_speed_dps").to_radians(),
            torque_slew_s: default_of("torque_slew_ms") * 1e-3,
            hold_max_s: default_of("hold_max_s"),
        }
    }

    /// Each setting in the rig file's units, by [`SETTINGS`]' names.
    pub fn in_rig_units(&self) -> [(&'static str, f64); 11] {
        // Unit conversions round-trip to the decimal the rig file wrote (5° → rad → 5°).
        let unit = |x: f64| (x * 1e9).round() / 1e9;
        [
            ("watchdog_ms", unit(self.watchdog_s * 1e3)),
            ("comm_loss_ms", self.comm_loss_ms as f64),
            ("stop_ramp_s", self.stop_ramp_s),
            ("soft_margin_deg", unit(self.soft_margin.to_degrees())),
            (
                "max_following_error_deg",
                unit(self.max_following_error.to_degrees()),
            ),
            ("overrun_streak", self.overrun_streak as f64),
            ("hold_kp", self.hold_kp),
            ("hold_kd", self.hold_kd),
            ("lower_speed_dps", unit(self.lower_speed.to_degrees())),
            ("torque_slew_ms", unit(self.torque_slew_s * 1e3)),
            ("hold_max_s", self.hold_max_s),
        ]
    }

    /// The bounds that do not depend on the rate ([`SETTINGS`]), and between settings.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in self.in_rig_units() {
            if let Some(s) = Setting::by_name(name) {
                s.check(v)?;
            }
        }
        if self.watchdog_s * 1e3 >= self.comm_loss_ms as f64 {
            return Err(format!(
                "safety.watchdog_ms: must be below comm_loss_ms ({} ms), got {}",
                self.comm_loss_ms,
                self.watchdog_s * 1e3
            ));
        }
        if self.rest_pose.iter().any(|v| !v.is_finite()) {
            return Err("safety.rest_pose_deg: must be finite".into());
        }
        Ok(())
    }

    /// The bounds in ticks at `rate_hz`.
    pub fn validate_rate(&self, rate_hz: f64) -> Result<(), String> {
        let tick_ms = 1e3 / rate_hz;
        if (self.comm_loss_ms as f64) < 3.0 * tick_ms {
            return Err(format!(
                "safety.comm_loss_ms: must be at least 3 ticks ({:.1} ms at {rate_hz} Hz), got {}",
                3.0 * tick_ms,
                self.comm_loss_ms
            ));
        }
        if self.watchdog_s * 1e3 < 2.0 * tick_ms - 1e-9 {
            return Err(format!(
                "safety.watchdog_ms: must be at least 2 ticks ({:.1} ms at {rate_hz} Hz), got {}",
                2.0 * tick_ms,
                self.watchdog_s * 1e3
            ));
        }
        if self.torque_slew_s * 1e3 < 2.0 * tick_ms - 1e-9 {
            return Err(format!(
                "safety.torque_slew_ms: must be at least 2 ticks ({:.1} ms at {rate_hz} Hz)",
                2.0 * tick_ms
            ));
        }
        if self.overrun_streak as f64 > 0.5 * rate_hz {
            return Err(format!(
                "safety.overrun_streak: at most half a second of ticks ({} at {rate_hz} Hz), got {}",
                (0.5 * rate_hz).floor(),
                self.overrun_streak
            ));
        }
        Ok(())
    }
}
