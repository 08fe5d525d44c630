"""Type stubs of the compiled module aanexo._core (PyO3 bindings of aanexo-core)."""

from typing import Any, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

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

F64 = NDArray[np.float64]

class AanexoError(ValueError): ...
class ModelError(AanexoError): ...
class FisError(AanexoError): ...

def rig_defaults() -> dict[str, dict[str, float]]: ...

class Model:
    def __init__(self, text: str, format: str = "toml") -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def convention(self) -> str: ...
    @property
    def gravity_vector(self) -> F64: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def masses(self) -> F64: ...
    @property
    def limits(self) -> F64: ...
    def validate(self) -> list[str]: ...
    def to_toml_string(self) -> str: ...
    def to_urdf_string(self) -> str: ...
    def scaled(self, mass: list[float], inertia: list[float]) -> Model: ...
    def with_point_mass(self, link: int, mass: float, com: list[float]) -> Model: ...
    def dynamic_parameters(self) -> F64: ...
    def joint_parameters(self) -> F64: ...
    def with_parameters(self, pi: ArrayLike, joint: ArrayLike | None = None) -> Model: ...
    def regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> F64: ...
    def joint_regressor(self, qd: ArrayLike, qdd: ArrayLike) -> F64: ...
    def rnea(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, f_tip: ArrayLike | None = None
    ) -> F64: ...
    def gravity(self, q: ArrayLike, f_tip: ArrayLike | None = None) -> F64: ...
    def mass_matrix(self, q: ArrayLike) -> F64: ...
    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> F64: ...
    def forward_dynamics(
        self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, f_tip: ArrayLike | None = None
    ) -> F64: ...
    def controller_terms(self, q: ArrayLike, qd: ArrayLike) -> tuple[F64, F64, F64]: ...
    def tool_pose(self, q: ArrayLike) -> F64: ...

class FuzzySystem:
    def __init__(self, text: str) -> None: ...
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
    def _inputs(self) -> list: ...
    def _outputs(self) -> list: ...
    def _rules(self) -> list: ...
    def _evaluate_rows(self, x: F64) -> tuple[F64, NDArray[np.uint32]]: ...
    def _mf_values(self, variable: int, mf: int, x: list[float], output: bool = False) -> F64: ...
    def _aggregate(self, x: list[float], output: int = 0) -> tuple[F64, F64]: ...

class EffortPipeline:
    def __init__(
        self,
        fs: float,
        *,
        sos: F64,
        window: int,
        calibration: int,
        rails: tuple[float, float] | None,
        flat_samples: int,
        flat_tol: float,
        gap_factor: float,
        holdoff: int,
        noise_floor: float = 0.0,
    ) -> None: ...
    def reset(self) -> None: ...
    def push(
        self, x: F64, t: F64 | None = None
    ) -> tuple[F64, F64, F64, F64, NDArray[np.bool_], NDArray[np.uint32]]: ...
    def check(self, x: F64, t: F64 | None = None) -> tuple[F64, NDArray[np.uint32]]: ...
    def estimate(
        self, filtered: F64, quality: list[int]
    ) -> tuple[F64, F64, F64, F64, NDArray[np.bool_], NDArray[np.uint32]]: ...

class Trajectory:
    def __init__(
        self,
        waypoints: list[list[float]],
        v_max: list[float],
        a_max: list[float],
        dwell: float = 0.0,
        repeats: int = 1,
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def duration(self) -> float: ...
    def _sample(self, t: F64) -> tuple[F64, F64, F64]: ...

class SmcSettings(TypedDict):
    """The sliding-mode law's settings by name (aanexo-core ``SmcParams``)."""

    eta: F64
    theta: F64
    rho: float
    disturbance_bound: F64

# The paper's single adapted joint by name (aanexo-core ``AanConfig``); ``lambda`` is a Python
# keyword, hence the functional form.
AanSettings = TypedDict(
    "AanSettings", {"lambda": F64, "joint": int, "output": int, "stale_s": float}
)

class UnitSettings(TypedDict):
    """One adapted joint by name (aanexo-core ``AanUnit`` and its ``Combine``), 0-based."""

    joint: int
    output: int
    fis: FuzzySystem
    channels: list[int]
    combine: str
    weights: list[float]
    agonist: list[int]
    antagonist: list[int]
    blend: float

class DisturbanceSettings(TypedDict):
    """A sinusoidal disturbance torque by name (aanexo-core ``Disturbance``), joint 0-based."""

    joint: int
    amplitude: float
    period: float
    phase: float

class HumanSettings(TypedDict):
    """The human's torque ``gain · α`` on a joint by name (aanexo-core ``HumanTorque``)."""

    joint: int
    gain: float

class Controller:
    def __init__(
        self,
        model: Model,
        trajectory: Trajectory,
        *,
        smc: SmcSettings,
        aan: AanSettings,
        fis: FuzzySystem | None = None,
        effort: EffortPipeline | None = None,
    ) -> None: ...
    @staticmethod
    def multi(
        model: Model,
        trajectory: Trajectory,
        *,
        smc: SmcSettings,
        units: list[UnitSettings],
        efforts: list[EffortPipeline],
        lambda_: F64,
        stale_s: float,
    ) -> Controller: ...
    @property
    def channels(self) -> int: ...
    def set_observer_gain(self, gain: ArrayLike) -> None: ...
    @property
    def tau_ext(self) -> F64: ...
    @property
    def adapted_joints(self) -> list[int]: ...
    def tick(
        self, t: float, q: ArrayLike, qd: ArrayLike, emg: list[float]
    ) -> tuple[F64, float, int]: ...

class Simulation:
    def __init__(
        self,
        controller: Controller,
        plant: Model,
        *,
        disturbances: list[DisturbanceSettings],
        human: list[HumanSettings],
        dt: float,
        substeps: int,
        duration: float,
        emg: F64,
        emg_fs: float,
    ) -> None: ...
    @property
    def ticks(self) -> int: ...
    @property
    def done(self) -> int: ...
    def advance(self, ticks: int) -> int: ...
    def log(self) -> dict[str, np.ndarray]: ...

# --- the real-time runtime (crates/aanexo-py/src/hw.rs) -----------------------------------

RUNTIME_FRAME_RECORD: int
# (joint 0-based, can_id, bus 0-based, kt, rated_torque, direction, zero_deg, brake)
#: A motor by name: joint, can_id, bus (0-based joint and bus), kt, rated_torque, direction,
#: zero_deg, brake (``Motor.as_config()``).
MotorConfig = dict[str, Any]
#: The safety settings in SI units by name (``Rig.safety_config()``).
SafetyConfig = dict[str, Any]
#: rate_hz, fine_every, status_every.
ScheduleConfig = dict[str, Any]
#: ``(lower, upper, velocity, effort)`` of a joint.
LimitTuple = tuple[float, float, float, float]

class Runtime:
    def __init__(
        self,
        controller: Controller,
        *,
        motors: list[MotorConfig],
        n_buses: int,
        safety: SafetyConfig,
        schedule: ScheduleConfig,
        velocity_bandwidth_hz: float,
        limits: list[LimitTuple] | None = None,
    ) -> None: ...
    def start(
        self, q0: list[float], v_max: list[float], a_max: list[float], duration: float
    ) -> float: ...
    def tick(
        self,
        t: float,
        now: float,
        rx: bytearray,
        n_rx: int,
        emg: F64,
        emg_t: F64,
        late: bool,
        row: F64,
    ) -> bytes: ...
    def joint_pose(self, motor_deg: list[float]) -> list[float]: ...
    def inject_nan_torque_at(self, t: float) -> None: ...
    def request_stop(self, code: int, index: int = -1) -> None: ...
    def arm(self, now: float) -> bytes: ...
    def confirm_comm_loss(self, rx: bytearray, n_rx: int) -> list[str]: ...
    @property
    def rest_pose(self) -> list[float]: ...
    @property
    def limits(self) -> list[LimitTuple]: ...
    @property
    def torque_limits(self) -> list[float]: ...
    @property
    def state(self) -> str: ...
    @property
    def cause(self) -> tuple[int, int, int, str]: ...
    @property
    def end_time(self) -> float: ...
    @property
    def width(self) -> int: ...
    def shutdown_frames(self) -> bytes: ...
    def start_problems(
        self, probes: list[tuple[bool, tuple[int, bool, int, int] | None, int | None]]
    ) -> list[str]: ...

class SimMotors:
    def __init__(
        self,
        plant: Model,
        disturbances: list[DisturbanceSettings],
        motors: list[MotorConfig],
        q0: list[float],
    ) -> None: ...
    def handle(self, t: float, id: int, bus: int, data: bytes) -> tuple[int, int, bytes] | None: ...
    def advance(self, t: float) -> None: ...
    def set_fault(
        self,
        m: int,
        silent_at: float = ...,
        error_at: float = ...,
        error_bits: int = 0,
        stuck_at: float = ...,
        frozen_at: float = ...,
    ) -> None: ...
    def set_state(self, q: list[float], qd: list[float]) -> None: ...
    @property
    def time(self) -> float: ...
    def state(self) -> tuple[F64, F64]: ...
    def torque(self) -> F64: ...
    def motor_on(self, m: int) -> tuple[bool, bool]: ...

def lockstep_run(
    rt: Runtime, sim: SimMotors, emg: list[float], emg_fs: float, latency: float, max_ticks: int
) -> NDArray[np.float64]: ...
def runtime_row_names(n: int) -> list[str]: ...
def rmd_request(can_id: int, cmd: int, value: int = 0) -> tuple[int, bytes]: ...
def rmd_decode(can_id: int, data: bytes) -> tuple | None: ...
def rmd_error_names(bits: int) -> list[str]: ...
def schedule_load(
    rate_hz: float, fine_every: int, status_every: int, bus_of: list[int], bitrates: list[float]
) -> list[tuple[int, int, float, float, float]]: ...
