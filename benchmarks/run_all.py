"""Run every benchmark and write docs/performance.md (tables and the machine they came from)."""

from __future__ import annotations

import sys
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_episodes  # noqa: E402
import bench_law  # noqa: E402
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
        "## Not measured yet\n",
        "Large swarms (N = 10,000 to 100,000 agents, M = 100 to 1,000 obstacles) and ORCA "
        "against `pyrvo` are not benchmarked yet. Sensing, the laws and the ORCA neighbour "
        "search are dense in N x M and N x N; they need spatial indexing first (issue 5).\n",
    ]
    out = Path(__file__).resolve().parents[1] / "docs" / "performance.md"
    text = "\n".join(parts)
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
