"""posevote: keypoint-voting 6D object pose estimation, from Python.

The C++ core (posevote._posevote) with numpy in and out; see docs/python.md.

    import posevote
    kp = posevote.vote("voter/wvwv", points, offsets, confidences, top_k=80)
    R, t = posevote.solve("solver/kabsch", model_fields, kp.positions, field_ok=kp.field_ok)

posevote.compat holds drop-ins for the reference implementations' voting functions
(FFB6D/PVN3D MeanShiftTorch, DFTr's linear_decode_point, best_fit_transform, cal_auc);
"""
import os as _os

# The thread policy's load-time parts (core/include/posevote/util/thread_policy.h): libgomp and
# OpenBLAS read these when they load, which is when the extension (or a learned plugin) loads them,
# so they go into the environment first, unless it sets them or asks for the libraries' defaults.
# (A process that loaded torch before posevote keeps what those libraries read then.)
if not _os.environ.get("POSEVOTE_KEEP_LIBRARY_DEFAULTS"):
    for _name, _value in (("OMP_WAIT_POLICY", "PASSIVE"), ("OPENBLAS_THREAD_TIMEOUT", "20")):
        if not _os.environ.get(_name):
            _os.environ[_name] = _value

from . import _posevote  # noqa: E402
from ._posevote import (  # noqa: F401
    AbiMismatchError,
    AlreadyExistsError,
    BopDataset,
    ConfigError,
    DegenerateError,
    Error,
    FailedPreconditionError,
    FrameResult,
    InternalError,
    InvalidArgumentError,
    IoError,
    Keypoints,
    NotFoundError,
    ObjectModel,
    ObjectSet,
    ParseError,
    Pipeline,
    Pose,
    accuracy_below,
    add,
    add_or_adds,
    adds,
    bop_fraction_list,
    bop_mspd_thresholds,
    mspd,
    mssd,
    plugin_load_errors,
    plugins,
    proj,
    read_bop_results,
    refine,
    render_synthetic_frame,
    rotation_error_deg,
    solve,
    synth,
    translation_error,
    vote,
    vsd,
    write_bop_results,
    ycb_video_auc,
)

__version__ = "0.1.0"


def _pipeline_run(self, rgb, depth, K, objects, *, depth_scale=None, label_map=None,
                  ground_truth=None, frame_id="python"):
    """One RGB-D frame through the whole pipeline: a list of Pose, sorted by obj_id.

    rgb: (H, W, 3) uint8 RGB or None; depth: (H, W) uint16 (with depth_scale, mm per unit,
    default 1) or float (metres, or × depth_scale / 1000 when depth_scale is given); K: 3×3
    intrinsics; objects: ObjectSet (or a list of ObjectModel). label_map (H, W) object ids and
    ground_truth [(obj_id, R, t)] are for predictor/oracle. Releases the GIL while it runs.
    """
    return self.run_frame(rgb, depth, K, objects, depth_scale=depth_scale, label_map=label_map,
                          ground_truth=ground_truth, frame_id=frame_id).poses


Pipeline.run = _pipeline_run

from . import compat  # noqa: E402,F401
from . import replay  # noqa: E402,F401
