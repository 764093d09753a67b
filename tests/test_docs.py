"""The documentation agrees with the code: every CLI option, the parameter tables, the output
columns, the README's synopsis, the results index, and the repository's own voice."""
import argparse
import fnmatch
import importlib.util
from pathlib import Path
import re
import subprocess

import pytest

from physarum_jax.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _subparsers(parser):
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices


def _options(parser):
    return {o for a in parser._actions for o in a.option_strings if o.startswith("--") and o != "--help"}


def _sections(text):
    """{heading: body} of a Markdown file's level-2 sections."""
    parts = re.split(r"^## (.+)$", text, flags=re.M)
    return {parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}


def test_cli_doc_names_every_option_of_every_command():
    parser = build_parser()
    sections = _sections((DOCS / "cli.md").read_text())
    missing = [f"global {o}" for o in _options(parser) if o not in sections["Options of every command"]]
    for name, sub in _subparsers(parser).items():
        assert name in sections, f"docs/cli.md has no section for {name}"
        missing += [f"{name} {o}" for o in _options(sub) if f"`{o}" not in sections[name]]
    assert not missing, missing


def test_readme_synopsis_uses_only_real_options():
    """Every `physarum-jax CMD --flag` line in the README's code blocks names a flag of CMD."""
    parser = build_parser()
    subs, glob = _subparsers(parser), _options(parser)
    text = (ROOT / "README.md").read_text()
    lines = [ln for block in re.findall(r"```(?:bash|sh)?\n(.*?)```", text, flags=re.S) for ln in block.splitlines()]
    checked = 0
    for ln in lines:
        ln = ln.split("#")[0]
        for part in re.split(r"&&|;", ln):
            words = part.split()
            if "physarum-jax" not in words:
                continue
            rest = words[words.index("physarum-jax") + 1:]
            cmd = next((w for w in rest if w in subs), None)
            if cmd is None:
                continue
            flags = {w.split("=")[0] for w in rest if w.startswith("--")}
            bad = flags - _options(subs[cmd]) - glob
            assert not bad, (ln, bad)
            checked += 1
    assert checked >= 5


def test_model_doc_parameter_tables_match_the_code():
    spec = importlib.util.spec_from_file_location("collect_docs", ROOT / "experiments" / "collect_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = (DOCS / "model.md").read_text()
    assert mod.with_parameter_tables(text) == text, \
        "docs/model.md's parameter tables differ from physarum_jax.model.params: run experiments/collect_docs.py"


@pytest.mark.slow
def test_output_doc_lists_every_column(tmp_path):
    pd = pytest.importorskip("pandas")
    from physarum_jax.cli.main import main
    from physarum_jax.model.params import SCALAR_FIELDS
    from physarum_jax.studies.results import load
    from physarum_jax.testing import tiny_room
    png = tiny_room(tmp_path, population=300)
    assert main(["run", str(png), "--steps", "40", "--every", "20", "--seeds", "2", "--out",
                 str(tmp_path / "r"), "--quiet"]) == 0
    assert main(["plan", str(ROOT / "tests" / "data" / "arena.map"), "--scen", str(ROOT / "tests" / "data" /
                 "arena.map.scen"), "--sample", "2", "--max-steps", "40", "--every", "20", "--out",
                 str(tmp_path / "p"), "--quiet"]) == 0
    cols = set(load(tmp_path / "r").columns) | set(load(tmp_path / "p").columns)
    assert isinstance(load(tmp_path / "r"), pd.DataFrame)
    doc = (DOCS / "outputs.md").read_text()
    named = set(re.findall(r"`([a-z_0-9*]+)`", doc))
    missing = []
    for c in sorted(cols - set(SCALAR_FIELDS)):
        base = c.removeprefix("readout_") if c.startswith("readout_") and "readout_*" in named else c
        if c not in named and base not in named:
            missing.append(c)
    assert not missing, f"docs/outputs.md does not name these columns: {missing}"


def test_results_index_lists_every_result_file():
    index = (DOCS / "results" / "README.md").read_text()
    files = sorted(str(p.relative_to(DOCS / "results")) for p in (DOCS / "results").rglob("*.json"))
    listed = set(re.findall(r"`([^`]+\.json)`", index))
    assert not [f for f in files if f not in listed], "docs/results/README.md leaves out some files"
    assert not [f for f in listed if not (DOCS / "results" / f).exists()], "docs/results/README.md names missing files"


# The repository speaks of the software, not of how it was developed.
# (Written with [ ] so that this file does not match its own patterns.)
PROCESS_WORDS = re.compile(r"\b[Ss]es[s]ion[ ]\d+|\bses[s]ions[ ]\d|\b[Ss]es[s]ion-\d|\bthis[ ]ses[s]ion\b"
                           r"|\bthe[ ]issue[ ](asks|names|calls)|device[ ]tool|tool[ ]said[ ].not[ ]drawn|was[ ]lent"
                           r"|\b(?:round|ses[s]ion)[ ]\d+'s[ ]code")


def test_no_development_diary_in_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    hits = []
    for f in files:
        p = ROOT / f
        if p.suffix not in {".py", ".md", ".toml", ".txt", ".cfg", ".ipynb", ".yml", ".yaml", ""} or not p.is_file() \
                or f.startswith("benchmarks/"):
            continue
        for k, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if PROCESS_WORDS.search(line):
                hits.append(f"{f}:{k}: {line.strip()[:80]}")
    assert not hits, "\n".join(hits[:20])


def test_pointers_into_the_docs_name_real_headings():
    """Code, tests and notebooks point into the docs as ``docs/PAGE.md, *Heading*``: each such
    page and heading exists."""
    files = subprocess.run(["git", "ls-files", "physarum_jax", "tests", "experiments", "notebooks"], cwd=ROOT,
                           capture_output=True, text=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    refs = set()
    for f in files:
        if f.endswith(".py"):
            text = re.sub(r"\s*\n\s*#?\s*", " ", (ROOT / f).read_text())   # pointers may wrap
            refs |= set(re.findall(r"docs/([a-z_-]+\.md), \*([^*]+)\*", text))
    assert len(refs) >= 5
    missing = []
    for page, heading in sorted(refs):
        headings = re.findall(r"^#+ (.+)$", (DOCS / page).read_text(), flags=re.M)
        if heading not in headings:
            missing.append(f"{page}: {heading}")
    assert not missing, missing


def test_api_page_lists_exactly_the_public_names():
    """docs/api.md is written from each package's ``__all__`` (experiments/collect_docs.py), and
    every public name resolves."""
    spec = importlib.util.spec_from_file_location("collect_docs", ROOT / "experiments" / "collect_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.api_page() == (DOCS / "api.md").read_text(), \
        "docs/api.md differs from the packages' __all__: run experiments/collect_docs.py"


def _doc_texts():
    return {p: p.read_text() for p in [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted(DOCS.rglob("*.md"))]}


def test_every_result_file_named_in_the_docs_exists():
    """Each `NAME.json` a page names is a file under docs/results/ (a brace or glob pattern: at
    least one file matches), so a table's backing can always be found."""
    have = {p.name for p in (DOCS / "results").rglob("*.json")}
    rel = {str(p.relative_to(DOCS / "results")) for p in (DOCS / "results").rglob("*.json")}
    missing = []
    for path, text in _doc_texts().items():
        if path.parent.name == "results":
            continue   # the index is checked against the folder by its own test
        for name in re.findall(r"`([^`\s]*?\.json)`", text):
            name = name.removeprefix("docs/results/")
            outputs = {"metrics.json", "manifest.json", "plans.json", "summary.json", "picks.json", "tune.json",
                       "study.json", "table.json", "FILE.json"}   # a command's outputs, not result files
            folder = name.split("/")[0] if "/" in name else None
            if name.startswith(("results/", "runs/", "OUT/", "DIR/")) or name in outputs or \
                    folder not in (None, "planner", "dead_ends", "repro"):
                continue
            pattern = re.sub(r"\{[^}]*\}", "*", name).replace("..", "*")
            if not any(fnmatch.fnmatch(n, pattern) for n in have | rel):
                missing.append(f"{path.name}: {name}")
    assert not missing, missing


def _script_options():
    """Every --option an experiments/ script's parser defines."""
    opts = set()
    for f in (ROOT / "experiments").glob("*.py"):
        opts |= set(re.findall(r"add_argument\(\s*\"(--[a-z0-9-]+)\"", f.read_text()))
    return opts


def test_every_option_named_in_the_docs_exists():
    """Each `--option` a page names is an option of the command line or of an experiments/
    script (pytest's and pip's own aside)."""
    parser = build_parser()
    known = _options(parser) | {o for sub in _subparsers(parser).values() for o in _options(sub)} | \
        _script_options() | {"--help", "--version"}
    outside = {"--durations", "--maxprocesses", "--dist", "--strict", "--quiet", "--upgrade", "--site-dir",
               "--no-deps", "--update", "--to", "--fix", "--diff", "--range"}
    missing = []
    for path, text in _doc_texts().items():
        for opt in set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)(?!\w)", text)):
            if opt not in known and opt not in outside:
                missing.append(f"{path.relative_to(ROOT)}: {opt}")
    assert not missing, sorted(missing)
