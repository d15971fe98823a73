"""Reading MJCF files and compiled models: where a problem is (file and line), what kind an
actuator is, which files a model reads, content hashes.

MuJoCo's compiler messages often name neither the file nor the line; these scanners read
the XML (and its ``<include>`` files) to say where a problem is.
"""

from __future__ import annotations

import hashlib
import os
import re
import xml.parsers.expat
from pathlib import Path

import mujoco


def one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


class XmlProblem(Exception):
    """A file of a model cannot be read, does not parse, or includes a missing file."""


def scan_mjcf(path: Path, main_dir: Path | None = None, chain: tuple = ()) -> list:
    """Every element of an MJCF file and the files it includes, in document order.

    Returns ``(file, line, tag, attrs)`` tuples. Includes are resolved against the
    including file's folder, then the main file's (as MuJoCo does).

    Raises:
        XmlProblem: a file is missing or unreadable, is not well-formed XML, or the
            includes loop; the message names the file and the line.
    """
    main_dir = path.parent if main_dir is None else main_dir
    try:
        data = path.read_bytes()
    except OSError as e:
        raise XmlProblem(f"cannot read {path}: {e.strerror or e}") from None
    parser = xml.parsers.expat.ParserCreate()
    found = []

    def start(tag, attrs):
        found.append((path, parser.CurrentLineNumber, tag, attrs))

    parser.StartElementHandler = start
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise XmlProblem(
            f"{path} is not well-formed XML: {xml.parsers.expat.ErrorString(e.code)} "
            f"at line {e.lineno}, column {e.offset + 1}"
        ) from None
    out = []
    for el in found:
        out.append(el)
        _, line, tag, attrs = el
        if tag != "include":
            continue
        name = attrs.get("file")
        if not name:
            raise XmlProblem(f"{path} line {line}: <include> has no file attribute")
        candidates = [path.parent / name, main_dir / name]
        target = next((c for c in candidates if c.is_file()), None)
        if target is None:
            raise XmlProblem(
                f"{path} line {line}: included file {name!r} does not exist "
                f"(looked for {candidates[0]})"
            )
        if target.resolve() in chain or target.resolve() == path.resolve():
            raise XmlProblem(f"{path} line {line}: {name!r} includes itself")
        out.extend(scan_mjcf(target, main_dir, chain + (path.resolve(),)))
    return out


def xml_problem(path: Path) -> str | None:
    """A one-line description of a parse error or missing include, or None."""
    try:
        scan_mjcf(path)
    except XmlProblem as e:
        return str(e)
    return None


def safe_scan(path: Path | None) -> list:
    if path is None:
        return []
    try:
        return scan_mjcf(path)
    except XmlProblem:
        return []


def element_location(path: Path, message: str) -> str:
    """`` (actuator 'knee_RH' is at robot.xml line 231)`` for MuJoCo's "Element name 'x'"."""
    m = re.search(r"Element name '([^']+)'", message)
    if not m:
        return ""
    name = m.group(1)
    kind = re.search(r"\b(actuator|joint|body|geom|site|sensor|tendon|camera|light|equality)\b", message)
    tags = ({"actuator": _ACTUATOR_TAGS, "tendon": {"spatial", "fixed"}}.get(kind.group(1), {kind.group(1)})
            if kind else set())
    elements = safe_scan(path)
    for file, line, tag, attrs in elements:
        if attrs.get("name") == name and tag in tags:
            return f" ({tag} {name!r} is at {file} line {line})"
    for file, line, tag, attrs in elements:
        if attrs.get("name") == name:
            return f" ({tag} {name!r} is at {file} line {line})"
    return ""


def attribute_location(path: Path, tag: str, attr: str) -> str:
    """`` (set at FILE line N)`` for the last ``<tag attr=...>`` of the model, or ''."""
    hits = [(f, ln) for f, ln, t, a in safe_scan(path) if t == tag and attr in a]
    return f" (set at {hits[-1][0]} line {hits[-1][1]})" if hits else ""


_ACTUATOR_TAGS = {"general", "motor", "position", "velocity", "intvelocity", "damper",
                  "cylinder", "muscle", "adhesion", "plugin", "dcmotor"}


def range_location(path: Path, kind: str, attr: str) -> str:
    """`` (set at FILE line N)`` for the first inverted ``attr="lo hi"`` of this kind."""
    tags = _ACTUATOR_TAGS if kind == "actuator" else {kind, "spatial", "fixed"} if kind == "tendon" else {kind}
    for file, line, tag, attrs in safe_scan(path):
        if tag in tags and attr in attrs:
            try:
                lo, hi = (float(v) for v in attrs[attr].split())
            except ValueError:
                continue
            if lo > hi:
                return f" (set at {file} line {line})"
    return ""


def actuator_kind(model, a: int) -> str:
    """``"position"``, ``"motor"`` or ``"other"``: how an actuator turns ctrl into force."""
    gt, bt = model.actuator_gaintype[a], model.actuator_biastype[a]
    dyn = model.actuator_dyntype[a]
    g, b = model.actuator_gainprm[a], model.actuator_biasprm[a]
    if gt != mujoco.mjtGain.mjGAIN_FIXED:
        return "other"
    if bt == mujoco.mjtBias.mjBIAS_NONE:
        return "motor" if dyn == mujoco.mjtDyn.mjDYN_NONE else "other"
    # a position servo may filter its ctrl (MJCF timeconst: dyntype filter or filterexact)
    if int(dyn) not in (int(mujoco.mjtDyn.mjDYN_NONE), int(mujoco.mjtDyn.mjDYN_FILTER),
                        int(mujoco.mjtDyn.mjDYN_FILTEREXACT)):
        return "other"
    if bt == mujoco.mjtBias.mjBIAS_AFFINE and g[0] > 0 and b[0] == 0 and abs(b[1] + g[0]) <= 1e-9 * g[0]:
        return "position"
    return "other"


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def model_files(spec: mujoco.MjSpec, main: Path) -> list[Path]:
    """The MJCF file, the files it includes, and every asset file the model reads."""
    files = [main]
    for f, _line, _tag, _attrs in safe_scan(main):  # a parse problem: the compiler says it
        if f not in files:
            files.append(f)
    root = Path(spec.modelfiledir) if spec.modelfiledir else main.parent
    for items, folder in ((spec.meshes, spec.meshdir), (spec.textures, spec.texturedir),
                          (spec.hfields, spec.meshdir), (spec.skins, spec.meshdir)):
        for el in items:
            name = getattr(el, "file", "")
            if not name:
                continue
            p = Path(name)
            if not p.is_absolute():
                p = root / (folder or "") / p
            if p.is_file() and p not in files:
                files.append(p)
    return files


def file_label(f: Path, main: Path) -> str:
    """A file's name relative to the main model file's folder (location independent)."""
    return os.path.relpath(f, main.parent).replace(os.sep, "/")
