"""Flight-layer benchmark: aircraft-steps/s of ``Aircraft.fly`` + guidance vs a bare JSBSim loop.

Both sides fly the same trimmed f16s (built by :class:`mrtgn.sim.aircraft.Aircraft`, so the trim
is identical) in the same process, interleaved per control period like the world loop:

- reference: per control period, ``physics_hz / control_hz`` bare ``fdm.run()`` calls per
  aircraft, hands off;
- flown: per control period, ``guide(goal, ...)`` + ``Aircraft.fly(command, 1 / control_hz)``
  per aircraft (autopilot, FCS writes, physics, state read, divergence checks), the aircraft
  cycling through FlyTo / Orbit / Pursue / Weave goals.

The two sides alternate ``--repeats`` times on fresh aircraft, each timed in process CPU time
(``time.process_time``: time the process is descheduled on a shared machine does not count), and
the best of each side is kept; alternating means both sides see the same background load. The
ratio flown / bare is the figure of merit (1.0 = control costs nothing; the issue's goal for the
whole simulation is >= 0.6).

    .venv/bin/python -m bench.bench_flight [--aircraft 8] [--seconds 30] [--repeats 5]
"""

from __future__ import annotations

import argparse
import math
import time

from mrtgn.sim.aircraft import Aircraft, InitialState
from mrtgn.sim.frames import GeoOrigin
from mrtgn.sim.guidance import FlyTo, Orbit, Pursue, Weave, guide

ORIGIN = GeoOrigin(30.0, 10.0)


def make_fleet(count: int, physics_hz: float) -> list[Aircraft]:
    return [
        Aircraft(
            "f16",
            InitialState(3000.0 * i, -2000.0 * i, 4000.0 + 300.0 * i, 0.4 * i, 220.0 + 5.0 * i),
            ORIGIN,
            physics_hz=physics_hz,
        )
        for i in range(count)
    ]


def goal_for(index: int, t_s: float):
    """A mix of the guidance laws, so the benchmark exercises each of them."""
    kind = index % 4
    if kind == 0:
        return FlyTo(40000.0, 60000.0, 5000.0, 250.0)
    if kind == 1:
        return Orbit(10000.0, 5.0 * t_s, 0.0, 5.0, 8000.0, 4500.0, 240.0, clockwise=True)
    if kind == 2:
        return Pursue(-20000.0 + 200.0 * t_s, 30000.0, 200.0, 0.0, 5000.0, 260.0)
    return Weave(math.radians(30.0), math.radians(35.0), 40.0, 4000.0, 230.0)


def time_bare(count: int, seconds: float, physics_hz: float, control_hz: float) -> float:
    fleet = make_fleet(count, physics_hz)
    runs = [a.fdm.run for a in fleet]
    steps = range(int(round(physics_hz / control_hz)))
    periods = int(round(seconds * control_hz))
    start = time.process_time()
    for _ in range(periods):
        for run in runs:
            for _ in steps:
                run()
    return time.process_time() - start


def time_flown(count: int, seconds: float, physics_hz: float, control_hz: float) -> float:
    fleet = make_fleet(count, physics_hz)
    dt_s = 1.0 / control_hz
    periods = int(round(seconds * control_hz))
    start = time.process_time()
    for k in range(periods):
        states = {i: a.state() for i, a in enumerate(fleet)}
        t_s = k * dt_s
        for i, aircraft in enumerate(fleet):
            command = guide(goal_for(i, t_s), states[i], states, min_alt_m=300.0)
            aircraft.fly(command, dt_s)
    return time.process_time() - start


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aircraft", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--physics-hz", type=float, default=60.0)
    parser.add_argument("--control-hz", type=float, default=10.0)
    args = parser.parse_args(argv)

    steps = args.aircraft * int(round(args.seconds * args.physics_hz))
    bare_times, flown_times = [], []
    run_args = (args.aircraft, args.seconds, args.physics_hz, args.control_hz)
    for _ in range(args.repeats):
        bare_times.append(time_bare(*run_args))
        flown_times.append(time_flown(*run_args))
    bare, flown = min(bare_times), min(flown_times)
    print(
        f"{args.aircraft} f16, {args.seconds:g} s at {args.physics_hz:g} Hz physics / "
        f"{args.control_hz:g} Hz control, best of {args.repeats} alternating runs (CPU time)"
    )
    print(f"bare fdm.run() loop : {steps / bare:10.0f} aircraft-steps/s")
    print(f"Aircraft.fly+guide  : {steps / flown:10.0f} aircraft-steps/s")
    print(f"ratio flown / bare  : {bare / flown:10.3f}")


if __name__ == "__main__":
    main()
