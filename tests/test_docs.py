"""The docs stay true: every generated table matches the run stored beside it, the check can
fail, the README stays short and runs what CI runs, and no page points at anything that
is not there."""

import importlib.util
import json
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MAX_README_LINES = 200

# Built, not written out, so that this file does not match its own scan.
FORBIDDEN = re.compile("|".join((re.escape("NOTES" + ".md"), "[Ii]ssue" + r" \d", "engine" + "ers")))


@pytest.fixture(scope="module")
def md():
    spec = importlib.util.spec_from_file_location("make_docs", ROOT / "experiments" / "make_docs.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_docs", mod)  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _copy(tmp_path) -> Path:
    """The pages and the stored runs, in a repository root of their own."""
    root = tmp_path / "repo"
    root.mkdir()
    shutil.copy(ROOT / "README.md", root / "README.md")
    shutil.copytree(ROOT / "docs", root / "docs")
    return root


# ----------------------------------------------------------------------------- generated tables
def test_every_page_matches_its_stored_runs(md, tmp_path, capsys):
    assert md.main(["--check"]) == 0, capsys.readouterr().out
    root = _copy(tmp_path)
    assert md.main(["--root", str(root)]) == 0
    for page in PAGES:
        assert (root / page.relative_to(ROOT)).read_text() == page.read_text(), f"{page.name} is stale"


def test_a_changed_number_in_a_stored_run_makes_the_check_fail(md, tmp_path, capsys):
    root = _copy(tmp_path)
    scores = root / "docs" / "results" / "evaluate" / "scores.json"
    data = json.loads(scores.read_text())
    data["modes"][0]["forward_speed_mps"] = 9.876
    scores.write_text(json.dumps(data))
    capsys.readouterr()
    assert md.main(["--check", "--root", str(root)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "README.md" in out[0] and "docs/criteria.md" in out[0], out
    assert md.main(["--root", str(root)]) == 0  # regenerating brings the new number in
    assert "9.876" in (root / "README.md").read_text()
    assert md.main(["--check", "--root", str(root)]) == 0


def test_a_run_that_is_not_stored_says_how_to_make_it(md, tmp_path):
    root = _copy(tmp_path)
    shutil.rmtree(root / "docs" / "results" / "paper")
    assert md.main(["--root", str(root)]) == 0
    page = (root / "docs" / "network-and-dead-zone.md").read_text()
    assert ("No stored run yet: run `cpg-mj paper --out DIR` and store it with "
            "`python experiments/make_docs.py --store DIR paper`.") in page
    # every block whose run is absent from the repository says the same on its page
    text = "\n".join(p.read_text() for p in PAGES)
    for name, block in md.BLOCKS.items():
        for run, command in zip(block.runs, block.commands):
            if not (ROOT / "docs" / "results" / run / "manifest.json").is_file():
                assert f"No stored run yet: run `{command}`" in text, name


def test_every_block_is_on_a_page_and_every_marker_is_a_block(md):
    text = "\n".join(p.read_text() for p in PAGES)
    markers = re.findall(r"<!-- generated:([\w.-]+) -->", text)
    assert sorted(set(markers)) == sorted(md.BLOCKS)
    assert len(markers) == len(set(markers)), "a block appears twice"


def test_a_marker_without_its_end_is_an_error(md, tmp_path, capsys):
    root = _copy(tmp_path)
    (root / "docs" / "broken.md").write_text("<!-- generated:headline -->\nno end\n")
    assert md.main(["--check", "--root", str(root)]) == 2
    assert "broken.md" in capsys.readouterr().err


def test_store_keeps_json_only_and_records_the_machine(md, tmp_path):
    run = tmp_path / "run"
    (run / "recordings").mkdir(parents=True)
    (run / "recordings" / "trot_seed0.npz").write_bytes(b"\0" * 100)
    (run / "plot.png").write_bytes(b"\x89PNG")
    (run / "scores.json").write_text('{"selected": "trot"}')
    (run / "manifest.json").write_text(json.dumps({"status": "complete", "command": ["cpg-mj", "evaluate"],
                                                   "created": "2026-01-01T00:00:00"}))
    root = tmp_path / "repo"
    (root / "docs").mkdir(parents=True)
    dest = md.store(run, "evaluate", root)
    assert sorted(p.name for p in dest.rglob("*")) == ["manifest.json", "scores.json"]
    man = json.loads((dest / "manifest.json").read_text())
    assert man["machine"]["cores"] >= 1 and man["machine"]["cpu"]
    assert man["created"] == "2026-01-01T00:00:00" and "machine" in man["added_when_stored"]
    assert md.command_text(man["command"]) == "cpg-mj evaluate"
    (run / "manifest.json").unlink()
    with pytest.raises(md.DocsError, match="records no command"):
        md.store(run, "other", root)


def test_the_provenance_line_drops_the_output_folder(md):
    assert md.command_text(["/x/cpg_mj/__main__.py", "evaluate", "--no-video", "--out", "/tmp/r"]) == \
        "cpg-mj evaluate --no-video"


# ----------------------------------------------------------------------------- the README
def test_readme_is_short():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    first_block = readme.split("```bash\n", 1)[1].split("```", 1)[0]
    test_cmd = next(line for line in first_block.splitlines() if "pytest" in line)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci, f"the README's test command is not a line of .ci/run: {test_cmd}"
    assert "cpg-mj evaluate" in first_block  # and the main job sits beside it, on the first screen
    assert readme.index("```bash\n") < 2000


# ----------------------------------------------------------------------------- references
def test_every_test_named_in_the_docs_exists():
    text = "\n".join(p.read_text() for p in PAGES)
    named = set(re.findall(r"tests/(test_\w+\.py)::(test_\w+)", text))
    assert named, "the guarantees page names no test"
    missing = [f"{f}::{t}" for f, t in sorted(named)
               if not (ROOT / "tests" / f).is_file()
               or not re.search(rf"^def {t}\(", (ROOT / "tests" / f).read_text(), re.M)]
    assert missing == []


def _resolves(ref: str) -> bool:
    """``cpg_mj.a.b.c``: the longest importable module prefix, then attributes."""
    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def test_every_name_of_the_package_in_the_docs_exists():
    docs = PAGES + [ROOT / "assets" / "README.md", *sorted((ROOT / "assets" / "robots").glob("*.md"))]
    refs = {r for p in docs for r in re.findall(r"cpg_mj(?:\.[A-Za-z_]\w*)+", p.read_text())}
    assert refs, "the docs name no part of the package"
    assert sorted(r for r in refs if not _resolves(r)) == []
    files = {f for p in docs for f in re.findall(r"cpg_mj/[\w/]+\.\w+", p.read_text())}
    assert sorted(f for f in files if not (ROOT / f).is_file()) == []


def test_relative_links_resolve():
    bad = []
    for page in PAGES + sorted((ROOT / "assets").rglob("*.md")):
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            path = target.split("#", 1)[0]
            if path and not re.match(r"[a-z]+:", path) and not (page.parent / path).exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}")
    assert bad == []


def _anchors(page: Path) -> set[str]:
    """The anchors of a page's headings, as GitHub makes them."""
    out = set()
    for line in page.read_text().splitlines():
        m = re.match(r"#+ (.*)", line)
        if m:
            out.add(re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-"))
    return out


def test_links_to_a_heading_find_it():
    bad = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            path, _, anchor = target.partition("#")
            dest = page.parent / path if path else page
            if anchor and not re.match(r"[a-z]+:", path) and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{page.relative_to(ROOT)}: {target}")
    assert bad == []


def _text_files(folder: Path):
    for p in sorted(folder.rglob("*")) if folder.is_dir() else [folder]:
        if not p.is_file() or "__pycache__" in p.parts or p == Path(__file__).resolve():
            continue
        raw = p.read_bytes()
        if b"\0" not in raw[:8192]:
            yield p, raw.decode("utf-8", errors="replace")


def _mentions(*folders) -> list[str]:
    out = []
    for folder in folders:
        for p, text in _text_files(ROOT / folder):
            for i, line in enumerate(text.splitlines(), 1):
                if FORBIDDEN.search(line):
                    out.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}")
    return out


def test_docs_and_tooling_speak_of_no_notes_issues_or_people():
    assert _mentions("README.md", "docs", "assets", "experiments", "tests") == []


def test_the_package_speaks_of_no_notes_issues_or_people():
    assert _mentions("cpg_mj") == []
