"""The two short real runs the analysis test modules analyse, and the analyzer as a process.

planar_af / multi_preview (imaginary manipulators, snapshots, (q1, q2) map of the planar arm) and
pa10_curve / predictive2 (predictions, the PA10's (q1, q2) view) are recorded with
``avoidman-launch`` inside a private network namespace, once per session (``analysis_recorded``
in conftest.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from netns import PrivateNetwork

from avoidman_ros.bag.recover import recover_bag
from avoidman_ros.cli.launch import command_line

REPOSITORY = Path(__file__).resolve().parents[1]
CASES = {
    "planar": ("planar_af", "multi_preview"),
    "pa10": ("pa10_curve", "predictive2"),
}
DURATION_S = 3


def analyze(
    *arguments: str, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``python -m avoidman_ros.cli.analyze ARGUMENTS`` from the repository, output captured."""
    return subprocess.run(
        [sys.executable, "-m", "avoidman_ros.cli.analyze", *arguments],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPOSITORY,
        env=env,
    )


def record_runs(directory: Path) -> dict[str, dict]:
    """Both runs launched at once (2 cores), each a bag plus the launcher's --json summary."""
    with PrivateNetwork() as network:
        processes = {}
        for key, (scenario, mode) in CASES.items():
            command = command_line(
                scenario,
                mode,
                1,
                directory / f"{key}.mcap",
                directory / f"{key}.json",
                300.0,
                "--set",
                f"simulation.duration_s={DURATION_S}",
            )
            processes[key] = network.popen(
                command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
        for key, process in processes.items():
            _, stderr = process.communicate(timeout=400)
            assert process.returncode == 0, stderr[-2000:]
    return {
        key: {
            "bag": directory / f"{key}.mcap",
            "summary": json.loads((directory / f"{key}.json").read_text()),
        }
        for key in CASES
    }


def cut_in_the_last_chunk(source: Path, target: Path) -> None:
    """A crashed recorder: the file ends halfway through its last chunk (no summary, no footer)."""
    # The short run's bag is one or two chunks (512 KiB, or closed by the recorder's 5 s flush,
    # which may fall before the first step): the same messages as a recorder closing 64 KiB chunks.
    rechunked = target.with_name("rechunked.mcap")
    recover_bag(source, rechunked, chunk_size=64 * 1024)
    source = rechunked
    with open(source, "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    last = max(chunks, key=lambda chunk: chunk.chunk_start_offset)
    assert len(chunks) >= 2
    data = source.read_bytes()
    target.write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
