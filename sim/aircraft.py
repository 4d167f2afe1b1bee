"""One JSBSim-flown aircraft: trimmed at its initial condition, flown by the autopilot.

Each :class:`Aircraft` owns one ``jsbsim.FGFDMExec`` (quiet), loaded with the airframe's model,
initialised at the geodetic point of its local initial state, engines running, fully trimmed.
:meth:`Aircraft.fly` runs the autopilot and the physics for one control period and raises
:class:`FlightDiverged` the moment the flight leaves the physically meaningful region (NaN,
extreme rates or speeds, ground contact, below the minimum height above terrain).

Speed: every property read and write goes through the bound methods of cached
``FGPropertyNode`` objects (0.07 us a read against 0.28 us for ``get_property_value``), the
autopilot runs once per control step (see :mod:`mrtgn.sim.autopilot` for why), the physics loop
in between is a bare ``fdm.run()`` loop, and the state is a NamedTuple (one is built per aircraft
per control step; a frozen dataclass costs three times as much to build).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import jsbsim

from mrtgn.sim.airframes import AirframeSpec, airframe_spec
from mrtgn.sim.autopilot import Autopilot, AutopilotCommand
from mrtgn.sim.frames import EnuProjector, GeoOrigin

FT_M = 0.3048
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_remainder = math.remainder
# Thresholds past which a state is not flight any more (the f16 rolls at ~5 rad/s at most).
MAX_SPEED_MPS = 1000.0
MAX_BODY_RATE_RAD_S = 20.0
STALL_SPEED_FRACTION = 0.5  # of the airframe's minimum speed
GEAR_CHECK_AGL_M = 20.0  # read weight-on-wheels only below this height



class _QuietLogger(jsbsim.FGLogger):
    """Keeps JSBSim's log records (e.g. "wdot doesn't appear to be trimmable") off the console;
    the last few are kept so a trim failure can say why."""

    def __init__(self, keep: int = 8):
        super().__init__()
        self.records: deque[str] = deque(maxlen=keep)
        self._parts: list[str] = []

    def set_level(self, level) -> None:
        self._parts = []

    def message(self, message: str) -> None:
        self._parts.append(message)

    def flush(self) -> None:
        text = "".join(self._parts).strip()
        if text:
            self.records.append(" ".join(text.split()))
        self._parts = []


# JSBSim prints a banner and trim reports at debug level >= 1 (a process-wide static) and routes
# every other record to a process-wide logger; both are silenced once, at import.
jsbsim.FGJSBBase().debug_lvl = 0
_LOG = _QuietLogger()
jsbsim.set_logger(_LOG)


class FlightDiverged(Exception):
    """The flight left the flyable region; ``reason`` says how (for the scenario manifest)."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


@dataclass(frozen=True)
class InitialState:
    """Initial condition in the scenario's local frame: ENU metres, altitude MSL, true heading
    (rad, clockwise from north) and true airspeed. Trimmed wings-level, flight-path angle 0."""

    x_m: float
    y_m: float
    alt_m: float
    heading_rad: float
    speed_mps: float


class AircraftState(NamedTuple):
    """A sample of one aircraft in the local frame (ENU, z = altitude MSL).

    ``vx, vy, vz`` are the velocity over the ground in the local east/north/up axes at the
    aircraft; ``yaw`` is the true heading clockwise from north in (-pi, pi]; ``speed_mps`` is the
    true airspeed (equal to the ground speed without wind); ``turn_rate_rad_s`` the heading rate
    (used by formation guidance to follow a turning leader). A NamedTuple (``_replace`` for a
    modified copy) because one is built per aircraft per control step.
    """

    time_s: float
    x_m: float
    y_m: float
    z_m: float
    vx_mps: float
    vy_mps: float
    vz_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    speed_mps: float
    alt_agl_m: float
    turn_rate_rad_s: float = 0.0  # heading rate d(yaw)/dt, positive turning right


class _Nodes:
    """Cached property nodes (reads via ``get_double_value``)."""

    READ = {
        "time_s": "simulation/sim-time-sec",
        "lat_deg": "position/lat-geod-deg",
        "lon_deg": "position/long-gc-deg",
        "alt_m": "position/h-sl-meters",
        "agl_ft": "position/h-agl-ft",
        "v_north_fps": "velocities/v-north-fps",
        "v_east_fps": "velocities/v-east-fps",
        "v_down_fps": "velocities/v-down-fps",
        "phi_rad": "attitude/phi-rad",
        "theta_rad": "attitude/theta-rad",
        "psi_rad": "attitude/psi-rad",
        "vt_fps": "velocities/vt-fps",
        "p_rad_s": "velocities/p-rad_sec",
        "q_rad_s": "velocities/q-rad_sec",
        "r_rad_s": "velocities/r-rad_sec",
        "psidot_rad_s": "velocities/psidot-rad_sec",
        "wow": "gear/wow",
    }
    WRITE = {
        "aileron": "fcs/aileron-cmd-norm",
        "elevator": "fcs/elevator-cmd-norm",
        "rudder": "fcs/rudder-cmd-norm",
        "throttle": "fcs/throttle-cmd-norm",
    }

    def __init__(self, fdm: jsbsim.FGFDMExec):
        pm = fdm.get_property_manager()
        for key, name in {**self.READ, **self.WRITE}.items():
            node = pm.get_node(name, False)
            if node is None:
                raise RuntimeError(f"JSBSim model has no property {name}")
            setattr(self, key, node)


class Aircraft:
    """One trimmed JSBSim aircraft flown by the heading/altitude/speed autopilot.

    The autopilot is evaluated every ``physics_hz / control_hz`` physics steps (the control rate,
    10 Hz by default); :meth:`fly` is normally called once per control period.
    """

    def __init__(
        self,
        airframe: str,
        init: InitialState,
        origin: GeoOrigin,
        physics_hz: float = 60.0,
        terrain_elevation_m: float = 0.0,
        min_agl_m: float = 30.0,
        control_hz: float = 10.0,
    ):
        self.spec: AirframeSpec = airframe_spec(airframe)
        if physics_hz <= 0 or control_hz <= 0:
            raise ValueError("physics_hz and control_hz must be positive")
        steps = physics_hz / control_hz
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(
                f"physics_hz ({physics_hz:g}) must be a whole multiple of control_hz "
                f"({control_hz:g})"
            )
        self.physics_hz = float(physics_hz)
        self.control_hz = float(control_hz)
        self.steps_per_control = int(round(steps))
        self.min_agl_m = float(min_agl_m)
        self.terrain_elevation_m = float(terrain_elevation_m)
        self.projector = EnuProjector(origin)
        self._stall_speed_mps = STALL_SPEED_FRACTION * self.spec.min_speed_mps

        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.disable_output()
        if not fdm.load_model(self.spec.name):
            raise RuntimeError(f"JSBSim could not load model {self.spec.name}")
        fdm.set_dt(1.0 / self.physics_hz)
        lat_deg, lon_deg, alt_m = self.projector.to_geodetic(init.x_m, init.y_m, init.alt_m)
        fdm["ic/lat-geod-deg"] = lat_deg
        fdm["ic/long-gc-deg"] = lon_deg
        fdm["ic/h-sl-ft"] = alt_m / FT_M
        fdm["ic/terrain-elevation-ft"] = self.terrain_elevation_m / FT_M
        fdm["ic/psi-true-deg"] = math.degrees(init.heading_rad) % 360.0
        fdm["ic/vt-fps"] = init.speed_mps / FT_M
        fdm["ic/gamma-deg"] = 0.0
        if not fdm.run_ic():
            raise FlightDiverged(f"JSBSim rejected the initial condition of {self.spec.name}")
        fdm["propulsion/set-running"] = -1  # trim needs the engines running
        _LOG.records.clear()
        try:
            fdm["simulation/do_simple_trim"] = 1  # full trim
        except jsbsim.TrimFailureError as exc:
            why = "; ".join(_LOG.records) or str(exc)
            raise FlightDiverged(
                f"trim failed for {self.spec.name} at {alt_m:.0f} m, {init.speed_mps:.0f} m/s: "
                f"{why}"
            ) from None
        self.fdm = fdm
        self._run = fdm.run
        self._n = n = _Nodes(fdm)
        # bound methods, looked up once: the per-step reads and writes of fly()
        self._reads = tuple(getattr(n, key).get_double_value for key in self._STATE_READS)
        self._rates = (n.p_rad_s.get_double_value, n.q_rad_s.get_double_value, n.r_rad_s.get_double_value)
        self._wow = n.wow.get_double_value
        self._writes = tuple(getattr(n, key).set_double_value for key in _Nodes.WRITE)
        self._to_en = self.projector.to_en
        self._dt_s = 1.0 / self.control_hz
        self._steps = range(self.steps_per_control)
        self.autopilot = Autopilot(self.spec)
        self.autopilot.reset(trim_throttle_norm=n.throttle.get_double_value())
        self._state = self._read_state()
        self._check(self._state)

    _STATE_READS = ("time_s", "lat_deg", "lon_deg", "alt_m", "v_east_fps", "v_north_fps", "v_down_fps",
                    "phi_rad", "theta_rad", "psi_rad", "vt_fps", "agl_ft", "psidot_rad_s")

    # ------------------------------------------------------------------ state
    def _read_state(self) -> AircraftState:
        time_s, lat_deg, lon_deg, alt_m, v_east, v_north, v_down, phi, theta, psi, vt, agl, psidot = self._reads
        x_m, y_m = self._to_en(lat_deg(), lon_deg())  # z is the altitude MSL itself (frames.py)
        yaw = _remainder(psi(), _TWO_PI)  # wrap_pi, inlined: (-pi, pi]
        return AircraftState(
            time_s(), x_m, y_m, alt_m(),
            v_east() * FT_M, v_north() * FT_M, -v_down() * FT_M,
            phi(), theta(), _PI if yaw <= -_PI else yaw,
            vt() * FT_M, agl() * FT_M, psidot(),
        )

    def state(self) -> AircraftState:
        """The state after the last :meth:`fly` (or the trimmed initial state)."""
        return self._state

    def _check(self, s: AircraftState) -> None:
        """Raise :class:`FlightDiverged` if ``s`` is not flight any more."""
        get_p, get_q, get_r = self._rates
        p = get_p()
        q = get_q()
        r = get_r()
        # one test for every NaN/inf: any non-finite term makes the sum non-finite
        total = (
            s.x_m + s.y_m + s.z_m + s.vx_mps + s.vy_mps + s.vz_mps + s.roll_rad + s.pitch_rad
            + s.yaw_rad + s.speed_mps + s.alt_agl_m + p + q + r
        )  # fmt: skip
        if not math.isfinite(total):
            raise FlightDiverged(f"NaN or infinite state at t={s.time_s:.2f} s")
        rate = max(abs(p), abs(q), abs(r))
        if s.speed_mps > MAX_SPEED_MPS or rate > MAX_BODY_RATE_RAD_S:
            raise FlightDiverged(
                f"extreme state at t={s.time_s:.2f} s: speed {s.speed_mps:.0f} m/s, "
                f"body rates {rate:.1f} rad/s"
            )
        if s.speed_mps < self._stall_speed_mps:
            raise FlightDiverged(
                f"extreme state at t={s.time_s:.2f} s: airspeed {s.speed_mps:.0f} m/s below "
                f"{self._stall_speed_mps:.0f} m/s (stall)"
            )
        # weight on wheels is only possible within gear height of the ground
        on_ground = s.alt_agl_m < GEAR_CHECK_AGL_M and self._wow() > 0.5
        if s.alt_agl_m <= 0.0 or on_ground:
            raise FlightDiverged(f"ground contact at t={s.time_s:.2f} s")
        if s.alt_agl_m < self.min_agl_m:
            raise FlightDiverged(
                f"below minimum altitude at t={s.time_s:.2f} s: {s.alt_agl_m:.0f} m above "
                f"terrain < {self.min_agl_m:.0f} m"
            )

    # ------------------------------------------------------------------ flight
    def fly(self, command: AutopilotCommand, duration_s: float) -> AircraftState:
        """Fly ``command`` for ``duration_s`` (a whole number of control periods, normally one).

        Each control period: autopilot update from the current state, write the FCS inputs,
        ``steps_per_control`` physics steps, read and check the new state.
        """
        dt_s = self._dt_s
        if duration_s == dt_s:  # the world loop's call: one period
            n_periods = 1
        else:
            periods = duration_s * self.control_hz
            n_periods = int(round(periods))
            if n_periods < 1 or abs(periods - n_periods) > 1e-6:
                raise ValueError(
                    f"duration {duration_s:g} s is not a whole number of control periods "
                    f"(1/{self.control_hz:g} s)"
                )
        set_aileron, set_elevator, set_rudder, set_throttle = self._writes
        run = self._run
        steps = self._steps
        state = self._state
        for _ in range(n_periods):
            aileron, elevator, rudder, throttle = self.autopilot.update(state, command, dt_s)
            set_aileron(aileron)
            set_elevator(elevator)
            set_rudder(rudder)
            set_throttle(throttle)
            for _ in steps:
                run()
            state = self._read_state()
            self._state = state
            self._check(state)
        return state
