"""ROS-free logic of m3imic_bringup: clip arrays, per-frame recorder, node parameters, parity comparison."""

from __future__ import annotations

import numpy as np
import pytest

from m3imic_core import motion, robot
from m3imic_core import rotations as rot

pytest.importorskip("m3imic_train.data.kinematics", reason="m3imic_train not installed")

from m3imic_bringup.clips import ReferenceClip, resolve_clip  # noqa: E402
from m3imic_bringup.parity import compare  # noqa: E402
from m3imic_bringup.recorder import RobotSample, TrackingRecorder  # noqa: E402
from m3imic_bringup.stack import StackConfig, node_parameters  # noqa: E402


@pytest.fixture(scope="module")
def clip():
    return ReferenceClip.load()


def _sample_of_reference(clip, f, stamp, dz=0.0):
    a = clip.arrays
    pos = a["body_pos_w"][f].copy()
    pos[:, 2] += dz
    return RobotSample(
        stamp, pos, a["body_quat_w"][f], a["body_lin_vel_w"][f, 0], a["joint_pos"][f]
    )


def test_clip_is_the_registry_default_at_50_fps_with_dataset_fields(clip):
    assert clip.path == motion.default_clip_path()
    for k in (
        "joint_pos",
        "body_pos_w",
        "body_quat_w",
        "body_lin_vel_w",
        "smplx_pose_body",
        "ee_pos",
    ):
        assert clip.arrays[k].shape[0] == clip.num_frames
    assert clip.arrays["body_pos_w"].shape[1:] == (len(robot.TRACKED_BODIES), 3)
    pos, quat, q = clip.start_pose()
    assert np.all(q >= robot.JOINT_LIMITS[:, 0]) and np.all(q <= robot.JOINT_LIMITS[:, 1])
    np.testing.assert_allclose(np.linalg.norm(quat), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        pos, clip.arrays["body_pos_w"][0, 0], atol=1e-9
    )  # the pelvis is body 0


def test_resolve_clip_names_registry_and_errors(tmp_path):
    assert resolve_clip("") == motion.default_clip_path()
    assert resolve_clip(motion.DEFAULT_CLIP) == motion.default_clip_path()
    with pytest.raises(FileNotFoundError, match="no such file"):
        resolve_clip(tmp_path / "nope.npz")


def test_amass_file_round_trips_through_the_smplx_nodes_loader(clip, tmp_path):
    from m3imic_reference import amass

    path = clip.write_amass(tmp_path / "c.npz")
    m = amass.load_resampled(path)
    assert m.body_quat.shape == (clip.num_frames, 21, 4)
    want = rot.axis_angle_to_quat(clip.arrays["smplx_pose_body"])
    dot = np.abs(np.sum(m.body_quat * want, axis=-1))  # q and -q are the same rotation
    assert dot.min() > 1 - 1e-9
    np.testing.assert_allclose(m.trans, clip.arrays["root_pos"], atol=1e-9)


def test_recorder_counts_each_frame_once_from_the_reference_start(clip):
    rec = TrackingRecorder(clip, seconds=1.0)
    assert rec.last_frame == 50
    t_start = 3.0
    # samples before the reference timing is known wait, and are scored once it is
    assert not rec.add(_sample_of_reference(clip, 0, t_start))
    assert not rec.add(_sample_of_reference(clip, 1, t_start + 0.02))
    assert rec.frames == []
    rec.on_reference(t_start + 0.04, frame_index=2)  # second message seen first: start = 3.0
    assert rec.reference_start == pytest.approx(t_start)
    assert rec.frames == [1]  # frame 0 is the initial state, frame 1 came early
    assert not rec.add(_sample_of_reference(clip, 1, t_start + 0.02))  # a repeat
    for f in range(2, 60):
        assert rec.add(_sample_of_reference(clip, f, t_start + f / 50)) == (f <= 50)
        assert not rec.add(
            _sample_of_reference(clip, f, t_start + f / 50 + 0.005)
        )  # a 200 Hz repeat
    s = rec.summary()
    assert rec.done and s["frames"] == 50 and s["missing_frames"] == 0
    # a monitor that lost the last frames still finishes once a later sample shows up
    late = TrackingRecorder(clip, seconds=1.0)
    late.on_reference(0.0, 0)
    for f in (1, 2, 3, 60):
        late.add(_sample_of_reference(clip, f, f / 50))
    assert late.done and late.summary()["missing_frames"] == 47
    assert s["success"] and s["mpkpe_mm"] < 1e-3 and s["mpjae_rad"] < 1e-9 and s["vel_mps"] < 1e-6


def test_recorder_stops_the_episode_means_at_a_fall(clip):
    rec = TrackingRecorder(clip, seconds=1.0)
    rec.on_reference(0.0, 0)
    for f in range(1, 51):
        rec.add(_sample_of_reference(clip, f, f / 50, dz=-0.4 if f >= 20 else 0.0))
    s = rec.summary()
    assert not s["success"] and "anchor_height" in s["failure_reasons"]
    assert s["failure_time_s"] == pytest.approx(20 / 50)
    assert s["steps"] == 20  # the means cover frames 1..20, like an m3imic-eval episode


def test_odometry_twist_is_rotated_into_the_world():
    q = rot.axis_angle_to_quat(np.array([0.0, 0.0, np.pi / 2]))
    s = RobotSample.from_odom_twist(
        0.0, np.zeros((14, 3)), np.tile(q, (14, 1)), q, [1.0, 0.0, 0.0], np.zeros(29)
    )
    np.testing.assert_allclose(s.pelvis_lin_vel_w, [0.0, 1.0, 0.0], atol=1e-12)


def test_node_parameters_per_modality(clip, tmp_path):
    for mod, exe in (
        ("robot", "joint_replay_node"),
        ("human", "smplx_node"),
        ("ee", "mocap_ee_node"),
    ):
        p = node_parameters(StackConfig(modality=mod, workdir=tmp_path, hold_base=True), clip)
        pkg, e, ref = p["reference"]
        assert (pkg, e) == ("m3imic_reference", exe)
        assert (
            ref["mode"] == "once" and ref["align_source"] == "none" and ref["use_sim_time"] is True
        )
        pol = p["policy_node"][2]
        assert pol["modality"] == mod and pol["ramp_duration"] == 0.0 and pol["auto_enable"] is True
        assert (
            p["sim_node"][2]["hold_base"] is True and p["sim_node"][2]["clock_mode"] == "lockstep"
        )
        if mod == "human":
            assert (
                ref["clip"].endswith("_smplx.npz")
                and (tmp_path / ref["clip"].split("/")[-1]).is_file()
            )
        else:
            assert ref["clip"] == str(clip.path)
        assert ("source" in ref) == (mod == "ee")
        assert set(p) == {"sim_node", "reference", "policy_node"}  # no recorder, no viewer
    extra = node_parameters(StackConfig(workdir=tmp_path, record_path="b", viewer_port=8091), clip)
    assert extra["bag_record"] == ("m3imic_bringup", "bag_record", {"path": "b"})
    assert extra["viewer_node"] == ("m3imic_viewer", "viewer_node", {"port": 8091})
    # the bridge path: lockstep relays the clock through the bridge, one LowCmd per command; real
    # time streams LowCmd at the bridge's own rate (500 Hz) on the sim's /clock, as on the robot
    lock = node_parameters(StackConfig(workdir=tmp_path, bridge=True), clip)
    assert lock["sim_node"][2]["interface"] == "lowlevel"
    assert lock["sim_node"][2]["clock_topic"] == "/sim/clock"
    assert lock["bridge"][2] == {"command_rate": 0.0, "clock_relay": True}
    rt = node_parameters(StackConfig(workdir=tmp_path, bridge=True, clock_mode="realtime"), clip)
    assert rt["sim_node"][2]["interface"] == "lowlevel" and "clock_topic" not in rt["sim_node"][2]
    assert rt["bridge"][2] == {"use_sim_time": True}
    # odometry for a policy with the anchor position error: the sim's ground truth, or the legs
    assert p["policy_node"][2]["odometry_topic"] == "/sim/ground_truth/odom"
    leg = node_parameters(StackConfig(workdir=tmp_path, leg_odometry=True), clip)
    assert leg["leg_odometry"] == ("m3imic_controller", "leg_odometry_node", {"use_sim_time": True})
    assert leg["policy_node"][2]["odometry_topic"] == "/odom"
    with pytest.raises(ValueError, match="modality"):
        StackConfig(modality="telepathy")
    with pytest.raises(ValueError, match="clock_mode"):
        StackConfig(clock_mode="fast")


def test_teleop_specs_start_the_gantry_stack_with_the_one_machine_state_timeout():
    """The teleop stand-in runs the operator's nodes on the robot's cores; its policy takes the
    wider state timeout (their start-up held the robot path up past the node's default), the
    rig is optional and the bridge puts the sim behind LowCmd / LowState."""
    from m3imic_bringup.teleop import TeleopConfig, teleop_specs

    specs = teleop_specs(TeleopConfig(live_mode="delay"))
    assert list(specs) == ["sim_node", "policy_node", "reference", "rig"]
    pol = specs["policy_node"][2]
    assert pol["state_timeout"] == 1.0 and pol["auto_enable"] is False and pol["use_sim_time"]
    assert specs["sim_node"][2]["clock_mode"] == "realtime" and specs["sim_node"][2]["hold_base"]
    assert specs["reference"][2]["live_mode"] == "delay"
    own = teleop_specs(TeleopConfig(rig=False, bridge=True, state_timeout=0.25))
    assert list(own) == ["sim_node", "bridge", "policy_node", "reference"]
    assert own["policy_node"][2]["state_timeout"] == 0.25
    assert own["sim_node"][2]["interface"] == "lowlevel"
    assert "odometry_topic" not in own["policy_node"][2]
    leg = teleop_specs(TeleopConfig(leg_odometry=True))
    assert list(leg)[:3] == ["sim_node", "leg_odometry", "policy_node"]
    assert leg["policy_node"][2]["odometry_topic"] == "/odom"


def test_parity_comparison():
    a = {
        "mpkpe_mm": 100.0,
        "mpjae_rad": 0.2,
        "vel_mps": 0.5,
        "success": False,
        "failure_step": 2,
        "curve_frames": [1, 2, 3, 4],
        "curve_mpkpe_mm": [10.0, 20.0, 30.0, 40.0],
    }
    b = {
        "mpkpe_mm": 108.0,
        "mpjae_rad": 0.2,
        "vel_mps": 0.6,
        "success": False,
        "failure_step": 3,
        "curve_frames": [1, 2, 3, 4],
        "curve_mpkpe_mm": [11.0, 23.0, 30.0, 90.0],
    }
    c = compare(a, b, 0.10)
    assert c["pass"] and c["relative"]["mpkpe_mm"] == pytest.approx(0.08)
    assert (
        c["curve_max_abs_mm"] == pytest.approx(3.0) and c["curve_frames"] == 3
    )  # up to the first failure
    assert not compare(a, {**b, "mpkpe_mm": 120.0}, 0.10)["pass"]
    assert not compare(a, {**b, "success": True}, 0.10)["pass"]


def test_command_kind_reads_the_policy_state_off_the_command():
    from types import SimpleNamespace

    from m3imic_bringup.stack import command_kind

    names = list(robot.JOINT_NAMES)
    kp = robot.KP.tolist() if hasattr(robot, "KP") else [40.0] * 29
    standby = SimpleNamespace(joint_names=names, position=robot.DEFAULT_JOINT_POS.tolist(), kp=kp)
    moved = SimpleNamespace(
        joint_names=names, position=(robot.DEFAULT_JOINT_POS + 0.01).tolist(), kp=kp
    )
    damping = SimpleNamespace(
        joint_names=names, position=robot.DEFAULT_JOINT_POS.tolist(), kp=[0.0] * 29
    )
    shuffled = SimpleNamespace(
        joint_names=names[::-1], position=robot.DEFAULT_JOINT_POS[::-1].tolist(), kp=kp
    )
    assert command_kind(standby) == "STANDBY" and command_kind(shuffled) == "STANDBY"
    assert command_kind(moved) == "TRACKING"
    assert command_kind(damping) == "DAMPING"
    # the policy node labels its commands: the label wins over the content (a RAMP ending on the
    # default pose is RAMP, not STANDBY)
    assert command_kind(SimpleNamespace(**vars(standby), mode="RAMP")) == "RAMP"


def test_stack_call_asks_again_when_an_answer_is_lost():
    """A service answer lost right after discovery ("failed to send response"): the request goes out again."""
    from m3imic_bringup.stack import StackRun

    class Future:
        def __init__(self, answered):
            self.answered = answered

        def done(self):
            return self.answered

        def result(self):
            return "answer"

    class Client:
        srv_name = "/sim/pause"

        def __init__(self, lost):
            self.lost, self.requests, self.removed = lost, 0, 0

        def service_is_ready(self):
            return True

        def call_async(self, request):
            self.requests += 1
            return Future(self.requests > self.lost)

        def remove_pending_request(self, fut):
            self.removed += 1

    run = StackRun.__new__(
        StackRun
    )  # no graph needed: spin_until only evaluates the predicate here
    run.spin_until = lambda pred, timeout: pred()
    logged = []
    run.log = logged.append
    cli = Client(lost=2)
    assert run.call(cli, object(), timeout=30.0, attempt_timeout=0.01) == "answer"
    assert (cli.requests, cli.removed) == (3, 2) and len(logged) == 2 and "/sim/pause" in logged[0]
    with pytest.raises(RuntimeError, match="/sim/pause did not answer"):
        run.call(Client(lost=10**9), object(), timeout=0.05, attempt_timeout=0.01)


def test_recorder_travel_and_the_verdict_see_a_robot_that_stays_behind(clip):
    """The walk's reference pelvis moves ~1 m in 2 s; a robot that marches on the spot scores on the
    root-relative metrics, and the travel ratio and the demo's verdict say what happened."""
    from m3imic_bringup.demo import honest_verdict

    follow, stay = TrackingRecorder(clip, seconds=2.0), TrackingRecorder(clip, seconds=2.0)
    for rec in (follow, stay):
        rec.on_reference(0.0, 0)
    for f in range(1, 101):
        follow.add(_sample_of_reference(clip, f, f / 50))
        s = _sample_of_reference(clip, f, f / 50)
        s.body_pos[:, :2] -= (
            clip.arrays["body_pos_w"][f, 0, :2] - clip.arrays["body_pos_w"][1, 0, :2]
        )  # on the spot
        stay.add(s)
    a, b = follow.summary(), stay.summary()
    assert (
        a["reference_travel_m"] > 0.5
        and a["travel_ratio"] == pytest.approx(1.0)
        and a["drift_m"] < 1e-9
    )
    assert b["travel_ratio"] < 0.05 and b["drift_m"] == pytest.approx(
        b["reference_travel_m"], rel=1e-6
    )
    assert b["success"] and b["mpkpe_mm"] < 1e-3  # what the paper's metric sees: nothing wrong
    for s in (a, b):
        s.update(hold_base=False, sim_fallen=False, nonfinite_commands=0, first_tracking_frame=0)
    assert "followed" in honest_verdict(a, {}) and "STAYED BEHIND" in honest_verdict(b, {})


def test_a_user_set_ros_domain_id_is_joined_not_leased():
    from m3imic_bringup import ros_domain

    d = ros_domain.domain_for_run({"ROS_DOMAIN_ID": "42"})
    assert isinstance(d, ros_domain.UserDomain) and d.domain_id == 42
    env = ros_domain.isolated_env(
        42, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, keep_discovery=True
    )
    assert env["ROS_DOMAIN_ID"] == "42" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    leased = ros_domain.domain_for_run({})
    try:
        assert isinstance(leased, ros_domain.DomainLease)
        env = ros_domain.isolated_env(leased.domain_id, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    finally:
        leased.release()
    for bad in ("seven", "-1", "300"):
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            ros_domain.domain_for_run({"ROS_DOMAIN_ID": bad})


def test_side_by_side_video_stacks_the_runs_frame_by_frame(tmp_path, monkeypatch):
    imageio = pytest.importorskip("imageio.v2")
    from m3imic_bringup.report import side_by_side_video

    paths = []
    for k, (n, shade) in enumerate([(5, 40), (4, 200)]):
        p = tmp_path / f"{k}.mp4"
        w = imageio.get_writer(str(p), fps=10, codec="libx264", pixelformat="yuv420p")
        for _ in range(n):
            w.append_data(np.full((32, 48, 3), shade, np.uint8))
        w.close()
        paths.append(p)
    assert side_by_side_video(paths, tmp_path / "all.mp4", fps=10) == 4  # the shorter run
    frames = imageio.mimread(str(tmp_path / "all.mp4"))
    assert len(frames) == 4 and frames[0].shape == (32, 96, 3)
    assert (
        abs(int(frames[0][:, :48].mean()) - 40) < 8 and abs(int(frames[0][:, 48:].mean()) - 200) < 8
    )
    assert sorted(q.name for q in tmp_path.iterdir()) == ["0.mp4", "1.mp4", "all.mp4"]
    # a video that breaks off mid-way (a decode error): the error leaves no all2.mp4 behind
    real_reader = imageio.get_reader

    class Broken:
        def __init__(self, r):
            self.r = r

        def __iter__(self):
            for k, f in enumerate(self.r):
                if k == 2:
                    raise OSError("decode error")
                yield f

        def __getattr__(self, name):
            return getattr(self.r, name)

    monkeypatch.setattr(imageio, "get_reader", lambda path: Broken(real_reader(path)))
    with pytest.raises(OSError, match="decode error"):
        side_by_side_video(paths, tmp_path / "all2.mp4", fps=10, progress=False)
    assert not list(tmp_path.glob("*all2*"))


def test_run_progress_eta_comes_from_the_rate_so_far():
    from m3imic_bringup.stack import eta_text

    assert eta_text(0, 400, 12.0) == "ETA ?"
    assert eta_text(100, 400, 20.0) == "ETA 1m00s"  # 300 frames left at 5 frames/s
    assert eta_text(399, 400, 399.0) == "ETA 0m01s"
    assert eta_text(450, 400, 10.0) == "ETA 0m00s"


def test_launch_file_starts_sim_reference_and_policy():
    import ast
    from pathlib import Path

    src = (Path(__file__).resolve().parents[1] / "launch" / "sim_stack.launch.py").read_text()
    tree = ast.parse(src)
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    for exe in ("sim_node", "joint_replay_node", "smplx_node", "mocap_ee_node", "policy_node"):
        assert f'"{exe}"' in src
