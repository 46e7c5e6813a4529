"""The repository reads as a product: no word of how the work was organised in its text, no
checkpoints outside models/, a README that fits on a few screens."""
from __future__ import annotations

import fnmatch
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: the product's text files (fnmatch patterns on repository-relative paths; '*' crosses folders)
PRODUCT = ("README.md", "docs/*.md", "models/README.md", "config/*", "cropweed_ros/*.py",
           "scripts/*.py", "package.xml", "setup.py")

#: words about the work, not the product (case-insensitive), in every product file
ORGANISATION = [re.compile(p, re.IGNORECASE) for p in (
    r"\bsessions?\b",
    r"\b(training|speed|performance|real[- ]fields?|generalisation|arrangement|accuracy|maintainers'?)"
    r"\s+issues?\b",
    r"\b(the|this|that|an?) issue (asked|listed|says|said|set|sets|wanted|wants|required|requires)\b",
    r"\blent\b",
    r"\bbefore this version\b",
    r"\bthis task\b",
)]

#: in prose (Markdown) any "issue" is about the work, except these technical uses
PROSE_ISSUE = re.compile(r"\bissues?\b", re.IGNORECASE)
PROSE_ISSUE_ALLOWED = [re.compile(p) for p in (
    r"`issues`",          # the processing report's key
    r"InputIssue",        # the codec's enum of rejection reasons
)]

CHECKPOINT_SUFFIXES = (".pt", ".ckpt", ".pth")
README_MAX_LINES = 200


def _git_files() -> list[str] | None:
    """Tracked files, or None outside a git checkout."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        return None
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=False)
    if out.returncode != 0:
        return None
    return [p for p in out.stdout.decode().split("\0") if p]


def _product_files() -> list[Path]:
    tracked = _git_files()
    if tracked is None:
        tracked = [p.relative_to(REPO).as_posix() for p in REPO.rglob("*") if p.is_file()
                   and ".venv" not in p.parts and ".git" not in p.parts]
    return sorted(REPO / p for p in tracked
                  if any(fnmatch.fnmatch(p, pat) for pat in PRODUCT) and (REPO / p).is_file())


def _hits(path: Path, root: Path = REPO) -> list[str]:
    data = path.read_bytes()
    if b"\0" in data:
        return []
    rel = path.relative_to(root).as_posix()
    prose = path.suffix == ".md"
    found = []
    for n, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
        bad = [m.group(0) for rx in ORGANISATION for m in rx.finditer(line)]
        if prose and PROSE_ISSUE.search(line) and not any(a.search(line) for a in PROSE_ISSUE_ALLOWED):
            bad.append(PROSE_ISSUE.search(line).group(0))  # type: ignore[union-attr]
        if bad:
            found.append(f"{rel}:{n}: {', '.join(dict.fromkeys(bad))}: {line.strip()[:120]}")
    return found


def test_product_text_has_no_word_of_how_the_work_was_organised() -> None:
    files = _product_files()
    assert any(p.name == "README.md" for p in files), "no product files found"
    hits = [h for p in files for h in _hits(p)]
    assert not hits, "words about the work, not the product:\n" + "\n".join(hits)


def test_the_scan_catches_the_work_words(tmp_path: Path) -> None:
    bad = tmp_path / "notes.md"
    bad.write_text("fine\nSYNTHETIC (sixth session)\nthe training issue's target\nno GPU was lent\n"
                   "the list as `issues`\nthe issue asked for it\n")
    assert [h.split(":")[1] for h in _hits(bad, tmp_path)] == ["2", "3", "4", "6"]
    code = tmp_path / "x.py"
    code.write_text("for _, issue in bad:  # the issue each must be rejected as\n    pass\n")
    assert _hits(code, tmp_path) == []


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
SCRIPT = re.compile(r"\bscripts/\w+\.py\b")


def test_docs_link_and_name_only_what_exists() -> None:
    """Relative links and images resolve; every script a page names is in scripts/ (or the line
    says it lives at the git tag that keeps the research variants)."""
    missing = []
    for page in [p for p in _product_files() if p.suffix == ".md"]:
        rel = page.relative_to(REPO).as_posix()
        for n, line in enumerate(page.read_text().splitlines(), 1):
            for target in LINK.findall(line):
                if "://" not in target and not (page.parent / target).exists():
                    missing.append(f"{rel}:{n}: link {target}")
            if "research-variants" not in line:
                missing += [f"{rel}:{n}: {m}" for m in SCRIPT.findall(line) if not (REPO / m).exists()]
    assert not missing, "pages point at what is not in the repository:\n" + "\n".join(missing)


def test_no_checkpoint_outside_models() -> None:
    tracked = _git_files()
    if tracked is None:
        pytest.skip("not a git checkout")
    stray = [p for p in tracked if p.endswith(CHECKPOINT_SUFFIXES) and not p.startswith("models/")]
    assert not stray, "checkpoints belong in models/ (or in git history):\n" + "\n".join(stray)


def test_readme_is_short() -> None:
    n = len((REPO / "README.md").read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines, at most {README_MAX_LINES}"
