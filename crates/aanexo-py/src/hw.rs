//! Bindings of aanexo-core's `hw`: the runtime tick, simulated motors, lock-step runs, the RMD
//! codec, the bus schedule and the supervisor's start checks.
//!
//! Frames cross as packed records of 12 bytes (`<HBB8s`: CAN id, bus index, DLC, 8 data bytes),
//! so a tick's frames are one `bytes` each way. Settings cross by name: a motor, the safety
//! settings and the schedule are each a mapping whose keys are the Rust fields' names (a key
//! missing or of the wrong type is a `TypeError`/`KeyError` naming it).

use super::control::{sample_rows, HumanArgs, PersonArgs};
use super::law::Law;
use super::vector;
use super::{DisturbanceArgs, PyController, PyModel};
use aanexo_core::hw::rmd::{self, Reply};
use aanexo_core::hw::runtime::row_names;
use aanexo_core::hw::supervisor::{
    self, exit_status, hazards, start_problems, Notice, Probe, Setting, SETTINGS,
};
use aanexo_core::hw::{
    lockstep, Cause, Frame, MotorConfig, MotorFault, Push, Runtime, RuntimeConfig, SafetyConfig,
    Schedule, SimMotors, State,
};
use aanexo_core::model::Limits;
use aanexo_core::sim::Plant;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyDict};

const RECORD: usize = 12;
const MAX_FRAMES: usize = 256;

fn unpack(buf: &[u8], n: usize, out: &mut Vec<Frame>) -> PyResult<()> {
    if buf.len() < n * RECORD {
        return Err(PyValueError::new_err(format!(
            "frames: {n} records need {} bytes, got {}",
            n * RECORD,
            buf.len()
        )));
    }
    out.clear();
    for r in buf[..n * RECORD].chunks_exact(RECORD) {
        let mut data = [0u8; 8];
        data.copy_from_slice(&r[4..12]);
        out.push(Frame {
            id: u16::from_le_bytes([r[0], r[1]]),
            bus: r[2],
            dlc: r[3],
            data,
        });
    }
    Ok(())
}

fn pack<'py>(py: Python<'py>, frames: &[Frame]) -> Bound<'py, PyBytes> {
    PyBytes::new_with(py, frames.len() * RECORD, |b| {
        for (r, f) in b.chunks_exact_mut(RECORD).zip(frames) {
            r[0..2].copy_from_slice(&f.id.to_le_bytes());
            r[2] = f.bus;
            r[3] = f.dlc;
            r[4..12].copy_from_slice(&f.data);
        }
        Ok(())
    })
    .expect("bytes")
}

/// One motor of the rig, by name (`Motor.as_config()` in Python): joint and bus 0-based.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct MotorArgs {
    joint: usize,
    can_id: u8,
    bus: u8,
    kt: f64,
    rated_torque: f64,
    direction: f64,
    zero_deg: f64,
    brake: bool,
}

impl From<MotorArgs> for MotorConfig {
    fn from(m: MotorArgs) -> MotorConfig {
        MotorConfig {
            joint: m.joint,
            can_id: m.can_id,
            bus: m.bus,
            kt: m.kt,
            rated_torque: m.rated_torque,
            direction: m.direction,
            zero_deg: m.zero_deg,
            brake: m.brake,
        }
    }
}

/// The safety settings in SI units, by name (`Rig.safety_config()` in Python).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct SafetyArgs {
    watchdog_s: f64,
    comm_loss_ms: u32,
    stop_ramp_s: f64,
    soft_margin: f64,
    max_following_error: f64,
    overrun_streak: u32,
    hold_kp: f64,
    hold_kd: f64,
    lower_speed: f64,
    rest_pose: Vec<f64>,
    torque_slew_s: f64,
    hold_max_s: f64,
}

impl From<SafetyArgs> for SafetyConfig {
    fn from(s: SafetyArgs) -> SafetyConfig {
        SafetyConfig {
            watchdog_s: s.watchdog_s,
            comm_loss_ms: s.comm_loss_ms,
            stop_ramp_s: s.stop_ramp_s,
            soft_margin: s.soft_margin,
            max_following_error: s.max_following_error,
            overrun_streak: s.overrun_streak,
            hold_kp: s.hold_kp,
            hold_kd: s.hold_kd,
            rest_pose: s.rest_pose,
            lower_speed: s.lower_speed,
            torque_slew_s: s.torque_slew_s,
            hold_max_s: s.hold_max_s,
        }
    }
}

/// The bus schedule, by name.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct ScheduleArgs {
    rate_hz: f64,
    fine_every: usize,
    status_every: usize,
}

/// `(old_protocol, (temperature, brake_released, voltage 0.1 V, errors) or None, angle or None)`.
type ProbeTuple = (bool, Option<(i8, bool, u16, u16)>, Option<i32>);
/// `(motors, peak_frames, frames_per_s, nominal, worst)`.
type LoadTuple = (usize, usize, f64, f64, f64);
/// `(lower, upper, velocity, effort)` of a joint: rad, rad/s, N·m.
type LimitTuple = (f64, f64, f64, f64);

fn motor_configs(v: Vec<MotorArgs>) -> Vec<MotorConfig> {
    v.into_iter().map(MotorConfig::from).collect()
}

fn cause_tuple(c: Cause) -> (u32, i64, u8, String) {
    let (code, index) = c.code();
    (code, index, c.category(), c.describe())
}

/// The runtime's numeric core (aanexo-core `hw::Runtime`).
#[pyclass(module = "aanexo._core", name = "Runtime")]
pub struct PyRuntime {
    pub(crate) inner: Runtime<Law>,
    pub(crate) rx: Vec<Frame>,
}

#[pymethods]
impl PyRuntime {
    /// `motors`: one mapping per motor (joint, can_id, bus, kt, rated_torque, direction,
    /// zero_deg, brake); `safety`: a mapping of [`SafetyConfig`]'s fields; `schedule`: rate_hz,
    /// fine_every, status_every; `limits`: per joint `(lower, upper, velocity, effort)` in force
    /// (the model's and the subject's), or None for the model's.
    #[new]
    #[pyo3(signature = (controller, *, motors, n_buses, safety, schedule, velocity_bandwidth_hz, limits = None))]
    fn new(
        controller: PyRef<'_, PyController>,
        motors: Vec<MotorArgs>,
        n_buses: usize,
        safety: SafetyArgs,
        schedule: ScheduleArgs,
        velocity_bandwidth_hz: f64,
        limits: Option<Vec<LimitTuple>>,
    ) -> PyResult<Self> {
        let cfg = RuntimeConfig {
            motors: motor_configs(motors),
            n_buses,
            safety: safety.into(),
            schedule: Schedule {
                rate_hz: schedule.rate_hz,
                fine_every: schedule.fine_every,
                status_every: schedule.status_every,
            },
            velocity_bandwidth_hz,
            limits: limits.map(|v| {
                v.into_iter()
                    .map(|(lower, upper, velocity, effort)| Limits {
                        lower,
                        upper,
                        velocity,
                        effort,
                    })
                    .collect()
            }),
        };
        let inner = Runtime::new(controller.inner.clone(), cfg).map_err(PyValueError::new_err)?;
        Ok(PyRuntime {
            inner,
            rx: Vec::with_capacity(MAX_FRAMES),
        })
    }

    /// Begin at the measured pose `q0` with the lead-in's `v_max` and `a_max` (per joint,
    /// arrays); returns the lead-in's duration (s).
    fn start(
        &mut self,
        q0: &Bound<'_, PyAny>,
        v_max: &Bound<'_, PyAny>,
        a_max: &Bound<'_, PyAny>,
        duration: f64,
    ) -> PyResult<f64> {
        let n = self.inner.dof();
        let (q0, v, a) = (
            vector(q0, "q0", n)?,
            vector(v_max, "v_max", n)?,
            vector(a_max, "a_max", n)?,
        );
        self.inner
            .start(q0.slice(), v.slice(), a.slice(), duration)
            .map_err(PyValueError::new_err)
    }

    #[allow(clippy::too_many_arguments)]
    /// One tick at schedule time `t`, begun at `now` (monotonic s, the clock `arm` was given):
    /// `rx` holds `n_rx` packed frames; `emg` the sEMG samples that arrived and `emg_t` their
    /// time stamps (or nothing); `row` (float64, the row's width) is filled with the log row.
    /// Returns the frames to send, packed.
    fn tick<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        now: f64,
        rx: &Bound<'py, PyByteArray>,
        n_rx: usize,
        emg: &Bound<'py, PyArray1<f64>>,
        emg_t: &Bound<'py, PyArray1<f64>>,
        late: bool,
        row: &Bound<'py, PyArray1<f64>>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        // SAFETY: the GIL is held and no Python code runs while the bytes are read.
        unpack(unsafe { rx.as_bytes() }, n_rx, &mut self.rx)?;
        let width = self.inner.row().len();
        if row.len() != width {
            return Err(PyValueError::new_err(format!(
                "row: expected {width} values, got {}",
                row.len()
            )));
        }
        let emg = emg.readonly();
        let samples = emg
            .as_slice()
            .map_err(|_| PyValueError::new_err("emg: must be contiguous"))?;
        let emg_t = emg_t.readonly();
        let times = emg_t
            .as_slice()
            .map_err(|_| PyValueError::new_err("emg_t: must be contiguous"))?;
        let width = self.inner.emg_channels();
        if samples.len() % width != 0 {
            return Err(PyValueError::new_err(format!(
                "emg: {} values are not whole samples of {width} channels",
                samples.len()
            )));
        }
        if !times.is_empty() && times.len() != samples.len() / width {
            return Err(PyValueError::new_err(format!(
                "emg_t: {} time stamps for {} samples",
                times.len(),
                samples.len() / width
            )));
        }
        let tx = self.inner.tick_at(t, now, &self.rx, samples, times, late);
        let out = pack(py, tx);
        let mut row = row.readwrite();
        row.as_slice_mut()
            .map_err(|_| PyValueError::new_err("row: must be contiguous"))?
            .copy_from_slice(self.inner.row());
        Ok(out)
    }

    /// The joint pose (rad) of the motors' angles (degrees, in the rig's motor order).
    fn joint_pose(&self, motor_deg: Vec<f64>) -> Vec<f64> {
        self.inner.joint_pose(&motor_deg)
    }

    /// Fault injection (tests, demos): from `t` on the controller's torque is NaN.
    fn inject_nan_torque_at(&mut self, t: f64) {
        self.inner.inject_nan_torque_at(t)
    }

    /// Ask for a stop at the next tick: 2 = user (Ctrl-C, q), 3 = a termination signal (with
    /// its number as `index`: 15 SIGTERM, 1 SIGHUP, 3 SIGQUIT), 7 = the log cannot be written,
    /// 15 = exception.
    #[pyo3(signature = (code, index = -1))]
    fn request_stop(&mut self, code: u32, index: i64) -> PyResult<()> {
        let cause = Cause::from_code(code, index)
            .filter(|c| {
                matches!(
                    c,
                    Cause::UserStop | Cause::Terminate(_) | Cause::LogFailure | Cause::Exception
                )
            })
            .ok_or_else(|| PyValueError::new_err(format!("request_stop: bad cause {code}")))?;
        self.inner.request_stop(cause);
        Ok(())
    }

    /// The operator lowers a held limb again (at the next tick; only a held limb).
    fn operator_lower(&mut self) {
        self.inner.operator_lower();
    }

    /// The operator releases the limb, confirmed: its torque fades out where it is (at the
    /// next tick; only during a controlled stop).
    fn operator_release(&mut self) {
        self.inner.operator_release();
    }

    /// What the controlled stop told the operator, in words: the log row's `notice` and
    /// `notice_index` (the numbers in force now).
    fn notice_text(&self, code: u32, index: i64) -> PyResult<String> {
        let n = Notice::from_code(code, index)
            .ok_or_else(|| PyValueError::new_err(format!("notice_text: no notice {code}")))?;
        Ok(self.inner.supervisor().describe_notice(n))
    }

    /// The exit status of the session as it stopped, `unconfirmed` when a motor did not
    /// confirm its shutdown.
    fn exit_status(&self, unconfirmed: bool) -> u8 {
        exit_status(self.inner.cause(), self.inner.torque_sent(), unconfirmed)
    }

    /// The controlled stop's phase: "lower", "ramp", "hold", "release", or None.
    #[getter]
    fn phase(&self) -> Option<&'static str> {
        self.inner.supervisor().phase().map(|p| p.name())
    }

    /// The comm-loss timeout (0xB3) for every motor, packed, to be sent now (`now` on the
    /// loop's monotonic clock), immediately before the first tick.
    fn arm<'py>(&mut self, py: Python<'py>, now: f64) -> Bound<'py, PyBytes> {
        pack(py, &self.inner.arm(now))
    }

    /// Read the 0xB3 echoes among `n_rx` packed frames; one line per motor still unconfirmed.
    fn confirm_comm_loss(
        &mut self,
        rx: &Bound<'_, PyByteArray>,
        n_rx: usize,
    ) -> PyResult<Vec<String>> {
        let mut frames = Vec::with_capacity(n_rx);
        // SAFETY: the GIL is held and no Python code runs while the bytes are read.
        unpack(unsafe { rx.as_bytes() }, n_rx, &mut frames)?;
        Ok(self.inner.confirm_comm_loss(&frames))
    }

    /// The latest `now` (the loop's clock) by which the last tick's frames must be sent.
    #[getter]
    fn send_by(&self) -> f64 {
        self.inner.send_by()
    }

    /// The last tick's frames went out at `now` (the loop's clock): the host-stall check counts
    /// from then.
    fn sent_at(&mut self, now: f64) {
        self.inner.sent_at(now)
    }

    /// The host stalled after the tick began: category 0; the frames to send instead, packed.
    fn host_stalled<'py>(&mut self, py: Python<'py>, now: f64) -> Bound<'py, PyBytes> {
        pack(py, &self.inner.host_stalled(now))
    }

    /// Whether any torque command has gone out.
    #[getter]
    fn torque_sent(&self) -> bool {
        self.inner.torque_sent()
    }

    /// The rest pose the controlled stop lowers the limb to (rad, per joint).
    #[getter]
    fn rest_pose(&self) -> Vec<f64> {
        self.inner.supervisor().rest_pose().to_vec()
    }

    /// The joint limits in force, per joint `(lower, upper, velocity, effort)`, and the torque
    /// limits (N·m, the lower of the joint's effort and the motor's rated torque).
    #[getter]
    fn limits(&self) -> Vec<LimitTuple> {
        self.inner
            .supervisor()
            .limits()
            .iter()
            .map(|l| (l.lower, l.upper, l.velocity, l.effort))
            .collect()
    }

    #[getter]
    fn torque_limits(&self) -> Vec<f64> {
        self.inner.supervisor().torque_limits().to_vec()
    }

    /// "enable", "run", "stopping" or "off".
    #[getter]
    fn state(&self) -> &'static str {
        state_name(self.inner.state())
    }

    /// `(code, index, category, text)` of the stop (code 0 while running).
    #[getter]
    fn cause(&self) -> (u32, i64, u8, String) {
        cause_tuple(self.inner.cause())
    }

    /// The control law's name.
    #[getter]
    fn law(&self) -> String {
        use aanexo_core::control::ControlLaw;
        self.inner.controller().law().name().to_string()
    }

    /// What ended the law, `(tick, t, what)`, or None: it raised, returned NaN or the wrong
    /// shape, or went over its budget.
    #[getter]
    fn law_fault(&self) -> Option<(u64, f64, String)> {
        self.inner
            .controller()
            .law_fault()
            .map(|f| (f.tick, f.t, f.what.clone()))
    }

    /// The law's own compute time per tick, s: `{"count", "p50", "p99", "max"}`, or None when
    /// it is not timed.
    #[getter]
    fn law_timing<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(t) = self.inner.controller().law_timing() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("count", t.count())?;
        d.set_item("p50", t.quantile(0.5))?;
        d.set_item("p99", t.quantile(0.99))?;
        d.set_item("max", t.max_s())?;
        Ok(Some(d))
    }

    /// Time the law at every tick, and, with `budget_s`, end it when it goes over it
    /// (aanexo-core `Controller::set_law_budget`).
    #[pyo3(signature = (budget_s = None))]
    fn time_law(&mut self, budget_s: Option<f64>) -> PyResult<()> {
        let c = self.inner.controller_mut();
        c.time_law(true);
        c.set_law_budget(budget_s).map_err(PyValueError::new_err)
    }

    #[getter]
    fn end_time(&self) -> f64 {
        self.inner.end_time()
    }

    #[getter]
    fn width(&self) -> usize {
        self.inner.row().len()
    }

    fn shutdown_frames<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        pack(py, &self.inner.shutdown_frames())
    }

    /// The supervisor's start checks: `probes[m] = (old_protocol, status, angle)` with `status =
    /// (temperature, brake_released, voltage, errors)` or None, `angle` (0.01°) or None.
    fn start_problems(&self, probes: Vec<ProbeTuple>) -> Vec<String> {
        let motors = &self.inner.config().motors;
        let limits = self.inner.supervisor().limits();
        let probes: Vec<Probe> = probes
            .into_iter()
            .map(|(old, s, a)| Probe {
                old_protocol: old,
                status: s.map(
                    |(temperature, brake_released, voltage, errors)| rmd::Status1 {
                        temperature,
                        brake_released,
                        voltage,
                        errors,
                    },
                ),
                angle: a,
            })
            .collect();
        start_problems(motors, limits, &probes)
    }
}

fn state_name(s: State) -> &'static str {
    match s {
        State::Enable => "enable",
        State::Run => "run",
        State::Stopping => "stopping",
        State::Off => "off",
    }
}

/// Simulated RMD-X8 motors on the engine's plant (aanexo-core `hw::SimMotors`).
#[pyclass(module = "aanexo._core", name = "SimMotors")]
pub struct PySimMotors {
    pub(crate) inner: SimMotors,
}

#[pymethods]
impl PySimMotors {
    /// Motors on `plant` at rest at `q0`; `disturbances`, `human` and `person` by name, as
    /// `Simulation`'s (the human torques follow [`PySimMotors::set_human_effort`], the person
    /// decides at [`PySimMotors::drive_human`]).
    #[new]
    #[pyo3(signature = (plant, disturbances, motors, q0, *, human = Vec::new(), person = None))]
    fn new(
        py: Python<'_>,
        plant: PyRef<'_, PyModel>,
        disturbances: Vec<DisturbanceArgs>,
        motors: Vec<MotorArgs>,
        q0: &Bound<'_, PyAny>,
        human: Vec<HumanArgs>,
        person: Option<PersonArgs>,
    ) -> PyResult<Self> {
        let q0 = vector(q0, "q0", plant.model.dof())?;
        let disturbances = disturbances.into_iter().map(Into::into).collect();
        let human = human.into_iter().map(Into::into).collect();
        let plant =
            Plant::new(plant.model.clone(), disturbances, human).map_err(PyValueError::new_err)?;
        let mut inner = SimMotors::new(plant, motor_configs(motors), q0.slice())
            .map_err(PyValueError::new_err)?;
        if let Some(p) = person {
            inner = inner
                .with_person(p.build(py)?)
                .map_err(PyValueError::new_err)?;
        }
        Ok(PySimMotors { inner })
    }

    /// The person's effort from now on, one value per human torque (`gain · α` on its joint).
    fn set_human_effort(&mut self, alpha: Vec<f64>) -> PyResult<()> {
        if alpha.len() != self.inner.human_count() {
            return Err(PyValueError::new_err(format!(
                "alpha: expected {} values (one per human torque), got {}",
                self.inner.human_count(),
                alpha.len()
            )));
        }
        self.inner.set_human_effort(&alpha);
        Ok(())
    }

    /// The person pushes on these motors as the offline loop's does: each human torque follows
    /// the effort `rt`'s controller estimated at its last tick.
    fn drive_human(&mut self, rt: &PyRuntime) {
        self.inner.follow_efforts(rt.inner.controller());
        self.inner.follow_person(rt.inner.controller());
    }

    /// The simulated person's muscles' next `samples` sEMG samples, `(samples, muscles)` (no
    /// columns without a person).
    fn person_emg<'py>(&mut self, py: Python<'py>, samples: usize) -> Bound<'py, PyArray2<f64>> {
        let width = self.inner.person().map_or(0, |p| p.muscles());
        let mut out = Vec::with_capacity(samples * width);
        self.inner.person_emg(samples, &mut out);
        let rows = if width == 0 { 0 } else { samples };
        Array2::from_shape_vec((rows, width), out)
            .expect("samples × muscles")
            .into_pyarray(py)
    }

    /// The human torque now, per joint (N·m).
    fn human_torque<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut out = vec![0.0; self.inner.state().0.len()];
        self.inner.human_torque(&mut out);
        PyArray1::from_vec(py, out)
    }

    /// A request arrives at time `t`: the reply `(id, bus, data)`, or None.
    fn handle<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        id: u16,
        bus: u8,
        data: &[u8],
    ) -> Option<(u16, u8, Bound<'py, PyBytes>)> {
        let mut d = [0u8; 8];
        let k = data.len().min(8);
        d[..k].copy_from_slice(&data[..k]);
        let f = Frame {
            bus,
            id,
            dlc: k as u8,
            data: d,
        };
        self.inner
            .handle(t, &f)
            .map(|r| (r.id, r.bus, PyBytes::new(py, &r.data)))
    }

    fn advance(&mut self, t: f64) {
        self.inner.advance(t)
    }

    /// A person's push: `torque` N·m on joint `joint` (0-based) from `t0` for `duration` s,
    /// rising and falling over 50 ms.
    fn push(&mut self, joint: usize, torque: f64, t0: f64, duration: f64) -> PyResult<()> {
        self.inner
            .push(Push {
                joint,
                torque,
                t0,
                duration,
            })
            .map_err(PyValueError::new_err)
    }

    /// Inject faults on motor `m` (0-based) from the given times (inf: never).
    #[pyo3(signature = (m, silent_at = f64::INFINITY, error_at = f64::INFINITY, error_bits = 0, stuck_at = f64::INFINITY, frozen_at = f64::INFINITY))]
    fn set_fault(
        &mut self,
        m: usize,
        silent_at: f64,
        error_at: f64,
        error_bits: u16,
        stuck_at: f64,
        frozen_at: f64,
    ) -> PyResult<()> {
        if m >= self.inner.state().0.len() {
            return Err(PyValueError::new_err(format!("set_fault: no motor {m}")));
        }
        self.inner.set_fault(
            m,
            MotorFault {
                silent_at,
                error_at,
                error_bits,
                stuck_at,
                frozen_at,
            },
        );
        Ok(())
    }

    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The true joint state `(q, qd)`.
    fn state<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (q, qd) = self.inner.state();
        (PyArray1::from_slice(py, q), PyArray1::from_slice(py, qd))
    }

    /// Move the arm (as the person would): the joint state `(q, qd)` from now on.
    fn set_state(&mut self, q: &Bound<'_, PyAny>, qd: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.state().0.len();
        let (q, qd) = (vector(q, "q", n)?, vector(qd, "qd", n)?);
        self.inner.set_state(q.slice(), qd.slice());
        Ok(())
    }

    /// The joint torque the motors apply now.
    fn torque<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.torque())
    }

    /// `(producing torque, turned off by its comm-loss protection)` of motor `m`.
    fn motor_on(&self, m: usize) -> (bool, bool) {
        self.inner.motor_on(m)
    }
}

/// Run the runtime against the simulated motors in lock-step (no wall clock); the log rows.
/// `emg` is the sEMG as a `(samples, channels)` array at `emg_fs`, the runtime's channels.
#[pyfunction]
fn lockstep_run<'py>(
    py: Python<'py>,
    rt: &mut PyRuntime,
    sim: &mut PySimMotors,
    emg: PyReadonlyArray2<'py, f64>,
    emg_fs: f64,
    latency: f64,
    max_ticks: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let emg = sample_rows(&emg, rt.inner.emg_channels(), "runtime")?;
    let (r, s) = (&mut rt.inner, &mut sim.inner);
    let width = r.row().len();
    let rows = py.detach(|| lockstep::run(r, s, &emg, emg_fs, latency, max_ticks));
    let m = rows.len() / width;
    Ok(Array2::from_shape_vec((m, width), rows)
        .expect("ticks × width")
        .into_pyarray(py))
}

/// The log row's column names for `n` joints and the adapted joints (0-based).
#[pyfunction]
#[pyo3(signature = (n, adapted = Vec::new(), signals = Vec::new()))]
fn runtime_row_names(n: usize, adapted: Vec<usize>, signals: Vec<String>) -> Vec<String> {
    row_names(n, &adapted, &signals)
}

/// A V3 request with no argument (`cmd`), or 0xA1 with `value` (0.01 A), or 0xB3 with `value`
/// (ms): the 8 data bytes and the CAN id.
#[pyfunction]
#[pyo3(signature = (can_id, cmd, value = 0))]
fn rmd_request<'py>(
    py: Python<'py>,
    can_id: u8,
    cmd: u8,
    value: i64,
) -> PyResult<(u16, Bound<'py, PyBytes>)> {
    if !(1..=rmd::MAX_ID).contains(&can_id) {
        return Err(PyValueError::new_err(format!(
            "can_id: must be 1..32, got {can_id}"
        )));
    }
    let f = match cmd {
        rmd::CMD_TORQUE => rmd::torque_request(
            0,
            can_id,
            value.clamp(i16::MIN as i64, i16::MAX as i64) as i16,
        ),
        rmd::CMD_COMM_LOSS => {
            rmd::comm_loss_request(0, can_id, value.clamp(0, u32::MAX as i64) as u32)
        }
        c => rmd::request(0, can_id, c),
    };
    Ok((f.id, PyBytes::new(py, &f.data)))
}

/// Decode a frame: `("v3", id, kind, fields)` for a V3 reply, `("old", id, cmd, None)` for a frame
/// on 0x140+id, None otherwise. Kinds: "feedback" (temperature °C, current A, speed dps, angle °),
/// "angle" (degrees), "status" (temperature, brake released, voltage V, errors), "model" (text),
/// "comm_loss" (the 0xB3 echo's timeout, ms), "echo" (the command). A V3 frame with fewer than 8
/// data bytes is not decoded (None).
#[pyfunction]
fn rmd_decode(py: Python<'_>, can_id: u16, data: &[u8]) -> PyResult<Option<Py<PyAny>>> {
    let mut d = [0u8; 8];
    let k = data.len().min(8);
    d[..k].copy_from_slice(&data[..k]);
    let f = Frame {
        bus: 0,
        id: can_id,
        dlc: k as u8,
        data: d,
    };
    let out = match rmd::protocol_of(can_id) {
        rmd::Protocol::Old(id) => Some(
            ("old", id, d[0] as u32, py.None())
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        ),
        rmd::Protocol::V3(_) => match rmd::decode(&f) {
            Some((id, r)) => {
                let (kind, fields): (&str, Py<PyAny>) = match r {
                    Reply::Feedback(_, fb) => (
                        "feedback",
                        (
                            fb.temperature,
                            fb.iq as f64 * rmd::CURRENT_LSB_A,
                            fb.speed as f64 * rmd::SPEED_LSB_DPS,
                            fb.angle as f64 * rmd::COARSE_ANGLE_LSB_DEG,
                        )
                            .into_pyobject(py)?
                            .into_any()
                            .unbind(),
                    ),
                    Reply::MultiTurnAngle(a) => (
                        "angle",
                        (a as f64 * rmd::FINE_ANGLE_LSB_DEG)
                            .into_pyobject(py)?
                            .into_any()
                            .unbind(),
                    ),
                    Reply::Status1(s) => (
                        "status",
                        (
                            s.temperature,
                            s.brake_released,
                            s.voltage as f64 * rmd::VOLTAGE_LSB_V,
                            s.errors,
                        )
                            .into_pyobject(py)?
                            .into_any()
                            .unbind(),
                    ),
                    Reply::Model(m) => {
                        let text = String::from_utf8_lossy(&m);
                        let text = text.trim_end_matches(['\0', ' ']).to_string();
                        ("model", text.into_pyobject(py)?.into_any().unbind())
                    }
                    Reply::CommLoss(ms) => ("comm_loss", ms.into_pyobject(py)?.into_any().unbind()),
                    Reply::Echo(c) => ("echo", (c as u32).into_pyobject(py)?.into_any().unbind()),
                };
                Some(
                    ("v3", id, kind, fields)
                        .into_pyobject(py)?
                        .into_any()
                        .unbind(),
                )
            }
            None => None,
        },
        rmd::Protocol::Other => None,
    };
    Ok(out)
}

/// The names of the error bits set in a 0x9A errorState word.
#[pyfunction]
fn rmd_error_names(bits: u16) -> Vec<String> {
    rmd::error_names(bits)
}

/// Bus loads of a schedule: per bus `(motors, peak_frames, frames_per_s, nominal, worst)`;
/// ValueError naming the numbers above the limit.
#[pyfunction]
fn schedule_load(
    rate_hz: f64,
    fine_every: usize,
    status_every: usize,
    bus_of: Vec<u8>,
    bitrates: Vec<f64>,
) -> PyResult<Vec<LoadTuple>> {
    let s = Schedule {
        rate_hz,
        fine_every,
        status_every,
    };
    let loads = s.check(&bus_of, &bitrates).map_err(PyValueError::new_err)?;
    Ok(loads
        .into_iter()
        .map(|l| (l.motors, l.peak_frames, l.frames_per_s, l.nominal, l.worst))
        .collect())
}

/// The rig file's defaults, in its units, from the one table in Rust ([`SafetyConfig::defaults`],
/// [`RuntimeConfig::paper`]): `{"safety": {...}, "runtime": {...}}`. `rest_pose_deg` has no
/// number for a default (the model's zero moved inside the soft limits) and is left out.
#[pyfunction]
fn rig_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let r = RuntimeConfig::paper();
    let safety = PyDict::new(py);
    for (name, v) in SafetyConfig::defaults().in_rig_units() {
        match Setting::by_name(name) {
            Some(st) if st.integer => safety.set_item(name, v as i64)?,
            _ => safety.set_item(name, v)?,
        }
    }
    let runtime = PyDict::new(py);
    runtime.set_item("rate_hz", r.schedule.rate_hz)?;
    runtime.set_item("fine_every", r.schedule.fine_every)?;
    runtime.set_item("status_every", r.schedule.status_every)?;
    runtime.set_item("velocity_bandwidth_hz", r.velocity_bandwidth_hz)?;
    let out = PyDict::new(py);
    out.set_item("safety", safety)?;
    out.set_item("runtime", runtime)?;
    Ok(out)
}

/// The controlled stop's damping on a joint of model inertia `m` (kg·m²) with the rig's
/// `hold_kp`, `hold_kd`: at least a damping ratio of 0.5 (the stop law's own rule).
#[pyfunction]
fn stop_law_damping(kp: f64, kd: f64, m: f64) -> f64 {
    supervisor::stop_law::damping(kp, kd, m)
}

/// Every rule the supervisor enforces that Python needs to read, from the one place in Rust that
/// owns it: the `[safety]` settings' defaults and bounds, the causes (code, name, category), the
/// state and stop-phase numbers of the log, the notices, the exit statuses, the pose tolerances,
/// the CAN id bases and the shutdown sequence.
#[pyfunction]
fn safety_rules(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use aanexo_core::hw::supervisor::cause as c;
    let out = PyDict::new(py);
    let settings = PyDict::new(py);
    for st in SETTINGS.iter() {
        let d = PyDict::new(py);
        let Setting {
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
        } = *st;
        d.set_item("unit", unit)?;
        if integer {
            d.set_item("default", default as i64)?;
        } else {
            d.set_item("default", default)?;
        }
        d.set_item("lo", lo)?;
        d.set_item("lo_inclusive", lo_inclusive)?;
        d.set_item("hi", if hi >= 1e9 { None } else { Some(hi) })?;
        d.set_item("hi_inclusive", hi_inclusive)?;
        d.set_item("integer", integer)?;
        d.set_item("per_tick", per_tick)?;
        d.set_item("why", why)?;
        settings.set_item(name, d)?;
    }
    out.set_item("settings", settings)?;
    let causes = PyDict::new(py);
    for cause in Cause::ALL {
        let (code, _) = cause.code();
        let d = PyDict::new(py);
        d.set_item("code", code)?;
        d.set_item("category", cause.category())?;
        causes.set_item(cause.name(), d)?;
    }
    out.set_item("causes", causes)?;
    let states = PyDict::new(py);
    for s in [State::Enable, State::Run, State::Stopping, State::Off] {
        states.set_item(state_name(s), s as u8)?;
    }
    out.set_item("states", states)?;
    let phases = PyDict::new(py);
    use supervisor::StopPhase;
    for p in [
        StopPhase::Lower,
        StopPhase::Ramp,
        StopPhase::Hold,
        StopPhase::Release,
    ] {
        phases.set_item(p.name(), p as u8)?;
    }
    out.set_item("phases", phases)?;
    let exits = PyDict::new(py);
    exits.set_item("end", c::EXIT_END)?;
    exits.set_item("bad_input", c::EXIT_BAD_INPUT)?;
    exits.set_item("stopped", c::EXIT_STOPPED)?;
    exits.set_item("fault", c::EXIT_FAULT)?;
    exits.set_item("unconfirmed", c::EXIT_UNCONFIRMED)?;
    out.set_item("exit", exits)?;
    out.set_item(
        "start_pose_tolerance_deg",
        hazards::START_POSE_TOLERANCE_DEG,
    )?;
    out.set_item("rest_tolerance_deg", supervisor::REST_TOLERANCE_DEG)?;
    out.set_item("request_base", rmd::REQUEST_BASE)?;
    out.set_item("reply_base", rmd::REPLY_BASE)?;
    out.set_item("shutdown_tries", aanexo_core::hw::runtime::SHUTDOWN_TRIES)?;
    out.set_item("shutdown_wait_s", aanexo_core::hw::runtime::SHUTDOWN_WAIT_S)?;
    out.set_item("transitions", supervisor::transition_table())?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRuntime>()?;
    m.add_class::<PySimMotors>()?;
    m.add_function(wrap_pyfunction!(lockstep_run, m)?)?;
    m.add_function(wrap_pyfunction!(runtime_row_names, m)?)?;
    m.add_function(wrap_pyfunction!(rmd_request, m)?)?;
    m.add_function(wrap_pyfunction!(rmd_decode, m)?)?;
    m.add_function(wrap_pyfunction!(rmd_error_names, m)?)?;
    m.add_function(wrap_pyfunction!(schedule_load, m)?)?;
    m.add_function(wrap_pyfunction!(rig_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(safety_rules, m)?)?;
    m.add_function(wrap_pyfunction!(stop_law_damping, m)?)?;
    m.add("RUNTIME_FRAME_RECORD", RECORD)?;
    Ok(())
}
