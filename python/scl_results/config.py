"""What the plots need from the resolved config YAML (root attribute `config`): per stage the
fatal bounds (FSS) on states and the input saturation bounds.

PyYAML is used when it is installed; otherwise (or if it fails) a small tolerant extraction
reads the fixed layout scl's config writer produces. Anything that cannot be found is simply
absent (the figures then skip the shading)."""

import math
import re


def _number(v):
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        s = v.strip().strip("\"'").lower()
        table = {".inf": math.inf, "+.inf": math.inf, "-.inf": -math.inf, "inf": math.inf,
                 "-inf": -math.inf, ".nan": math.nan, "nan": math.nan}
        if s in table:
            return table[s]
        try:
            return float(s)
        except ValueError:
            return None
    return None


def _numbers(v):
    if not isinstance(v, (list, tuple)):
        return None
    out = [_number(x) for x in v]
    return None if any(x is None for x in out) else out


class StageBounds:
    def __init__(self):
        self.name = None
        self.fatal = {}  # state -> (lower, upper)
        self.input_lower = None  # list per plant input (config order = input_names order)
        self.input_upper = None
        self.regulated = []  # states in task.errors without a reference (driven to 0)

    def __repr__(self):
        return "StageBounds(%r, fatal=%r, lower=%r, upper=%r, regulated=%r)" % (
            self.name, self.fatal, self.input_lower, self.input_upper, self.regulated)


def _from_tree(tree):
    stages = tree.get("stages") if isinstance(tree, dict) else None
    if not isinstance(stages, list):
        return None
    out = []
    for s in stages:
        b = StageBounds()
        if isinstance(s, dict):
            if s.get("name") is not None:
                b.name = str(s.get("name"))
            for fb in s.get("fatal_bounds") or []:
                if isinstance(fb, dict) and "state" in fb:
                    rng = _numbers(fb.get("range"))
                    if rng and len(rng) == 2:
                        b.fatal[str(fb["state"])] = (rng[0], rng[1])
            task = s.get("task")
            for e in (task.get("errors") or []) if isinstance(task, dict) else []:
                if isinstance(e, dict) and "state" in e and not e.get("reference"):
                    b.regulated.append(str(e["state"]))
            bd = s.get("bounds")
            if isinstance(bd, dict):
                lo, up = _numbers(bd.get("lower")), _numbers(bd.get("upper"))
                if lo is not None and up is not None and len(lo) == len(up):
                    b.input_lower, b.input_upper = lo, up
        out.append(b)
    return out


_FLOW_LIST = r"\[([^\]]*)\]"


def _split_list(text):
    return [x.strip() for x in text.split(",") if x.strip()]


def _from_text(text):
    """Tolerant line-based extraction for the writer's layout:
         stages:
           - name: one_mass
             ...
             bounds: {lower: [-5], upper: [5]}
             fatal_bounds:
               - {state: m3.x, range: [-0.5, 0.5]}"""
    lines = text.splitlines()
    try:
        start = next(i for i, l in enumerate(lines) if re.match(r"^stages:\s*$", l))
    except StopIteration:
        return None
    blocks, cur = [], None
    for l in lines[start + 1 :]:
        if re.match(r"^\S", l):  # next top-level key
            break
        m = re.match(r"^(\s*)-\s+(\w+):\s*(.*)$", l)
        if m and (cur is None or len(m.group(1)) <= cur[0]):
            cur = [len(m.group(1)), [l[: len(m.group(1))] + "  " + l[len(m.group(1)) + 2 :]]]
            blocks.append(cur)
            continue
        if cur is not None:
            cur[1].append(l)
    out = []
    for _, body in blocks:
        b = StageBounds()
        in_fatal = in_errors = False
        fatal_indent = errors_indent = None
        for l in body:
            m = re.match(r"^(\s*)errors:\s*$", l)
            if m:
                in_errors, errors_indent = True, len(m.group(1))
                continue
            if in_errors:
                m = re.match(r"^(\s*)-\s*\{(.*)\}\s*$", l)
                if m and len(m.group(1)) >= errors_indent:
                    st = re.search(r"state:\s*(\"[^\"]*\"|'[^']*'|[^,}\s]+)", m.group(2))
                    if st and not re.search(r"reference:", m.group(2)):
                        b.regulated.append(st.group(1).strip("\"'"))
                    continue
                in_errors = False
            m = re.match(r"^(\s*)name:\s*(.+?)\s*$", l)
            if m and b.name is None:
                b.name = m.group(2).strip("\"'")
            m = re.match(r"^(\s*)bounds:\s*\{(.*)\}\s*$", l)
            if m:
                lo = re.search(r"lower:\s*" + _FLOW_LIST, m.group(2))
                up = re.search(r"upper:\s*" + _FLOW_LIST, m.group(2))
                if lo and up:
                    lo = _numbers(_split_list(lo.group(1)))
                    up = _numbers(_split_list(up.group(1)))
                    if lo is not None and up is not None and len(lo) == len(up):
                        b.input_lower, b.input_upper = lo, up
                in_fatal = False
                continue
            m = re.match(r"^(\s*)fatal_bounds:\s*(\S.*)?$", l)
            if m:
                in_fatal = (m.group(2) or "").strip() in ("", )
                fatal_indent = len(m.group(1))
                continue
            if in_fatal:
                m = re.match(r"^(\s*)-\s*\{(.*)\}\s*$", l)
                if m and len(m.group(1)) >= fatal_indent:
                    st = re.search(r"state:\s*(\"[^\"]*\"|'[^']*'|[^,}\s]+)", m.group(2))
                    rg = re.search(r"range:\s*" + _FLOW_LIST, m.group(2))
                    if st and rg:
                        rng = _numbers(_split_list(rg.group(1)))
                        if rng and len(rng) == 2:
                            b.fatal[st.group(1).strip("\"'")] = (rng[0], rng[1])
                    continue
                if re.match(r"^\s*$", l):
                    continue
                in_fatal = False
        out.append(b)
    return out


def stage_bounds(yaml_text, use_yaml=True):
    """[StageBounds] per config stage, or [] if nothing could be read."""
    if not yaml_text:
        return []
    if use_yaml:
        try:
            import yaml  # noqa: F401

            tree = yaml.safe_load(yaml_text)
            out = _from_tree(tree)
            if out is not None:
                return out
        except Exception:  # PyYAML missing or text it rejects: fall back
            pass
    try:
        return _from_text(yaml_text) or []
    except Exception:
        return []
