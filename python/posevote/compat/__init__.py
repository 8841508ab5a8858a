"""Drop-ins for the reference implementations' voting and pose functions.

A reference evaluation script swaps its voter by changing one import:

    from utils.meanshift_pytorch import MeanShiftTorch          # FFB6D
    from posevote.compat.ffb6d import MeanShiftTorch             # posevote, same calls

| reference | drop-in | posevote plugin |
|---|---|---|
| FFB6D ffb6d/utils/meanshift_pytorch.py MeanShiftTorch | posevote.compat.ffb6d.MeanShiftTorch | voter/meanshift, variant blurring |
| PVN3D pvn3d/lib/utils/meanshift_pytorch.py MeanShiftTorch | posevote.compat.pvn3d.MeanShiftTorch | voter/meanshift, variant classic |
| DFTr models/utils_my/iteration_decode_kps.py vector2Kps.linear_decode_point | posevote.compat.dftr.vector2Kps | voter/wvwv |
| FFB6D ffb6d/utils/basic_utils.py best_fit_transform | posevote.compat.ffb6d.best_fit_transform | solver/kabsch |
| FFB6D ffb6d/utils/basic_utils.py Basic_Utils.cal_auc | posevote.compat.ffb6d.cal_auc | eval YcbVideoAuc |

Each accepts torch tensors (any device; computed on the CPU) and numpy arrays and returns what
the reference returns (tensors on the input's device for the MeanShift classes, numpy for the
rest). Where a drop-in differs from the reference, its docstring says how (docs/python.md).
"""
from . import dftr, ffb6d, pvn3d  # noqa: F401
from ._common import as_numpy  # noqa: F401
