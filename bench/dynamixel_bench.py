"""Control-loop rate over the Dynamixel bus emulator: read 5 servos, compute, sync write.

    python bench/dynamixel_bench.py [--cycles 500]

Prints one JSON line per transport: the pty emulator (`stiffgrip emulate dynamixel` in its own
process, 1 Mbps, real time) driven through the SDK with a low-latency timer, and the same loop
in-process on the simulated clock (its wall-clock rate, and the rate the simulated wire allows).
Not a test: the figures depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

from stiffgrip.devices.dynamixel import BusConfig, DynamixelBus, ServoChain
from stiffgrip.emulators.dynamixel import DynamixelBusCore, InProcessPortHandler
from stiffgrip.kinematics import JOINT_NAMES, ArmGeometry, damped_pinv, forward, jacobian

GEOMETRY = ArmGeometry()


def cycle(chain: ServoChain, g: np.ndarray) -> None:
    states = chain.read_state()  # five READs: Protocol 1.0 has no sync read
    theta = np.array([states[name].angle_rad for name in JOINT_NAMES])
    theta_dot = damped_pinv(jacobian(theta, GEOMETRY)) @ (g - forward(theta, GEOMETRY))
    goal = np.clip(theta + 0.02 * 0.1 * theta_dot, GEOMETRY.lower, GEOMETRY.upper)
    chain.write_goals(dict(zip(JOINT_NAMES, goal, strict=True)))


def measure(chain: ServoChain, cycles: int, clock=None) -> dict[str, float]:
    chain.configure()
    chain.enable_torque()
    g = np.array([0.15, 0.05, 0.15])
    periods = []
    start_sim = clock.now() if clock else 0.0
    for _ in range(cycles):
        t0 = time.perf_counter()
        cycle(chain, g)
        periods.append(time.perf_counter() - t0)
    periods_ms = np.array(periods) * 1000
    result = {"cycles": cycles, "wall_rate_hz": round(1000 / periods_ms.mean(), 1),
              "period_ms_median": round(float(np.median(periods_ms)), 3),
              "period_ms_p99": round(float(np.percentile(periods_ms, 99)), 3),
              "retries": chain.bus.stats.retries, "failures": chain.bus.stats.failures}
    if clock is not None:
        result["simulated_bus_rate_hz"] = round(cycles / (clock.now() - start_sim), 1)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=500)
    args = parser.parse_args()
    config = BusConfig.default_rig()
    emulator = subprocess.Popen([sys.executable, "-m", "stiffgrip.cli.main", "emulate",
                                 "dynamixel", "--baud", "1000000"], stdout=subprocess.PIPE,
                                text=True)
    try:
        path = emulator.stdout.readline().strip()
        for latency_ms in (1.0, 16.0):
            bus = DynamixelBus.open(path, 1_000_000, latency_ms, config.retries)
            chain = ServoChain(bus, config)
            result = measure(chain, args.cycles)
            chain.disable_torque()
            chain.close()
            print(json.dumps({"transport": "pty", "baud": 1_000_000,
                              "latency_timer_ms": latency_ms, **result}), flush=True)
    finally:
        emulator.terminate()
        emulator.wait(timeout=5)
    core = DynamixelBusCore({s.id: s.model for s in config.servos})
    port = InProcessPortHandler(core)
    port.openPort()
    chain = ServoChain(DynamixelBus(port, config.retries), config)
    result = measure(chain, args.cycles, port.clock)
    print(json.dumps({"transport": "in-process", "baud": 1_000_000, "latency_timer_ms": 1.0,
                      **result}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
