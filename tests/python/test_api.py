"""The numpy API: plugins, vote, solve, refine, Pipeline, metrics, BOP I/O, synthetic scenes."""
import math

import numpy as np
import pytest

import posevote
from conftest import make_votes


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_plugins_lists_the_torch_free_families():
    keys = {p["key"] for p in posevote.plugins()}
    assert {"voter/wvwv", "voter/meanshift", "voter/ransac", "solver/kabsch", "predictor/oracle"} <= keys
    wvwv = next(p for p in posevote.plugins("voter") if p["key"] == "voter/wvwv")
    top_k = next(p for p in wvwv["params"] if p["name"] == "top_k")
    assert top_k["default"] == 80 and top_k["type"] == "int"
    assert all(p["kind"] == "voter" for p in posevote.plugins("voter"))


@pytest.mark.parametrize("key", ["voter/wvwv", "voter/meanshift", "voter/ransac"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vote_recovers_exact_keypoints(key, dtype):
    keypoints, points, offsets, conf = make_votes(num_points=300, dtype=dtype)
    kp = posevote.vote(key, points, offsets, conf)
    # float32 inputs: offsets are exact to ~1e-8 m, so the intersection is too.
    np.testing.assert_allclose(kp.positions, keypoints, atol=2e-6)
    assert kp.field_status == ["ok"] * 9 and kp.field_ok.all()


def test_vote_accepts_any_memory_order_and_shapes():
    keypoints, points, offsets, conf = make_votes(num_points=500, noise=0.002)
    reference = posevote.vote("voter/wvwv", points, offsets, conf).positions
    fortran = posevote.vote("voter/wvwv", np.asfortranarray(points), np.asfortranarray(offsets), np.asfortranarray(conf))
    np.testing.assert_array_equal(fortran.positions, reference)
    strided = np.zeros((9, 500, 6), np.float32)
    strided[:, :, ::2] = offsets
    np.testing.assert_array_equal(posevote.vote("voter/wvwv", points, strided[:, :, ::2], conf[:, :, None]).positions,
                                  reference)
    one = posevote.vote("voter/wvwv", points, offsets[3], conf[3])
    np.testing.assert_array_equal(one.positions[0], reference[3])
    # float64 inputs are read as float32 (the voters' storage) without an intermediate copy.
    np.testing.assert_array_equal(
        posevote.vote("voter/wvwv", points.astype(np.float64), offsets.astype(np.float64), conf).positions, reference)


@pytest.mark.parametrize("key", ["voter/wvwv", "voter/meanshift", "voter/ransac"])
def test_viewed_and_copied_votes_vote_alike(key):
    # float32 votes with packed rows are viewed in place (no copy), fields sliced from a larger
    # array included; every other layout is copied. Both give the same result, bit for bit.
    keypoints, points, offsets, conf = make_votes(num_points=500, noise=0.002, seed=3)
    offsets[2, 11] = np.nan  # one vote skipped alike
    wide = np.zeros((18, 500, 3), np.float32)
    wide[::2] = offsets
    viewed = [posevote.vote(key, points, offsets, conf), posevote.vote(key, points, wide[::2], conf[:, :, None]),
              posevote.vote(key, points, offsets.copy(), conf.copy())]  # temporaries live through the call
    copied = posevote.vote(key, np.asfortranarray(points), np.asfortranarray(offsets), conf.astype(np.float64))
    for kp in viewed:
        np.testing.assert_array_equal(kp.positions, copied.positions)
        np.testing.assert_array_equal(kp.spread_m, copied.spread_m)
        np.testing.assert_array_equal(kp.inlier_counts, copied.inlier_counts)
        assert kp.field_status == copied.field_status
    one = posevote.vote(key, points, offsets[4], conf[4])  # (M, 3) and (M,): viewed
    np.testing.assert_array_equal(one.positions[0], posevote.vote(key, points, offsets[4].astype(np.float64),
                                                                  conf[4]).positions[0])


def test_vote_params_change_the_result_and_are_validated():
    keypoints, points, offsets, conf = make_votes(num_points=800, noise=0.01, seed=2)
    a = posevote.vote("voter/wvwv", points, offsets, conf, top_k=0).positions
    b = posevote.vote("voter/wvwv", points, offsets, conf, top_k=20).positions
    assert np.abs(a - b).max() > 1e-6
    robust = posevote.vote("voter/wvwv", points, offsets, conf, robust={"loss": "huber", "scale_m": 0.005})
    assert robust.positions.shape == (9, 3)
    with pytest.raises(posevote.ConfigError) as e:
        posevote.vote("voter/wvwv", points, offsets, top_kk=3)
    assert "did you mean 'top_k'" in str(e.value) and e.value.diagnostics
    with pytest.raises(posevote.ConfigError, match="top_k"):
        posevote.vote("voter/wvwv", points, offsets, top_k=0.5)
    with pytest.raises(posevote.ConfigError, match="bandwidth_m"):
        posevote.vote("voter/meanshift", points, offsets, bandwidth_m=-1.0)
    with pytest.raises(posevote.NotFoundError, match="known voter plugins"):
        posevote.vote("voter/nope", points, offsets)
    with pytest.raises(ValueError, match="'voter/...' plugin key"):
        posevote.vote("solver/kabsch", points, offsets)


def test_vote_bad_input_raises_naming_the_argument():
    _, points, offsets, conf = make_votes(num_points=100)
    with pytest.raises(ValueError, match=r"points: expected an \(M, 3\)"):
        posevote.vote("voter/wvwv", points[:, :2], offsets)
    with pytest.raises(ValueError, match="offsets: expected .* M = 100"):
        posevote.vote("voter/wvwv", points, offsets[:, :50])
    with pytest.raises(ValueError, match="confidences"):
        posevote.vote("voter/wvwv", points, offsets, conf[:4])
    with pytest.raises(TypeError, match="points: expected a float32 or float64 array, got dtype int64"):
        posevote.vote("voter/wvwv", points.astype(np.int64), offsets)
    with pytest.raises(TypeError, match="offsets: expected a float32 or float64 array, got None"):
        posevote.vote("voter/wvwv", points, None)
    swapped = ">f4" if np.little_endian else "<f4"
    with pytest.raises(TypeError, match=f"confidences: expected native byte order, got dtype {swapped}"):
        posevote.vote("voter/wvwv", points, offsets, conf.astype(swapped))
    np.testing.assert_array_equal(posevote.vote("voter/wvwv", points, offsets, conf.astype("=f4")).positions,
                                  posevote.vote("voter/wvwv", points, offsets, conf).positions)
    with pytest.raises(ValueError, match="at least one field"):
        posevote.vote("voter/wvwv", points, offsets[:0])
    # No usable vote: empty, or every vote NaN → the voter's kDegenerate.
    with pytest.raises(posevote.DegenerateError):
        posevote.vote("voter/wvwv", points[:0], offsets[:, :0])
    with pytest.raises(posevote.DegenerateError):
        posevote.vote("voter/meanshift", np.full_like(points, np.nan), offsets)
    # Some NaN votes are skipped, as the voters document.
    keypoints, points, offsets, conf = make_votes(num_points=200)
    offsets[:, :20] = np.nan
    np.testing.assert_allclose(posevote.vote("voter/wvwv", points, offsets, conf).positions, keypoints, atol=2e-6)


def test_solve_and_refine():
    rng = np.random.default_rng(3)
    model = rng.uniform(-0.05, 0.05, size=(9, 3))
    R = rot([1, 2, 3], 0.7)
    t = np.array([0.1, -0.05, 0.9])
    cam = model @ R.T + t
    R_est, t_est = posevote.solve("solver/kabsch", model, cam)
    np.testing.assert_allclose(R_est, R, atol=1e-12)
    np.testing.assert_allclose(t_est, t, atol=1e-12)
    bad = cam.copy()
    bad[0] += 1.0
    R_ok, t_ok = posevote.solve("solver/kabsch", model, bad, field_ok=np.arange(9) != 0)
    np.testing.assert_allclose(R_ok, R, atol=1e-12)
    with pytest.raises(posevote.DegenerateError):
        posevote.solve("solver/kabsch", model[:2], cam[:2])
    with pytest.raises(ValueError, match="keypoints: expected 9 rows"):
        posevote.solve("solver/kabsch", model, cam[:5])
    with pytest.raises(ValueError, match="keypoints: expected finite values"):
        posevote.solve("solver/kabsch", model, np.full_like(cam, np.nan))
    refined = posevote.refine("refiner/ceres", rot([0, 0, 1], 0.02) @ R, t + 0.003, model, cam)
    np.testing.assert_allclose(refined["R"], R, atol=1e-6)
    np.testing.assert_allclose(refined["t"], t, atol=1e-6)
    assert isinstance(refined["report"], str)


def test_refine_reads_viewed_and_copied_votes_alike():
    # float32 points with offsets are viewed (no copy), float64 ones copied: the same ICP result.
    rng = np.random.default_rng(4)
    vertices = rng.uniform(-0.05, 0.05, size=(400, 3)).astype(np.float32)
    R = rot([1, 2, 3], 0.7)
    t = np.array([0.1, -0.05, 0.9])
    observed = (vertices.astype(np.float64) @ R.T + t).astype(np.float32)
    model = vertices[:9].astype(np.float64)
    offsets = np.zeros((9, 400, 3), np.float32)
    start = (rot([0, 0, 1], 0.02) @ R, t + 0.003)
    viewed = posevote.refine("refiner/icp", *start, model, model @ R.T + t, points=observed, offsets=offsets,
                             model_vertices=vertices)
    copied = posevote.refine("refiner/icp", *start, model, model @ R.T + t, points=observed.astype(np.float64),
                             offsets=offsets.astype(np.float64), model_vertices=vertices)
    np.testing.assert_array_equal(viewed["R"], copied["R"])
    np.testing.assert_array_equal(viewed["t"], copied["t"])
    np.testing.assert_allclose(viewed["t"], t, atol=1e-3)


def test_pipeline_run_on_oracle_fields_is_exact(oracle_pipeline, synthetic_objects, synthetic_frame):
    f = synthetic_frame
    poses = oracle_pipeline.run(f["rgb"], f["depth"], f["K"], synthetic_objects,
                                label_map=f["label_map"], ground_truth=f["ground_truth"])
    assert [p.obj_id for p in poses] == sorted(gt[0] for gt in f["ground_truth"])
    truth = {gt[0]: gt for gt in f["ground_truth"]}
    for p in poses:
        assert p.ok and p.status == "ok" and p.score == 1.0
        np.testing.assert_allclose(p.R, truth[p.obj_id][1], atol=1e-4)
        np.testing.assert_allclose(p.t, truth[p.obj_id][2], atol=1e-5)
        assert p.keypoints.positions.shape == (9, 3) and p.field_status == ["ok"] * 9
        assert set(p.timings) == {"vote", "solve"}
    result = oracle_pipeline.run_frame(f["rgb"], f["depth"], f["K"], synthetic_objects,
                                       label_map=f["label_map"], ground_truth=f["ground_truth"])
    fields = result.fields
    assert fields["points"].shape == (2048, 3) and fields["offsets"].shape == (9, 2048, 3)
    assert list(result.timings)[0] == "preprocess"
    # estimate() on one object's fields gives the pose run() found.
    obj = poses[0].obj_id
    rows = fields["labels"] == obj
    est = oracle_pipeline.estimate(fields["points"][rows], fields["offsets"][:, rows],
                                   fields["confidences"][:, rows], obj, synthetic_objects)
    np.testing.assert_array_equal(est.R, poses[0].R)
    # uint16 depth in 0.1 mm units gives the same frame.
    depth_u16 = np.round(f["depth"] * 10000).astype(np.uint16)
    poses16 = oracle_pipeline.run(f["rgb"], depth_u16, f["K"], synthetic_objects, depth_scale=0.1,
                                  label_map=f["label_map"], ground_truth=f["ground_truth"])
    np.testing.assert_allclose(poses16[0].t, poses[0].t, atol=1e-4)


def test_pipeline_errors(oracle_pipeline, synthetic_objects, synthetic_frame, tmp_path):
    f = synthetic_frame
    with pytest.raises(posevote.FailedPreconditionError, match="ground-truth labels"):
        oracle_pipeline.run(f["rgb"], f["depth"], f["K"], synthetic_objects)
    with pytest.raises(ValueError, match="rgb: expected the size of depth"):
        oracle_pipeline.run(f["rgb"][:10], f["depth"], f["K"], synthetic_objects)
    with pytest.raises(ValueError, match="K: expected a 3×3 matrix"):
        oracle_pipeline.run(f["rgb"], f["depth"], np.eye(4), synthetic_objects)
    with pytest.raises(TypeError, match="objects"):
        oracle_pipeline.run(f["rgb"], f["depth"], f["K"], "objects")
    with pytest.raises(KeyError, match="obj_id 99"):
        oracle_pipeline.estimate(np.zeros((3, 3)), np.zeros((9, 3, 3)), None, 99, synthetic_objects)
    bad = tmp_path / "bad.yaml"
    bad.write_text("posevote: 1\npredictor: {type: predictor/oracle}\nvoter: {type: voter/wvwvv}\n")
    with pytest.raises(posevote.ConfigError) as e:
        posevote.Pipeline.from_yaml(str(bad))
    assert "bad.yaml:3" in str(e.value) and "voter/wvwv" in str(e.value)
    with pytest.raises(posevote.ConfigError, match="missing.yaml"):
        posevote.Pipeline.from_yaml(str(tmp_path / "missing.yaml"))
    p = posevote.Pipeline.from_string("posevote: 1\npredictor: predictor/oracle\nvoter: voter/meanshift\n")
    assert p.voter == "voter/meanshift" and "bandwidth_m" in p.config


def model_metrics_reference(points, R_e, t_e, R_g, t_g):
    est = points @ R_e.T + t_e
    gt = points @ R_g.T + t_g
    add = np.linalg.norm(est - gt, axis=1).mean()
    d = np.linalg.norm(gt[:, None, :] - est[None, :, :], axis=2)
    return add, d.min(axis=1).mean(), np.linalg.norm(est - gt, axis=1).max()


def test_metrics_against_their_definitions():
    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.05, 0.05, size=(400, 3)).astype(np.float32)
    R_g, t_g = rot([0, 1, 1], 0.4), np.array([0.0, 0.1, 0.7])
    R_e, t_e = rot([1, 0, 1], 0.05) @ R_g, t_g + [0.002, -0.001, 0.004]
    add, adds, mssd = model_metrics_reference(pts.astype(np.float64), R_e, t_e, R_g, t_g)
    assert posevote.add(pts, R_e, t_e, R_g, t_g) == pytest.approx(add, rel=1e-9)
    assert posevote.adds(pts, R_e, t_e, R_g, t_g) == pytest.approx(adds, rel=1e-9)
    assert posevote.add_or_adds(pts, R_e, t_e, R_g, t_g, True) == pytest.approx(adds, rel=1e-9)
    assert posevote.mssd(pts, R_e, t_e, R_g, t_g) == pytest.approx(mssd, rel=1e-9)
    K = np.array([[500.0, 0, 80], [0, 500.0, 60], [0, 0, 1]])

    def proj(x):
        return (x[:, :2] / x[:, 2:]) * [500.0, 500.0] + [80, 60]
    mspd = np.linalg.norm(proj(pts @ R_e.T + t_e) - proj(pts @ R_g.T + t_g), axis=1).max()
    assert posevote.mspd(pts, R_e, t_e, R_g, t_g, K) == pytest.approx(mspd, rel=1e-9)
    # proj: the mean (not the max) of the same 2D distances, through a non-square K with an
    # off-centre principal point (the numpy pinhole: u = fx·X/Z + cx, v = fy·Y/Z + cy).
    K2 = np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]])
    xe, xg = pts.astype(np.float64) @ R_e.T + t_e, pts.astype(np.float64) @ R_g.T + t_g
    pe = (K2 @ xe.T).T
    pg = (K2 @ xg.T).T
    proj2d = np.linalg.norm(pe[:, :2] / pe[:, 2:] - pg[:, :2] / pg[:, 2:], axis=1).mean()
    assert posevote.proj(pts, R_e, t_e, R_g, t_g, K2) == pytest.approx(proj2d, rel=1e-9)
    assert proj2d > 1.0 and posevote.proj(pts, R_g, t_g, R_g, t_g, K2) == 0.0
    with pytest.raises(ValueError, match="K"):
        posevote.proj(pts, R_e, t_e, R_g, t_g, np.zeros((3, 3)))
    assert posevote.rotation_error_deg(R_e, R_g) == pytest.approx(math.degrees(0.05), rel=1e-9)
    assert posevote.translation_error(t_e, t_g) == pytest.approx(np.linalg.norm([0.002, -0.001, 0.004]))
    # The AUC's closed form: 100·(max·m − Σ_{k<m} d_k)/(max·n).
    d = np.array([0.01, 0.03, 0.2, np.inf, 0.05])
    m = np.sort(d[d <= 0.1])
    assert posevote.ycb_video_auc(d) == pytest.approx(100 * (0.1 * 3 - m[:-1].sum()) / (0.1 * 5), rel=1e-12)
    assert posevote.accuracy_below(d, 0.04) == pytest.approx(0.4)
    with pytest.raises(ValueError, match="model_points: expected at least one"):
        posevote.add(pts[:0], R_e, t_e, R_g, t_g)
    with pytest.raises(ValueError, match="R_est, t_est rotation: expected finite"):
        posevote.add(pts, np.full((3, 3), np.nan), t_e, R_g, t_g)
    # VSD: identical estimate and truth → 0 for every τ; an empty estimate → 1.
    depth = np.full((40, 50), 0.7, np.float32)
    assert posevote.vsd(depth, depth, depth, K, 0.1) == [0.0] * 10
    assert posevote.vsd(depth, np.zeros_like(depth), depth, K, 0.1) == [1.0] * 10


def test_bop_reader_synthetic_split_and_scoring(synthetic_split, tmp_path):
    ds = posevote.BopDataset(str(synthetic_split))
    scene = ds.scene_ids[0]
    assert len(ds.scene_ids) == 1 and len(ds.image_ids(scene)) == 3
    info = ds.image_info(scene, ds.image_ids(scene)[0])
    assert info["ground_truth"] and info["camera"]["width"] == 160
    frame = ds.load_frame(scene, ds.image_ids(scene)[0], masks_visib=True)
    assert frame["rgb"].shape == (120, 160, 3) and frame["depth"].dtype == np.float32
    assert len(frame["masks_visib"]) == len(info["ground_truth"])
    mesh = ds.load_model(1)
    assert mesh["vertices"].shape[1] == 3 and mesh["faces"].shape[1] == 3
    assert ds.model_infos[2]["symmetric"] and ds.symmetries(2).shape[1:] == (4, 4)
    assert len(ds.targets()) > 0
    # Ground truth as the estimate scores 100 / AR 1.
    results = []
    for im in ds.image_ids(scene):
        for gt in ds.image_info(scene, im)["ground_truth"]:
            results.append(dict(scene_id=scene, im_id=im, obj_id=gt["obj_id"], score=1.0, R=gt["R"], t=gt["t"]))
    csv = tmp_path / "gt_synth-test.csv"
    posevote.write_bop_results(str(csv), results)
    assert len(posevote.read_bop_results(str(csv))) == len(results)
    report = ds.evaluate(str(csv), vsd=False)
    assert report["add_s_auc_all"] == pytest.approx(100.0)
    assert report["ar_mssd"] == pytest.approx(1.0) and report["ar_mspd"] == pytest.approx(1.0)
    assert report["instances"] == len(results)
    with pytest.raises(posevote.NotFoundError, match="split"):
        posevote.BopDataset(str(synthetic_split), split="val")
    with pytest.raises(posevote.NotFoundError):
        ds.image_info(scene, 99)
    objects = ds.objects()
    assert len(objects) == len(ds.model_infos) and objects[1].keypoints.shape == (8, 3)


def test_objects_and_synthetic_frames(synthetic_objects):
    assert synthetic_objects.ids() == [1, 2, 3, 4] and 2 in synthetic_objects
    can = synthetic_objects[2]
    assert can.symmetric and can.keypoints.shape == (8, 3) and can.field_points().shape == (9, 3)
    model = posevote.ObjectModel(5, can.vertices, can.keypoints, diameter=can.diameter)
    assert model.radius > 0 and posevote.ObjectSet([model])[5].obj_id == 5
    with pytest.raises(ValueError, match="obj_id"):
        posevote.ObjectModel(0, can.vertices, can.keypoints)
    a = posevote.render_synthetic_frame(synthetic_objects, 3, width=80, height=60)
    b = posevote.render_synthetic_frame(synthetic_objects, 3, width=80, height=60)
    np.testing.assert_array_equal(a["depth"], b["depth"])
    assert a["label_map"].dtype == np.int32 and set(np.unique(a["label_map"])) <= {0, 1, 2, 3, 4}


def test_synth_object_counts_are_never_clamped_silently(tmp_path):
    # As `posevote synth`: a min_objects there are not enough objects for is an error, a
    # max_objects above them is lowered with a warning; the defaults adapt without one.
    with pytest.raises(ValueError, match="--min-objects 3 is more than the 2 object"):
        posevote.synth(str(tmp_path / "a"), frames=1, width=32, height=24, objects=[1, 2], min_objects=3)
    with pytest.warns(UserWarning, match="--max-objects 9 is more than the 2 object"):
        s = posevote.synth(str(tmp_path / "b"), frames=1, width=32, height=24, objects=[1, 2], max_objects=9)
    assert s["num_objects"] == 2 and len(s["warnings"]) == 1
    s = posevote.synth(str(tmp_path / "c"), frames=1, width=32, height=24, objects=[4], instances=2)
    assert s["num_instances"] == 2 and s["warnings"] == []
