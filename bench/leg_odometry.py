"""How far ``leg_odometry`` drifts on a recorded run: a bag from ``demo --record`` (its
/joint_states, /imu and the sim's /sim/ground_truth/odom), the estimate replayed from the first
two against the third.

    python bench/leg_odometry.py outputs/demo/bag_robot

Prints the path the pelvis walked, the estimate's error at the end (absolute and as a share of
the path) and the displacement each counts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from m3imic_bringup import bag
from m3imic_controller.leg_odometry import LegOdometry
from m3imic_core import robot


def read(path: Path) -> tuple[list[float], dict, dict, dict]:
    """Stamps present in all three topics, and joint angles (SDK order), IMU wxyz, true pelvis."""
    js, imu, gt = {}, {}, {}
    topics = ["/joint_states", "/imu", "/sim/ground_truth/odom"]
    for topic, _, m in bag.read_messages(path, topics):
        t = round(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, 4)
        if topic == "/joint_states":
            order = [list(m.name).index(n) for n in robot.JOINT_NAMES]
            js[t] = np.asarray(m.position, dtype=np.float64)[order]
        elif topic == "/imu":
            o = m.orientation
            imu[t] = np.array([o.w, o.x, o.y, o.z])
        else:
            p = m.pose.pose.position
            gt[t] = np.array([p.x, p.y, p.z])
    return sorted(set(js) & set(imu) & set(gt)), js, imu, gt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="a bag folder written by `demo --record`")
    a = ap.parse_args(argv)
    try:
        stamps, js, imu, gt = read(a.bag)
    except bag.BagError as e:
        print(f"leg_odometry: {e}", file=sys.stderr)
        return 2
    if len(stamps) < 2:
        print(f"leg_odometry: {a.bag}: no /joint_states, /imu and ground truth at the same stamps")
        return 2
    od = LegOdometry()
    od.reset(gt[stamps[0]])
    est = np.array([od.update(js[t], imu[t]) for t in stamps])
    true = np.array([gt[t] for t in stamps])
    path = float(np.linalg.norm(np.diff(true[:, :2], axis=0), axis=1).sum())
    end = float(np.linalg.norm(est[-1, :2] - true[-1, :2]))

    def disp(x: np.ndarray) -> float:
        return float(np.linalg.norm(x[-1, :2] - x[0, :2]))

    print(
        f"{len(stamps)} samples over {stamps[-1] - stamps[0]:.1f} s: the pelvis walked {path:.2f} m; "
        f"the estimate ends {end:.2f} m off ({100 * end / max(path, 1e-9):.0f} % of the path), "
        f"displacement {disp(est):.2f} m against {disp(true):.2f} m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
