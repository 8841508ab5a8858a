#!/usr/bin/env python3
"""Fails when a source file breaks the module layers (issue 17, item 5; docs/architecture.md §5).

Usage: check_layers.py SOURCE_DIR   (or --self-test: the checker on a small tree of known breaks)

The core modules, lowest first: util, geometry, config, plugin, io, render, eval, pipeline, nn.
Checked in every file under core/include/posevote/<module>/ and core/src/<module>/:
  1. an include of a higher module's header ("posevote/<higher>/..."), an upward include;
  2. an include of another module's private header (a relative path into core/src, such as
     "../geometry/x.h"): core/src/<module>/*.h is private to its module;
  3. a LibTorch header (<torch/...>, <ATen/...>, <c10/...>) outside nn: util ... pipeline form
     the torch-free libposevote_core.
Checked everywhere else (plugins, apps, python, tests, benchmarks, fuzz):
  4. an include of a private core header (a path into core/src).
Prints every finding as FILE:LINE: message and exits 1 if there is one, 0 otherwise.
"""
import os
import re
import sys
import tempfile

MODULES = ["util", "geometry", "config", "plugin", "io", "render", "eval", "pipeline", "nn"]
RANK = {m: i for i, m in enumerate(MODULES)}
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')
TORCH = re.compile(r"^(torch|ATen|c10)/")
OUTSIDE = ["plugins", "apps", "python", "tests", "benchmarks", "fuzz"]
SOURCE_EXT = (".h", ".hpp", ".cc", ".cpp", ".cxx", ".inc")


def includes(path):
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            match = INCLUDE.match(line)
            if match:
                yield number, match.group(1), match.group(2)


def source_files(top):
    for folder, dirs, files in os.walk(top):
        dirs[:] = sorted(d for d in dirs if d not in ("__pycache__", "regressions"))
        for name in sorted(files):
            if name.endswith(SOURCE_EXT):
                yield os.path.join(folder, name)


def check(root):
    findings = []
    for base in (os.path.join("core", "include", "posevote"), os.path.join("core", "src")):
        for module in MODULES:
            top = os.path.join(root, base, module)
            if not os.path.isdir(top):
                continue
            for path in source_files(top):
                rel = os.path.relpath(path, root)
                here = os.path.dirname(path)
                for number, kind, header in includes(path):
                    where = f"{rel}:{number}"
                    parts = header.split("/")
                    if kind == '"' and len(parts) > 2 and parts[0] == "posevote" and parts[1] in RANK:
                        if RANK[parts[1]] > RANK[module]:
                            findings.append(f"{where}: {module} includes {header}, a header of {parts[1]}, "
                                            f"a higher module ({' < '.join(MODULES)})")
                    elif kind == '"' and ".." in parts:
                        target = os.path.normpath(os.path.join(here, header))
                        src = os.path.join(root, "core", "src")
                        if target.startswith(src + os.sep):
                            owner = os.path.relpath(target, src).split(os.sep)[0]
                            if owner != module:
                                findings.append(f"{where}: {module} includes {header}, a private header of "
                                                f"{owner} (move it to core/include/posevote/{owner}/ or keep it "
                                                f"in its module)")
                    if kind == "<" and TORCH.match(header) and module != "nn":
                        findings.append(f"{where}: {module} includes the LibTorch header <{header}>; only nn "
                                        f"may (libposevote_core is torch-free)")
    for top_name in OUTSIDE:
        top = os.path.join(root, top_name)
        if not os.path.isdir(top):
            continue
        for path in source_files(top):
            rel = os.path.relpath(path, root)
            for number, kind, header in includes(path):
                target = os.path.normpath(os.path.join(os.path.dirname(path), header))
                if "core/src/" in header or target.startswith(os.path.join(root, "core", "src") + os.sep):
                    findings.append(f"{rel}:{number}: includes {header}, a private header of core "
                                    f"(only core/include/posevote/... is public)")
    return findings


def self_test():
    cases = {
        "core/include/posevote/geometry/a.h": '#include "posevote/util/status.h"\n#include "posevote/io/ply.h"\n',
        "core/src/geometry/private.h": "// private\n",
        "core/src/geometry/b.cc": '#include "private.h"\n#include "posevote/geometry/a.h"\n',
        "core/src/render/c.cc": '#include "../geometry/private.h"\n#include "posevote/eval/x.h"\n',
        "core/src/pipeline/d.cc": "#include <torch/torch.h>\n#include <vector>\n",
        "core/src/nn/e.cc": "#include <torch/torch.h>\n#include \"posevote/pipeline/x.h\"\n",
        "plugins/voting/f.cc": '#include "../../core/src/geometry/private.h"\n#include "posevote/util/x.h"\n',
        "tests/g/g.cc": '#include "core/src/io/y.h"\n',
    }
    expected = {
        "core/include/posevote/geometry/a.h:2",  # geometry includes io
        "core/src/render/c.cc:1",                # geometry's private header
        "core/src/render/c.cc:2",                # render includes eval
        "core/src/pipeline/d.cc:1",              # torch outside nn
        "plugins/voting/f.cc:1",                 # private core header from a plugin
        "tests/g/g.cc:1",
    }
    with tempfile.TemporaryDirectory() as root:
        for rel, text in cases.items():
            path = os.path.join(root, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as f:
                f.write(text)
        found = {f.split(": ")[0] for f in check(root)}
    if found != expected:
        print("check_layers self-test failed:")
        print("  missed:", sorted(expected - found))
        print("  wrongly flagged:", sorted(found - expected))
        return 1
    print(f"check_layers self-test: {len(expected)} breaks found, no false finding")
    return 0


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    if sys.argv[1] == "--self-test":
        return self_test()
    findings = check(sys.argv[1])
    for finding in findings:
        print(finding)
    if findings:
        print(f"check_layers: {len(findings)} finding(s)")
        return 1
    print("check_layers: the module layers hold")
    return 0


if __name__ == "__main__":
    sys.exit(main())
