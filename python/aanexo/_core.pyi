"""Type stubs of the compiled module aanexo._core (PyO3 bindings of aanexo-core).

Checked against the built module by mypy's stubtest in ``make lint`` (allowlist:
``python/aanexo/_core.stubtest-allowlist``). PyO3 classes are built by ``__new__`` (there is no
``__init__``). Those without ``#[pyclass(subclass)]`` are ``@final``; those with it are
``@disjoint_base`` (their instance layout is their own: no class can derive from two of them).
Names starting with ``_`` that are not methods (``_F64``, ``_SmcSettings``, ...) exist only here,
to type the mappings and arrays that cross the boundary; they cannot be imported at runtime.
"""

from collections.abc import Mapping, Sequence
from typing import Any, Literal, Self, TypeAlias, TypedDict, final

import numpy as np
from numpy.typing import ArrayLike, NDArray
from typing_extensions import disjoint_base

__all__ = [
    "ASSIST_CALIBRATING",
    "ASSIST_EMG_FAULT",
    "ASSIST_FIS_FLAG",
    "ASSIST_NO_EMG",
    "COULOMB_EPSILON",
    "EMG_CLIPPED",
    "EMG_FLAT",
    "EMG_GAP",
    "EMG_NONFINITE",
    "EMG_NO_REFERENCE",
    "EMG_SETTLING",
    "FLAG_INPUT_OUT_OF_RANGE",
    "FLAG_INVALID_INPUT",
    "FLAG_NO_RULE_FIRED",
    "LAW_BUDGET_SHARE",
    "LAW_OVERRUNS",
    "LAW_STALL_FACTOR",
    "PAPER_FIS",
    "PAPER_MODEL_TOML",
    "RUNTIME_FRAME_RECORD",
    "AanexoError",
    "Controller",
    "EffortPipeline",
    "FisError",
    "FuzzySystem",
    "Model",
    "ModelError",
    "Runtime",
    "SimMotors",
    "Simulation",
    "Tick",
    "Trajectory",
    "__version__",
    "control_laws",
    "lockstep_run",
    "lowpass_zero_phase",
    "rig_defaults",
    "safety_rules",
    "stop_law_damping",
    "rmd_decode",
    "rmd_error_names",
    "rmd_request",
    "runtime_row_names",
    "schedule_load",
]

__version__: str
PAPER_MODEL_TOML: str
PAPER_FIS: str
COULOMB_EPSILON: float
FLAG_INPUT_OUT_OF_RANGE: int
FLAG_NO_RULE_FIRED: int
FLAG_INVALID_INPUT: int
EMG_NONFINITE: int
EMG_FLAT: int
EMG_CLIPPED: int
EMG_GAP: int
EMG_SETTLING: int
EMG_NO_REFERENCE: int
ASSIST_NO_EMG: int
ASSIST_CALIBRATING: int
ASSIST_EMG_FAULT: int
ASSIST_FIS_FLAG: int
#: A law's default budget on the runtime, a share of the tick (``[runtime] law_budget_ms``).
LAW_BUDGET_SHARE: float
#: A law over its budget this many ticks in a row, or this many times it once, is ended.
LAW_OVERRUNS: int
LAW_STALL_FACTOR: float
#: Bytes of one packed CAN frame record (``<HBB8s``: id, bus index, DLC, 8 data bytes).
RUNTIME_FRAME_RECORD: int

# --- stub-only helper types (not in the compiled module) ---------------------------------------

_F64: TypeAlias = NDArray[np.float64]
#: A Rust ``Vec<f64>`` argument: any sequence of numbers, numpy arrays included.
_Floats: TypeAlias = Sequence[float] | NDArray[np.float64]
#: A Rust ``Vec<usize>``/``Vec<u32>`` argument.
_Ints: TypeAlias = Sequence[int] | NDArray[np.integer[Any]]

class AanexoError(ValueError): ...
class ModelError(AanexoError): ...
class FisError(AanexoError): ...

def rig_defaults() -> dict[str, dict[str, float]]: ...
def safety_rules() -> dict[str, Any]: ...
def stop_law_damping(kp: float, kd: float, m: float) -> float: ...

# --- model and dynamics (crates/aanexo-py/src/model.rs) --------------------------------------

@disjoint_base
class Model:
    def __new__(cls, text: str, format: str = "toml") -> Self: ...
    @property
    def dof(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def convention(self) -> str: ...
    @property
    def gravity_vector(self) -> _F64: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def masses(self) -> _F64: ...
    @property
    def limits(self) -> _F64: ...
    def validate(self) -> list[str]: ...
    def to_toml_string(self) -> str: ...
    def to_urdf_string(self) -> str: ...
    # The derived models are of the caller's class (an ``aanexo.Model`` gives ``aanexo.Model``s).
    def scaled(self, mass: _Floats, inertia: _Floats) -> Self: ...
    def with_point_mass(self, link: int, mass: float, com: _Floats) -> Self: ...
    def dynamic_parameters(self) -> _F64: ...
    def joint_parameters(self) -> _F64: ...
    def with_parameters(self, pi: _Floats, joint: _Floats | None = None) -> Self: ...
    def regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> _F64: ...
    def joint_regressor(self, qd: ArrayLike, qdd: ArrayLike) -> _F64: ...
    def rnea(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, f_tip: ArrayLike | None = None
    ) -> _F64: ...
    def gravity(self, q: ArrayLike, f_tip: ArrayLike | None = None) -> _F64: ...
    def mass_matrix(self, q: ArrayLike) -> _F64: ...
    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> _F64: ...
    def forward_dynamics(
        self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, f_tip: ArrayLike | None = None
    ) -> _F64: ...
    def controller_terms(self, q: ArrayLike, qd: ArrayLike) -> tuple[_F64, _F64, _F64]: ...
    def tool_pose(self, q: ArrayLike) -> _F64: ...

# --- fuzzy inference (crates/aanexo-py/src/fuzzy.rs) -----------------------------------------

#: ``(name, (low, high), [(mf name, mf kind, params), ...])`` of an input or output variable.
_Variable: TypeAlias = tuple[str, tuple[float, float], list[tuple[str, str, list[float]]]]
#: ``(antecedent, consequent, weight, and)`` of a rule (MF indices 1-based, 0 any, negative NOT).
_Rule: TypeAlias = tuple[list[int], list[int], float, bool]

@disjoint_base
class FuzzySystem:
    def __new__(cls, text: str) -> Self: ...
    def to_fis_string(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def methods(self) -> tuple[str, str, str, str, str]: ...
    @property
    def num_samples(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def n_outputs(self) -> int: ...
    def _inputs(self) -> list[_Variable]: ...
    def _outputs(self) -> list[_Variable]: ...
    def _rules(self) -> list[_Rule]: ...
    def _evaluate_rows(self, x: _F64) -> tuple[_F64, NDArray[np.uint32]]: ...
    def _mf_values(self, variable: int, mf: int, x: _Floats, output: bool = False) -> _F64: ...
    def _aggregate(self, x: _Floats, output: int = 0) -> tuple[_F64, _F64]: ...

# --- sEMG effort (crates/aanexo-py/src/emg.rs) -----------------------------------------------

#: ``(filtered, rms, beta, alpha, calibrating, quality)``, one value per sample each.
_EffortArrays: TypeAlias = tuple[_F64, _F64, _F64, _F64, NDArray[np.bool_], NDArray[np.uint32]]

def lowpass_zero_phase(x: NDArray[np.float64], cutoff_hz: float, fs: float) -> NDArray[np.float64]:
    """Each column of ``x`` (samples × channels) through the 2nd-order Butterworth low-pass at
    ``cutoff_hz``, forward and backward (zero phase, as ``scipy.signal.sosfiltfilt``)."""

@final
class EffortPipeline:
    def __new__(
        cls,
        fs: float,
        *,
        sos: _F64,
        window: int,
        calibration: int,
        rails: tuple[float, float] | None,
        flat_samples: int,
        flat_tol: float,
        gap_factor: float,
        holdoff: int,
        noise_floor: float = 0.0,
    ) -> Self: ...
    def reset(self) -> None: ...
    @property
    def beta_freeze(self) -> int: ...
    def push(self, x: _F64, t: _F64 | None = None) -> _EffortArrays: ...
    def check(self, x: _F64, t: _F64 | None = None) -> tuple[_F64, NDArray[np.uint32]]: ...
    def estimate(self, filtered: _F64, quality: _Ints) -> _EffortArrays: ...

# --- trajectory, controller, simulation (crates/aanexo-py/src/control.rs) --------------------

class _FourierSettings(TypedDict):
    """A Fourier excitation by name (aanexo-core ``Fourier``): rad, rad/s, s."""

    offset: Sequence[float]
    a: Sequence[Sequence[float]]
    b: Sequence[Sequence[float]]
    period_s: float
    periods: int
    ramp_periods: int

@disjoint_base
class Trajectory:
    def __new__(
        cls,
        waypoints: Sequence[Sequence[float]] | _F64 | None = None,
        v_max: _Floats | None = None,
        a_max: _Floats | None = None,
        dwell: float = 0.0,
        repeats: int = 1,
        *,
        fourier: _FourierSettings | None = None,
    ) -> Self: ...
    @property
    def is_excitation(self) -> bool: ...
    @property
    def dof(self) -> int: ...
    @property
    def duration(self) -> float: ...
    def _sample(self, t: _F64) -> tuple[_F64, _F64, _F64]: ...

class _LawParam(TypedDict):
    """A built-in law's parameter (aanexo-core ``control::Param``)."""

    name: str
    unit: str
    default: list[float]
    per_joint: bool
    lo: float
    hi: float
    doc: str

class _LawInfo(TypedDict):
    """A built-in law (aanexo-core ``control::LawInfo``)."""

    name: str
    summary: str
    analysis: Literal["sliding-mode", "pd", ""]
    params: list[_LawParam]

def control_laws() -> list[_LawInfo]: ...

@final
class Tick:
    """What a Python law sees at one tick (``aanexo.ControlLaw.step``)."""

    @property
    def t(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def trial(self) -> int: ...
    @property
    def trial_t(self) -> float: ...
    @property
    def q(self) -> _F64: ...
    @property
    def qd(self) -> _F64: ...
    @property
    def q_des(self) -> _F64: ...
    @property
    def qd_des(self) -> _F64: ...
    @property
    def qdd_des(self) -> _F64: ...
    @property
    def effort(self) -> _F64: ...
    @property
    def effort_flags(self) -> NDArray[np.uint32]: ...
    @property
    def tau_ext(self) -> _F64: ...
    @property
    def g(self) -> _F64: ...
    @property
    def friction(self) -> _F64: ...
    @property
    def M(self) -> _F64: ...
    @property
    def C(self) -> _F64: ...

class _UnitSettings(TypedDict):
    """One adapted joint by name (aanexo-core ``AanUnit`` and its ``Combine``), 0-based."""

    joint: int
    output: int
    fis: FuzzySystem
    channels: _Ints
    combine: Literal["max", "mean", "weighted", "direction"]
    weights: _Floats
    agonist: _Ints
    antagonist: _Ints
    blend: float

class _DisturbanceSettings(TypedDict):
    """A sinusoidal disturbance torque by name (aanexo-core ``Disturbance``), joint 0-based."""

    joint: int
    amplitude: float
    period: float
    phase: float

class _HumanSettings(TypedDict):
    """The human's torque ``gain · α`` on a joint by name (aanexo-core ``HumanTorque``)."""

    joint: int
    gain: float

@final
class Controller:
    def __new__(
        cls,
        model: Model,
        trajectory: Trajectory,
        *,
        law: str | object,
        units: Sequence[_UnitSettings],
        efforts: Sequence[EffortPipeline],
        stale_s: float,
        params: Mapping[str, float | ArrayLike] | None = None,
        law_name: str | None = None,
    ) -> Self: ...
    @property
    def law(self) -> str: ...
    @property
    def signal_names(self) -> list[str]: ...
    @property
    def channels(self) -> int: ...
    def set_observer_gain(self, gain: _F64) -> None: ...
    @property
    def tau_ext(self) -> _F64: ...
    @property
    def adapted_joints(self) -> list[int]: ...
    def tick(
        self, t: float, q: ArrayLike, qd: ArrayLike, emg: ArrayLike
    ) -> tuple[_F64, float, int]: ...

class _PersonSettings(TypedDict):
    """The simulated person by name (``aanexo.assemble.person``): per joint lists, joints
    0-based; ``muscles`` (joint, flexor) pairs; ``robot`` the controller's model and ``arm`` the
    same with their arm; ``dt`` how often they decide; ``carrier`` the sEMG noise's band-pass,
    second-order sections."""

    kind: str
    capability: list[float]
    max_torque: list[float]
    stiffness: list[float]
    damping: list[float]
    kp: list[float]
    kd: list[float]
    delay_s: float
    noise: float
    spasticity: list[float]
    spasticity_speed: float
    fatigue_rate: float
    recovery_rate: float
    forgetting: float
    learning: float
    muscles: list[tuple[int, bool]]
    cocontraction: float
    emg_mv: float
    emg_floor_mv: float
    seed: int
    robot: Model
    arm: Model
    dt: float
    carrier: list[list[float]]

@final
class Simulation:
    def __new__(
        cls,
        controller: Controller,
        plant: Model,
        *,
        disturbances: Sequence[_DisturbanceSettings],
        human: Sequence[_HumanSettings],
        dt: float,
        substeps: int,
        duration: float,
        emg: _F64,
        emg_fs: float,
        person: _PersonSettings | None = None,
    ) -> Self: ...
    @property
    def ticks(self) -> int: ...
    @property
    def done(self) -> int: ...
    def advance(self, ticks: int) -> int: ...
    def log(self) -> dict[str, NDArray[Any]]: ...

# --- the real-time runtime (crates/aanexo-py/src/hw.rs) --------------------------------------

class _MotorConfig(TypedDict):
    """A motor by name (``Motor.as_config()``): joint and bus 0-based."""

    joint: int
    can_id: int
    bus: int
    kt: float
    rated_torque: float
    direction: float
    zero_deg: float
    brake: bool

class _SafetyConfig(TypedDict):
    """The safety settings in SI units by name (``Rig.safety_config()``)."""

    watchdog_s: float
    comm_loss_ms: int
    stop_ramp_s: float
    soft_margin: float
    max_following_error: float
    overrun_streak: int
    hold_kp: float
    hold_kd: float
    lower_speed: float
    rest_pose: _Floats
    torque_slew_s: float

class _ScheduleConfig(TypedDict):
    """The bus schedule by name."""

    rate_hz: float
    fine_every: int
    status_every: int

#: ``(lower, upper, velocity, effort)`` of a joint: rad, rad/s, N·m.
_LimitTuple: TypeAlias = tuple[float, float, float, float]
#: ``(old_protocol, (temperature, brake_released, voltage 0.1 V, errors) or None, angle or None)``.
_ProbeTuple: TypeAlias = tuple[bool, tuple[int, bool, int, int] | None, int | None]

@final
class Runtime:
    def __new__(
        cls,
        controller: Controller,
        *,
        motors: Sequence[_MotorConfig],
        n_buses: int,
        safety: _SafetyConfig,
        schedule: _ScheduleConfig,
        velocity_bandwidth_hz: float,
        limits: Sequence[_LimitTuple] | None = None,
    ) -> Self: ...
    def start(
        self, q0: ArrayLike, v_max: ArrayLike, a_max: ArrayLike, duration: float
    ) -> float: ...
    def tick(
        self,
        t: float,
        now: float,
        rx: bytearray,
        n_rx: int,
        emg: _F64,
        emg_t: _F64,
        late: bool,
        row: _F64,
    ) -> bytes: ...
    def joint_pose(self, motor_deg: _Floats) -> list[float]: ...
    def inject_nan_torque_at(self, t: float) -> None: ...
    # ``index`` defaults to -1 (no index); PyO3 shows a negative default as ``...``.
    def request_stop(self, code: int, index: int = ...) -> None: ...
    def operator_lower(self) -> None: ...
    def operator_release(self) -> None: ...
    def notice_text(self, code: int, index: int) -> str: ...
    def exit_status(self, unconfirmed: bool) -> int: ...
    @property
    def phase(self) -> Literal["lower", "ramp", "hold", "release"] | None: ...
    def arm(self, now: float) -> bytes: ...
    def confirm_comm_loss(self, rx: bytearray, n_rx: int) -> list[str]: ...
    @property
    def send_by(self) -> float: ...
    def sent_at(self, now: float) -> None: ...
    def host_stalled(self, now: float) -> bytes: ...
    @property
    def torque_sent(self) -> bool: ...
    @property
    def rest_pose(self) -> list[float]: ...
    @property
    def limits(self) -> list[_LimitTuple]: ...
    @property
    def torque_limits(self) -> list[float]: ...
    @property
    def state(self) -> Literal["enable", "run", "stopping", "off"]: ...
    @property
    def cause(self) -> tuple[int, int, int, str]: ...
    @property
    def law(self) -> str: ...
    @property
    def law_fault(self) -> tuple[int, float, str] | None: ...
    @property
    def law_timing(self) -> dict[str, float] | None: ...
    def time_law(self, budget_s: float | None = None) -> None: ...
    @property
    def end_time(self) -> float: ...
    @property
    def width(self) -> int: ...
    def shutdown_frames(self) -> bytes: ...
    def start_problems(self, probes: Sequence[_ProbeTuple]) -> list[str]: ...

@final
class SimMotors:
    # ``human`` defaults to no human torque (``[]``).
    def __new__(
        cls,
        plant: Model,
        disturbances: Sequence[_DisturbanceSettings],
        motors: Sequence[_MotorConfig],
        q0: ArrayLike,
        *,
        human: Sequence[_HumanSettings] = ...,
        person: _PersonSettings | None = None,
    ) -> Self: ...
    def set_human_effort(self, alpha: Sequence[float]) -> None: ...
    def drive_human(self, rt: Runtime) -> None: ...
    def person_emg(self, samples: int) -> _F64: ...
    def human_torque(self) -> _F64: ...
    def handle(self, t: float, id: int, bus: int, data: bytes) -> tuple[int, int, bytes] | None: ...
    def advance(self, t: float) -> None: ...
    # The times default to infinity (never); PyO3 shows them as ``...``.
    def push(self, joint: int, torque: float, t0: float, duration: float) -> None: ...
    def set_fault(
        self,
        m: int,
        silent_at: float = ...,
        error_at: float = ...,
        error_bits: int = 0,
        stuck_at: float = ...,
        frozen_at: float = ...,
    ) -> None: ...
    def set_state(self, q: ArrayLike, qd: ArrayLike) -> None: ...
    @property
    def time(self) -> float: ...
    def state(self) -> tuple[_F64, _F64]: ...
    def torque(self) -> _F64: ...
    def motor_on(self, m: int) -> tuple[bool, bool]: ...

def lockstep_run(
    rt: Runtime, sim: SimMotors, emg: _F64, emg_fs: float, latency: float, max_ticks: int
) -> _F64: ...

# ``adapted`` defaults to no adapted joints (``[]``).
def runtime_row_names(n: int, adapted: _Ints = ..., signals: Sequence[str] = ...) -> list[str]: ...
def rmd_request(can_id: int, cmd: int, value: int = 0) -> tuple[int, bytes]: ...

#: ``("v3", id, kind, fields)``, the fields' shape set by ``kind``, or ``("old", id, cmd, None)``.
_Decoded: TypeAlias = tuple[Literal["v3"], int, str, Any] | tuple[Literal["old"], int, int, None]

def rmd_decode(can_id: int, data: bytes) -> _Decoded | None: ...
def rmd_error_names(bits: int) -> list[str]: ...
def schedule_load(
    rate_hz: float, fine_every: int, status_every: int, bus_of: _Ints, bitrates: _Floats
) -> list[tuple[int, int, float, float, float]]: ...
