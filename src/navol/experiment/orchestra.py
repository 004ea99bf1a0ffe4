"""The experiment as a whole: which stages a request means, in which order, and its report.

``Experiment(cfg).run("all")`` runs every unfinished stage: the held-out diagnostics set, the O
priors, both online rules at every seed, the rule selection (training-pool validation at the
first seed), B and S, the ablations of the chosen rule, then every evaluation. ``run(ARM)`` runs
one arm's stages at every seed, with what they need; ``run("eval")`` the evaluations of what is
trained.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from navol.errors import ConfigError
from navol.experiment.plan import ExperimentConfig, arm_of, build_stages
from navol.experiment.runner import StageRunner
from navol.experiment.selection import choose_rule

logger = logging.getLogger(__name__)

__all__ = ["Experiment", "with_needs"]

#: the order in which `all` works through the arms (training first, evaluations last)
ORDER = ("heldout", "O", "N-latest", "N-replay", "select", "B", "S")


class Experiment:
    """Stages of one experiment configuration, run by a :class:`StageRunner`."""

    def __init__(self, cfg: ExperimentConfig, jobs: int = 1, dry: bool = False, echo=print, execute=None):
        self.cfg, self.jobs, self.dry, self.echo, self.execute = cfg, jobs, dry, echo, execute

    @property
    def main_rule(self) -> str | None:
        """The online rule chosen by stage ``select`` (None until it has run)."""
        sel = Path(self.cfg.results) / "select"
        if not (sel / "DONE").is_file():
            return None
        return choose_rule(json.loads((sel / "validation.json").read_text())["results"])

    def stages(self):
        return build_stages(self.cfg, self.main_rule, self.jobs)

    def runner(self) -> StageRunner:
        return StageRunner(self.stages(), self.cfg.results, self.cfg.work, self.dry, self.execute, self.echo)

    def resolve(self, request: str) -> list[str]:
        """Stage names meant by ``request`` (with the stages they need), in a runnable order.

        ``request`` may list several comma-separated requests (``N-replay/seed-0,eval:O/seed-2``),
        which then share one runner and its ``--jobs`` cores."""
        if "," in request:
            names: list[str] = []
            for part in request.split(","):
                names += [n for n in self.resolve(part.strip()) if n not in names]
            return names
        stages = self.stages()
        if request == "all":
            names = [n for a in ORDER for n in stages if arm_of(n) == a]
            names += [n for n in stages if n not in names and not n.startswith("eval:")]
            names += [n for n in stages if n.startswith("eval:")]
        elif request == "eval":
            names = [n for n in stages if n.startswith("eval:")]
            runner = self.runner()
            names = [n for n in names if all(runner.done(d) for d in stages[n].needs)]
        elif request in stages:
            names = [request]
        else:
            names = [n for n in stages if arm_of(n) == request]
            if not names:
                arms = sorted({arm_of(n) for n in stages if not n.startswith("eval:")})
                hint = "" if self.main_rule else " (ablations appear once stage 'select' has chosen the rule)"
                raise ConfigError(f"--stage: unknown stage or arm {request!r}; arms: {', '.join(arms)}, or all, "
                                  f"eval, report{hint}")
        return with_needs(names, stages)

    def run(self, request: str) -> None:
        names = self.resolve(request)
        if request == "all" and not self.dry:  # the ablations exist only once the rule is chosen: two passes
            before = [n for n in names if n in ("heldout", "select") or arm_of(n) in ORDER[:4]]
            self.runner().run(before, self.jobs)
            names = self.resolve(request)
        self.runner().run(names, self.jobs)

    def report(self, docs: str | Path) -> Path:
        from navol.experiment.report import write_report
        return write_report(self.cfg, self.stages(), self.main_rule, Path(docs))


def with_needs(names: list[str], stages: dict) -> list[str]:
    """``names`` with every stage they need (transitively) before them, each once."""
    out: list[str] = []

    def add(n):
        for d in stages[n].needs:
            if d not in out:
                add(d)
        if n not in out:
            out.append(n)
    for n in names:
        add(n)
    return out
