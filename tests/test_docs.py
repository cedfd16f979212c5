"""The docs cannot drift from the code: generated tables are current, every keyword and id is
documented, and the README's and docs' links to files in the repository resolve."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
from pathlib import Path

import rover_slip_env
from rover_slip_env.envs import RoverSlipEnv, RoverSlipVectorEnv

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def test_generated_tables_are_current():
    out = subprocess.run(
        [sys.executable, str(DOCS / "generate.py"), "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr


def test_every_env_keyword_and_id_is_documented():
    text = (DOCS / "envs.md").read_text()
    table = text.split("## Keyword arguments")[1].split("###")[0]
    documented = set(re.findall(r"^\| `(\w+)` \|", table, re.M))
    for cls in (RoverSlipEnv, RoverSlipVectorEnv):
        params = inspect.signature(cls.__init__).parameters
        want = {n for n, p in params.items() if n not in ("self", "task") and p.kind is not p.VAR_KEYWORD}
        assert want <= documented, sorted(want - documented)
    for env_id in rover_slip_env.ENV_IDS:
        assert f"`{env_id}`" in text


def test_tools_doc_lists_every_subcommand_and_option():
    from rover_slip_env import cli
    from rover_slip_env.tools import bench, demo, limits

    text = (DOCS / "tools.md").read_text()
    for name in cli.COMMANDS:
        assert f"`rover-slip {name}`" in text, name
    for build in (demo.build_parser, limits.build_parser, bench.build_parser, cli.build_validate_parser):
        for act in build()._actions:
            for opt in act.option_strings:
                if opt.startswith("--") and opt != "--help":
                    assert f"`{opt}" in text, (build, opt)


def test_links_to_repository_files_resolve():
    missing = []
    for md in [ROOT / "README.md", *DOCS.glob("*.md")]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text()):
            if "://" in target:
                continue
            if not (md.parent / target).exists():
                missing.append(f"{md.relative_to(ROOT)} -> {target}")
    assert not missing, missing
