"""The documentation lives in the repository: no file points outside it, links resolve."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

# Spelled in pieces so that this file does not match itself.
OUTSIDE = ("../" + "shared", "shared" + "/design", "/work" + "/shared", "MODEL" + ".md")
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".ini", ""}


def tracked_files() -> list[Path]:
    """The repository's tracked files (git), or every file outside hidden dirs and results/."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        files = [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*") if p.is_file()
                 and not any(part.startswith(".") or part == "results"
                             for part in p.relative_to(ROOT).parts)]
    return [p for p in files if p.suffix in TEXT_SUFFIXES and p.is_file()]


def test_no_file_refers_outside_the_repository():
    files = tracked_files()
    assert any(p.name == "README.md" for p in files) and len(files) > 20
    hits = []
    for p in files:
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            hits += [f"{p.relative_to(ROOT)}:{n}: {needle}" for needle in OUTSIDE
                     if needle in line]
    assert not hits, "\n".join(hits)


def _sections(md: Path) -> set[int]:
    return {int(m) for m in re.findall(r"^## (\d+)\.", md.read_text(), flags=re.M)}


def test_section_references_to_the_model_exist():
    """Every ``docs/model.md section N`` (or ``sections N-M``) names a real section."""
    have = _sections(DOCS / "model.md")
    assert have == set(range(1, max(have) + 1))
    refs = []
    for p in tracked_files():
        for m in re.finditer(r"docs/model\.md sections? (\d+)(?:-(\d+))?", p.read_text()):
            refs += [(p, int(m.group(1))), (p, int(m.group(2) or m.group(1)))]
    assert refs, "the code points to docs/model.md sections"
    missing = [f"{p.relative_to(ROOT)}: section {n}" for p, n in refs if n not in have]
    assert not missing, missing


MARKDOWN = sorted([ROOT / "README.md", *DOCS.glob("*.md")])


@pytest.mark.parametrize("md", MARKDOWN, ids=[p.name for p in MARKDOWN])
def test_relative_links_resolve(md):
    """Markdown links and images to files in the repository point at existing files."""
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text())
    local = [t for t in targets if "://" not in t and not t.startswith("mailto:")]
    missing = [t for t in local if not (md.parent / t).exists()]
    assert not missing, missing


# ----------------------------------------------------------------------------- reproduction.md


def reproduction_commands() -> list[list[str]]:
    """The command lines of docs/reproduction.md's ```sh blocks (as `make repro-docs` runs them)."""
    import shlex

    text = (DOCS / "reproduction.md").read_text()
    blocks = re.findall(r"^ *```sh\n(.*?)^ *```$", text, flags=re.M | re.S)
    lines = [ln.strip() for block in blocks for ln in block.splitlines()
             if ln.strip().startswith(("quadswarm ", "make "))]
    return [shlex.split(ln, comments=True) for ln in lines]


def _sets(args: list[str]) -> list[str]:
    return [args[i + 1] for i, a in enumerate(args) if a == "--set"]


def test_every_reproduction_command_names_a_valid_config_or_an_earlier_result():
    from quadswarm_cli.config.loader import load

    commands = reproduction_commands()
    assert len(commands) >= 20
    makefile = (ROOT / "Makefile").read_text()
    written: set[str] = {f"results/{p.stem}.h5" for p in (ROOT / "configs").glob("pso_*.yaml")}
    for args in commands:
        if args[0] == "make":
            assert re.search(rf"^{re.escape(args[1])}:", makefile, flags=re.M), args
            continue
        cmd = args[1]
        if cmd in ("swarm", "tune", "simulate", "plot-apf", "validate"):
            cfg = load(ROOT / args[2], _sets(args))  # raises on a bad file, key or value
            out = args[args.index("--out") + 1] if "--out" in args else \
                (cfg.output.path if getattr(cfg, "output", None) and cfg.output.path
                 else f"results/{Path(args[2]).stem}.h5")
            written.add(out)
        elif cmd == "plot":
            assert args[2] in written, f"{args[2]} is not written by an earlier command"
        elif cmd == "sweep":
            from quadswarm_cli.sweep.spec import load_sweep

            spec = load_sweep(ROOT / args[2])
            assert spec.runs  # raises on a bad sweep or run
            written.add(f"results/sweeps/{spec.name}")
        elif cmd == "compare":
            assert args[2] in written, f"{args[2]} is not written by an earlier sweep"
        else:
            raise AssertionError(f"unexpected command in reproduction.md: {args}")


@pytest.mark.slow
@pytest.mark.parametrize(("name", "sets", "occupied", "min_sep"), [
    ("formation_pointmass", [], 0, 0.009),
    ("formation", [], 0, 0.276),
    ("formation_pointmass", ["apf.cs=3"], 4, 2.271),
])
def test_thesis_parameter_runs_do_what_reproduction_md_says(name, sets, occupied, min_sep,
                                                            tmp_path):
    """docs/reproduction.md, "The thesis's swarm parameters": the measured outcomes."""
    import quadswarm_cli as qs

    out = qs.swarm(qs.load_config(ROOT / "configs" / "thesis_params" / f"{name}.yaml", sets))
    assert out.metrics["nodes_occupied"] == occupied
    assert round(out.metrics["min_separation"], 3) == min_sep
