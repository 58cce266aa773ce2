"""Run every benchmark and write docs/performance.md (tables and the machine they came from).

Only the sections written here are replaced: a section of the page under another heading
(written by another bench, e.g. ``compare_commits.py``, ``bench_topology.py --write``) stays
where it is."""

from __future__ import annotations

import sys
import re
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_compiled  # noqa: E402
import bench_config  # noqa: E402
import bench_episodes  # noqa: E402
import bench_law  # noqa: E402
import bench_orca  # noqa: E402
import bench_swarm  # noqa: E402
from common import machine  # noqa: E402


def main() -> None:
    parts = [
        "# Performance\n",
        f"Measured {date.today().isoformat()} on {machine()}, one process, by "
        "`python benchmarks/run_all.py`. Each table puts reformation beside its peer, "
        "measured in the same process and the same run.\n",
        "## The paper law: vectorised against per-agent Python\n",
        "`benchmarks/bench_law.py`: one evaluation of the `paper` law, B = 1, all pairs "
        "known, against `benchmarks/reference_paper_law.py` (also the reference of "
        "`tests/test_reference_law.py`).\n",
        bench_law.run(),
        "## Batched episodes of paper-linear\n",
        "`benchmarks/bench_episodes.py`: `simulate_episodes` with per-episode randomisation, "
        "online metrics only, beside B separate runs of one episode each (per-step cost from "
        "runs of 200 and 400 steps), and one measured full-length run of 10,000 episodes.\n",
        bench_episodes.run(),
        bench_compiled.HEADING + "\n",
        bench_compiled.INTRO + "\n",
        f"{bench_compiled.BEGIN}\n{bench_compiled.run()}{bench_compiled.END}\n",
        "## Large swarms: KD-tree paths beside the dense reference\n",
        "`benchmarks/bench_swarm.py`: `reformation.studies.swarm.lattice_swarm` (N agents on a lattice, "
        "about 3 links per agent, M linear obstacles, the paper law, eq. (3) estimates every 2 "
        "steps), B = 1. \"step\" is `simulate.step`; \"+ metrics\" adds that step's online metrics. "
        "The dense reference (`neighbor_search = \"dense\"`, same results) runs where its N x M and "
        "N x N arrays stay small. `docs/swarms.md` describes the paths.\n",
        bench_swarm.run(),
        "## ORCA against RVO2 (pyrvo)\n",
        "`benchmarks/bench_orca.py`: RVO2's circle scenario (neighbour distance 15, max neighbours "
        "10, time horizon 10, radius 1.5, max speed 2, step 0.25 s), reformation's `orca_step` "
        "(the NumPy engine, and the numba kernel on one thread and on two) beside `pyrvo` (the PyPI "
        "binding of the RVO2 C++ library, one thread) driven from Python and its `do_step` alone, "
        "same states, same process.\n",
        bench_orca.run(),
        "## Scenario set-up: load, overrides, validation, model build\n",
        "`benchmarks/bench_config.py`: `lattice_swarm(N, N / 100)` through `with_overrides`, `validate` "
        "and `build_model`, median of 3 (the engine redesign's target: under 1 s together at N = 100,000).\n",
        bench_config.run(),
    ]
    out = Path(__file__).resolve().parents[1] / "docs" / "performance.md"
    text = merge(out.read_text() if out.exists() else "", "\n".join(parts))
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(text)


def _sections(text: str) -> list[tuple[str, str]]:
    """``(heading, text)`` for each ``## `` section, the part before the first as heading ""."""
    cuts = [m.start() for m in re.finditer(r"^## ", text, flags=re.M)]
    bounds = [0, *cuts, len(text)]
    out = []
    for a, b in zip(bounds, bounds[1:]):
        chunk = text[a:b]
        out.append((chunk.split("\n", 1)[0].strip() if chunk.startswith("## ") else "", chunk))
    return out


def merge(old: str, new: str) -> str:
    """``new``'s sections in place of ``old``'s of the same heading; ``old``'s other sections
    kept in their order; ``new``'s sections that ``old`` lacks after the last one kept.

    >>> merge("# P\\nold\\n## A\\na\\n## X\\nx\\n", "# P\\nnew\\n## A\\nA\\n## B\\nB\\n")
    '# P\\nnew\\n## A\\nA\\n## X\\nx\\n## B\\nB\\n'
    """
    fresh = dict(_sections(new))
    used, parts = set(), []
    for heading, chunk in _sections(old) if old else [("", "")]:
        if heading in fresh:
            parts.append(fresh[heading])
            used.add(heading)
        elif heading:
            parts.append(chunk if chunk.endswith("\n") else chunk + "\n")
    parts += [chunk for heading, chunk in _sections(new) if heading not in used]
    return "".join(parts)


if __name__ == "__main__":
    main()
