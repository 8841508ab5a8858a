"""Tensor/array plumbing shared by the compat modules."""
import numpy as np

try:  # torch is optional: numpy inputs work without it
    import torch
except ImportError:  # pragma: no cover - Debian's python3-torch is installed here
    torch = None


def is_tensor(x):
    return torch is not None and isinstance(x, torch.Tensor)


def as_numpy(x, name, dtype=None, floating=True):
    """A numpy view of a tensor (CPU, no copy when it can) or array; floating: it must be float."""
    if is_tensor(x):
        x = x.detach()
        if x.device.type != "cpu":
            x = x.cpu()
        x = x.numpy()
    a = np.asarray(x)
    if dtype is not None and a.dtype != dtype:
        a = a.astype(dtype)
    if floating and a.dtype.kind != "f":
        raise TypeError(f"{name}: expected a float tensor or array, got dtype {a.dtype}")
    return a


def like_input(array, reference):
    """`array` as a tensor on reference's device and dtype when reference is a tensor."""
    if is_tensor(reference):
        out = torch.from_numpy(np.ascontiguousarray(array))
        if out.dtype.is_floating_point:
            out = out.to(dtype=reference.dtype)
        return out.to(device=reference.device)
    return array
