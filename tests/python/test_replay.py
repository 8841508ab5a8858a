"""predictor/replay and posevote.replay: a model's outputs written with numpy, replayed by
`posevote eval --config configs/replay.yaml`, give the poses the C++ pipeline gives on the same
fields; the helper's shapes (the references' tensors), and the reader's errors."""
import os
import pathlib
import subprocess

import numpy as np
import pytest

import posevote
from posevote import replay
from conftest import SOURCE_DIR, posevote_bin

torch = pytest.importorskip("torch")


def run_eval(root, out, *extra):
    return subprocess.run([posevote_bin(), "eval", "--config", str(SOURCE_DIR / "configs" / "replay.yaml"),
                           "--dataset", str(root), "--out", str(out), "--no-vsd", *extra],
                          capture_output=True, text=True, env={**os.environ, "POSEVOTE_PLUGIN_PATH": ""})


def label_map_of(frame, ground_truth):
    """The frame's label map from its visible masks (a later instance wins, as pipeline::ToFrame)."""
    labels = np.zeros(frame["depth"].shape, np.int32)
    for mask, gt in zip(frame["masks_visib"], ground_truth):
        labels[np.asarray(mask) > 0] = gt["obj_id"]
    return labels


@pytest.fixture(scope="module")
def replay_split(tmp_path_factory):
    """A synthetic split, the noisy oracle's fields of each frame through the C++ pipeline (WVWV)
    and re-voted with MeanShift, and those fields written as replay files."""
    root = tmp_path_factory.mktemp("replay")
    posevote.synth(str(root), scenes=1, frames=3, seed=23, width=160, height=120)
    ds = posevote.BopDataset(str(root))
    objects = posevote.ObjectSet.load(str(root / "models"), num_keypoints=8)
    oracle = str(SOURCE_DIR / "configs" / "oracle.yaml")
    wvwv = posevote.Pipeline.from_yaml(oracle, ["preprocess.num_points=1500"])
    meanshift = posevote.Pipeline.from_yaml(oracle, ["preprocess.num_points=1500", "voter.type=voter/meanshift"])
    expected = {"voter/wvwv": {}, "voter/meanshift": {}}
    scene = ds.scene_ids[0]
    for n, im in enumerate(ds.image_ids(scene)):
        info = ds.image_info(scene, im)
        frame = ds.load_frame(scene, im, masks_visib=True)
        gts = info["ground_truth"]
        result = wvwv.run_frame(frame["rgb"], frame["depth"], frame["K"], objects,
                                label_map=label_map_of(frame, gts),
                                ground_truth=[(g["obj_id"], g["R"], g["t"]) for g in gts],
                                frame_id=f"{scene:06d}/{im:06d}")
        f = result.fields
        k = f["num_keypoints"]
        assert f["has_center"] and f["offsets"].shape[0] == k + 1
        for pose in result.poses:
            assert pose.ok, pose.status
            expected["voter/wvwv"][(im, pose.obj_id)] = (pose.R, pose.t)
            rows = f["labels"] == pose.obj_id
            again = meanshift.estimate(f["points"][rows], f["offsets"][:, rows], f["confidences"][:, rows],
                                       pose.obj_id, objects)
            assert again.ok, again.status
            expected["voter/meanshift"][(im, pose.obj_id)] = (again.R, again.t)
        # The references' batch tensors (torch, B = 1): FFB6D's layout, labels as logits on odd frames.
        points = torch.from_numpy(f["points"].T.copy())[None]            # (1, 3, N) channels first
        kp_ofs = torch.from_numpy(f["offsets"][:k])[None]                 # (1, K, N, 3)
        ctr_ofs = torch.from_numpy(f["offsets"][k:])[None]                # (1, 1, N, 3)
        scores = torch.from_numpy(f["confidences"][:, :, None])[None]     # (1, K + 1, N, 1)
        extra = {}
        if n % 2:
            num_classes = max(objects.ids()) + 1
            logits = np.full((num_classes, f["labels"].shape[0]), -3.0, np.float32)
            logits[f["labels"], np.arange(f["labels"].shape[0])] = 4.0
            extra["pred_rgbd_segs"] = torch.from_numpy(logits)[None]      # (1, C, N)
        else:
            extra["labels"] = torch.from_numpy(f["labels"])[None]
        paths = replay.save_outputs(root, [scene], [im], points=points, pred_kp_ofs=kp_ofs, pred_ctr_ofs=ctr_ofs,
                                    pred_kp_ofs_score=scores[:, :k], pred_ctr_ofs_score=scores[:, k:],
                                    compressed=bool(n % 2), **extra)
        assert paths == [root / "test" / f"{scene:06d}" / "replay" / f"{im:06d}.npz"]
    return root, expected


def test_replay_gives_the_pipelines_poses_on_the_same_fields(replay_split, tmp_path):
    root, expected = replay_split
    run = run_eval(root, tmp_path, "--compare-voter", "voter/meanshift", "--fail-fast")
    assert run.returncode == 0, run.stdout + run.stderr
    csvs = sorted(tmp_path.glob("*.csv"))
    assert [p.name for p in csvs] == [f"posevote-replay-meanshift_{root.name}-test.csv", f"posevote-replay_{root.name}-test.csv"]
    for voter, csv in [("voter/meanshift", csvs[0]), ("voter/wvwv", csvs[1])]:
        results = posevote.read_bop_results(str(csv))
        got = {(r["im_id"], r["obj_id"]): (np.asarray(r["R"]), np.asarray(r["t"])) for r in results}
        assert set(got) == set(expected[voter]) and len(got) >= 6
        for key, (R, t) in expected[voter].items():
            # The same float32 fields into the same voter and solver: the same doubles (the CSV
            # keeps them exactly), so equality holds, well inside the 1e-9 asked for.
            np.testing.assert_array_equal(got[key][0], R, err_msg=f"{voter} {key}")
            np.testing.assert_array_equal(got[key][1], t, err_msg=f"{voter} {key}")


def test_replay_file_layout_and_fields(replay_split):
    root, _ = replay_split
    path = next((root / "test").glob("*/replay/*.npz"))
    with np.load(path) as z:
        assert {"points", "kp_offsets", "ctr_offsets", "confidences", "scene_id", "im_id"} <= set(z.files)
        n = z["points"].shape[0]
        assert z["points"].shape == (n, 3) and z["kp_offsets"].shape == (8, n, 3)
        assert z["ctr_offsets"].shape == (n, 3) and z["confidences"].shape == (9, n)
        assert z["points"].dtype == np.float32 and z["scene_id"].shape == ()
    assert replay.frame_path("R", 3, 41) == pathlib.Path("R/test/000003/replay/000041.npz")
    assert replay.frame_path(None, 3, 41, dir="D") == pathlib.Path("D/000003/000041.npz")
    assert not list(path.parent.glob("*.tmp"))  # written under a temporary name, then renamed


def test_write_frame_checks_the_shapes(tmp_path):
    n = 10
    kp = np.zeros((8, n, 3), np.float32)
    pts = np.zeros((n, 3), np.float32)
    with pytest.raises(ValueError, match="exactly one of seg"):
        replay.write_frame(tmp_path / "a.npz", points=pts, kp_ofs=kp, scene_id=1, im_id=1)
    with pytest.raises(ValueError, match=r"points: expected \(10, 3\)"):
        replay.write_frame(tmp_path / "a.npz", points=np.zeros((2, n)), kp_ofs=kp, labels=np.zeros(n, int),
                           scene_id=1, im_id=1)
    with pytest.raises(ValueError, match="confidences"):
        replay.write_frame(tmp_path / "a.npz", points=pts, kp_ofs=kp, labels=np.zeros(n, int), scene_id=1, im_id=1,
                           confidences=np.ones((9, n)))  # 8 fields without ctr_ofs
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        replay.write_frame(tmp_path / "a.npz", points=pts, kp_ofs=kp, labels=np.zeros(n, int), scene_id=1, im_id=1,
                           confidences=np.full((8, n), 1.5))
    with pytest.raises(TypeError, match="labels|float"):
        replay.write_frame(tmp_path / "a.npz", points=pts, kp_ofs=kp.astype(int), labels=np.zeros(n, int),
                           scene_id=1, im_id=1)
    # DFTr's layout: segs (N, C), scores (F, N, 1); float64 kept.
    path = replay.write_frame(tmp_path / "sub" / "b.npz", points=pts.astype(np.float64), kp_ofs=kp, scene_id=2, im_id=5,
                              seg=np.zeros((n, 3)), ctr_ofs=np.zeros((1, n, 3)), confidences=np.ones((9, n, 1)),
                              class_ids=[0, 4, 7])
    with np.load(path) as z:
        assert z["points"].dtype == np.float64 and z["label_scores"].shape == (n, 3)
        assert z["confidences"].shape == (9, n) and list(z["class_ids"]) == [0, 4, 7] and int(z["im_id"]) == 5


def test_bad_replay_files_are_reported_naming_the_file_and_the_array(replay_split, tmp_path):
    root, _ = replay_split
    ds = posevote.BopDataset(str(root))
    scene = ds.scene_ids[0]
    im = ds.image_ids(scene)[0]
    path = replay.frame_path(root, scene, im)
    good = path.read_bytes()
    try:
        with np.load(path) as z:
            fields = {name: z[name] for name in z.files}
        cases = [
            ({**fields, "im_id": np.int64(im + 1)}, f"array 'im_id': is {im + 1}, the frame's is {im}"),
            ({k: v for k, v in fields.items() if k != "kp_offsets"}, "no array 'kp_offsets'"),
            ({**fields, "kp_offsets": fields["kp_offsets"][:, :5]}, "array 'kp_offsets': expected (K, "),
            ({**fields, "confidences": fields["confidences"] * 2 + 0.5}, "array 'confidences': field 0"),
            ({**fields, "points": np.where(np.arange(fields["points"].shape[0])[:, None] == 3, np.nan, fields["points"])},
             "array 'points': element 3 is not finite"),
            ({**fields, "label_scores": np.zeros((fields["points"].shape[0], 2), np.float32)},
             "exactly one of 'labels' (N,) and 'label_scores' (N, C); both are there"),
        ]
        for arrays, message in cases:
            with open(path, "wb") as f:
                np.savez(f, **arrays)
            run = run_eval(root, tmp_path, "--fail-fast")
            assert run.returncode == 1, run.stdout + run.stderr
            assert str(path) in run.stderr and message in run.stderr, run.stderr
        path.write_bytes(good[: len(good) // 2])
        run = run_eval(root, tmp_path, "--fail-fast")
        assert run.returncode == 1 and "damaged zip archive" in run.stderr, run.stderr
        path.unlink()
        run = run_eval(root, tmp_path)  # without --fail-fast: the frame is refused and counted
        assert run.returncode == 0, run.stdout + run.stderr
        assert "1 of 3 frames refused" in run.stdout and "not_found" in run.stdout, run.stdout
    finally:
        path.write_bytes(good)
