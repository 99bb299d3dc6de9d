"""Fault injection on the JAW-I stack: the driver and ``JawI`` against the bus emulator (a real
pseudo-terminal, the simulation driving the servos), under each kind of fault.

For each scenario: faults injected, transactions retried, whether the run survived (finished
its steps) or ended in a safe stop, and whether every servo that still answers had its torque
off afterwards. Also the bus's cost per control step (one SYNC_WRITE and one SYNC_READ).

Prints a table and writes ``bench/results/jaw_i_faults.json``.

    python bench/jaw_i_faults.py [--steps 200]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pgm_snake.files import write_text_atomic  # noqa: E402
from robots.jaw_i.emulator import BusEmulator, Faults  # noqa: E402
from robots.jaw_i.robot import BusLost, JawI  # noqa: E402

SCENARIOS = {
    "none": (Faults(), None),
    "drop 5 %": (Faults(drop=0.05), None),
    "corrupt 5 %": (Faults(corrupt=0.05), None),
    "late 5 %": (Faults(late=0.05, late_delay=0.1), None),
    "all three 5 %": (Faults(drop=0.05, corrupt=0.05, late=0.05, late_delay=0.1), None),
    "servo 4 dies at step 50": (Faults(), ("kill", 4)),
    "servo 3 overloads at step 50": (Faults(), ("overload", 3)),
    "controller stops at step 50": (Faults(), ("stall", None)),
}


def run(name: str, faults: Faults, event, steps: int) -> dict:
    with BusEmulator("desk", seed=0, faults=faults) as emu:
        robot = JawI(emu.port, pace=False, retries=3, watchdog_timeout=0.3)
        outcome, t_bus = "survived", []
        try:
            with robot:
                robot.reset()
                for k in range(steps):
                    if k == 50 and event is not None:
                        kind, arg = event
                        if kind == "kill":
                            emu.kill(arg)
                        elif kind == "overload":
                            emu.overload(arg)
                        else:
                            time.sleep(0.6)  # no commands: the watchdog must act
                    t0 = time.perf_counter()
                    robot.command(0.5 * np.sin(0.2 * k + np.arange(6)))
                    robot.observe()
                    t_bus.append(time.perf_counter() - t0)
                    robot.advance()
        except BusLost as err:
            outcome = f"safe stop at step {k}: {str(err)[:70]}"
        states = emu.torque_states()
        silent = emu.faults.dead
        torque_off = not any(v for i, v in states.items() if i not in silent)
        return {"scenario": name, "injected": dict(emu.injected), "injected_total": sum(emu.injected.values()),
                "retries": robot.bus.counts["retry"], "outcome": outcome, "safe_stops": robot.safe_stops,
                "torque_off_after": torque_off, "bus_ms_median": 1000 * float(np.median(t_bus)) if t_bus else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    rows = []
    print(f"{'scenario':<30} {'injected':>8} {'retries':>7} {'torque off':>10} {'bus ms':>7}  outcome")
    for name, (faults, event) in SCENARIOS.items():
        r = run(name, faults, event, args.steps)
        rows.append(r)
        print(f"{name:<30} {r['injected_total']:>8} {r['retries']:>7} {str(r['torque_off_after']):>10} "
              f"{r['bus_ms_median'] or 0:>7.2f}  {r['outcome']}", flush=True)
    survived = sum(r["outcome"] == "survived" for r in rows)
    print(f"\n{sum(r['injected_total'] for r in rows)} faults injected; {survived} of {len(rows)} runs finished; "
          f"{sum(r['safe_stops'] for r in rows)} safe stops; torque off after every run: {all(r['torque_off_after'] for r in rows)}")
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    write_text_atomic(out / "jaw_i_faults.json", json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
