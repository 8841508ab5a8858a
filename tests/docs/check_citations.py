#!/usr/bin/env python3
"""Fails when the tree cites a document it does not contain (issue 17, item 3).

Usage: check_citations.py SOURCE_DIR   (or --self-test: the checker on a tree of known citations)

Scans the source, docs, configs and scripts of the repository (text files only) for
  1. names of documents that live outside the repository (the design notes and reference notes
     the project was started from); a clone has none of them;
  2. repository paths ending in .md (`docs/NAME.md`, `plugins/voting/README.md`) that do not exist;
  3. `NAME.md §N` with a bare file name that no file in the repository has;
  4. `PATH.md §N` (also `§N–M`, `§N, §M`, `§N item K`) whose file has no numbered heading N, and
     `PATH.md, "Title"` whose file has no heading containing Title;
  5. relative Markdown links `[text](path)` in .md files whose target does not exist.
A citation of another project's file names that project first (`bop_toolkit docs/...`,
`FFB6D's README.md`) and is not checked. Prints every finding as FILE:LINE: message and exits 1
if there is one, 0 otherwise.
"""
import os
import re
import sys

SCANNED = ["core", "plugins", "apps", "python", "tests", "benchmarks", "fuzz", "scripts",
           "configs", "docs", "cmake", "README.md", "CMakeLists.txt"]
# Crash reproducers are data, not prose (the seed corpora are the project's own files).
SKIPPED_DIRS = {os.path.join("fuzz", "regressions"),
                "__pycache__"}
TOP_DIRS = ("docs", "plugins", "core", "tests", "benchmarks", "configs", "apps", "python",
            "scripts", "fuzz", "cmake")
# Projects whose own files a comment may name (the name comes right before the path).
EXTERNAL = ("bop_toolkit", "ffb6d", "pvn3d", "dftr", "dftr_voting", "pvnet", "clean-pvnet",
            "normalspeed", "ip_basic", "randla", "pytorch", "torch", "eigen", "ceres", "colmap")

# Built from pieces so that this file does not match itself.
BANNED = [
    (re.compile(r"\banchors(?:\.md|:? ?§|:)"), "the reference notes (anchors) are not in the "
     "repository: cite docs/references.md §N"),
    (re.compile("ARCHI" + r"TECTURE(?:\.md|\s*§|\.md section)"), "the design note is not in the "
     "repository: cite docs/architecture.md §N"),
    (re.compile("metrics_and" + r"_bop"), "not in the repository: cite docs/references.md §7-§8"),
    (re.compile(r"\bdeps" + r"\.md"), "not in the repository: cite docs/references.md §9"),
    (re.compile(r"\.\./" + "shared/|" + r"\bshared/(?:reference|design)/"),
     "a path outside the repository"),
    (re.compile("STY" + r"LE\.md"), "the style guide is not in the repository"),
]
WRAPPED = re.compile(r"\b(?:anchors|ARCHI" + r"TECTURE)[ \t]*\n[\s/#*]*§")
HINTS = (".md", "anchors", "ARCHI", "shared/", "metrics_and")
MD_PATH = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)+[\w.-]+\.md)\b")
BARE_MD_SECTION = re.compile(r"(?<![\w/.-])([\w.-]+\.md)`?\s*§")
SECTION_LIST = re.compile(r"`?\s*§\s*(\d+(?:\.\d+)*)((?:\s*(?:–|-|,|and)\s*§?\s*\d+(?:\.\d+)*)*)")
# `docs/x.md, "Heading"` or `docs/x.md "Heading"`: a section cited by (part of) its title.
QUOTED_SECTION = re.compile(r'`?,?\s*\(?"([^"\n]{2,80})"')
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#+\s+(\d+(?:\.\d+)*)\.?\s")


def text_files(root):
    for entry in SCANNED:
        path = os.path.join(root, entry)
        if os.path.isfile(path):
            yield entry
            continue
        for folder, dirs, files in os.walk(path):
            rel_folder = os.path.relpath(folder, root)
            dirs[:] = sorted(d for d in dirs if d not in SKIPPED_DIRS
                             and os.path.join(rel_folder, d) not in SKIPPED_DIRS)
            for name in sorted(files):
                yield os.path.join(rel_folder, name)


def read_text(path):
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except (UnicodeDecodeError, OSError):
        return None
    return None if "\0" in text else text


def external(line, start):
    """True when the path at `start` is another project's file: its name comes just before."""
    before = re.sub(r"[`'’s:\s]+$", "", line[max(0, start - 40):start].lower())
    return before.endswith(EXTERNAL) or before.endswith(tuple(e + "/" for e in EXTERNAL))


def sections(root, rel, cache):
    """The numbered sections of a Markdown file and the text of all its headings (lower case)."""
    if rel not in cache:
        numbers, titles = set(), []
        text = read_text(os.path.join(root, rel)) or ""
        for line in text.splitlines():
            m = HEADING.match(line)
            if m:
                numbers.add(m.group(1))
            if line.startswith("#"):
                titles.append(line.lstrip("#").replace("`", "").strip().lower())
        cache[rel] = (numbers, titles)
    return cache[rel]


def cited_sections(line, end):
    m = SECTION_LIST.match(line, end)
    if not m:
        return []
    return [m.group(1)] + re.findall(r"\d+(?:\.\d+)*", m.group(2))


def check(root):
    findings = []
    basenames = set()
    for rel in text_files(root):
        basenames.add(os.path.basename(rel))
    heading_cache = {}
    self_path = os.path.relpath(os.path.abspath(__file__), os.path.abspath(root))
    for rel in text_files(root):
        if rel == self_path:
            continue
        text = read_text(os.path.join(root, rel))
        if text is None:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if not any(hint in line for hint in HINTS):
                continue  # the quick filter: every pattern below needs one of these
            where = f"{rel}:{number}"
            for pattern, message in BANNED:
                if pattern.search(line):
                    findings.append(f"{where}: {message}: {line.strip()}")
            for m in MD_PATH.finditer(line):
                path = m.group(1)
                if path.split("/")[0] not in TOP_DIRS or external(line, m.start()):
                    continue
                if not os.path.isfile(os.path.join(root, path)):
                    findings.append(f"{where}: cites {path}, which is not in the repository")
                    continue
                numbers, titles = sections(root, path, heading_cache)
                for sec in cited_sections(line, m.end()):
                    if sec not in numbers:
                        findings.append(f"{where}: {path} has no section {sec}")
                quoted = QUOTED_SECTION.match(line, m.end())
                if quoted and path.endswith(".md"):
                    title = quoted.group(1).replace("`", "").lower()
                    if not any(title in t for t in titles):
                        findings.append(f'{where}: {path} has no section "{quoted.group(1)}"')
            for m in BARE_MD_SECTION.finditer(line):
                if m.group(1) not in basenames and not external(line, m.start()):
                    findings.append(f"{where}: cites {m.group(1)}, which is not in the repository")
            if rel.endswith(".md"):
                for m in MD_LINK.finditer(line):
                    target = m.group(1).split("#")[0]
                    if not target or re.match(r"^[a-z]+:", target):
                        continue
                    resolved = os.path.normpath(os.path.join(os.path.dirname(rel), target))
                    if not os.path.exists(os.path.join(root, resolved)):
                        findings.append(f"{where}: link to {target}, which does not exist")
        # A name at the end of one line, its section on the next (wrapped comments).
        for m in WRAPPED.finditer(text):
            number = text.count("\n", 0, m.start()) + 1
            findings.append(f"{rel}:{number}: the reference notes (anchors) are not in the "
                            "repository: cite docs/references.md §N (wrapped onto the next line)")
    return findings


def self_test():
    """The checker on a small tree with known good and bad citations: each bad one is found, no
    good one is. Returns the number of failed expectations."""
    import tempfile
    files = {
        "docs/a.md": "# A\n\n## 1. One\n\n### 1.2 Sub `x`\n\n[ok](../core/x.h)\n[bad](nope.md)\n",
        "core/x.h": "\n".join([
            "// ok docs/a.md §1.2, §1 and bop_toolkit docs/bop_datasets_format.md, FFB6D's README.md",
            "// ok anchors_ of a YAML parser, image_anchors, docs/a.md §1.2–1",
            "// bad docs/missing.md",
            "// bad docs/a.md §3",
            "// bad anchors " + "§1.3",
            "// bad ARCHI" + "TECTURE §2",
            "// bad metrics_and" + "_bop.md",
            "// bad ../" + "shared/x",
            "// bad nothere.md §4",
            "// bad wrapped, anchors",
            "// §1.1",
            "// bad docs/a.md §1.2–1.7",
            '// ok docs/a.md, "Sub x" and docs/a.md "One"',
            '// bad docs/a.md, "Two"',
        ]) + "\n",
    }
    expected_bad = {"docs/a.md:8", "core/x.h:3", "core/x.h:4", "core/x.h:5", "core/x.h:6",
                    "core/x.h:7", "core/x.h:8", "core/x.h:9", "core/x.h:10", "core/x.h:12",
                    "core/x.h:14"}
    with tempfile.TemporaryDirectory() as root:
        for rel, text in files.items():
            os.makedirs(os.path.join(root, os.path.dirname(rel)), exist_ok=True)
            with open(os.path.join(root, rel), "w", encoding="utf-8") as f:
                f.write(text)
        found = {":".join(finding.split(":")[:2]) for finding in check(root)}
    failures = 0
    for where in sorted(expected_bad - found):
        print(f"self-test: the bad citation at {where} was not found")
        failures += 1
    for where in sorted(found - expected_bad):
        print(f"self-test: {where} was flagged but is a good citation")
        failures += 1
    return failures


def main():
    if sys.argv[1:] == ["--self-test"]:
        failures = self_test()
        print(f"check_citations --self-test: {failures} failed expectation(s)")
        return 1 if failures else 0
    if len(sys.argv) != 2:
        print("usage: check_citations.py SOURCE_DIR | --self-test", file=sys.stderr)
        return 2
    findings = check(sys.argv[1])
    for finding in findings:
        print(finding)
    print(f"check_citations: {len(findings)} citation(s) of documents or sections not in the "
          "repository", file=sys.stderr if findings else sys.stdout)
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
