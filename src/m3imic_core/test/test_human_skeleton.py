"""The SMPL-X stick figure: rest pose, bone lengths kept by any pose, batching, bad input."""

import numpy as np
import pytest

from m3imic_core import human_skeleton as hs
from m3imic_core import rotations as rot

UPRIGHT_FACING_X = hs.UPRIGHT_ROOT_WXYZ


def test_rest_pose_is_a_t_pose_standing_upright():
    p = hs.joint_positions(np.zeros((21, 3)), UPRIGHT_FACING_X)
    j = {n: p[i] for i, n in enumerate(hs.JOINTS)}
    assert j["head"][2] > j["neck"][2] > j["spine3"][2] > 0 > j["left_knee"][2] > j["left_foot"][2]
    assert j["left_wrist"][1] > j["left_elbow"][1] > j["left_shoulder"][1] > 0  # left = +y
    assert j["left_foot"][0] > j["left_ankle"][0]  # the toes point forward (+x)
    assert -j["left_foot"][2] == pytest.approx(hs.REST_PELVIS_HEIGHT)


def test_any_pose_keeps_the_bone_lengths_and_frames_batch_like_single_calls():
    rng = np.random.default_rng(0)
    aa = rng.normal(scale=0.8, size=(6, 21, 3))
    root = rot.quat_normalize(rng.normal(size=(6, 4)))
    pelvis = rng.normal(size=(6, 3))
    batch = hs.joint_positions(aa, root, pelvis, scale=0.5)
    lengths = np.linalg.norm(hs.REST_OFFSETS, axis=-1)
    for parent, child in hs.BONES:
        got = np.linalg.norm(batch[:, child] - batch[:, parent], axis=-1)
        np.testing.assert_allclose(got, 0.5 * lengths[child], atol=1e-12)
    for k in range(6):
        np.testing.assert_allclose(hs.joint_positions(aa[k], root[k], pelvis[k], 0.5), batch[k])


@pytest.mark.parametrize(
    "aa, q, match",
    [
        (np.zeros((22, 3)), UPRIGHT_FACING_X, "shape"),
        (np.zeros((21, 3)), np.zeros(3), "shape"),
        (np.full((21, 3), np.inf), UPRIGHT_FACING_X, "non-finite"),
        (np.zeros((21, 3)), np.array([0.0, 0, 0, 0]), "unit quaternion"),
    ],
)
def test_bad_input_names_what_is_wrong(aa, q, match):
    with pytest.raises(hs.SkeletonError, match=match):
        hs.joint_positions(aa, q)
