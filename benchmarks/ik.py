"""IK time and accuracy: our Pinocchio damped-least-squares solver against PyBullet's
calculateInverseKinematics on the same URDF, for the solve the control loop does (a target
up to one 5 cm step from the current pose, gripper down), warm-started from the current
joints. Errors are measured by Pinocchio FK of each returned solution.

    python benchmarks/ik.py [--solves 500]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pybullet as p

from eil.robots.kinematics import DEFAULT_Q, R_DOWN, PandaKinematics
from eil.robots.safety import SafetyLimits
from eil.sim.robot import HOME_TCP, SimRobot


def problems(kin: PandaKinematics, n: int, seed: int = 0):
    """(seed joints, target) pairs: random workspace poses and a random step of <= 5 cm."""
    rng = np.random.default_rng(seed)
    limits = SafetyLimits()
    low, high = np.array(limits.workspace_low), np.array(limits.workspace_high)
    home = kin.ik(np.array(HOME_TCP), DEFAULT_Q)
    out = []
    while len(out) < n:
        start = rng.uniform(low + 0.05, high - 0.05)
        q = kin.ik(start, home)
        step = rng.normal(size=3)
        step *= rng.uniform(0, 0.05) / np.linalg.norm(step)
        out.append((q, np.clip(start + step, low, high)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--solves", type=int, default=500)
    args = parser.parse_args()
    kin = PandaKinematics()
    cases = problems(kin, args.solves)

    ours_t, ours_err = [], []
    for q, target in cases:
        t0 = time.perf_counter()
        sol = kin.ik(target, q)
        ours_t.append(time.perf_counter() - t0)
        ours_err.append(np.linalg.norm(kin.fk(sol) - target))

    robot = SimRobot(task="reach").connect()
    c, body = robot.client, robot.panda
    down = [1.0, 0.0, 0.0, 0.0]  # quaternion (x, y, z, w) of R_DOWN: 180 deg about x
    assert np.allclose(np.array(p.getMatrixFromQuaternion(down)).reshape(3, 3), R_DOWN)
    base_t, base_err = [], []
    for q, target in cases:
        robot._set_joints(q)  # PyBullet IK starts from the body's current joints
        t0 = time.perf_counter()
        sol = c.calculateInverseKinematics(
            body,
            robot.tcp_link,
            target.tolist(),
            down,
            maxNumIterations=100,
            residualThreshold=1e-5,
        )
        base_t.append(time.perf_counter() - t0)
        base_err.append(np.linalg.norm(kin.fk(np.array(sol[:7])) - target))
    robot.close()

    res = {
        "ik_us": round(1e6 * float(np.median(ours_t)), 1),
        "baseline_ik_us": round(1e6 * float(np.median(base_t)), 1),
        "max_err_m": float(np.max(ours_err)),
        "baseline_max_err_m": float(np.max(base_err)),
        "baseline_median_err_m": float(np.median(base_err)),
        "solves": args.solves,
    }
    print(f"pinocchio DLS : {res['ik_us']:8.1f} us/solve, max error {res['max_err_m']:.2e} m")
    print(
        f"pybullet IK   : {res['baseline_ik_us']:8.1f} us/solve, max error "
        f"{res['baseline_max_err_m']:.2e} m"
    )
    print(json.dumps(res))


if __name__ == "__main__":
    main()
