"""Running an experiment's stages: resumable, accounted, one or two at a time.

A stage is finished when ``<results>/<stage>/DONE`` exists; a finished stage is skipped. Inside a
stage, a step is finished when its record ``steps/<step>.json`` exists (:mod:`.ledger`). A killed
stage starts again at its first unfinished step: a partial dataset is collected again (collection
is deterministic from its seed), a training run continues from its newest checkpoint with the
time it already trained counted against its limit. Datasets and run directories live under the
work directory and are not committed; a dataset that a later stage reads and that a fresh clone
lacks is regenerated, bit-identically, from its producing step (without charging it again). While a
training step runs, its newest checkpoint is copied to ``<results>/<stage>/resume/`` (:mod:`.carry`):
committed, it lets a fresh clone continue the run instead of starting it over.

Commands run as ``python -m navol.cli ...`` subprocesses, their output in ``<work>/logs/<stage>/<step>.log``.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Callable

from navol.atomic import write_atomic
from navol.errors import ConfigError, NavolError
from navol.experiment.carry import CARRY, restore_carry, save_carry
from navol.experiment.ledger import (HEARTBEAT_S, finished_seconds, has_attempts, log_attempt,
                                     stage_charged_minutes, step_record, unfinished_charge, unfinished_seconds,
                                     write_step_record)
from navol.experiment.plan import Stage, Step, stage_dir

logger = logging.getLogger(__name__)

__all__ = ["StageRunner", "DRIVER", "StageFailed"]

#: how a step's command is started: this interpreter running the navol CLI
DRIVER = (sys.executable, "-m", "navol.cli")


class StageFailed(NavolError):
    """A step's command exited with an error (its log names the cause)."""


class StageRunner:
    """Runs stages of one experiment.

    stages: every stage by name (``plan.build_stages``); results / work: the committed and the
    scratch roots; dry: print the commands only; execute(argv, log, on_start) -> (rc, wall_s, cpu_s)
    runs a command, calling ``on_start(pid)`` once its process runs (tests pass a fake).
    """

    def __init__(self, stages: dict[str, Stage], results: str | Path, work: str | Path, dry: bool = False,
                 execute: Callable[[list[str], Path, Callable[[int], None]], tuple[int, float, float]] | None = None,
                 echo: Callable[[str], None] = print):
        self.stages, self.results, self.work = stages, Path(results), Path(work)
        self.dry, self.execute, self.echo = dry, execute or run_command, echo
        self._lock = threading.Lock()
        self._regen_locks: dict[str, threading.Lock] = {}  # one per dataset: two stages needing it regenerate it once
        self.producers = {st.out: (s, st) for s in stages.values() for st in s.steps if st.kind == "collect"}

    # -- state ---------------------------------------------------------------------------------
    def stage_dir(self, name: str) -> Path:
        """:func:`navol.experiment.plan.stage_dir` under this runner's results."""
        return stage_dir(self.results, name)

    def done(self, name: str) -> bool:
        return (self.stage_dir(name) / "DONE").is_file()

    def charged(self, name: str) -> float:
        """Core-minutes charged to stage ``name`` so far."""
        return stage_charged_minutes(self.stage_dir(name))

    def budget(self, stage: Stage) -> float:
        """The stage's budget in core-minutes: its own plus what its ``charged_from`` stages cost."""
        return stage.budget_min + sum(self.charged(c) for c in stage.charged_from)

    # -- running -------------------------------------------------------------------------------
    def run(self, names: list[str], jobs: int = 1) -> None:
        """Run ``names`` (and nothing else): up to ``jobs`` at once, each after the stages it needs."""
        pending = [n for n in names if not self.done(n)]
        for n in names:
            if self.done(n):
                self.echo(f"[{n}] done already ({self.stage_dir(n) / 'DONE'})")
        if self.dry:
            for n in pending:  # callers pass stages after what they need (Experiment.resolve)
                self.run_stage(self.stages[n])
            return
        running: dict = {}
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            while pending or running:
                ready = [n for n in pending if all(self.done(d) for d in self.stages[n].needs)]
                while ready and len(running) < jobs:
                    if running and (self._wide(ready[0]) or any(self._wide(r) for r in running.values())):
                        break
                    n = ready.pop(0)
                    pending.remove(n)
                    running[pool.submit(self.run_stage, self.stages[n])] = n
                if not running:
                    missing = {n: [d for d in self.stages[n].needs if not self.done(d)] for n in pending}
                    raise ConfigError(f"stages cannot start, what they need is not done: {missing}")
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for f in finished:
                    running.pop(f)
                    f.result()  # a failure stops the run (other running stages finish first)

    def _wide(self, name: str) -> bool:
        """True when a step of stage ``name`` uses more than one core (it runs alone)."""
        return max(st.cores for st in self.stages[name].steps) > 1

    def run_stage(self, stage: Stage) -> None:
        """Run the unfinished steps of ``stage``, then write its artifacts and DONE."""
        if stage.snapshot and not self.dry:
            self._keep_snapshot(stage)
        for step in stage.steps:
            self._run_step(stage, step)
        if self.dry:
            return
        self._finish(stage)
        self.echo(f"[{stage.name}] done: {self.charged(stage.name):.1f} core-minutes")

    def _command(self, stage: Stage, step: Step) -> list[str]:
        argv = list(step.argv)
        out = Path(step.out)
        if step.kind in ("offline", "online") and any((out / "checkpoints").glob("iter-*")):
            return ["train", step.kind, "--resume", str(out), "--no-progress"]  # limits are in its config
        if step.budget_rest:
            rest = self.budget(stage) - self.charged(stage.name)
            if rest <= 0:
                raise ConfigError(f"{stage.name}: its budget of {self.budget(stage):.1f} core-minutes is spent "
                                  f"before step {step.name!r}")
            argv += ["--time-limit-min", f"{rest:.2f}"]
        return argv

    def _run_step(self, stage: Stage, step: Step) -> None:
        sdir = self.stage_dir(stage.name)
        if step_record(sdir, step.name) is not None:
            return
        if not self.dry:
            self._ensure_inputs(step)
        out = Path(step.out)
        trains = step.kind in ("offline", "online")
        if trains and not self.dry and restore_carry(sdir / CARRY, out):  # a fresh clone: the committed copy
            self.echo(f"[{stage.name}] continuing {out} from the copy in {sdir / CARRY}")
        if not self.dry and self._clear_partial(step, out) and has_attempts(sdir, step.name):
            log_attempt(sdir, step.name, "abandon")  # earlier attempts' work is gone: lost, not charged
        argv = self._command(stage, step)
        self.echo(f"[{stage.name}] navol {' '.join(argv)}")
        if self.dry:
            return
        log = self.work / "logs" / stage.name / f"{step.name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        log_attempt(sdir, step.name, "start")
        stop, pids = threading.Event(), []
        keep = (lambda: save_carry(out, sdir / CARRY)) if trains else (lambda: False)
        beat = threading.Thread(target=_heartbeat, args=(sdir, step.name, stop, pids, keep), daemon=True)
        beat.start()
        try:
            rc, wall, cpu = self.execute(argv, log, pids.append)
        finally:
            stop.set()
            beat.join()
        log_attempt(sdir, step.name, "end", rc=rc, wall_s=wall, cpu_s=cpu)
        if rc != 0:
            raise StageFailed(f"{stage.name}: step {step.name!r} failed (exit {rc}); see {log}")
        fw, fc = finished_seconds(sdir, step.name)
        kept_wall, _ = unfinished_seconds(sdir, step.name)
        kept, lost = unfinished_charge(sdir, step.name)
        extra = {k: round(v, 1) for k, v in (("killed_attempt_s", kept), ("killed_attempt_wall_s", kept_wall),
                                             ("lost_s", lost)) if v}
        write_step_record(sdir, step.name, list(step.argv), step.cores, fw + kept_wall, fc, extra or None)

    def _clear_partial(self, step: Step, out: Path) -> bool:
        """Remove what a killed step left that cannot be continued; True when the step starts over."""
        if step.kind in ("offline", "online") and any((out / "checkpoints").glob("iter-*")):
            return False  # resumed
        if step.kind == "eval":
            return True  # `navol bench eval` rewrites its records; the step's own DONE/steps stay
        if out.is_file():
            out.unlink()
        elif out.exists():  # a dataset without a record (finished or not: collection is deterministic),
            shutil.rmtree(out)  # or a run without a checkpoint
        return True

    def _ensure_inputs(self, step: Step) -> None:
        """Regenerate datasets ``step`` reads that are missing here (a fresh clone), uncharged."""
        for arg in step.argv:
            if arg in self.producers and arg != step.out:
                with self._lock:
                    lock = self._regen_locks.setdefault(arg, threading.Lock())
                with lock:  # another stage may be regenerating it right now: wait, then see whether it is there
                    self._regenerate(step, arg)

    def _regenerate(self, step: Step, arg: str) -> None:
        """Regenerate dataset ``arg`` from its producing step unless its manifest is there."""
        if (Path(arg) / "manifest.json").is_file():
            return
        src_stage, src = self.producers[arg]
        if not self.done(src_stage.name) and step_record(self.stage_dir(src_stage.name), src.name) is None:
            raise ConfigError(f"{arg}: needed by step {step.name!r} but its stage {src_stage.name} "
                              "has not collected it yet")
        self.echo(f"[{src_stage.name}] regenerating {arg} (not committed; deterministic from its seed)")
        if self.dry:
            return
        if Path(arg).exists():
            shutil.rmtree(arg)
        log = self.work / "logs" / src_stage.name / f"{src.name}.regen.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        rc, _, _ = self.execute(list(src.argv), log, lambda pid: None)
        if rc != 0:
            raise StageFailed(f"regenerating {arg} failed (exit {rc}); see {log}")

    def _finish(self, stage: Stage) -> None:
        sdir = self.stage_dir(stage.name)
        commands = [step_record(sdir, st.name)["command"] for st in stage.steps]
        done = {"stage": stage.name, "arm": stage.arm, "seed": stage.seed, "commands": commands,
                "core_minutes": round(self.charged(stage.name), 2), "budget_core_minutes": round(self.budget(stage), 2),
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        if stage.checkpoint_from:
            step = next(st for st in stage.steps if st.name == stage.checkpoint_from)
            done.update(self._keep_checkpoints(stage, Path(step.out), sdir))
            self._settle_carry(stage, Path(step.out), sdir / CARRY)
        if stage.snapshot:
            done["snapshot"] = self._snapshot_source(stage).name
            shutil.rmtree(self.stage_dir(stage.needs[0]) / CARRY, ignore_errors=True)  # the snapshot was its use
        if stage.name.startswith("eval:"):
            trained = sdir.parent  # evaluated: its learning-curve checkpoints are not needed any more, nor its
            for p in (trained / "curve",) + (() if stage.commit_checkpoint else (trained / "checkpoint",)):
                if p.exists():  # final one unless a later stage needs it (the O priors, N at the first seed)
                    shutil.rmtree(p)
        (sdir / "command.txt").write_text("\n".join(commands) + "\n")
        write_atomic(sdir / "DONE", json.dumps(done, indent=2) + "\n")

    def _keep_checkpoints(self, stage: Stage, run: Path, sdir: Path) -> dict:
        """Copy the run's final checkpoint (and the learning-curve ones) into the stage's results,
        without optimizer state, with its metrics and config; returns facts for DONE."""
        cks = sorted((run / "checkpoints").glob("iter-*"))
        if not cks:
            raise StageFailed(f"{stage.name}: {run} wrote no checkpoint")
        _copy_checkpoint(cks[-1], sdir / "checkpoint")
        for name, target in (("metrics.jsonl", "metrics.jsonl"), ("config.json", "run_config.json")):
            if (run / name).is_file():
                shutil.copy(run / name, sdir / target)
        secs = [_train_seconds(c) for c in cks]
        facts = {"checkpoint": cks[-1].name, "train_seconds": round(secs[-1], 1), "curve": []}
        for i, frac in enumerate(stage.curve):
            j = min(range(len(cks)), key=lambda j: abs(secs[j] - frac * secs[-1]))
            _copy_checkpoint(cks[j], sdir / "curve" / f"c{i + 1}")
            facts["curve"].append({"name": f"c{i + 1}", "checkpoint": cks[j].name, "fraction": round(frac, 3),
                                   "train_seconds": round(secs[j], 1)})
        return facts

    def _settle_carry(self, stage: Stage, run: Path, carry: Path) -> None:
        """A finished training stage's copy: removed, unless a snapshot evaluation of it is still to run; then
        it keeps the run's last two checkpoints without optimizer state (what that evaluation reads)."""
        if not any(st.snapshot and st.needs[:1] == (stage.name,) and not self.done(n) for n, st in self.stages.items()):
            shutil.rmtree(carry, ignore_errors=True)
            return
        save_carry(run, carry)
        for state in carry.glob("checkpoints/iter-*/training_state"):
            shutil.rmtree(state)

    def _snapshot_source(self, stage: Stage) -> Path:
        """The checkpoint a snapshot evaluation evaluates: ``stage.snapshot`` before the final one in the run
        directory of the training stage it needs (StageFailed when that directory no longer holds it)."""
        trained = self.stages[stage.needs[0]]
        run = Path(next(st for st in trained.steps if st.name == trained.checkpoint_from).out)
        cks = sorted((run / "checkpoints").glob("iter-*"))
        if not cks:  # a fresh clone: the run's copy kept for this evaluation (:meth:`_settle_carry`)
            cks = sorted((self.stage_dir(trained.name) / CARRY / "checkpoints").glob("iter-*"))
        final = json.loads((self.stage_dir(trained.name) / "DONE").read_text()).get("checkpoint")
        if len(cks) <= stage.snapshot or cks[-1].name != final:
            raise StageFailed(f"{stage.name}: {run}/checkpoints must hold {trained.name}'s final checkpoint {final} "
                              f"and the {stage.snapshot} before it (it holds {[c.name for c in cks]}); the run "
                              f"directory is scratch: train the stage again (remove "
                              f"{self.stage_dir(trained.name) / 'DONE'}; its command is in command.txt there)")
        return cks[-1 - stage.snapshot]

    def _keep_snapshot(self, stage: Stage) -> None:
        """Copy the snapshot a snapshot evaluation reads to ``<its stage>/checkpoint`` (model and config)."""
        _copy_checkpoint(self._snapshot_source(stage), self.stage_dir(stage.name).parent / "checkpoint")

def _copy_checkpoint(src: Path, dst: Path) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("training_state"))


def _train_seconds(ck: Path) -> float:
    """Training seconds of the run when ``ck`` was written (its training state's count)."""
    state = ck / "training_state" / "state.json"
    if not state.is_file():
        return 0.0
    return float(json.loads(state.read_text()).get("extra", {}).get("train_seconds", 0.0))


def _heartbeat(stage_dir: Path, step: str, stop: threading.Event, pids: list[int],
               keep: Callable[[], bool] = lambda: False) -> None:
    """A 'beat' line every HEARTBEAT_S seconds, with the CPU seconds of the command's process tree;
    then ``keep()`` (a training step's copy of its newest checkpoint, :mod:`.carry`)."""
    while not stop.wait(HEARTBEAT_S):
        cpu = process_tree_cpu_s(pids[0]) if pids else None
        log_attempt(stage_dir, step, "beat", **({"cpu_s": round(cpu, 1)} if cpu is not None else {}))
        try:
            keep()
        except OSError as e:  # a full disk, say: the run goes on, only its copy is not refreshed
            logger.warning("%s: could not copy the run's newest checkpoint: %s", stage_dir, e)


def process_tree_cpu_s(pid: int) -> float | None:
    """CPU seconds (user + system, every thread) used so far by process ``pid`` and its descendants:
    the live ones, and the reaped ones through their parents' counts. From Linux's /proc; None
    where ``pid`` is not readable there (gone, or another OS)."""
    tree: dict[int, list[int]] = {}
    cpu: dict[int, int] = {}
    proc = Path("/proc")
    if not (proc / str(pid) / "stat").is_file():
        return None
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            text = (d / "stat").read_text()
        except OSError:  # ended meanwhile
            continue
        fields = text[text.rindex(")") + 2:].split()  # from field 3 (state) on
        tree.setdefault(int(fields[1]), []).append(int(d.name))
        cpu[int(d.name)] = sum(int(x) for x in fields[11:15])  # utime stime cutime cstime [ticks]
    if pid not in cpu:
        return None
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += cpu.get(p, 0)
        todo.extend(tree.get(p, ()))
    return total / os.sysconf("SC_CLK_TCK")


def run_command(argv: list[str], log: Path, on_start: Callable[[int], None] = lambda pid: None
                ) -> tuple[int, float, float]:
    """Run ``navol ARGV`` as a subprocess, output appended to ``log``; (exit code, wall s, CPU s).
    ``on_start(pid)`` is called once the process runs (the heartbeat reads its CPU time)."""
    t0 = time.time()
    with open(log, "a") as fh:
        fh.write(f"$ navol {' '.join(argv)}\n")
        fh.flush()
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        proc = subprocess.Popen([*DRIVER, *argv], stdout=fh, stderr=subprocess.STDOUT, env=env)
        on_start(proc.pid)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, time.time() - t0, usage.ru_utime + usage.ru_stime
