"""The three nodes as processes (installed executables, isolated ROS domain):
window content against the source file, alignment, end clamping, services,
sim time, broken files, live mocap in hold and delay mode.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pytest
import rosutil

rosutil.require_workspace(("m3imic_msgs", "m3imic_reference"))

import amass_fixtures as fx  # noqa: E402
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_reference_readme import assert_policy_accepts  # noqa: E402

from m3imic_core import layout, motion, robot  # noqa: E402
from m3imic_core import rotations as rot  # noqa: E402
from m3imic_msgs.msg import (  # noqa: E402
    EndEffectorReference,
    HumanPoseReference,
    ReferenceStatus,
    RobotReference,
)
from m3imic_msgs.srv import Seek  # noqa: E402
from m3imic_reference import alignment, amass  # noqa: E402
from m3imic_ros.convert import (  # noqa: E402
    pose_arrays,
    pose_msg,
    quat_msg,
    quat_wxyz,
    seconds,
    time_from_ns,
    time_msg,
)
from m3imic_ros.references import decode_reference  # noqa: E402

PKG = "m3imic_reference"
REPO = Path(__file__).resolve().parents[3]
PIPELINE_AMASS = Path(os.environ.get("M3IMIC_DATASET", REPO / "data" / "m3imic_dataset")) / "amass"
ROBOT_XY = np.array([3.0, -2.0])
ROBOT_YAW = math.pi / 2


# ------------------------------------------------------------------ helpers
def odom_publisher(graph, node):
    """Publish the robot's pose (ROBOT_XY, ROBOT_YAW) on the ground-truth odometry at 20 Hz."""
    pub = node.create_publisher(Odometry, "/sim/ground_truth/odom", 10)
    msg = Odometry()
    msg.pose.pose.position = Point(x=ROBOT_XY[0], y=ROBOT_XY[1], z=0.78)
    msg.pose.pose.orientation = quat_msg(
        rot.quat_mul(
            alignment.yaw_to_quat(ROBOT_YAW), rot.axis_angle_to_quat(np.array([0.05, 0.0, 0.0]))
        )
    )
    node.create_timer(0.05, lambda: pub.publish(msg))
    return pub


def collector(node, msg_type, topic):
    got: list = []
    node.create_subscription(msg_type, topic, got.append, 50)
    return got


def match_frame(source: np.ndarray, frame: np.ndarray) -> int:
    """Index of the source frame equal to ``frame`` (the content identifies the clip time)."""
    d = np.abs(source - frame[None]).reshape(len(source), -1).max(axis=1)
    i = int(np.argmin(d))
    assert d[i] < 1e-5, f"published frame is no frame of the source (closest {i}, error {d[i]:.2e})"
    return i


def check_robot_window(
    msg: RobotReference, clip: motion.MotionClip, align: alignment.PlanarAlignment
) -> int:
    """frames[k] == source frame min(i0 + 2k, N - 1), joints and aligned root; returns i0."""
    assert list(msg.joint_names) == list(robot.JOINT_NAMES)
    assert msg.frame_dt == pytest.approx(0.04)
    q = np.array([list(f.positions) for f in msg.frames])
    assert q.shape == (10, 29)
    i0 = match_frame(clip.joint_pos, q[0])
    idx = np.minimum(i0 + 2 * np.arange(10), clip.num_frames - 1)
    np.testing.assert_allclose(q, clip.joint_pos[idx], atol=1e-9)
    exp_p, exp_q = align.apply(clip.root_pos[idx], clip.root_quat[idx])
    got = [pose_arrays(f.root_pose) for f in msg.frames]
    np.testing.assert_allclose(np.array([p for p, _ in got]), exp_p, atol=1e-9)
    np.testing.assert_allclose(
        np.abs(np.sum(np.array([r for _, r in got]) * exp_q, -1)), 1.0, atol=1e-9
    )
    return i0


# ------------------------------------------------------- joint_replay_node
def test_joint_replay_registry_clip_aligned_clamped_and_controlled(ros_graph, start_node):
    clip_path = motion.default_clip_path()
    clip = motion.load_npz(clip_path)  # already 50 fps
    node = ros_graph.node("tester")
    odom_publisher(ros_graph, node)
    robots = collector(node, RobotReference, "/reference/robot")
    status = collector(node, ReferenceStatus, "/reference/status")
    start_node(
        PKG,
        "joint_replay_node",
        parameters={"clip": str(clip_path), "mode": "once", "align_source": "odom"},
    )

    assert ros_graph.spin_until(lambda: len(robots) >= 5, 30.0), (
        "no /reference/robot from joint_replay_node"
    )
    # started at frame 0 under the robot: the clip's first root pose maps to the robot's pose
    align = alignment.align_pose(clip.root_pos[0], clip.root_quat[0], ROBOT_YAW, ROBOT_XY)
    p0, q0 = align.apply(clip.root_pos[0], clip.root_quat[0])
    np.testing.assert_allclose(p0[:2], ROBOT_XY, atol=1e-12)
    assert float(alignment.heading(q0)) == pytest.approx(ROBOT_YAW)
    firsts = [check_robot_window(m, clip, align) for m in robots[:5]]
    assert_policy_accepts("robot", robots[0], now=seconds(robots[0].header.stamp))
    assert firsts[0] <= 25, "playback did not start at the top of the clip"
    idx = [m.frame_index for m in robots[:5]]
    # the index is the 50 fps stream time: it never decreases, and an equal index (timer jitter
    # rounding two ticks to one frame) carries the same frame
    assert all(b >= a for a, b in zip(idx, idx[1:])) and idx[-1] > idx[0], f"frame_index: {idx}"
    for a, b in zip(robots[:4], robots[1:5]):
        if a.frame_index == b.frame_index:
            assert list(a.frames[0].positions) == list(b.frames[0].positions)
    # clip time advances with the stream index (both 50 fps)
    assert firsts[-1] - firsts[0] == pytest.approx(idx[-1] - idx[0], abs=1)

    # pause: the frame is held (all 10 entries), the index keeps growing
    pause = node.create_client(Trigger, "/reference/pause")
    res = ros_graph.call(pause, Trigger.Request())
    assert res is not None and res.success, res
    n = len(robots)
    assert ros_graph.spin_until(lambda: len(robots) >= n + 10, 10.0)
    held = robots[-1]
    q_held = np.array([list(f.positions) for f in held.frames])
    assert np.allclose(q_held, q_held[0]) and robots[-2].frame_index < held.frame_index
    np.testing.assert_allclose(np.array(robots[-5].frames[0].positions), q_held[0])

    # seek near the end, resume: the window clamps at the last frame
    seek = node.create_client(Seek, "/reference/seek")
    res = ros_graph.call(seek, Seek.Request(time=clip.duration - 0.3))
    assert res is not None and res.success, res
    start = node.create_client(Trigger, "/reference/start")
    res = ros_graph.call(start, Trigger.Request())
    assert res is not None and res.success and "resumed" in res.message, res
    n = len(robots)
    assert ros_graph.spin_until(lambda: len(robots) >= n + 3, 10.0)
    # the first playing window after the resume (held windows, all frames equal, may still be in flight)
    moving = [
        m
        for m in robots[max(0, n - 2) :]
        if list(m.frames[0].positions) != list(m.frames[1].positions)
    ]
    assert moving, "no playing window after the resume"
    m = moving[0]
    i0 = check_robot_window(m, clip, align)
    assert clip.num_frames - 17 <= i0 < clip.num_frames - 1
    q = np.array([list(f.positions) for f in m.frames])
    k_last = int(np.ceil((clip.num_frames - 1 - i0) / 2))  # first window entry at or past the end
    np.testing.assert_allclose(q[k_last:], np.tile(clip.joint_pos[-1], (10 - k_last, 1)), atol=1e-9)

    # once: FINISHED, last frame held, reported on the status topic
    assert ros_graph.spin_until(lambda: any(s.state == "FINISHED" for s in status), 10.0), [
        s.state for s in status
    ]
    fin = [s for s in status if s.state == "FINISHED"][-1]
    assert fin.clip == clip_path.stem and fin.duration == pytest.approx(clip.duration)
    assert fin.time == pytest.approx(clip.duration)
    # the held last frame: the status and the windows come on two topics, so a window published
    # before FINISHED may still be the newest received when the status is; wait for a held one
    held = np.tile(clip.joint_pos[-1], (10, 1))

    def holding() -> bool:
        q = np.array([list(f.positions) for f in robots[-1].frames])
        return q.shape == held.shape and np.allclose(q, held, rtol=1e-7, atol=0)

    assert ros_graph.spin_until(holding, 10.0), "no window holding the last frame after FINISHED"
    assert "aligned to odom: yaw" in fin.message, fin.message


def test_joint_replay_g1_moves_csv_as_recorded_and_sim_time(ros_graph, start_node, g1_csv):
    """A 60 fps G1 Moves CSV, resampled to 50 fps; node time from /clock; no alignment."""
    clip = motion.load_csv(g1_csv, fps=60.0).resample(50.0)
    node = ros_graph.node("tester")
    robots = collector(node, RobotReference, "/reference/robot")
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    start_node(
        PKG,
        "joint_replay_node",
        parameters={
            "clip": str(g1_csv),
            "align_source": "none",
            "use_sim_time": True,
            "mode": "loop",
        },
    )
    t = [1000.0]

    def step(n=1):
        for _ in range(n):
            t[0] += 0.02
            clock_pub.publish(Clock(clock=time_msg(t[0])))
            ros_graph.spin_for(0.03)

    assert ros_graph.spin_until(lambda: (step(), len(robots) >= 1)[1], 60.0), (
        "no output on simulated time"
    )
    assert ros_graph.spin_until(lambda: (step(), len(robots) >= 15)[1], 60.0)
    for m in robots[-12:]:
        s = seconds(m.header.stamp)
        assert 1000.0 < s <= t[0] + 1e-6, f"stamp {s} is not simulation time (clock at {t[0]})"
        i0 = check_robot_window(m, clip, alignment.IDENTITY)
        # lockstep: the clip frame IS the stream index (started at frame 0, never paused)
        assert i0 == m.frame_index
    stamps = np.array([seconds(m.header.stamp) for m in robots[-12:]])
    idx = np.array([m.frame_index for m in robots[-12:]])
    np.testing.assert_allclose(np.diff(idx), np.round(np.diff(stamps) * 50), atol=0)


def test_standing_clock_sends_the_current_window_paused_sim_start(ros_graph, start_node):
    """A lockstep sim paused at t = 0 repeats /clock with the same time: the node starts playback
    and sends frame 0 then (a timer on the node clock alone would wait for the clock to move), again
    on every repeat, and the stream goes on from there once the clock moves."""
    node = ros_graph.node("tester")
    robots = collector(node, RobotReference, "/reference/robot")
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    start_node(
        PKG,
        "joint_replay_node",
        parameters={
            "clip": str(motion.default_clip_path()),
            "align_source": "none",
            "use_sim_time": True,
            "mode": "once",
        },
    )
    t_ns = [0]

    def repeat():  # what a paused or waiting lockstep sim does (every 0.5 s there; faster here)
        clock_pub.publish(Clock(clock=time_from_ns(t_ns[0])))
        ros_graph.spin_for(0.1)

    assert ros_graph.spin_until(lambda: (repeat(), len(robots) >= 3)[1], 60.0), (
        "no window on a standing clock"
    )
    assert {(seconds(m.header.stamp), m.frame_index) for m in robots} == {(0.0, 0)}, (
        "not frame 0 at t = 0, repeated"
    )
    n0 = len(robots)
    t_ns[0] = 20_000_000  # the sim resumes: one control period
    assert ros_graph.spin_until(lambda: (repeat(), len(robots) > n0)[1], 30.0)
    assert (seconds(robots[n0].header.stamp), robots[n0].frame_index) == (0.02, 1)


# ---------------------------------------------------------------- smplx_node
def amass_files(tmp_path) -> list[Path]:
    made = fx.write(tmp_path / "test_made_walk.npz", fps=120.0, seconds=2.0)
    # real human capture (Bandai BVH -> AMASS-format SMPL-X by the data pipeline), a walk if there is one
    real = sorted(PIPELINE_AMASS.glob("*.npz")) if PIPELINE_AMASS.is_dir() else []
    real = ([f for f in real if "walk" in f.name] or real)[:1]
    return [made, *real]


def test_smplx_node_window_against_source_and_heading_alignment(ros_graph, start_node, tmp_path):
    imu_yaw = -0.7
    for path in amass_files(tmp_path):
        src = amass.load_resampled(path)
        node = ros_graph.node(f"tester_{path.stem}")
        humans = collector(node, HumanPoseReference, "/reference/human")
        imu = Imu()
        imu.orientation = quat_msg(alignment.yaw_to_quat(imu_yaw))
        imu_pub = node.create_publisher(Imu, "/imu", 10)
        node.create_timer(0.05, lambda: imu_pub.publish(imu))
        proc = start_node(
            PKG,
            "smplx_node",
            node_name=f"smplx_{path.stem}",
            parameters={"clip": str(path), "mode": "once"},
        )
        assert ros_graph.spin_until(lambda: len(humans) >= 3, 30.0), (
            f"no /reference/human for {path}"
        )
        assert list(humans[0].joint_names) == list(layout.SMPLX_BODY_JOINTS)
        # heading of the first played root = the IMU heading; the rest turns with the recorded motion
        first_root = src.root_quat[0]
        a = alignment.align_pose(np.zeros(3), first_root, imu_yaw, None, alignment.SMPLX_FORWARD)
        # and near the end of the clip (seek): the window clamps at the last frame
        res = ros_graph.call(
            node.create_client(Seek, "/reference/seek"), Seek.Request(time=src.duration - 0.2)
        )
        assert res is not None and res.success
        n = len(humans)
        assert ros_graph.spin_until(lambda: len(humans) >= n + 4, 10.0)
        checked_end = False
        for m in humans[:3] + humans[max(3, n - 2) : n + 4]:
            aa = np.array([[[v.x, v.y, v.z] for v in f.body_pose] for f in m.frames])
            assert aa.shape == (10, 21, 3)
            q = rot.axis_angle_to_quat(aa)
            dist = np.abs(np.einsum("njc,jc->nj", src.body_quat, q[0])).mean(
                axis=1
            )  # q and -q: one rotation
            i0 = int(np.argmax(dist))
            assert dist[i0] > 1 - 1e-9, f"{path.name}: published pose is no frame of the file"
            idx = np.minimum(i0 + 2 * np.arange(10), src.num_frames - 1)
            np.testing.assert_allclose(np.abs(np.sum(q * src.body_quat[idx], -1)), 1.0, atol=1e-9)
            checked_end |= bool(idx[-1] == src.num_frames - 1 and idx[0] < src.num_frames - 1)
            if path.name.startswith("test_made"):
                # against the analytic truth of the file (slerp resampling, not linear axis-angle)
                truth = rot.axis_angle_to_quat(fx.pose_body(idx / 50.0))
                assert np.abs(np.sum(q * truth, -1)).min() > np.cos(5e-4 / 2)
            assert_policy_accepts("human", m, now=seconds(m.header.stamp))
            root = np.array([quat_wxyz(f.root_orientation) for f in m.frames])
            np.testing.assert_allclose(
                np.abs(np.sum(root * a.rotate(src.root_quat[idx]), -1)), 1.0, atol=1e-9
            )
        assert checked_end, "no window reached past the end of the clip"
        assert float(
            alignment.heading(a.rotate(first_root), alignment.SMPLX_FORWARD)
        ) == pytest.approx(imu_yaw)
        proc.stop()


# ---------------------------------------------------------- broken files
def _csv(tmp_path, name, rows):
    p = tmp_path / name
    p.write_text("\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    return p


def broken_cases(tmp_path):
    good = np.tile(np.r_[0.0, 0.0, 0.78, 0.0, 0.0, 0.0, 1.0, robot.DEFAULT_JOINT_POS], (20, 1))
    nan = good.copy()
    nan[7, 12] = np.nan
    deg = good.copy()
    deg[:, 7 + 3] = 38.0  # a knee in degrees
    cases = [
        (
            "joint_replay_node",
            {"clip": str(_csv(tmp_path, "short_row.csv", [good[0], good[1, :35]]))},
            "row 2 has 35 columns, expected 36",
        ),
        ("joint_replay_node", {"clip": str(_csv(tmp_path, "nan.csv", nan))}, "row 8 has a NaN"),
        (
            "joint_replay_node",
            {"clip": str(_csv(tmp_path, "degrees.csv", deg))},
            "left_knee_joint = 38.000 rad",
        ),
        ("joint_replay_node", {"clip": str(tmp_path / "missing.csv")}, "no such file"),
        (
            "joint_replay_node",
            {"clip": str(_csv(tmp_path, "ok.csv", good)), "csv_fps": 0.0},
            "csv_fps",
        ),
        (
            "mocap_ee_node",
            {"source": "file", "clip": str(_csv(tmp_path, "ee_nan.csv", nan))},
            "row 8 has a NaN",
        ),
        (
            "smplx_node",
            {"clip": str(fx.write(tmp_path / "no_trans.npz", trans=None))},
            "missing field 'trans'",
        ),
        (
            "smplx_node",
            {"clip": str(fx.write(tmp_path / "rate.npz", mocap_frame_rate=np.array(5000.0)))},
            "mocap_frame_rate = 5000.0 is outside",
        ),
        (
            "smplx_node",
            {
                "clip": str(
                    fx.write(tmp_path / "shape.npz", seconds=0.2, pose_body=np.zeros((25, 66)))
                )
            },
            "pose_body has shape (25, 66)",
        ),
        ("smplx_node", {}, "no file to play"),
        ("mocap_ee_node", {"live_mode": "predict"}, "live_mode"),
        (
            "joint_replay_node",
            {"clip": str(motion.default_clip_path()), "alignsource": "none"},
            "unknown parameter 'alignsource' (did you mean 'align_source'?)",
        ),
    ]
    # wrong joint names in the project format
    clip = motion.MotionClip(
        fps=50.0,
        root_pos=good[:, :3],
        root_quat=np.tile([1.0, 0, 0, 0], (20, 1)),
        joint_pos=good[:, 7:],
    )
    p = tmp_path / "names.npz"
    clip.save(p)
    d = dict(np.load(p))
    d["joint_names"] = np.array(list(robot.ISAACLAB_JOINT_NAMES))
    np.savez(p, **d)
    cases.append(
        ("joint_replay_node", {"clip": str(p)}, "joint_names differ from the G1 SDK order")
    )
    # mjlab-style npz with 28 joints
    p = tmp_path / "joints28.npz"
    np.savez(
        p,
        fps=np.array([50.0]),
        joint_pos=np.zeros((20, 28)),
        body_pos_w=np.zeros((20, 30, 3)),
        body_quat_w=np.tile([1.0, 0, 0, 0], (20, 30, 1)),
    )
    cases.append(
        ("joint_replay_node", {"clip": str(p)}, "joint_pos has shape (20, 28), expected (T, 29)")
    )
    return cases


def test_broken_files_exit_2_naming_file_and_problem(ros_graph, start_node, tmp_path):
    node = ros_graph.node("watcher")
    published = {
        t: collector(node, ty, t)
        for t, ty in (
            ("/reference/robot", RobotReference),
            ("/reference/human", HumanPoseReference),
            ("/reference/ee", EndEffectorReference),
        )
    }
    cases = broken_cases(tmp_path)
    procs = [
        start_node(PKG, exe, node_name=f"broken_{i}", parameters=params)
        for i, (exe, params, _) in enumerate(cases)
    ]
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and any(p.alive() for p in procs):
        ros_graph.spin_for(0.2)
    problems = []
    for (exe, params, expected), proc in zip(cases, procs):
        alive = proc.alive()
        rc = proc.stop()
        log = proc.log_path.read_text(errors="replace")
        if (
            alive
            or rc != 2
            or expected not in log
            or ("clip" in params and Path(params["clip"]).name not in log)
        ):
            problems.append(
                f"{exe} {params}: rc {rc}{' (still running)' if alive else ''}, expected {expected!r} in:\n{log[-600:]}"
            )
    assert not problems, "\n\n".join(problems)
    assert not any(published.values()), "a node given a broken file published a reference"


# ----------------------------------------------------------- mocap_ee_node
LINKS = (robot.ROOT_BODY, *robot.END_EFFECTOR_BODIES)
OFFSETS = np.array(
    [[0, 0, 0], [0, 0, 0.3], [0.2, 0.25, 0.1], [0.2, -0.25, 0.1], [0, 0.1, -0.7], [0, -0.1, -0.7]],
    float,
)
T_BASE = 3.0  # rig time of the first sample, s; heading = 0.5 rad/s * (t - T_BASE)


def rig_local(t):
    local = OFFSETS.copy()
    local[2, 0] += 0.1 * np.sin(4 * t)
    return local


def rig_pose_array(t: float, stamp_s: float) -> PoseArray:
    yaw = 0.5 * (t - T_BASE)
    root_q = alignment.yaw_to_quat(yaw)
    root_p = np.array([0.8 * (t - T_BASE), 0.3, 0.8])
    pos = root_p + rot.quat_apply(np.tile(root_q, (6, 1)), rig_local(t))
    msg = PoseArray()
    msg.header.stamp = time_msg(stamp_s)
    msg.header.frame_id = "mocap"
    msg.poses = [pose_msg(p, root_q) for p in pos]
    return msg


def run_rig(ros_graph, node, seconds: float, rate: float = 100.0):
    """Stream the rig at ``rate`` for ``seconds``, stamped with the wall clock (= node clock here).

    Samples are due every 1/rate s; a late timer (a loaded machine) sends the overdue ones at once,
    each stamped with its due time, so the stamped stream is regular even when the sending is not.
    """
    pub = node.create_publisher(PoseArray, "/mocap/poses", 100)
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 30.0), (
        "mocap_ee_node did not subscribe"
    )
    ros_graph.spin_for(0.3)
    t_wall0 = time.time()
    sent = []

    def tick():
        now = time.time()
        k = len(sent)
        while t_wall0 + k / rate <= now:
            due = t_wall0 + k / rate
            pub.publish(rig_pose_array(T_BASE + k / rate, due))
            sent.append((due, T_BASE + k / rate))
            k += 1

    timer = node.create_timer(0.5 / rate, tick)
    ros_graph.spin_for(seconds)
    timer.cancel()
    return t_wall0, sent


def check_ee_frames(m: EndEffectorReference, expect_len: int, tol: float):
    """Each frame equals the rig at the time its heading says; returns the times of the frames."""
    assert list(m.link_names) == list(robot.END_EFFECTOR_BODIES)
    assert len(m.frames) == expect_len
    times = []
    for f in m.frames:
        yaw = float(alignment.heading(quat_wxyz(f.root_orientation)))
        t = T_BASE + yaw / 0.5
        pos = np.array([pose_arrays(p)[0] for p in f.poses])
        np.testing.assert_allclose(pos, rig_local(t)[1:], atol=tol)
        times.append(t)
    return np.array(times)


def test_mocap_live_hold_mode(ros_graph, start_node):
    node = ros_graph.node("rig")
    ees = collector(node, EndEffectorReference, "/reference/ee")
    start_node(
        PKG,
        "mocap_ee_node",
        parameters={"live_input": "pose_array", "live_mode": "hold", "align_source": "none"},
    )
    t_wall0, sent = run_rig(ros_graph, node, 2.5)
    assert len(ees) > 20, f"only {len(ees)} /reference/ee messages in 2.5 s of live input"
    for m in ees[-15:]:
        (t,) = check_ee_frames(m, 1, tol=1e-6)  # hold: exactly the newest sample, no future
        assert any(abs(t - ts) < 1e-6 for _, ts in sent), (
            "held frame is not one of the samples sent"
        )
        age = seconds(m.header.stamp) - (t_wall0 + (t - T_BASE))
        assert -1e-3 < age < 0.5, f"hold published a frame {age:.3f} s old (stale_timeout 0.5 s)"
    idx = [m.frame_index for m in ees]
    assert all(b > a for a, b in zip(idx, idx[1:]))
    # the rig stops: after stale_timeout (0.5 s) nothing more is published
    n = len(ees)
    ros_graph.spin_for(1.2)
    n_after = len(ees)
    ros_graph.spin_for(0.5)
    assert len(ees) == n_after and n_after - n < 40


def test_mocap_live_delay_mode_gives_a_true_future(ros_graph, start_node):
    node = ros_graph.node("rig")
    ees = collector(node, EndEffectorReference, "/reference/ee")
    start_node(
        PKG,
        "mocap_ee_node",
        parameters={
            "live_input": "pose_array",
            "live_mode": "delay",
            "delay": 0.36,
            "use_message_stamps": True,
            "align_source": "none",
        },
    )
    t_wall0, sent = run_rig(ros_graph, node, 2.5)
    assert len(ees) > 20, f"only {len(ees)} /reference/ee messages"
    for m in ees[-15:]:
        # interpolated between 100 Hz samples: a line through a 0.1 m, 4 rad/s swing is within 2e-5 m;
        # a frame 0.04 s off would miss by ~16 mm
        times = check_ee_frames(m, 10, tol=1e-4)
        assert_policy_accepts("ee", m, now=seconds(m.header.stamp))
        np.testing.assert_allclose(np.diff(times), 0.04, atol=1e-6)
        # frames[9] is a sample really received (the newest), frames[0] lies 0.36 s before it:
        # the window is a true future of 0.36 s, paid for by 0.36 s (+ input age) of latency
        assert any(abs(times[-1] - ts) < 1e-6 for _, ts in sent), (
            "last frame is not the newest input"
        )
        behind = seconds(m.header.stamp) - (t_wall0 + (times[0] - T_BASE))
        # ... plus the input's own age, which the node bounds by stale_timeout (0.5 s)
        assert 0.36 - 1e-3 < behind < 0.36 + 0.5, behind


def test_mocap_single_hand_typed_frame_is_accepted(ros_graph, start_node):
    node = ros_graph.node("hand")
    ees = collector(node, EndEffectorReference, "/reference/ee")
    start_node(
        PKG,
        "mocap_ee_node",
        parameters={"live_input": "pose_array", "stale_timeout": 0.0, "align_source": "none"},
    )
    pub = node.create_publisher(PoseArray, "/mocap/poses", 10)
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 30.0)
    ros_graph.spin_for(
        1.0
    )  # let the node's side of the discovery finish too (best effort: no resend)
    msg = PoseArray()  # zero stamp, as `ros2 topic pub` sends by default
    msg.poses = [
        Pose(
            position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2]) + 0.76),
            orientation=Quaternion(w=1.0),
        )
        for p in OFFSETS
    ]
    pub.publish(msg)
    assert ros_graph.spin_until(lambda: len(ees) >= 30, 15.0), (
        "a single frame was not accepted and held"
    )
    w = decode_reference("ee", ees[-1])
    np.testing.assert_allclose(w.ee_pos, np.tile(OFFSETS[1:], (10, 1, 1)), atol=1e-9)


def test_mocap_file_mode_playlist_continues_into_the_next_clip(ros_graph, start_node):
    """FK end effectors of registry clips, a playlist: the window crosses into clip 2, whose root heading
    continues from where clip 1 ended."""
    from m3imic_core import scene
    from m3imic_reference.ee_clip import ee_trajectory

    paths = [
        motion.registry_clip_dir() / "WalkandRun" / n
        for n in ("step_rotate_idle_000_002__A026.npz", "jog_forward_loop_003__A022.npz")
    ]
    model = scene.load_model()
    trajs = [ee_trajectory(model, motion.load_npz(p)) for p in paths]
    node = ros_graph.node("tester")
    odom_publisher(ros_graph, node)
    ees = collector(node, EndEffectorReference, "/reference/ee")
    start_node(
        PKG,
        "mocap_ee_node",
        parameters={
            "source": "file",
            "playlist": [str(p) for p in paths],
            "mode": "once",
            "align_source": "odom",
        },
    )
    assert ros_graph.spin_until(lambda: len(ees) >= 2, 40.0), "no /reference/ee in file mode"
    a0 = alignment.align_pose(trajs[0].root_pos[0], trajs[0].root_quat[0], ROBOT_YAW, ROBOT_XY)
    end_p, end_q = a0.apply(trajs[0].root_pos[-1], trajs[0].root_quat[-1])
    a1 = alignment.align_pose(
        trajs[1].root_pos[0], trajs[1].root_quat[0], float(alignment.heading(end_q)), end_p[:2]
    )
    n0 = trajs[0].ee_pos.shape[0]

    # 16 frames before the end of clip 1: the 18-frame window reaches into clip 2 for the next 0.3 s
    res = ros_graph.call(
        node.create_client(Seek, "/reference/seek"), Seek.Request(time=(n0 - 16) / 50.0)
    )
    assert res is not None and res.success
    n = len(ees)
    assert ros_graph.spin_until(lambda: len(ees) >= n + 3, 10.0)

    def first_frame(m):
        return np.array([pose_arrays(p)[0] for p in m.frames[0].poses])

    after = [
        m
        for m in ees[max(0, n - 2) :]
        if np.abs(trajs[0].ee_pos[n0 - 17 :] - first_frame(m)).max(axis=(1, 2)).min() < 1e-9
    ]
    assert after, "no window from the end of clip 1 after the seek"
    m = after[0]
    pos = np.array([[pose_arrays(p)[0] for p in f.poses] for f in m.frames])
    root = np.array([quat_wxyz(f.root_orientation) for f in m.frames])
    i0 = match_frame(trajs[0].ee_pos, pos[0])
    assert n0 - 17 <= i0 < n0 - 1, i0
    crossed = 0
    for k in range(10):
        j = i0 + 2 * k
        clip, frame, a = (0, j, a0) if j < n0 else (1, j - n0, a1)
        crossed += clip
        np.testing.assert_allclose(pos[k], trajs[clip].ee_pos[frame], atol=1e-9)
        assert abs(np.dot(root[k], a.rotate(trajs[clip].root_quat[frame]))) == pytest.approx(
            1.0, abs=1e-9
        )
    assert crossed >= 1, "the window did not continue into the second clip"


def test_mocap_live_pose_stamped_per_link(ros_graph, start_node):
    node = ros_graph.node("rig")
    ees = collector(node, EndEffectorReference, "/reference/ee")
    # one rig instant = one stamp on all 6 topics (use_message_stamps): arrival times of 6 topics would
    # scatter by the executor's scheduling, tens of ms on a loaded machine
    start_node(
        PKG,
        "mocap_ee_node",
        parameters={
            "live_input": "pose_stamped",
            "live_mode": "hold",
            "use_message_stamps": True,
            "align_source": "none",
        },
    )
    from geometry_msgs.msg import PoseStamped

    pubs = {n: node.create_publisher(PoseStamped, f"/mocap/{n}/pose", 10) for n in LINKS}
    assert ros_graph.spin_until(
        lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30.0
    )
    ros_graph.spin_for(0.5)
    t_wall0 = time.time()

    def tick():
        t = T_BASE + (time.time() - t_wall0)
        arr = rig_pose_array(t, time.time())
        for name, pose in zip(LINKS, arr.poses):
            pubs[name].publish(PoseStamped(header=arr.header, pose=pose))

    timer = node.create_timer(0.01, tick)
    ros_graph.spin_for(2.0)
    timer.cancel()
    assert len(ees) > 20, f"only {len(ees)} /reference/ee messages"
    for m in ees[-10:]:
        check_ee_frames(m, 1, tol=1e-6)  # the 6 links of one rig instant, put together exactly
