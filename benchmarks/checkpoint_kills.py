"""SIGKILL a process that saves and prunes training checkpoints, at random moments; count broken ones.

    .venv/bin/python benchmarks/checkpoint_kills.py [--kills 24] [--mb 4] [--seed 0]

A child process runs ``navol.train.run_checkpoints.CheckpointManager`` (keep 2) in a loop,
writing checkpoints shaped like the real ones (``model.safetensors`` of ``--mb`` MB,
``config.json``, ``training_state/state.json``), so every moment of a save (write, flush, rename)
and of a prune (rename aside, delete) is hit by some kill. After each kill the parent checks that
every ``iter-*`` directory is whole (every file present with its full size), then opens a new
manager on the folder (as a resumed run does) and checks that the hidden leftovers are gone.
Prints the number of kills, of broken ``iter-*`` directories and of leftovers not cleaned.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = """
import sys
from pathlib import Path
from navol.train.run_checkpoints import CheckpointManager
root, size = Path(sys.argv[1]), int(sys.argv[2])
m = CheckpointManager(root, keep=2)
it = max([m.iteration_of(p) for _, p in m.list()] or [0])
payload = b"w" * size
print("ready", flush=True)

def write(path):
    (path / "training_state").mkdir(parents=True)
    (path / "model.safetensors").write_bytes(payload)
    (path / "config.json").write_text('{"schema_version": 3}')
    (path / "training_state" / "state.json").write_text('{"iteration": %d}' % it)

while True:
    it += 1
    m.save(it, write)
"""


def whole(ck: Path, size: int) -> bool:
    files = {ck / "model.safetensors": size, ck / "config.json": None, ck / "training_state" / "state.json": None}
    return all(p.is_file() and (n is None or p.stat().st_size == n) for p, n in files.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=24)
    ap.add_argument("--mb", type=float, default=4.0, help="size of each checkpoint's weights file [MB]")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    from navol.train.run_checkpoints import CheckpointManager

    rng = np.random.default_rng(args.seed)
    size = int(args.mb * 1e6)
    broken = leftovers = saved = 0
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "checkpoints"
        for k in range(args.kills):
            proc = subprocess.Popen([sys.executable, "-c", CHILD, str(root), str(size)], stdout=subprocess.PIPE)
            proc.stdout.readline()  # imported; from here it saves and prunes back to back
            time.sleep(float(rng.uniform(0.02, 0.8)))
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            cks = [p for p in root.iterdir() if p.name.startswith("iter-")] if root.is_dir() else []
            bad = [p.name for p in cks if not whole(p, size)]
            broken += len(bad)
            saved = max([int(p.name.split("-")[1]) for p in cks] or [saved])
            CheckpointManager(root, keep=2)  # what a resumed run does first
            left = [p.name for p in root.iterdir() if p.name.startswith(".")] if root.is_dir() else []
            leftovers += len(left)
            print(f"kill {k + 1:>2}: {len(cks)} iter-* dirs ({', '.join(sorted(p.name for p in cks))}), "
                  f"broken {bad or 0}, leftovers after restart {left or 0}")
    print(f"{args.kills} kills while saving and pruning ({saved} checkpoints written in all): "
          f"{broken} broken iter-* directories, {leftovers} leftovers not cleaned at restart")
    return 0 if broken == leftovers == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
