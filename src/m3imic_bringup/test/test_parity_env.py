"""Side (a) of ``parity``, the training environment stepping an artifact, without ROS: a random
policy falls, and the share of periods the policy drove counts the scored periods only (it had
counted the whole clip, so a fall read as 39 % policy-driven where the ROS side read 100 %)."""

import pytest

pytest.importorskip("m3imic_train.env", reason="m3imic_train not importable")
from m3imic_bringup.clips import ReferenceClip  # noqa: E402
from m3imic_bringup.parity import training_env_run  # noqa: E402
from m3imic_controller.testing import make_test_artifact  # noqa: E402


@pytest.fixture(scope="module")
def falling_run(tmp_path_factory):
    path = make_test_artifact(
        tmp_path_factory.mktemp("policy") / "random.safetensors", action_gain=3.0
    )
    clip = ReferenceClip.load()
    return clip, lambda standby: training_env_run(
        str(path), clip, "robot", 4.0, standby_frames=standby
    )


@pytest.mark.parametrize("standby", [0, 5])
def test_a_fall_ends_the_scored_periods_and_the_policy_share_counts_only_those(
    falling_run, standby
):
    clip, run = falling_run
    out = run(standby)
    n = len(out["curve_frames"])
    assert not out["success"] and n < 4.0 * 50, "a random policy should fall within the 4 s"
    assert out["tracking_fraction"] == pytest.approx((n - standby) / n)
