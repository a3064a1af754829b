#!/usr/bin/python3
"""Checks that README.md and docs/*.md cannot rot silently (ctest docs_examples, docs_links,
docs_config_keys, docs_words, cli_help).

  docs_check.py examples --root SRC --scl BIN   runs every marked block, in order per page, in a
                                                scratch copy of the source tree with BIN on PATH
  docs_check.py links --root SRC                every relative link, image and anchor resolves
  docs_check.py config-keys --root SRC          docs/config-reference.md and the loader's
                                                strict key lists agree, both directions; every
                                                `--set a.b.c=...` path in the docs uses loader keys
  docs_check.py words --root SRC                no machine paths or development-process words
                                                in the user-facing files
  docs_check.py help --root SRC --scl BIN       every --help names an example; `scl run --help`
                                                lists every built-in config

Markers (fenced code blocks; the info string's first word stays the language, so a renderer
shows them as ordinary code):
  ```sh run            a bash block, run with `set -euo pipefail`; must finish in 120 s
  ```python run        a block run by /usr/bin/python3 (the repository's python/ on PYTHONPATH)
  ```yaml file=NAME    written to NAME in the scratch directory before the blocks after it run
Blocks of one page share one scratch directory, so a later block sees what an earlier one wrote.
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)
BLOCK_TIMEOUT_S = 120  # a marked block is meant to take seconds; this catches a hang


def pages(root):
    docs = os.path.join(root, "docs")
    out = [os.path.join(root, "README.md")]
    out += sorted(os.path.join(docs, f) for f in os.listdir(docs) if f.endswith(".md"))
    for extra in (os.path.join(docs, "figures", "README.md"), os.path.join(root, "python", "README.md")):
        if os.path.exists(extra):
            out.append(extra)
    return out


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def line_of(text, pos):
    return text.count("\n", 0, pos) + 1


def rel(root, path):
    return os.path.relpath(path, root)


# --- examples -------------------------------------------------------------------------------

def marked_blocks(text):
    for m in FENCE.finditer(text):
        words = m.group(1).split()
        if len(words) < 2:
            continue
        lang, rest = words[0], words[1:]
        if lang in ("sh", "bash") and "run" in rest:
            yield ("sh", None, m.group(2), line_of(text, m.start()))
        elif lang == "python" and "run" in rest:
            yield ("python", None, m.group(2), line_of(text, m.start()))
        else:
            for w in rest:
                if w.startswith("file="):
                    yield ("file", w[len("file="):], m.group(2), line_of(text, m.start()))


def scratch_copy(root, dest):
    ignore = shutil.ignore_patterns(".git", "build", "build-*", "results", "__pycache__")
    for name in os.listdir(root):
        if name in (".git", "results") or name.startswith("build"):
            continue
        src = os.path.join(root, name)
        if os.path.isdir(src):
            shutil.copytree(src, os.path.join(dest, name), ignore=ignore, symlinks=True)
        else:
            shutil.copy2(src, dest)


def cmd_examples(args):
    root = os.path.abspath(args.root)
    scl = os.path.abspath(args.scl)
    failures = 0
    total = 0
    for page in pages(root):
        text = read(page)
        blocks = list(marked_blocks(text))
        if not blocks:
            continue
        with tempfile.TemporaryDirectory(prefix="scl-docs-") as tmp:
            scratch_copy(root, tmp)
            bindir = os.path.join(tmp, ".docs-bin")
            os.mkdir(bindir)
            os.symlink(scl, os.path.join(bindir, "scl"))
            env = dict(os.environ)
            env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
            env["PYTHONPATH"] = os.path.join(tmp, "python")
            env["MPLBACKEND"] = "Agg"
            for kind, name, body, line in blocks:
                where = f"{rel(root, page)}:{line}"
                if kind == "file":
                    target = os.path.join(tmp, name)
                    os.makedirs(os.path.dirname(target), exist_ok=True)
                    with open(target, "w", encoding="utf-8") as f:
                        f.write(body)
                    print(f"{where}: wrote {name}")
                    continue
                total += 1
                if kind == "sh":
                    argv = ["bash", "-c", "set -euo pipefail\n" + body]
                else:
                    argv = ["/usr/bin/python3", "-c", body]
                try:
                    p = subprocess.run(argv, cwd=tmp, env=env, capture_output=True, text=True,
                                       timeout=BLOCK_TIMEOUT_S)
                    ok = p.returncode == 0
                    detail = f"exit {p.returncode}\n--- stdout\n{p.stdout}\n--- stderr\n{p.stderr}"
                except subprocess.TimeoutExpired:
                    ok = False
                    detail = f"timed out after {BLOCK_TIMEOUT_S} s"
                if ok:
                    print(f"{where}: {kind} block ok")
                else:
                    failures += 1
                    print(f"{where}: {kind} block FAILED ({detail})\n--- the block:\n{body}")
    print(f"{total} marked blocks run, {failures} failed")
    if total == 0:
        print("no marked block found (markers: ```sh run, ```python run, ```yaml file=NAME)")
        return 1
    return 1 if failures else 0


# --- links ----------------------------------------------------------------------------------

def slug(heading):
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    s = heading.strip().lower()
    s = re.sub(r"[`*_]", lambda m: "_" if m.group(0) == "_" else "", s)
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def anchors(text):
    prose = FENCE.sub("", text)
    out = set()
    counts = {}
    for m in re.finditer(r"^#{1,6} +(.*?) *#*$", prose, re.M):
        a = slug(m.group(1))
        n = counts.get(a, 0)
        counts[a] = n + 1
        out.add(a if n == 0 else f"{a}-{n}")
    out |= set(re.findall(r'<a (?:name|id)="([^"]+)"', prose))
    return out


def links_of(text):
    prose = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    prose = re.sub(r"`[^`\n]*`", lambda m: " " * len(m.group(0)), prose)
    for m in re.finditer(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", prose):
        yield m.group(1), line_of(prose, m.start())
    for m in re.finditer(r'<img [^>]*src="([^"]+)"', prose):
        yield m.group(1), line_of(prose, m.start())


def cmd_links(args):
    root = os.path.abspath(args.root)
    bad = []
    checked = 0
    for page in pages(root):
        text = read(page)
        for target, line in links_of(text):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
                continue
            checked += 1
            path, _, frag = target.partition("#")
            dest = os.path.normpath(os.path.join(os.path.dirname(page), path)) if path else page
            where = f"{rel(root, page)}:{line}: {target}"
            if not os.path.exists(dest):
                bad.append(f"{where}: {rel(root, dest)} does not exist")
            elif not os.path.realpath(dest).startswith(root + os.sep) and dest != root:
                bad.append(f"{where}: points outside the repository")
            elif frag and dest.endswith(".md") and frag not in anchors(read(dest)):
                bad.append(f"{where}: no heading with anchor #{frag} in {rel(root, dest)}")
    for b in bad:
        print(b)
    print(f"{checked} relative links checked, {len(bad)} broken")
    return 1 if bad or checked == 0 else 0


# --- config keys ----------------------------------------------------------------------------

def call_args(src, start):
    """The text between the parenthesis at `start` and its match."""
    depth = 0
    for i in range(start, len(src)):
        if src[i] == "(":
            depth += 1
        elif src[i] == ")":
            depth -= 1
            if depth == 0:
                return src[start + 1:i]
    raise ValueError("unbalanced parentheses")


def last_brace_list(args_text):
    """String literals of the last top-level {...} argument (the allowed keys)."""
    end = args_text.rstrip().rfind("}")
    if end < 0:
        return []
    depth = 0
    for i in range(end, -1, -1):
        if args_text[i] == "}":
            depth += 1
        elif args_text[i] == "{":
            depth -= 1
            if depth == 0:
                return re.findall(r'"([^"\\]*)"', args_text[i:end + 1])
    return []


def loader_schema(root):
    """Keys: every `MapField(field, {"key", ...})`, the list the strict unknown-key check uses.
    Values: every `read_choice(field, {...})` list (enumerated values such as vi, pi)."""
    src = ""
    for f in ("lib/config/loader.cpp", "lib/config/fields.cpp"):
        src += re.sub(r"//[^\n]*", "", read(os.path.join(root, f))) + "\n"
    keys, values = set(), set()
    for m in re.finditer(r"\bMapField\s+\w+\s*(?=\()|\bMapField\s*(?=\()", src):
        keys |= set(last_brace_list(call_args(src, m.end())))
    for m in re.finditer(r"\bread_choice\s*(?=\()", src):
        values |= set(last_brace_list(call_args(src, m.end())))
    return keys, values


IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def cmd_config_keys(args):
    root = os.path.abspath(args.root)
    keys, values = loader_schema(root)
    if len(keys) < 50:
        print(f"only {len(keys)} keys parsed from lib/config/loader.cpp: the parser no longer "
              "matches the loader's MapField lists")
        return 1
    ref_path = os.path.join(root, "docs", "config-reference.md")
    ref = FENCE.sub("", read(ref_path))
    spans = re.findall(r"`([^`\n]+)`", ref)
    # Loader -> docs: a key is documented if it appears as a word in a code span of the
    # reference (`sample_factor`, `{name, m, k, c}`, `Ixx Iyy Izz`, `horizon: [h_min, h_max]`).
    words = set()
    for s in spans:
        words |= set(re.findall(IDENT, s))
    missing = sorted(keys - words)
    # Docs -> loader: what the reference writes in a key position must be a loader key: the
    # first column of its key tables, `key` followed by " (" (a value there must be one of the
    # loader's enumerated values or a boolean), and `key:` inside a code span.
    doc_keys = {}
    for m in re.finditer(rf"^\| `({IDENT})` \|", ref, re.M):
        doc_keys.setdefault(m.group(1), line_of(ref, m.start()))
    for m in re.finditer(rf"`({IDENT})` \(", ref):
        name = m.group(1)
        if name not in values and name not in ("true", "false"):
            doc_keys.setdefault(name, line_of(ref, m.start()))
    for m in re.finditer(r"`([^`\n]+)`", ref):
        for k in re.findall(rf"(?:^|[{{,\s])({IDENT}):\s", m.group(1) + " "):
            doc_keys.setdefault(k, line_of(ref, m.start()))
    unknown = sorted((k, ln) for k, ln in doc_keys.items() if k not in keys)
    # --set paths anywhere in the docs: every segment a loader key (list indices aside).
    bad_sets = []
    for page in pages(root):
        text = read(page)
        for m in re.finditer(r"--set[ =]'?((?:" + IDENT + r"(?:\[\d+\])?\.)*" + IDENT + r")=", text):
            if m.group(1) in ("path", "yaml.path"):  # the placeholder of a usage line
                continue
            for seg in re.sub(r"\[\d+\]", "", m.group(1)).split("."):
                if seg not in keys:
                    bad_sets.append(f"{rel(root, page)}:{line_of(text, m.start())}: --set "
                                    f"{m.group(1)}: '{seg}' is not a config key of the loader")
    for k in missing:
        print(f"lib/config/loader.cpp: key '{k}' is not documented in docs/config-reference.md")
    for k, ln in unknown:
        print(f"docs/config-reference.md:{ln}: '{k}' is documented as a key but the loader has "
              "no such key")
    for b in bad_sets:
        print(b)
    print(f"{len(keys)} loader keys, {len(doc_keys)} documented keys: {len(missing)} undocumented, "
          f"{len(unknown)} unknown, {len(bad_sets)} bad --set paths")
    return 1 if missing or unknown or bad_sets else 0


# --- help -----------------------------------------------------------------------------------

def cmd_help(args):
    """`scl --help` and every subcommand's name an example; `scl run --help` lists every config
    under configs/ (the built-in ones)."""
    scl = os.path.abspath(args.scl)
    root = os.path.abspath(args.root)
    bad = []

    def help_of(*argv):
        p = subprocess.run([scl, *argv, "--help"], capture_output=True, text=True, timeout=30)
        if p.returncode != 0:
            bad.append(f"scl {' '.join(argv)} --help: exit {p.returncode}")
        return p.stdout

    top = help_of()
    listing = top.split("Subcommands:", 1)[-1].split("\n\n", 1)[0]
    subs = re.findall(r"^  (\w+)\s{2,}\S", listing, re.M)
    if len(subs) < 5:
        bad.append(f"scl --help lists {len(subs)} subcommands: {subs}")
    for argv, text in [((), top)] + [((s,), help_of(s)) for s in subs]:
        if not re.search(r"^Examples?:", text, re.M):
            bad.append(f"scl {' '.join(argv)} --help names no example (a line 'Example: ...')")
    run_help = help_of("run")
    configs = sorted(os.path.relpath(os.path.join(d, f), os.path.join(root, "configs"))[:-5]
                     for d, _, fs in os.walk(os.path.join(root, "configs"))
                     for f in fs if f.endswith(".yaml"))
    listed = set(re.findall(r"^  (\S+)", run_help.split("Built-in configs", 1)[-1], re.M))
    for c in configs:
        if c not in listed:
            bad.append(f"scl run --help does not list the built-in config {c}")
    for b in bad:
        print(b)
    print(f"{len(subs)} subcommands, {len(configs)} configs checked, {len(bad)} problems")
    return 1 if bad else 0


# --- words ----------------------------------------------------------------------------------

FORBIDDEN = [
    (r"/work/", "a machine path"),
    (r"/home/\w+", "a machine path"),
    (r"\bSPEC\b", "the development specification, which users do not have"),
    (r"\b[Ii]ssue \d+", "a development issue number"),
    (r"\bthis round\b|\bround \d+\b|\bprevious round\b", "a development round"),
    (r"\bsession\b", "a development session"),
    (r"\bCEO\b", "a development role"),
]


def user_facing(root):
    files = pages(root)
    files.append(os.path.join(root, "results", "thesis-table.md"))
    return [f for f in files if os.path.exists(f)]


def cmd_words(args):
    root = os.path.abspath(args.root)
    hits = []
    for f in user_facing(root):
        text = read(f)
        if f.endswith("thesis-table.md"):  # the generated table: its header is user-facing
            text = text.split("\n| row |", 1)[0]
        for pat, why in FORBIDDEN:
            for m in re.finditer(pat, text):
                hits.append(f"{rel(root, f)}:{line_of(text, m.start())}: '{m.group(0)}': {why}")
    for h in hits:
        print(h)
    print(f"{len(user_facing(root))} files checked, {len(hits)} hits")
    return 1 if hits else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["examples", "links", "config-keys", "words", "help"])
    ap.add_argument("--root", required=True, help="the source tree")
    ap.add_argument("--scl", help="the scl binary (examples)")
    args = ap.parse_args()
    if args.what in ("examples", "help") and not args.scl:
        ap.error(f"{args.what} needs --scl")
    return {"examples": cmd_examples, "links": cmd_links, "config-keys": cmd_config_keys,
            "words": cmd_words, "help": cmd_help}[args.what](args)


if __name__ == "__main__":
    sys.exit(main())
