"""The thesis's comparisons, reproduced in the simulation (``pgm-snake reproduce NAME``).

Each experiment runs its settings over seeds, writes ``NAME.md`` (our figures beside the
thesis's, with the number of seeds), ``NAME.json`` (every run) and ``NAME.png`` under
``docs/results/``. What the numbers mean, and where ours disagree with the thesis's and why, is
discussed in ``docs/results/README.md``.

- ``table-4.2``: BF (2000 samples), PFC (1000), CenBC (300), DecBC (300) on peg-array: gait
  cycles and unexpected collisions (BSC, a Q-learning controller, is left out);
- ``table-5.1``: DisBC (90) against CenBC (300) and CenBC (90): time, cycles, collisions;
- ``fig-8.2``: collisions against the number of samples, 200 to 600, for CenBC, DecBC, DisBC in
  the corridor;
- ``fig-3.4``: RMSE of the head path against the reference path, CenBC against SCC, ten starts
  in the random scene.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.densities import check_density_params
from pgm_snake.controllers.bayesian import BAYESIAN
from pgm_snake.experiments import RunSpec, format_table, run_many, summarise
from pgm_snake.files import write_figure_atomic, write_text_atomic
from pgm_snake.runs import check_output_folder, safe_name

__all__ = ["EXPERIMENTS", "Experiment", "reproduce"]


@dataclass(frozen=True)
class Experiment:
    title: str
    scene: str
    settings: tuple[tuple[str, str, int | None], ...]  # (label, controller, particles)
    seeds: int
    thesis: str  # the thesis's table, as Markdown
    plot: Callable[[list[dict[str, Any]], list[dict[str, Any]], Any], None] | None = None
    by: str = "setting"


def _bar_plot(metric: str, ylabel: str):
    def plot(runs, rows, ax):
        labels = [r["setting"] for r in rows]
        means = [r[metric]["mean"] for r in rows]
        err = [0 if math.isnan(r[metric]["ci95"]) else r[metric]["ci95"] for r in rows]
        ax.bar(labels, means, yerr=err, capsize=4, color="#7a9cc6")
        for i, label in enumerate(labels):
            ys = [r[metric] for r in runs if r["setting"] == label and r[metric] is not None]
            ax.plot(np.full(len(ys), i) + np.linspace(-0.15, 0.15, len(ys)), ys, "k.", ms=4)
        ax.set_ylabel(ylabel)
    return plot


def _particles_plot(runs, rows, ax):
    for controller, colour in (("cenbc", "C0"), ("decbc", "C1"), ("disbc", "C2")):
        sel = [r for r in rows if r["setting"].startswith(controller)]
        ns = [int(r["setting"].split("-")[1]) for r in sel]
        m = [r["unexpected_collisions"]["mean"] for r in sel]
        e = [0 if math.isnan(r["unexpected_collisions"]["ci95"]) else r["unexpected_collisions"]["ci95"] for r in sel]
        ax.errorbar(ns, m, yerr=e, marker="o", capsize=3, color=colour, label=controller)
    ax.set_xlabel("number of samples")
    ax.set_ylabel("unexpected collisions")
    ax.legend()


def _rmse_plot(runs, rows, ax):
    for controller, colour in (("scc", "C0"), ("cenbc", "C3")):
        rs = sorted((r for r in runs if r["setting"] == controller), key=lambda r: r["seed"])
        ax.plot([r["seed"] + 1 for r in rs], [r["rmse_to_reference"] for r in rs], marker="o", color=colour, label=controller)
    ax.set_xlabel("test (start)")
    ax.set_ylabel("RMSE to the reference path (m)")
    ax.legend()


EXPERIMENTS: dict[str, Experiment] = {
    "table-4.2": Experiment(
        "Table 4.2: BF, PFC, CenBC, DecBC on peg-array", "peg-array",
        (("bf", "bf", 2000), ("pfc", "pfc", 1000), ("cenbc", "cenbc", 300), ("decbc", "decbc", 300)), 20,
        "| method | samples | cycles | unexpected collisions |\n|---|---|---|---|\n| BF | 2000 | 53 | 18 |\n"
        "| PFC | 1000 | 37 | 16 |\n| BSC | 300 | 33 | 14 |\n| CenBC | 300 | 31 | 8 |\n| DecBC | 300 | 27 | 3 |",
        _bar_plot("unexpected_collisions", "unexpected collisions")),
    "table-5.1": Experiment(
        "Table 5.1: DisBC (90 samples) against CenBC (300 and 90)", "peg-array",
        (("disbc-90", "disbc", 90), ("cenbc-300", "cenbc", 300), ("cenbc-90", "cenbc", 90)), 6,
        "| method | time (s) | samples | cycles | unexpected collisions |\n|---|---|---|---|---|\n"
        "| DisBC | 17.11 | 90 | 31 | 3.6 |\n| CenBC | 51.41 | 300 | 33 | 3.8 |\n| CenBC | 19.06 | 90 | 46 | 18.8 |",
        _bar_plot("compute_ms_mean", "compute per control step (ms)")),
    "fig-8.2": Experiment(
        "Fig. 8.2: collisions against the number of samples (corridor)", "corridor",
        tuple((f"{c}-{n}", c, n) for c in ("cenbc", "decbc", "disbc") for n in (200, 300, 400, 500, 600)), 5,
        "Fig. 8.2 (a plot): CenBC collision-free with many samples and much worse with few; DisBC and DecBC "
        "less sensitive to the number of samples.",
        _particles_plot),
    "fig-3.4": Experiment(
        "Fig. 3.4: RMSE against the reference path, CenBC against SCC (ten starts, random scene)", "random",
        (("scc", "scc", None), ("cenbc", "cenbc", 500)), 10,
        "Fig. 3.4 (a plot): CenBC's RMSE lower and steadier than SCC's over ten tests; Table 3.1 used 500 samples.",
        _rmse_plot),
}


def _discussion_link(folder: Path) -> str:
    """The sentence pointing at the discussion of the results: a link when ``folder`` holds it
    (``docs/results/README.md``), otherwise where it lives in the repository."""
    if (folder / "README.md").is_file():
        return "See [README.md](README.md) for how these compare and why."
    return "How these compare with the thesis and why is discussed in `docs/results/README.md` of the pgm-snake repository."


def reproduce(name: str, out: str | Path = "docs/results", seeds: int | None = None, seconds: float | None = None,
              jobs: int = 1, progress: bool = True, store: str | Path | None = None, engine: str = "local",
              densities: str | None = None, params: dict[str, float] | None = None) -> list[Path]:
    """Run experiment ``name``; returns the paths written (the Markdown first). With ``densities``
    (a learned density set: ``"thesis"`` or a folder), the Bayesian controllers run with it and the
    files are ``NAME-densities-SET.*``. With ``params`` (density parameters, e.g. ``{"weight_r":
    10}``) every controller runs with them and the files are ``NAME-PARAMVALUE.*``
    (``fig-8.2-weight_r10.md``).

    Each finished run is kept in ``store`` (default ``runs/reproduce-NAME``) as it completes; run
    again after an interrupt, the experiment resumes from them (:func:`~pgm_snake.experiments.run_many`).
    """
    if name not in EXPERIMENTS:
        raise KeyError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    params = check_density_params(params)  # a clear error for an unknown name or a bad value, before any run
    folder = check_output_folder(out)
    exp = EXPERIMENTS[name]
    stem = name if densities is None else safe_name(name, "densities", Path(str(densities)).name)
    if params:  # the values are checked numbers and the names the densities' own: safe in a file name
        stem = "-".join([stem, *(f"{k}{v:g}" for k, v in sorted(params.items()))])
    store = check_output_folder(store if store is not None else Path("runs") / f"reproduce-{stem}", "the runs folder")
    n_seeds = seeds or exp.seeds
    specs, labels = [], []
    for label, controller, particles in exp.settings:
        learned = {"densities": str(densities)} if densities is not None and controller in BAYESIAN else {}
        for seed in range(n_seeds):
            specs.append(RunSpec(controller, exp.scene, "acm-r5", seed, seconds, particles, params=dict(params), settings=learned))
            labels.append(label)
    runs = run_many(specs, jobs=jobs, progress=progress, store=store, engine=engine)
    for spec, label, r in zip(specs, labels, runs, strict=True):
        r.update(setting=label, controller=spec.controller, seed=spec.seed, particles=spec.particles)
    rows = summarise(runs, by="setting")
    with_set = ("" if densities is None else f" --densities {densities}") + "".join(f" --param {k}={v:g}" for k, v in sorted(params.items()))
    md = [f"# {exp.title}" + ("" if densities is None else f", learned densities `{densities}`")
          + "".join(f", `{k} = {v:g}`" for k, v in sorted(params.items())), "",
          f"Generated by `pgm-snake reproduce {name}{with_set}`: ACM-R5 in the `{exp.scene}` scene, {n_seeds} seeds per setting "
          f"(seeds 0..{n_seeds - 1}), mean ± 95 % confidence interval (success: Wilson). Collisions are contact onsets "
          "with obstacles and walls (contacts with the same object less than 0.25 s apart are one); cycles are gait "
          "periods until the target (or the time limit); compute is the controller's time per 10 ms control step on "
          "one core.", "", "## Ours", "", format_table(rows, by="setting"), "", "## The thesis's", "", exp.thesis, "",
          _discussion_link(folder) + f" Figure: [{stem}.png]({stem}.png).", ""]
    paths = [write_text_atomic(folder / f"{stem}.md", "\n".join(md))]
    paths.append(write_text_atomic(folder / f"{stem}.json", json.dumps({"experiment": name, "seeds": n_seeds, "densities": densities, "params": params,
                                                                        "summary": rows,
                                                                        "runs": runs}, indent=1)))
    if exp.plot is not None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4))
        exp.plot(runs, rows, ax)
        ax.set_title(exp.title, fontsize=9)
        paths.append(write_figure_atomic(folder / f"{stem}.png", fig, tight=True))
    return paths



