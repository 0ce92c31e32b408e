"""The live anchor-position error against the training term, in frames that differ."""

import numpy as np
import pytest
import torch

from m3imic_controller.anchor_error import AnchorErrorTracker, Odometry
from m3imic_core import observations
from m3imic_core import rotations as rot

DT = 0.02


def _yaw(a: float) -> np.ndarray:
    return rot.axis_angle_to_quat(np.array([0.0, 0.0, a]))


def _reference(t: float) -> tuple[np.ndarray, np.ndarray]:
    """A reference pelvis that walks an arc and turns, in its own world (position, wxyz)."""
    return np.array([1.2 * t, 0.3 * np.sin(t), 0.78 + 0.02 * np.sin(3 * t)]), _yaw(0.2 * t)


def test_the_dead_reckoned_error_equals_the_training_term_in_another_odometry_frame():
    """The odometry frame is the reference's world turned 1 rad and moved; the robot falls behind
    at 0.3 m/s. Integrating the reference's (finite-difference) velocity from the start gives the
    error training computes from the true positions, to integration accuracy."""
    turn, shift = _yaw(1.0), np.array([5.0, -2.0, 0.0])

    def to_odom(p: np.ndarray) -> np.ndarray:
        return rot.quat_apply(turn, p) + shift

    def robot_odom(t: float, lag: float) -> Odometry:
        p_ref, q_ref = _reference(t)
        heading = rot.quat_apply(q_ref, np.array([1.0, 0.0, 0.0]))
        p = p_ref - lag * t * heading  # behind the reference along its heading
        return Odometry(to_odom(p), rot.quat_mul(turn, q_ref), stamp=t)

    tr = AnchorErrorTracker()
    tr.start(robot_odom(0.0, 0.3), _reference(0.0)[1])
    assert np.allclose(tr.error_b(robot_odom(0.0, 0.3)), 0.0)
    for k in range(100):
        t = k * DT
        vel = (_reference(t + DT)[0] - _reference(t)[0]) / DT  # the source's estimate
        tr.advance(vel, DT)
    t = 100 * DT
    odom = robot_odom(t, 0.3)
    p_ref, _ = _reference(t)
    heading = rot.quat_apply(_reference(t)[1], np.array([1.0, 0.0, 0.0]))
    p_rob = p_ref - 0.3 * t * heading
    want = observations.anchor_position_error(
        torch.tensor(p_rob[None]),
        torch.tensor(_reference(t)[1][None]),
        torch.tensor(p_ref[None]),
    )[0].numpy()
    got = tr.error_b(odom)
    assert want[0] == pytest.approx(0.6, abs=1e-6)  # 2 s at 0.3 m/s, straight ahead
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_a_robot_that_keeps_up_sees_no_error_and_a_stop_forgets_the_reference():
    tr = AnchorErrorTracker()
    assert not tr.active
    with pytest.raises(RuntimeError, match="before start"):
        tr.error_b(Odometry(np.zeros(3), _yaw(0.0), 0.0))
    tr.start(Odometry(np.array([1.0, 1.0, 0.8]), _yaw(0.5), 0.0), _yaw(-1.0))
    for _ in range(50):  # the reference walks 1 m/s along its own heading (-1 rad)
        tr.advance(rot.quat_apply(_yaw(-1.0), np.array([1.0, 0.0, 0.0])), DT)
    # the robot walked 1 m along its own heading (+0.5 rad): it kept up
    here = np.array([1.0, 1.0, 0.8]) + rot.quat_apply(_yaw(0.5), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(tr.error_b(Odometry(here, _yaw(0.5), 1.0)), 0.0, atol=1e-9)
    tr.stop()
    assert not tr.active
