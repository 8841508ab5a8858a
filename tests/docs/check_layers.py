#!/usr/bin/env python3
"""Fails when a source file breaks the module layers (issue 17, item 5; docs/architecture.md §5).

Usage: check_layers.py SOURCE_DIR   (or --self-test: the checker on a small tree of known breaks)
       check_layers.py --include-roots COMPILE_COMMANDS_JSON

The core modules, lowest first: util, geometry, config, plugin, io, render, eval, pipeline, synth, nn.
Checked in every file under core/include/posevote/<module>/ and core/src/<module>/:
  1. an include of a higher module's header ("posevote/<higher>/..."), an upward include;
  2. an include of another module's private header (a relative path into core/src, such as
     "../geometry/x.h"): core/src/<module>/*.h is private to its module;
  3. a LibTorch header (<torch/...>, <ATen/...>, <c10/...>) outside nn: util ... synth form
     the torch-free libposevote_core.
Checked everywhere else (plugins, apps, python, tests, benchmarks, fuzz):
  4. an include of a private core header (a path into core/src).
Prints every finding as FILE:LINE: message and exits 1 if there is one, 0 otherwise.

--include-roots checks the build instead of the text: core/CMakeLists.txt compiles each module
against an include root that holds only its own and the lower modules' headers. With the flags
of each module's own compile command (from the build tree's compile_commands.json), a file that
includes one header of every module up to it must preprocess, and one that includes a header of
any higher module must fail with "No such file": an upward include does not build.
"""
import concurrent.futures
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile

MODULES = ["util", "geometry", "config", "plugin", "io", "render", "eval", "pipeline", "synth", "nn"]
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
        "core/src/synth/h.cc": '#include "posevote/pipeline/x.h"\n#include "posevote/nn/x.h"\n',
        "core/src/pipeline/i.cc": '#include "posevote/synth/x.h"\n',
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
        "core/src/synth/h.cc:2",                 # synth includes nn
        "core/src/pipeline/i.cc:1",              # pipeline includes synth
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


def module_commands(compile_commands):
    """The compile command (as an argument list without -o, -c, the source and the depfile
    flags) of one source of each core module target, keyed by module."""
    with open(compile_commands, encoding="utf-8") as f:
        entries = json.load(f)
    commands = {}
    for entry in entries:
        args = entry["arguments"] if "arguments" in entry else shlex.split(entry["command"])
        for module in MODULES:
            if module in commands or f"posevote_{module}.dir/" not in " ".join(args):
                continue
            kept, skip = [], False
            for arg in args:
                if skip:
                    skip = False
                elif arg in ("-o", "-c", "-MT", "-MF"):
                    skip = True
                elif arg != "-MD" and arg != entry["file"]:
                    kept.append(arg)
            commands[module] = (entry["directory"], kept)
    return commands


def check_include_roots(compile_commands):
    source = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    include = os.path.join(source, "core", "include", "posevote")
    first_header = {}
    for module in MODULES:
        headers = sorted(h for h in os.listdir(os.path.join(include, module)) if h.endswith(".h"))
        first_header[module] = f"posevote/{module}/{headers[0]}"
    commands = module_commands(compile_commands)
    def preprocess(module, headers):
        directory, args = commands[module]
        text = "".join(f'#include "{h}"\n' for h in headers)
        run = subprocess.run(args + ["-M", "-x", "c++", "-", "-o", os.devnull], cwd=directory, input=text,
                             capture_output=True, text=True)
        return run.returncode, run.stderr

    findings = []
    probes = {}  # (module, higher module or None) → future of preprocess
    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        for module in MODULES:
            if module not in commands:
                if module != "nn":  # nn is built only in LibTorch trees
                    findings.append(f"{compile_commands}: no compile command of the target posevote_{module}")
                continue
            allowed = [first_header[m] for m in MODULES[:RANK[module] + 1]]
            probes[(module, None)] = pool.submit(preprocess, module, allowed)
            for higher in MODULES[RANK[module] + 1:]:
                probes[(module, higher)] = pool.submit(preprocess, module, [first_header[higher]])
    for (module, higher), probe in probes.items():
        code, err = probe.result()
        if higher is None:
            if code != 0:
                findings.append(f"{module}: its own and lower modules' headers do not preprocess with its flags:\n{err}")
        elif code == 0:
            findings.append(f"{module}: {first_header[higher]}, a header of the higher module {higher}, is "
                            f"visible to it (core/CMakeLists.txt's include roots do not hold)")
        elif "No such file" not in err:
            findings.append(f"{module}: including {first_header[higher]} failed for another reason than a "
                            f"missing file:\n{err}")
    for finding in findings:
        print(finding)
    if findings:
        print(f"check_layers --include-roots: {len(findings)} finding(s)")
        return 1
    print(f"check_layers --include-roots: {len(commands)} modules see their own and lower headers and no higher one")
    return 0


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--include-roots":
        return check_include_roots(sys.argv[2])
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
