#!/usr/bin/python3
"""Writes checkpoint files with real PyTorch (Debian's python3-torch), for posevote's torch.save reader.

Each file X.pth gets a manifest X.manifest.tsv listing every leaf value the file holds, so that the
C++ tests compare what posevote reads with what PyTorch wrote, value by value:

    path<TAB>kind<TAB>detail
    model_state/conv.weight<TAB>tensor<TAB>float32 4x3x3x3 crc32=<hex> bytes=<n>
    epoch<TAB>int<TAB>3

`path` joins dict keys, list/tuple indices with '/'; tensor bytes are the contiguous little-endian
elements (bool as one byte) and crc32 is zlib's.

    make_torch_files.py small OUT_DIR
        The small fixtures (committed in tests/torch_file/data/; CI regenerates them and checks that
        the committed files are what this script writes):
          train_checkpoint.pth  a training checkpoint as the DFTr / FFB6D training scripts write it
                                (epoch, it, best_prec, model_state, optimizer_state of Adam after one
                                step, amp), reference-style module names (normlayer.bn, bn.bn)
          state_dict.pth        torch.save(model.state_dict())
          legacy.pth            the same, _use_new_zipfile_serialization=False (PyTorch < 1.6 format)
          dataparallel.pth      torch.nn.DataParallel(model).state_dict() ("module." names)
          float16.pth           model.half().state_dict()
          values_p{2,3,4,5}.pth every dtype, strided views sharing one storage, a Parameter, and
                                non-tensor values (nested containers, big ints, bytes, a set, an
                                argparse Namespace, a numpy scalar), at pickle protocols 2-5
          values_legacy.pth     the same in the legacy format
          values_deflated.pth   values_p2.pth re-zipped by Python's zipfile with deflate

    make_torch_files.py from-keys KEYS.tsv OUT.pth [--legacy] [--bare] [--dataparallel] [--half]
        A full-size training checkpoint whose model_state has exactly the names, dtypes and shapes of
        KEYS.tsv (tests/data/reference_keys/), seeded values, an Adam optimizer_state after one step
        and an amp entry, as the references' training scripts write it. --legacy: the PyTorch < 1.6
        format; --bare: torch.save(state_dict) alone; --dataparallel: "module." names;
        --half: float16 tensors (model.half()).
"""
import argparse
import collections
import io
import os
import sys
import zipfile
import zlib

import numpy as np
import torch

DTYPES = {
    'float32': torch.float32, 'float64': torch.float64, 'float16': torch.float16, 'bfloat16': torch.bfloat16,
    'int8': torch.int8, 'int16': torch.int16, 'int32': torch.int32, 'int64': torch.int64, 'uint8': torch.uint8,
    'bool': torch.bool,
}
NAMES = {v: k for k, v in DTYPES.items()}


def tensor_bytes(t):
    t = t.detach().contiguous()
    if t.dtype in (torch.float16, torch.bfloat16):
        t = t.view(torch.int16)
    elif t.dtype == torch.bool:
        t = t.to(torch.uint8)
    return t.numpy().astype(t.numpy().dtype.newbyteorder('<'), copy=False).tobytes()


def describe(path, value, out):
    if isinstance(value, torch.Tensor):
        b = tensor_bytes(value)
        shape = 'x'.join(str(d) for d in value.shape) or 'scalar'
        out.append((path, 'tensor', f'{NAMES[value.dtype]} {shape} crc32={zlib.crc32(b):08x} bytes={len(b)}'))
    elif isinstance(value, dict):
        for k, v in value.items():
            describe(f'{path}/{k}' if path else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            describe(f'{path}/{i}' if path else str(i), v, out)
    elif isinstance(value, np.generic) or not isinstance(value, (type(None), bool, int, float, str, bytes, set,
                                                                  frozenset)):
        # An object the pickle rebuilds with a callable: named as the pickle names it.
        reduce = value.__reduce_ex__(2)
        maker = reduce[1][0] if reduce[0].__name__ == '__newobj__' else reduce[0]
        out.append((path, 'object', f'{maker.__module__}.{maker.__qualname__}'))
    elif value is None:
        out.append((path, 'None', ''))
    elif isinstance(value, bool):
        out.append((path, 'bool', str(value)))
    elif isinstance(value, int):
        out.append((path, 'int', str(value) if -2**63 <= value < 2**63 else hex(value)))
    elif isinstance(value, float):
        out.append((path, 'float', repr(value)))
    elif isinstance(value, str):
        out.append((path, 'str', value))
    elif isinstance(value, bytes):
        out.append((path, 'bytes', value.hex()))
    else:
        out.append((path, 'set', str(len(value))))


def write(obj, path, **kwargs):
    tmp = path + '.tmp'
    torch.save(obj, tmp, **kwargs)
    os.replace(tmp, path)
    rows = []
    describe('', obj, rows)
    manifest = os.path.splitext(path)[0] + '.manifest.tsv'
    with open(manifest + '.tmp', 'w') as f:
        for row in rows:
            f.write('\t'.join(row) + '\n')
    os.replace(manifest + '.tmp', manifest)


class ConvBn(torch.nn.Module):
    """The conv wrappers of the references' pytorch_utils: conv, then normlayer.bn (or bn.bn)."""

    def __init__(self, cin, cout, norm_name):
        super().__init__()
        self.conv = torch.nn.Conv2d(cin, cout, 1)
        wrapper = torch.nn.Module()
        wrapper.bn = torch.nn.BatchNorm2d(cout)
        setattr(self, norm_name, wrapper)


class SmallReferenceNet(torch.nn.Module):
    """A few modules named as in DFTr's / FFB6D's FFB6D class (not a whole network)."""

    def __init__(self):
        super().__init__()
        self.cnn_pre_stages = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3), torch.nn.BatchNorm2d(4))
        self.rndla_pre_stages = ConvBn(9, 8, 'bn')
        self.ds_fuse_r2p_pre_layers = torch.nn.ModuleList([ConvBn(4, 6, 'normlayer')])
        self.rgbd_seg_layer = torch.nn.Sequential(ConvBn(6, 5, 'normlayer'), torch.nn.Conv1d(5, 3, 1))

    def forward(self, x):
        return self.cnn_pre_stages(x).sum()


def small_model():
    torch.manual_seed(7)
    net = SmallReferenceNet()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-1, 1)
                m.running_var.uniform_(0.5, 2)
                m.num_batches_tracked.fill_(11)
    return net


def adam_after_one_step(net, lr=0.01):
    optimizer = torch.optim.Adam(net.parameters(), lr=lr)
    for p in net.parameters():
        p.grad = torch.randn_like(p) if p.dtype.is_floating_point else None
    optimizer.step()
    return optimizer


def amp_state():
    return collections.OrderedDict(loss_scaler0={'loss_scale': 1.0, 'unskipped': 0})


def training_checkpoint(net, optimizer):
    # checkpoint_state() of the references' train scripts.
    return {'epoch': 3, 'it': 4321, 'best_prec': 0.0123, 'model_state': net.state_dict(),
            'optimizer_state': optimizer.state_dict(), 'amp': amp_state()}


def values():
    torch.manual_seed(11)
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6)
    out = collections.OrderedDict()
    for name, dtype in DTYPES.items():
        if dtype == torch.bool:
            out[name] = torch.tensor([True, False, True])
        elif dtype.is_floating_point:
            out[name] = (torch.randn(2, 3) * 100).to(dtype)
        else:
            info = torch.iinfo(dtype)
            out[name] = torch.tensor([info.min, -1 if info.min < 0 else 0, 1, info.max], dtype=dtype)
    out['view_row'] = base[1]           # offset 6, shares base's storage
    out['view_col'] = base[:, 2]        # stride 6
    out['view_t'] = base.t()            # transposed strides
    out['base'] = base
    out['scalar'] = torch.tensor(2.5)
    out['empty'] = torch.zeros(0, 3)
    out['parameter'] = torch.nn.Parameter(torch.ones(2, 2))
    out['nested'] = {'list': [1, 2.5, 'three', None, True], 'tuple': (b'\x00\xffbytes', -7),
                     'big': 2 ** 70, 'negative_big': -(2 ** 65), 'int_keys': {0: 'a', 1: 'b'},
                     'set': {1, 2, 3}, 'unicode': 'm\u00e9tres \u2192 mm'}
    out['namespace'] = argparse.Namespace(lr=0.01, dataset='ycb')
    out['numpy_scalar'] = np.float64(1.5)
    return out


def make_small(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    net = small_model()
    optimizer = adam_after_one_step(net)
    write(training_checkpoint(net, optimizer), os.path.join(out_dir, 'train_checkpoint.pth'))
    write(net.state_dict(), os.path.join(out_dir, 'state_dict.pth'))
    write(net.state_dict(), os.path.join(out_dir, 'legacy.pth'), _use_new_zipfile_serialization=False)
    write(torch.nn.DataParallel(net).state_dict(), os.path.join(out_dir, 'dataparallel.pth'))
    write(small_model().half().state_dict(), os.path.join(out_dir, 'float16.pth'))
    v = values()
    for protocol in (2, 3, 4, 5):
        write(v, os.path.join(out_dir, f'values_p{protocol}.pth'), pickle_protocol=protocol)
    write(v, os.path.join(out_dir, 'values_legacy.pth'), _use_new_zipfile_serialization=False)
    # Re-zipped with deflate by another zip writer; torch.load reads it too.
    src = os.path.join(out_dir, 'values_p2.pth')
    dst = os.path.join(out_dir, 'values_deflated.pth')
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst + '.tmp', 'w', zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            fixed = zipfile.ZipInfo(info.filename, date_time=(2020, 1, 1, 0, 0, 0))
            fixed.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(fixed, zin.read(info.filename))
    os.replace(dst + '.tmp', dst)
    with open(os.path.join(out_dir, 'values_p2.manifest.tsv')) as f, \
            open(os.path.join(out_dir, 'values_deflated.manifest.tsv'), 'w') as g:
        g.write(f.read())
    for name in sorted(os.listdir(out_dir)):  # every file reads back in torch itself
        if name.endswith('.pth'):
            torch.load(os.path.join(out_dir, name))


# Modules the references register twice, so that state_dict() saves them under two names with one
# storage: the FFB6D class (DFTr's and FFB6D's) puts PSPNet's `final` both in cnn_up_stages[2] and,
# after up_3, in cnn_up_stages[3].
SHARED = {'cnn_up_stages.3.1.': 'cnn_up_stages.2.0.'}


def make_from_keys(keys_path, out, legacy=False, bare=False, dataparallel=False, half=False):
    torch.manual_seed(1234)
    state = collections.OrderedDict()
    with open(keys_path) as f:
        for line in f:
            if line.startswith('#') or not line.strip():
                continue
            name, dtype, shape = line.rstrip('\n').split('\t')
            dims = [] if shape == 'scalar' else [int(d) for d in shape.split('x')]
            dt = DTYPES[dtype]
            alias = next((name.replace(a, b, 1) for a, b in SHARED.items() if name.startswith(a)), None)
            if alias in state:
                state[name] = state[alias]
            elif dt.is_floating_point:
                state[name] = torch.randn(dims, dtype=dt)
            else:
                state[name] = torch.randint(0, 1000, dims, dtype=dt)
    if half:
        state = collections.OrderedDict((n, t.half() if t.is_floating_point() else t) for n, t in state.items())
        for a, b in SHARED.items():  # .half() made two tensors of the shared module
            for n in list(state):
                if n.startswith(a) and n.replace(a, b, 1) in state:
                    state[n] = state[n.replace(a, b, 1)]
    if dataparallel:
        state = collections.OrderedDict(('module.' + n, t) for n, t in state.items())
    kwargs = {'_use_new_zipfile_serialization': False} if legacy else {}
    if bare:
        write(state, out, **kwargs)
        return
    params = list({id(t): t for n, t in state.items() if t.dtype.is_floating_point and 'running_' not in n}.values())
    for p in params:
        p.requires_grad_(True)
    optimizer = torch.optim.Adam(params, lr=1e-3)
    for p in params:
        p.grad = torch.randn_like(p)
    optimizer.step()
    for p in params:
        p.requires_grad_(False)
    ckpt = {'epoch': 9, 'it': 123456, 'best_prec': 0.5, 'model_state': state,
            'optimizer_state': optimizer.state_dict(), 'amp': amp_state()}
    write(ckpt, out, **kwargs)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('small')
    p.add_argument('out_dir')
    p = sub.add_parser('from-keys')
    p.add_argument('keys')
    p.add_argument('out')
    for flag in ('--legacy', '--bare', '--dataparallel', '--half'):
        p.add_argument(flag, action='store_true')
    args = parser.parse_args()
    if args.command == 'small':
        make_small(args.out_dir)
    else:
        make_from_keys(args.keys, args.out, args.legacy, args.bare, args.dataparallel, args.half)
    return 0


if __name__ == '__main__':
    sys.exit(main())
