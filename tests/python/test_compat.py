"""posevote.compat against direct re-computations of the references' definitions (written here
from the definitions, not copied), with torch tensors and numpy arrays."""
import numpy as np
import pytest
import torch

import posevote
from posevote.compat import dftr, ffb6d, pvn3d


def clusters(seed=0, spread=0.01):
    rng = np.random.default_rng(seed)
    a = np.concatenate([rng.normal(size=(120, 3)) * spread + [0.0, 0.0, 0.8],
                        rng.normal(size=(60, 3)) * spread + [0.3, 0.0, 0.8],
                        rng.uniform(-0.5, 0.5, size=(20, 3)) + [0.0, 0.0, 0.8]])
    return a


def meanshift_definition(a, h, max_iter, blurring):
    """Gaussian MeanShift as the references define it (the kernel's constant cancels)."""
    c = a.copy()
    it = 0
    while True:
        it += 1
        src = c if blurring else a
        d = np.linalg.norm(c[:, None, :] - src[None, :, :], axis=2)
        w = np.exp(-0.5 * (d / h) ** 2)
        new = (w @ src) / w.sum(axis=1, keepdims=True)
        move = np.linalg.norm(new - c, axis=1).max()
        c = new
        if move < h * 1e-3 or it > max_iter:
            break
    base = c if blurring else a
    d = np.linalg.norm(base[:, None, :] - base[None, :, :], axis=2)
    i = int(np.argmax((d < h).sum(axis=1)))
    return c[i], d[i] < h


@pytest.mark.parametrize("as_tensor", [False, True])
def test_ffb6d_meanshift(as_tensor):
    a = clusters()
    ctr_ref, labels_ref = meanshift_definition(a, 0.05, 300, blurring=True)
    A = torch.tensor(a, dtype=torch.float32) if as_tensor else a.astype(np.float32)
    ctr, labels = ffb6d.MeanShiftTorch(bandwidth=0.05).fit(A)
    if as_tensor:
        assert isinstance(ctr, torch.Tensor) and ctr.dtype == torch.float32 and labels.dtype == torch.bool
        ctr, labels = ctr.numpy(), labels.numpy()
    # float32 votes: the mode agrees to ~1e-7 m with the float64 definition.
    np.testing.assert_allclose(ctr, ctr_ref, atol=1e-5)
    # labels: the exact count; the set may differ where a scattered vote's mode joined the
    # winner (docs/python.md): here 2 of 200.
    assert labels.sum() == labels_ref.sum()
    assert (labels != labels_ref).sum() <= 4
    with pytest.raises(NotImplementedError):
        ffb6d.MeanShiftTorch().fit(A, ret_mid_res=True)


def test_ffb6d_meanshift_labels_exact_on_separated_clusters():
    rng = np.random.default_rng(5)
    a = np.concatenate([rng.normal(size=(150, 3)) * 0.008, rng.normal(size=(80, 3)) * 0.008 + [0.4, 0, 0]])
    _, labels_ref = meanshift_definition(a, 0.05, 300, blurring=True)
    _, labels = ffb6d.MeanShiftTorch(bandwidth=0.05).fit(a)
    np.testing.assert_array_equal(labels, labels_ref)


@pytest.mark.parametrize("as_tensor", [False, True])
def test_pvn3d_meanshift(as_tensor):
    a = clusters(seed=1, spread=0.02)
    ctr_ref, labels_ref = meanshift_definition(a, 0.08, 300, blurring=False)
    A = torch.tensor(a) if as_tensor else a
    ctr, labels = pvn3d.MeanShiftTorch(bandwidth=0.08).fit(A)
    if as_tensor:
        assert ctr.dtype == torch.float64
        ctr, labels = ctr.numpy(), labels.numpy()
    np.testing.assert_allclose(ctr, ctr_ref, atol=1e-5)
    np.testing.assert_array_equal(labels, labels_ref)


def linear_decode_definition(p, v, c, k):
    out = np.zeros((v.shape[0], 3))
    for f in range(v.shape[0]):
        top = np.argsort(-c[f, :, 0], kind="stable")[:k]
        A = np.zeros((3, 3))
        b = np.zeros(3)
        for i in top:
            P = np.eye(3) - np.outer(v[f, i], v[f, i])
            A += c[f, i, 0] * P
            b += c[f, i, 0] * P @ p[i]
        out[f] = np.linalg.lstsq(A, b, rcond=None)[0]
    return out


@pytest.mark.parametrize("as_tensor", [False, True])
def test_dftr_linear_decode_point(as_tensor):
    rng = np.random.default_rng(2)
    kps = rng.uniform(-0.05, 0.05, size=(9, 3)) + [0, 0, 0.8]
    p = rng.uniform(-0.1, 0.1, size=(400, 3)) + [0, 0, 0.8]
    v = p[None] - kps[:, None]
    v += rng.normal(scale=0.01, size=v.shape)
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    c = rng.uniform(0.0, 1.0, size=(9, 400, 1))  # distinct scores: no top-K ties
    ref = linear_decode_definition(p, v, c, 30)
    args = (torch.tensor(p), torch.tensor(v), torch.tensor(c)) if as_tensor else (p, v, c)
    out = dftr.vector2Kps().linear_decode_point(*args, K=30)
    assert isinstance(out, np.ndarray) and out.shape == (9, 3)
    # The voter reads float32 votes: 1e-6 m against the float64 definition.
    np.testing.assert_allclose(out, ref, atol=1e-5)


def test_best_fit_transform_and_cal_auc():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(9, 3)) * 0.05
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    B = A @ R.T + [0.1, 0.2, 0.9] + rng.normal(scale=1e-3, size=(9, 3))
    # Definition: centroids, H = AAᵀ BB, R = V Uᵀ with the reflection fix, t = b̄ − R ā.
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    Rr = Vt.T @ U.T
    if np.linalg.det(Rr) < 0:
        Vt[2] *= -1
        Rr = Vt.T @ U.T
    T = ffb6d.best_fit_transform(torch.tensor(A), B)
    np.testing.assert_allclose(T[:, :3], Rr, atol=1e-12)
    np.testing.assert_allclose(T[:, 3], cb - Rr @ ca, atol=1e-12)
    with pytest.raises(ValueError, match="3-D"):
        ffb6d.best_fit_transform(A[:, :2], B[:, :2])

    def vocap_definition(d, max_dis):
        d = np.array(d, dtype=np.float64)
        d[d > max_dis] = np.inf
        d = np.sort(d)
        acc = np.cumsum(np.ones(len(d))) / len(d)
        keep = d != np.inf
        if not keep.any():
            return 0.0
        rec = np.concatenate([[0.0], d[keep], [0.1]])
        pre = np.concatenate([[0.0], acc[keep], [acc[keep][-1]]])
        for i in range(1, len(pre)):
            pre[i] = max(pre[i], pre[i - 1])
        i = np.where(rec[1:] != rec[:-1])[0] + 1
        return float(np.sum((rec[i] - rec[i - 1]) * pre[i]) * 10 * 100)

    d = rng.uniform(0, 0.12, size=50)
    for max_dis in (0.1, 0.05):
        assert ffb6d.cal_auc(d, max_dis) == pytest.approx(vocap_definition(d, max_dis), rel=1e-9)
        assert ffb6d.cal_auc(torch.tensor(d), max_dis) == pytest.approx(vocap_definition(d, max_dis), rel=1e-9)
    assert ffb6d.cal_auc([np.inf, 0.5]) == 0.0
