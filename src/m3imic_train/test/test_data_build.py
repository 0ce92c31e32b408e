"""The dataset build: format of docs/interfaces.md, per-file failures, resume, split."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from m3imic_core import motion, robot
from m3imic_core import rotations as rot
from m3imic_train.data import build, dataset

SHARED = Path(
    os.environ.get(
        "M3IMIC_SHARED_DATA", Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
    )
)
SHARED = SHARED.resolve()


@pytest.fixture(scope="module")
def small_shared(tmp_path_factory):
    """A shared-data folder with a few short real clips and some broken files."""
    csvs = sorted((SHARED / "g1_moves").rglob("*.csv"))
    run = SHARED / "bandai_bvh" / "dataset-1_run_normal_001.bvh"
    if not csvs or not run.is_file():
        pytest.skip(f"shared motion data not found at {SHARED} (set M3IMIC_SHARED_DATA)")
    root = tmp_path_factory.mktemp("shared")
    (root / "g1_moves").mkdir()
    (root / "bandai_bvh").mkdir()
    rows = csvs[0].read_text().splitlines()
    (root / "g1_moves" / "short.csv").write_text("\n".join(rows[:150]) + "\n")  # 2.5 s at 60 fps
    bad = rows[:20]
    bad[7] = ",".join(["nan"] + bad[7].split(",")[1:])
    (root / "g1_moves" / "nan.csv").write_text("\n".join(bad) + "\n")
    text = run.read_text().splitlines()
    (root / "bandai_bvh" / "dataset-1_run_normal_001.bvh").write_text("\n".join(text) + "\n")
    (root / "bandai_bvh" / "dataset-1_cut_x_001.bvh").write_text("\n".join(text[:-5]) + "\n")
    renamed = "\n".join(text).replace("JOINT LowerLeg_L", "JOINT Knee_L")
    (root / "bandai_bvh" / "dataset-1_renamed_x_001.bvh").write_text(renamed + "\n")
    return root


@pytest.fixture(scope="module")
def built(small_shared, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    m = build.build(
        out,
        seed=0,
        workers=1,
        sources=("g1_moves", "bandai_bvh"),
        shared=small_shared,
        progress=False,
    )
    return out, m


def test_bad_files_reported_per_file_with_reason(built):
    out, m = built
    reasons = {Path(f["path"]).name: f["reason"] for f in m["failed"]}
    assert set(reasons) == {"nan.csv", "dataset-1_cut_x_001.bvh", "dataset-1_renamed_x_001.bvh"}
    assert "row 8 has a NaN" in reasons["nan.csv"]
    assert "truncated" in reasons["dataset-1_cut_x_001.bvh"]
    assert "lacks joints ['LowerLeg_L']" in reasons["dataset-1_renamed_x_001.bvh"]
    assert sorted(c["id"] for c in m["clips"]) == ["bandai_run_normal_001", "g1moves_short"]
    assert "FAILED" in build.summary(m) and "nan.csv" in build.summary(m)
    assert json.loads((out / "manifest.json").read_text())["failed"] == m["failed"]


def test_clip_files_follow_the_interface(built):
    out, m = built
    assert m["version"] == 1 and m["fps"] == 50 and m["seed"] == 0
    for c in m["clips"]:
        a = dataset.load_clip_arrays(out, c)
        T = c["frames"]
        shapes = {
            "joint_pos": (T, 29),
            "joint_vel": (T, 29),
            "root_pos": (T, 3),
            "root_quat": (T, 4),
            "smplx_pose_body": (T, 21, 3),
            "smplx_root_orient": (T, 3),
            "ee_pos": (T, 5, 3),
            "ee_quat": (T, 5, 4),
            "body_pos_w": (T, 14, 3),
            "body_quat_w": (T, 14, 4),
            "body_lin_vel_w": (T, 14, 3),
            "body_ang_vel_w": (T, 14, 3),
        }
        assert {k: v.shape for k, v in a.items()} == shapes
        assert all(v.dtype == np.float32 and np.all(np.isfinite(v)) for v in a.values())
        assert c["segments"] == -(-T // 50) and c["split"] in ("train", "test")
        assert c["human_derived"] == (c["source"] != "bandai_bvh")
        # pelvis is body 0 of the tracked bodies and the root; EE in the root frame
        np.testing.assert_allclose(a["body_pos_w"][:, 0], a["root_pos"], atol=1e-6)
        torso = robot.TRACKED_BODIES.index("torso_link")
        ee_w = a["root_pos"] + rot.quat_apply(a["root_quat"], a["ee_pos"][:, 0])
        np.testing.assert_allclose(ee_w, a["body_pos_w"][:, torso], atol=1e-4)
        # velocities are the derivatives of the poses
        v = np.gradient(a["body_pos_w"].astype(np.float64), 0.02, axis=0)
        np.testing.assert_allclose(a["body_lin_vel_w"], v, atol=1e-3)
        assert np.all(a["joint_pos"] >= robot.JOINT_LIMITS[:, 0] - 1e-3)
        assert np.all(a["joint_pos"] <= robot.JOINT_LIMITS[:, 1] + 1e-3)
    bvh_clip = next(c for c in m["clips"] if c["source"] == "bandai_bvh")
    assert bvh_clip["quality"]["joint_limit_violations"] == 0
    with np.load(out / bvh_clip["amass_file"]) as z:
        assert z["pose_body"].shape == (bvh_clip["frames"], 63)


def test_csv_clip_matches_its_source_resampled(built, small_shared):
    out, m = built
    a = dataset.load_clip_arrays(out, "g1moves_short")
    src = motion.load_csv(small_shared / "g1_moves" / "short.csv", fps=60.0).resample(50.0)
    assert a["joint_pos"].shape[0] == src.num_frames == 125
    np.testing.assert_allclose(a["joint_pos"], src.joint_pos, atol=1e-5)
    np.testing.assert_allclose(a["root_pos"], src.root_pos, atol=1e-5)


def test_resume_skips_finished_clips(built, small_shared):
    out, m = built
    before = (out / "clips" / "g1moves_short.npz").stat().st_mtime_ns
    m2 = build.build(
        out,
        seed=0,
        workers=1,
        sources=("g1_moves", "bandai_bvh"),
        shared=small_shared,
        progress=False,
    )
    assert m2["build"]["skipped_done"] == 2 and m2["build"]["processed"] == 0
    assert m2["full_build"] == m["full_build"] == m["build"]  # the from-scratch record survives
    assert (out / "clips" / "g1moves_short.npz").stat().st_mtime_ns == before
    assert [c["id"] for c in m2["clips"]] == [c["id"] for c in m["clips"]]
    assert not list((out / "clips").glob("tmp*"))


def test_split_is_by_clip_deterministic_and_about_15_percent():
    entries = [{"id": f"src_{i:03d}", "source": "a"} for i in range(40)] + [
        {"id": f"b_{i}", "source": "b"} for i in range(3)
    ]
    build.assign_splits(entries, seed=0)
    first = [e["split"] for e in entries]
    build.assign_splits(entries[::-1], seed=0)
    assert [e["split"] for e in entries] == first
    assert sum(s == "test" for s in first[:40]) == 6 and sum(s == "test" for s in first[40:]) == 1
    build.assign_splits(entries, seed=1)
    assert [e["split"] for e in entries] != first


def test_segments_cover_every_frame_once():
    segs = dataset.segments([{"frames": 120}, {"frames": 50}, {"frames": 1}])
    assert segs.tolist() == [[0, 0, 50], [0, 50, 100], [0, 100, 120], [1, 0, 50], [2, 0, 1]]


def test_a_missing_or_empty_source_folder_is_an_error_naming_it(tmp_path, capsys):
    """--shared pointing at nothing used to build the registry clips alone and exit 0."""
    from m3imic_train.data import cli

    (tmp_path / "shared" / "g1_moves").mkdir(parents=True)
    for shared, words in (
        (tmp_path / "nowhere", "g1_moves: no such folder"),
        (tmp_path / "shared", "no *.csv files in it"),
    ):
        out = tmp_path / "ds"
        assert (
            cli.main(
                [
                    "build",
                    "--shared",
                    str(shared),
                    "--out",
                    str(out),
                    "--sources",
                    "g1_moves",
                    "--quiet",
                ]
            )
            == 2
        )
        err = capsys.readouterr().err
        assert words in err and str(shared) in err
        assert not out.exists()  # nothing half-written


def test_a_users_own_folder_builds_and_evaluates(tmp_path, capsys):
    """`m3imic-data build --from FOLDER` takes a user's G1 CSV / npz files (BVH too), reports a bad
    file with its reason, and `m3imic-eval --splits all` evaluates the result as 'user motion'."""
    import shutil

    from m3imic_core import artifact
    from m3imic_train import evaluate
    from m3imic_train.data import cli

    src = motion.load_npz(motion.default_clip_path())
    folder = tmp_path / "my_motion"
    (folder / "walks").mkdir(parents=True)
    rows = np.concatenate([src.root_pos, rot.wxyz_to_xyzw(src.root_quat), src.joint_pos], axis=1)[
        :120
    ]
    np.savetxt(folder / "walks" / "walk.csv", rows, delimiter=",", fmt="%.6f")
    shutil.copy(motion.default_clip_path(), folder / "loop.npz")
    (folder / "broken.csv").write_text("1,2,3\n4,5,6\n")
    (folder / "notes.txt").write_text("not motion\n")

    out = tmp_path / "ds"
    args = ["build", "--from", str(folder), "--out", str(out), "--workers", "1", "--quiet"]
    assert cli.main(args) == 2  # CSV files and no rate for them
    err = capsys.readouterr().err
    assert "--csv-fps" in err and str(folder) in err and not out.exists()

    assert cli.main(args + ["--csv-fps", str(src.fps)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert sorted(e["id"] for e in m["clips"]) == ["user_loop", "user_walks_walk"]
    assert {e["source"] for e in m["clips"]} == {"user"}
    (bad,) = m["failed"]
    assert bad["path"].endswith("broken.csv") and "3 columns, expected 36" in bad["reason"]
    walk = next(e for e in m["clips"] if e["id"] == "user_walks_walk")
    assert walk["source_frames"] == 120 and walk["source_fps"] == pytest.approx(src.fps)

    res_dir = tmp_path / "eval"
    policy = str(artifact.default_artifact_path())
    args = f"--dataset {out} --splits all --modalities robot --num-envs 4 --quiet --out {res_dir}"
    rc = evaluate.main([policy, *args.split()])
    assert rc == 0
    res = json.loads((res_dir / "eval.json").read_text())
    per = res["splits"]["all"]
    assert per["clips"] == 2 and per["robot"]["episodes"] == 4
    assert list(per["per_category"]["robot"]) == ["user motion (m3imic-data build --from)"]
