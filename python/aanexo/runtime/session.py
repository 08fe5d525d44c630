"""A session: the assist-as-needed controller driving the rig's motors in real time, phase by
phase (:meth:`Session.run`).

:class:`Session` takes a prepared runtime (:func:`aanexo.runtime.prepare.prepare`: every check
done, nothing sent), refuses a controller that the rate check finds unstable, probes the motors,
refuses to start on any problem, sets up the loop, re-reads every joint's angle, writes the
comm-loss timeout and checks every motor's echo of it, runs the fixed-rate loop immediately
after, and stops the way the supervisor says. Python does only the I/O and the timing; each
tick is one call into Rust (:class:`aanexo._core.Runtime`, :mod:`aanexo.runtime.tick`).

Every way out — the end, a stop, a signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT), an exception, a
log that cannot be written — ends with 0x80 on every motor, retried until each motor's echo
confirms it (bounded, :func:`aanexo.runtime.motors.shutdown`); the summary and the exit status
say which motors did not. Nothing on the stop path writes to a terminal or pipe in a way that can
fail (:mod:`aanexo.runtime.console`).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from aanexo import __version__, _core
from aanexo.runtime import signals
from aanexo.runtime.bus import Frames, MotorServer, open_bus, virtual_pair
from aanexo.runtime.console import Console
from aanexo.runtime.emg_source import EmgSource, FromPerson, open_source
from aanexo.runtime.errors import SessionError
from aanexo.runtime.faults import Fault
from aanexo.runtime.log import SessionLog
from aanexo.runtime.motors import arm, probe, reread_pose, shutdown
from aanexo.runtime.pacer import Pacer
from aanexo.runtime.prepare import Prepared, prepare
from aanexo.runtime.realtime import LoopConditions
from aanexo.runtime.summary import Summary, TickTimes
from aanexo.runtime.tick import Tick
from aanexo.scenario import Scenario, ScenarioError


class Session:
    """One session on real (``motors="can"``) or simulated (``"sim"``) motors.

    Refuses (``ScenarioError``, exit 2, before anything is sent) a controller that the rate check
    finds unstable or under-damped at the session's rate."""

    def __init__(
        self,
        prep: Prepared,
        motors: str = "sim",
        emg: str | None = None,
        emg_channel=None,
        log: str | Path | None = None,
        faults: list[Fault] | None = None,
        realtime: bool = True,
        status=sys.stderr,
        confirm=None,
        live: int | None = None,
    ):
        if motors not in ("can", "sim"):
            raise ScenarioError(f"--motors: expected can or sim, got '{motors}'")
        refused = prep.unstable
        if refused:
            raise ScenarioError(refused)
        self.motors = motors
        self.faults = faults or []
        if self.faults and motors != "sim":
            raise ScenarioError("--fault: only with --motors sim")
        if prep.built.person is not None and motors != "sim":
            raise ScenarioError(
                f"{prep.scenario.source}: [person]: a simulated person needs --motors sim"
            )
        self.emg: EmgSource = open_source(
            emg, prep.scenario, prep.built, prep.duration + 60.0, emg_channel
        )
        stated = getattr(self.emg, "rails", None)
        if stated is not None and not prep.scenario.raw["emg"]["rails"]:
            # The stream's metadata states the amplifier's range, and neither the scenario nor
            # the rig did: the pipeline's clipping check uses it.
            prep = prepare(
                prep.scenario.with_overrides({"emg.rails": list(stated)}),
                prep.rig,
                prep.rate,
                prep.duration,
                prep.subject,
            )
            prep.warnings.append(f"{self.emg.name}: rails {list(stated)} from the stream")
        self.p = prep
        self.log_path = Path(log) if log else None
        self.realtime = realtime
        self.console = Console(status)
        self.confirm = confirm
        self.stop_requests: list[tuple[int, int]] = []
        #: The operator's commands during a stop (the runtime's method names), from the console.
        self.operator: list[str] = []
        self.events: list[tuple[float, str, str]] = []
        self.frames: Frames | None = None
        self.server: MotorServer | None = None
        self.sim: _core.SimMotors | None = None
        self.t0 = 0.0
        self.loop_start = math.inf
        self.logw: SessionLog | None = None
        self.live_port = live
        self.live = None
        self.pose_deg: list[float] = []
        self.old_handlers: dict = {}
        self.conditions: LoopConditions | None = None

    # --- the phases -------------------------------------------------------------------------
    def run(self) -> Summary:
        """Open the buses (or simulated motors), probe and confirm, set up, enter the loop's
        conditions, re-read the pose and join the trajectory, arm, loop; then, on every way
        out, leave the loop's conditions, shut the motors down (confirmed), close, summarize."""
        summary = Summary(warnings=list(self.p.warnings))
        self.t0 = time.perf_counter()
        try:
            self.frames = frames = self._open()
            self._probe_and_confirm(frames)
            self._set_up()
            self._enter_loop()
            q0, lead = self._join(frames, summary)
            t_start = self._arm(frames)
            self._loop(frames, summary, t_start, q0, lead)
        finally:
            self._leave_loop()
            unconfirmed = self._shutdown()
            self._close()
            self._summarize(summary, unconfirmed)
        summary.events = self.events
        if self.logw is not None:
            summary.log = str(self.log_path)
            summary.emg_samples = self.logw.counts["emg_samples"]
        return summary

    def _open(self) -> Frames:
        """The rig's buses, or simulated motors (and their server) on virtual ones."""
        rig = self.p.rig
        if self.motors == "can":
            return Frames(
                [open_bus(b, f"{rig.source}: bus {i + 1}") for i, b in enumerate(rig.buses)]
            )
        ours, theirs = virtual_pair(len(rig.buses))
        frames = Frames([open_bus(b) for b in ours])
        motors = self._motors()
        sim = self.p.simulated_motors(np.zeros(self.p.built.model.dof), self.faults)
        self.server = MotorServer(
            sim,
            len(motors),
            [open_bus(x) for x in theirs],
            self.session_time,
            on_event=lambda text: self.event(self.session_time(), "motors", text),
        ).start()
        self.sim = sim
        if isinstance(self.emg, FromPerson):
            self.emg.attach(sim, self.server.lock)
        return frames

    def _probe_and_confirm(self, frames: Frames) -> None:
        """Probe every motor (refused on any problem), then the operator's yes to the pose."""
        self.pose_deg = probe(frames, self._motors(), self.p.runtime)
        q0 = self.p.runtime.joint_pose(self.pose_deg)
        if self.confirm is not None and not self.confirm(q0):
            raise SessionError("not confirmed: no torque was sent")

    def _set_up(self) -> None:
        """What the loop needs around it: the stop signals, the log, the live view, the
        warnings said, the loop's own faults, the ``q`` key."""
        p = self.p
        self.old_handlers = signals.install(self._on_signal)
        if self.log_path is not None:
            self.logw = SessionLog(self.log_path, p.names, self._meta(), self._attachments())
        if self.live_port is not None:
            from aanexo.runtime.live import LiveView

            self.live = LiveView(p.names, self.live_port)
            self.event(0.0, "live", f"Foxglove: ws://127.0.0.1:{self.live.port}")
        self._announce()
        # The law's own compute time, for the summary; a Python law's budget ends it (a
        # controlled stop) when it takes longer. Only here, in real time: lock-step never
        # budgets a law, so its results stay the same from one run to the next.
        p.runtime.time_law(p.law_budget_s)
        for f in self.faults:
            if f.kind == "nan":
                p.runtime.inject_nan_torque_at(f.at)
        signals.watch_keys(self.stop_requests, self.operator, self.console.say)

    def _announce(self) -> None:
        """The warnings, and whose limits the session runs with."""
        p = self.p
        for w in p.warnings:
            self.event(0.0, "warning", w)
        if p.subject is None and self.motors == "can":
            self.event(
                0.0,
                "warning",
                "no --subject: the session runs with the model's limits only, not the "
                "person's range of motion, speed and torque",
            )
        elif p.subject is not None:
            self.event(
                0.0,
                "subject",
                "; ".join(f"{k}: {v}" for k, v in p.subject.meta().items()),
            )

    def _enter_loop(self) -> None:
        """The loop's conditions (:mod:`aanexo.runtime.realtime`); a stop asked for by now
        ends the session before any torque."""
        conditions = LoopConditions(self.realtime)
        notes = conditions.enter()
        self.conditions = conditions
        for note in notes:
            self.event(0.0, "warning", note)
        if self.stop_requests:
            raise SessionError("stopped before the start: no torque was sent")

    def _join(self, frames: Frames, summary: Summary) -> tuple[list[float], float]:
        """Immediately before the first torque: where the arm is now, and the trajectory
        joined from there. Returns the pose (joint angles) and the lead-in."""
        self.pose_deg = self._reread_pose(frames)
        q0 = self.p.runtime.joint_pose(self.pose_deg)
        summary.lead_in_s = lead = self.p.start(q0)
        return q0, lead

    def _reread_pose(self, frames: Frames) -> list[float]:
        return reread_pose(frames, self._motors(), self.pose_deg)

    def _arm(self, frames: Frames) -> float:
        """The comm-loss timeout written and confirmed; returns the loop's start."""
        return arm(frames, self.p.runtime, self.clock)

    def _loop(self, frames: Frames, summary: Summary, t_start: float, q0, lead) -> None:
        """The pacer and the tick-time recorder around one tick (:class:`Tick`)."""
        p = self.p
        period = 1.0 / p.rate
        pacer = Pacer(self.clock, t_start, period)
        times = TickTimes(int((p.runtime.end_time + 60.0) * p.rate) + 16, period)
        step = Tick(self, frames, summary, p.built.model.dof, t_start)
        self.loop_start = t_start
        self.emg.start(self.t0 + t_start)
        try:
            while True:
                begin = pacer.wait()
                step.run(pacer.t, begin)
                end = self.clock()
                if times.n == 0:
                    self.event(
                        0.0,
                        "start",
                        f"q0 = {np.round(np.rad2deg(q0), 2).tolist()} deg, "
                        f"lead-in {lead:.2f} s, {p.rate:g} Hz, {self.motors} motors",
                    )
                timing = times.record(pacer.k, pacer.deadline, begin, end)
                done = step.record(pacer.t, timing)
                summary.misses += pacer.advance()
                if done:
                    break
        except Exception as e:
            step.fail(pacer.t, e)
        times.summarize(summary)
        summary.duration_s = pacer.t
        summary.max_error, summary.max_torque = step.max_err.tolist(), step.max_tau.tolist()
        self.console.clear_line()

    def _leave_loop(self) -> None:
        if self.conditions is not None:
            self.conditions.leave()

    def _shutdown(self) -> list[int]:
        """Every way out: torque off on every motor, confirmed, whatever happened before.
        Returns the motors (1-based) that never confirmed."""
        if self.frames is None:
            return []
        return shutdown(self.frames, self._motors(), self.p.runtime)

    def _close(self) -> None:
        """The signals given back; the simulated motors, the buses, the sEMG source and the
        live view closed."""
        signals.restore(self.old_handlers)
        if self.server is not None:
            time.sleep(0.01)
            self.server.stop()
        if self.frames is not None:
            self.frames.close()
        self.emg.close()
        if self.live is not None:
            self.live.close()

    def _summarize(self, summary: Summary, unconfirmed: list[int]) -> None:
        """How it ended into the summary and the log, the log closed, the console's lines
        out."""
        summary.end(self.p.runtime, unconfirmed)
        if self.logw is not None:
            self.logw.event(summary.duration_s, "summary", " | ".join(summary.lines()))
            self.logw.close()
            summary.log_error = self.logw.error or ""
        self.console.close()  # what was said before the summary (or the error) is out

    # --- events, clocks, stop requests ------------------------------------------------------
    def event(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))
        if self.logw is not None:
            self.logw.event(t, kind, text)
        if self.live is not None:
            self.live.event(t, kind, text)
        self.console.event(t, kind, text)

    def clock(self) -> float:
        return time.perf_counter() - self.t0

    def session_time(self) -> float:
        """Time since the first tick (negative before: simulated motors stand still then)."""
        return self.clock() - self.loop_start

    def _on_signal(self, signum, frame) -> None:
        self.stop_requests.append(signals.stop_request(signum))

    def _motors(self):
        return self.p.rig.by_joint

    # --- the log's metadata and attachments -------------------------------------------------
    def _meta(self) -> dict[str, str]:
        import platform

        p = self.p
        return {
            "aanexo": __version__,
            "python": platform.python_version(),
            "platform": platform.platform(),
            "scenario": p.scenario.name,
            "rig": p.rig.name or p.rig.source,
            "motors": self.motors,
            "rate_hz": f"{p.rate:g}",
            "duration_s": f"{p.duration:g}",
            "emg": self.emg.name,
            "emg_fs": f"{self.emg.fs:g}",
            "schedule": f"fine_every={p.rig.runtime['fine_every']} "
            f"status_every={p.rig.runtime['status_every']}",
            "law": p.law,
            **self._models(),
            "law_budget_ms": "" if p.law_budget_s is None else f"{1e3 * p.law_budget_s:g}",
            "faults": " ".join(f"{f.kind}:{f.motor}@{f.at}" for f in self.faults),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "rest_pose_deg": " ".join(f"{np.rad2deg(x):.2f}" for x in p.runtime.rest_pose),
            "torque_limits_nm": " ".join(f"{x:g}" for x in p.runtime.torque_limits),
            **(p.subject.meta() if p.subject is not None else {"subject": "none"}),
        }

    def _models(self) -> dict[str, str]:
        """The controller's model in words, and on simulated motors their plant (with the arm
        the faults add): what the session report names."""
        from aanexo.assemble import model_text, plant_text

        p = self.p
        sc = p.scenario
        out = {"model": model_text(sc.path(sc.raw["model"]["controller"]), p.built.model)}
        if self.motors == "sim":
            arm = [
                f"{f.kg:g} kg more at the wrist (--fault arm)"
                for f in self.faults
                if f.kind == "arm"
            ]
            out["plant"] = ", ".join([plant_text(sc, p.built.plant), *arm])
        return out

    def _attachments(self) -> dict[str, str]:
        p = self.p
        return {
            "scenario.toml": _scenario_text(p.scenario),
            "rig.toml": p.rig.text,
            "model.toml": p.built.model.to_toml_string(),
            **({"subject.toml": p.subject.text} if p.subject is not None else {}),
        }


def _scenario_text(sc: Scenario) -> str:
    from aanexo.scenario import to_toml

    return to_toml(sc.raw)
