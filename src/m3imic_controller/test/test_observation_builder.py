"""The deployed observation equals the training observation for the same state."""

import dataclasses

import numpy as np
import pytest
import torch

from m3imic_controller import observation_builder as ob
from m3imic_controller.state_inputs import RobotState
from m3imic_core import layout, robot
from m3imic_core import observations as obs
from m3imic_core import rotations as rot
from m3imic_ros.references import ReferenceWindow

RNG = np.random.default_rng(3)


def random_clip(T=40):
    """Dataset-shaped clip arrays (docs/interfaces.md, training dataset)."""
    q = lambda *s: rot.quat_normalize(RNG.standard_normal((*s, 4)))  # noqa: E731
    K, B = len(robot.END_EFFECTOR_BODIES), len(robot.TRACKED_BODIES)
    return {
        "joint_pos": robot.DEFAULT_JOINT_POS + 0.3 * RNG.standard_normal((T, 29)),
        "joint_vel": RNG.standard_normal((T, 29)),
        "root_pos": RNG.standard_normal((T, 3)),
        "root_quat": q(T),
        "smplx_pose_body": 0.5 * RNG.standard_normal((T, 21, 3)),
        "ee_pos": 0.4 * RNG.standard_normal((T, K, 3)),
        "ee_quat": q(T, K),
        "body_pos_w": RNG.standard_normal((T, B, 3)),
        "body_quat_w": q(T, B),
        "body_lin_vel_w": RNG.standard_normal((T, B, 3)),
        "body_ang_vel_w": RNG.standard_normal((T, B, 3)),
    }


def message_window(clip, modality, t, truncate=False) -> ReferenceWindow:
    """What the parser hands the builder for a reference published at frame t.

    A reference node sends frames t, t+2, ..., clamped at the clip end
    (m3imic_reference.windows); ``truncate`` instead sends only the frames
    inside the clip, which the parser pads by repeating the last one.
    """
    T = clip["joint_pos"].shape[0]
    idx = np.minimum(t + np.asarray(layout.WINDOW_OFFSETS), T - 1)
    if truncate:
        idx = np.unique(idx)
    pad = lambda a: np.concatenate([a[idx], np.repeat(a[idx[-1:]], layout.HORIZON - len(idx), 0)])  # noqa: E731
    kw = {
        "robot": {"joint_pos": pad(clip["joint_pos"])},
        "human": {"pose_body": pad(clip["smplx_pose_body"])},
        "ee": {"ee_pos": pad(clip["ee_pos"]), "ee_quat": pad(clip["ee_quat"])},
    }[modality]
    return ReferenceWindow(modality, 0.0, t, len(idx), pad(clip["root_quat"]), **kw)


@pytest.mark.parametrize("traced", [True, False])
def test_windows_equal_the_training_motion_library(traced):
    ml = pytest.importorskip("m3imic_train.motion_library")
    clip = random_clip()
    lib = ml.MotionLibrary([ml.ClipArrays("c", clip)])
    ts = [0, 7, 25, 35, 39]  # 35, 39: the window runs past the end and is clamped
    train = lib.windows(torch.zeros(len(ts), dtype=torch.long), torch.tensor(ts))
    builder = ob.ObservationBuilder(traced=traced)
    for m in layout.MODALITIES:
        for i, t in enumerate(ts):
            for truncate in (False, True):  # a short window padded by the parser = training's clamp
                w = builder.window(message_window(clip, m, t, truncate))
                assert w.shape == (1, layout.WINDOW_DIMS[m]) and w.dtype == torch.float32
                torch.testing.assert_close(
                    w[0], train[m][i], rtol=0, atol=1e-6, msg=f"{m} window at t={t}"
                )


def test_windows_equal_batched_observation_functions_without_the_training_package():
    clip = random_clip()
    t = 30
    idx = obs.window_frame_indices(torch.tensor([t]), clip["joint_pos"].shape[0])[0].numpy()
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    expected = {
        "robot": obs.robot_window(f32(clip["joint_pos"][idx])[None]),
        "human": obs.human_window(f32(clip["smplx_pose_body"][idx])[None]),
        "ee": obs.ee_window(f32(clip["ee_pos"][idx])[None], f32(clip["ee_quat"][idx])[None]),
    }
    builder = ob.ObservationBuilder(traced=True)
    for m in layout.MODALITIES:
        torch.testing.assert_close(
            builder.window(message_window(clip, m, t)), expected[m], rtol=0, atol=0
        )


@pytest.mark.parametrize("traced,numpy_proprio", [(True, True), (True, False), (False, False)])
def test_proprioception_equals_the_batched_training_call(traced, numpy_proprio):
    B = 5
    q_robot = rot.quat_normalize(RNG.standard_normal((B, 4)))
    q_ref = rot.quat_normalize(RNG.standard_normal((B, 4)))
    gyro = RNG.standard_normal((B, 3))
    jpos = robot.DEFAULT_JOINT_POS + 0.2 * RNG.standard_normal((B, 29))
    jvel = RNG.standard_normal((B, 29))
    last = RNG.standard_normal((B, 29))
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    train = obs.proprioception(
        f32(q_robot),
        f32(q_ref),
        f32(gyro),
        f32(jpos - robot.DEFAULT_JOINT_POS),
        f32(jvel),
        f32(last),
    )
    builder = ob.ObservationBuilder(traced=traced, numpy_proprioception=numpy_proprio)
    for i in range(B):
        st = RobotState(jpos[i], jvel[i], q_robot[i], gyro[i], 0.0, 0.0)
        p = builder.proprioception(st, q_ref[i], last[i])
        assert p.shape == (1, layout.PROPRIOCEPTION_DIM)
        # same functions, same float32 inputs; only q - q_default is formed in float64 first (and the
        # NumPy twin does the rotation in float64, rounding once)
        assert p.dtype == torch.float32
        torch.testing.assert_close(p[0], train[i], rtol=0, atol=1e-6)
    s = layout.term_slices(layout.PROPRIOCEPTION_TERMS)
    st = RobotState(
        robot.DEFAULT_JOINT_POS.copy(), np.zeros(29), np.array([1.0, 0, 0, 0]), np.zeros(3), 0, 0
    )
    p = builder.proprioception(st, np.array([1.0, 0, 0, 0]), np.zeros(29))[0]
    assert p[s["anchor_orientation_error_6d"]].tolist() == [1, 0, 0, 0, 1, 0]
    assert torch.all(p[s["joint_position_rel"]] == 0)


def test_traced_and_eager_observations_are_identical():
    clip = random_clip()
    eager = ob.ObservationBuilder(traced=False, numpy_proprioception=False)
    traced = ob.ObservationBuilder(traced=True, numpy_proprioception=False)
    for m in layout.MODALITIES:
        ref = message_window(clip, m, 4)
        torch.testing.assert_close(traced.window(ref), eager.window(ref), rtol=0, atol=0)
    st = RobotState(
        clip["joint_pos"][3], clip["joint_vel"][3], clip["root_quat"][3], np.ones(3), 0, 0
    )
    torch.testing.assert_close(
        traced.proprioception(st, clip["root_quat"][9], clip["joint_vel"][5]),
        eager.proprioception(st, clip["root_quat"][9], clip["joint_vel"][5]),
        rtol=0,
        atol=0,
    )


@pytest.mark.parametrize("traced", [True, False])
def test_proprioception_in_place_buffers_equal_a_fresh_conversion(traced):
    """The builder writes its inputs into reused float32 buffers: bit for bit what converting each
    array afresh gives, and a returned tensor does not change when the next tick reuses the buffers."""
    f = ob._Traced() if traced else obs
    conv = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))[None]  # noqa: E731  (the old path)
    builder = ob.ObservationBuilder(traced=traced, numpy_proprioception=False)
    outs, expected = [], []
    for _ in range(20):
        q, q_ref = (
            rot.quat_normalize(RNG.standard_normal(4)),
            rot.quat_normalize(RNG.standard_normal(4)),
        )
        st = RobotState(
            robot.DEFAULT_JOINT_POS + RNG.standard_normal(29),
            RNG.standard_normal(29),
            q,
            RNG.standard_normal(3),
            0.0,
            0.0,
        )
        last = RNG.standard_normal(29)
        with torch.no_grad():
            expected.append(
                f.proprioception(
                    conv(st.root_quat),
                    conv(q_ref),
                    conv(st.ang_vel),
                    conv(st.joint_pos - robot.DEFAULT_JOINT_POS),
                    conv(st.joint_vel),
                    conv(last),
                )
            )
        outs.append(builder.proprioception(st, q_ref, last))
    for got, exp in zip(outs, expected):
        torch.testing.assert_close(got, exp, rtol=0, atol=0)


def test_numpy_proprioception_returns_fresh_tensors_equal_to_torch_to_float32_rounding():
    """The default per-tick path: the NumPy twin of the torch function, within float32 rounding of it
    for random states (here at batch one, each tick), and a returned tensor is not overwritten by the
    next call (the controller may hold one while it computes a second for a modality cross-fade)."""
    torch_b = ob.ObservationBuilder(traced=True, numpy_proprioception=False)
    numpy_b = ob.ObservationBuilder()
    assert numpy_b.numpy_proprioception
    outs, expected = [], []
    for _ in range(50):
        q, q_ref = (
            rot.quat_normalize(RNG.standard_normal(4)),
            rot.quat_normalize(RNG.standard_normal(4)),
        )
        st = RobotState(
            robot.DEFAULT_JOINT_POS + RNG.standard_normal(29),
            3 * RNG.standard_normal(29),
            q,
            RNG.standard_normal(3),
            0.0,
            0.0,
        )
        last = RNG.standard_normal(29)
        outs.append(numpy_b.proprioception(st, q_ref, last))
        expected.append(torch_b.proprioception(st, q_ref, last))
    for got, exp in zip(outs, expected):
        assert got.shape == (1, layout.PROPRIOCEPTION_DIM) and got.dtype == torch.float32
        torch.testing.assert_close(
            got, exp, rtol=0, atol=1e-6
        )  # torch rotates in float32: a few ulp of 1
    assert len({o.data_ptr() for o in outs}) == len(outs)


@pytest.mark.parametrize("modality", layout.MODALITIES)
def test_the_root_motion_term_equals_the_training_motion_library(modality):
    ml = pytest.importorskip("m3imic_train.motion_library")
    clip = random_clip()
    lib = ml.MotionLibrary([ml.ClipArrays("c", clip)])
    ts = [0, 12, 35, 39]  # 35, 39: clamped at the clip end, the last frame's velocity repeats
    train = lib.windows(torch.zeros(len(ts), dtype=torch.long), torch.tensor(ts))["root_motion"]
    builder = ob.ObservationBuilder(reference_root_motion=True)
    anchor = robot.TRACKED_BODIES.index(robot.ANCHOR_BODY)
    st = RobotState(
        robot.DEFAULT_JOINT_POS.copy(), np.zeros(29), clip["root_quat"][0], np.zeros(3), 0, 0
    )
    for i, t in enumerate(ts):
        idx = np.minimum(t + np.asarray(layout.WINDOW_OFFSETS), clip["joint_pos"].shape[0] - 1)
        w = message_window(clip, modality, t)
        # what a reference node sends: the pelvis's world velocity of each window frame
        w = dataclasses.replace(
            w,
            root_lin_vel=clip["body_lin_vel_w"][idx, anchor],
            root_ang_vel=clip["body_ang_vel_w"][idx, anchor],
        )
        p = builder.actor_proprioception(st, w, np.zeros(29))
        assert p.shape == (1, layout.proprioception_dim(True))
        torch.testing.assert_close(p[0, 96:], train[i], rtol=0, atol=1e-5)
        torch.testing.assert_close(
            p[0, :96], builder.proprioception(st, w.root_quat[0], np.zeros(29))[0]
        )
    # a policy of the method's layout gets the 96 values alone
    assert ob.ObservationBuilder().actor_proprioception(st, w, np.zeros(29)).shape == (1, 96)
