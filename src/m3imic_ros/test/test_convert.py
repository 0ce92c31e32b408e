"""Stamps and quaternion order at the message boundary."""

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("builtin_interfaces.msg", reason="ROS 2 not sourced (source scripts/env.sh)")

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Pose  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from m3imic_core import rotations as rot  # noqa: E402
from m3imic_ros import convert  # noqa: E402


@pytest.mark.parametrize(
    "ns", [0, 1, 999_999_999, 1_000_000_000, 1_020_000_000, 1_700_000_000_123_456_789, -1]
)
def test_nanoseconds_round_trip_exactly(ns):
    t = convert.time_from_ns(ns)
    assert 0 <= t.nanosec < 1_000_000_000
    assert convert.nanoseconds(t) == ns


def test_seconds_round_to_the_nearest_nanosecond():
    # 1.02 s is 1.0199999... in binary: truncation gave nanosec 19999999
    assert convert.time_msg(1.02) == Time(sec=1, nanosec=20_000_000)
    assert convert.time_msg(0.9999999999) == Time(sec=1, nanosec=0)  # no nanosec == 1e9
    assert convert.time_msg(-0.25) == Time(sec=-1, nanosec=750_000_000)
    for ns in np.random.default_rng(0).integers(0, 2**40, 200):
        # a node clock read as ns * 1e-9 goes back to the same stamp
        assert convert.nanoseconds(convert.time_msg(int(ns) * 1e-9)) == ns
    assert convert.seconds(Time(sec=3, nanosec=500_000_000)) == 3.5


def test_set_time_fills_a_reused_stamp():
    msg = SimpleNamespace(header=SimpleNamespace(stamp=Time()))
    convert.set_time(msg.header.stamp, 12.34)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 340_000_000)
    assert convert.stamp_seconds(msg) == pytest.approx(12.34, abs=1e-9)


def test_quaternion_order_matches_scipy_and_core():
    q = rot.quat_normalize(np.random.default_rng(1).normal(size=(7, 4)))  # wxyz
    msgs = [convert.quat_msg(qi) for qi in q]
    # geometry_msgs stores (x, y, z, w) -- scipy's order
    xyzw = np.array([(m.x, m.y, m.z, m.w) for m in msgs])
    np.testing.assert_allclose(xyzw, rot.wxyz_to_xyzw(q))
    np.testing.assert_allclose(
        Rotation.from_quat(xyzw).as_matrix(), rot.quat_to_matrix(q), atol=1e-12
    )
    np.testing.assert_array_equal(convert.quats_wxyz(msgs), q)
    np.testing.assert_array_equal(convert.quat_wxyz(msgs[3]), q[3])


def test_poses_round_trip_and_fill_in_place():
    pos, q = np.array([1.0, -2.0, 0.5]), rot.quat_normalize(np.array([0.9, 0.1, -0.2, 0.3]))
    p, o = convert.pose_arrays(convert.pose_msg(pos, q))
    np.testing.assert_array_equal(p, pos)
    np.testing.assert_array_equal(o, q)
    reused = Pose()
    convert.set_pose(reused, pos, q)
    assert reused == convert.pose_msg(pos, q)
    ps, qs = convert.poses_arrays([convert.pose_msg(pos + k, q) for k in range(3)])
    assert ps.shape == (3, 3) and qs.shape == (3, 4)
    np.testing.assert_array_equal(ps[2], pos + 2)
    assert convert.poses_arrays([])[0].shape == (0, 3)
