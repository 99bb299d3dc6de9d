"""The steps shared by the benches that try a combination of settings against the defaults (issue 12).

A *table* maps a setting's name to ``(density parameters, controller settings, hidden)``.
``hidden`` names the setting whose runs with the obstacles hidden stand for it. Parts that
only act on obstacles (``weight_r``, ``sweep``) change nothing when the obstacles are hidden,
so the hidden runs are run without them. The steps: one controller's row at a setting, seeing
and hidden, kept in a run store; the rule that a candidate beats the defaults and each of its
parts; a reporting scene's pair of rows with the issue's acceptance; and Fig. 8.2's corridor
against ``fig-8.2.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from interaction_params import protocol_parser, seen_and_hidden, setting_header, setting_line, summary, write_report

from pgm_snake.experiments import RunSpec, run_many

#: name -> (density parameters, controller settings, the setting that stands for it with the obstacles hidden)
Table = dict[str, tuple[dict, dict, str]]
KEY = "setting"
FIG_8_2_SIZES = (200, 300, 400, 500, 600)


def spec_args(settings: dict) -> tuple[int | None, dict]:
    """A table's controller settings as a run's ``(particles, settings)``: a ``"particles"`` entry
    is the run's sample size (``RunSpec.particles``), not a controller setting.

    >>> spec_args({"particles": 300, "sweep": 4})
    (300, {'sweep': 4})
    """
    rest = dict(settings)
    return rest.pop("particles", None), rest


def slug(name: str) -> str:
    """A setting's name as part of a run store's folder name."""
    return name.replace(", ", "-").replace("=", "")


def row(controller: str, scene: str, robot: str, seeds: range, name: str, table: Table, work: Path, jobs: int,
        tag: str = "") -> dict:
    """One controller at setting ``name`` on ``scene``, seeing the obstacles and with them hidden."""
    params, settings, hidden = table[name]

    def specs(hide: bool) -> list[RunSpec]:
        p, s = (table[hidden][0], table[hidden][1]) if hide else (params, settings)
        n, s = spec_args(s)
        return [RunSpec(controller, scene, robot, seed=i, particles=n, params=dict(p), settings=s, hide_obstacles=hide) for i in seeds]

    stem = f"{controller}-{scene}{tag}"
    r = seen_and_hidden(controller, KEY, name, specs, (work / f"{stem}-{slug(name)}-seen", work / f"{stem}-{slug(hidden)}-hidden"),
                        jobs)
    print(scene, tag, setting_line(r, KEY), flush=True)
    return r


def qualifies(rows: dict[str, dict], candidate: str) -> bool:
    """The candidate's success seeing is at least the defaults' less 10 points, its seen / hidden
    ratio is below every other setting's, and its collisions seeing are no higher than the defaults'."""
    mine, base = rows[candidate], rows["defaults"]
    return (mine["success"] >= base["success"] - 0.1
            and all(mine["ratio"]["ratio"] < r["ratio"]["ratio"] for name, r in rows.items() if name != candidate)
            and mine["collisions"] <= base["collisions"])


def helps(mine: dict, base: dict) -> bool:
    """The rule for a setting on one training scene (``bench/weight_both_scenes.py``, step 2): success
    seeing at least the defaults' less 10 points, and the collisions seeing and the seen / hidden
    ratio both lower than the defaults'."""
    return (mine["success"] >= base["success"] - 0.1 and mine["collisions"] < base["collisions"]
            and mine["ratio"]["ratio"] < base["ratio"]["ratio"])


def scene_rows(controller: str, scene: str, robot: str, seeds: range, table: Table, candidate: str, work: Path, jobs: int,
               tag: str = "") -> list[dict]:
    """The defaults and the candidate on a reporting scene, the issue's acceptance on the latter
    (a ratio of at most 0.5, with the success no lower than the defaults')."""
    base, mine = (row(controller, scene, robot, seeds, s, table, work, jobs, tag) for s in ("defaults", candidate))
    mine["meets_acceptance"] = mine["ratio"]["ratio"] <= 0.5 and mine["success"] >= base["success"]
    return [base, mine]


def corridor(controller: str, table: Table, candidate: str, seeds: int, fig_8_2: Path, work: Path, jobs: int,
             beside: bool = False) -> dict:
    """Fig. 8.2's corridor with the candidate at every sample size, against ``fig-8.2.json``'s
    defaults; ``keeps``: every size's success within 10 points of the defaults' (None, with a
    ``note``, for a controller that Fig. 8.2 does not run; with ``beside``, that controller's
    defaults run beside the candidate at its default sample size instead)."""
    params, settings, _ = table[candidate]
    defaults = {r["setting"]: r for r in json.loads(fig_8_2.read_text())["summary"]}
    if not any(k.startswith(f"{controller}-") for k in defaults):
        if not beside:
            return {"sizes": [], "keeps": None, "note": f"Fig. 8.2 has no {controller} rows"}
        pair = [summary(run_many([RunSpec(controller, "corridor", "acm-r5", seed=s, particles=spec_args(table[name][1])[0],
                                          params=dict(table[name][0]), settings=spec_args(table[name][1])[1]) for s in range(seeds)],
                                 jobs=jobs, progress=False, store=work / f"{controller}-corridor-{slug(name)}"))
                for name in ("defaults", candidate)]
        size = {"particles": "default", "success": pair[1]["success"], "collisions": pair[1]["collisions"],
                "success_defaults": pair[0]["success"], "collisions_defaults": pair[0]["collisions"]}
        return {"sizes": [size], "keeps": size["success"] >= size["success_defaults"] - 0.1}
    sizes = []
    settings = spec_args(settings)[1]  # Fig. 8.2 sets the sample size itself
    for n in FIG_8_2_SIZES:
        got = run_many([RunSpec(controller, "corridor", "acm-r5", seed=s, particles=n, params=dict(params), settings=dict(settings))
                        for s in range(seeds)], jobs=jobs, progress=False, store=work / f"{controller}-corridor-{n}-{slug(candidate)}")
        base, s = defaults[f"{controller}-{n}"], summary(got)
        sizes.append({"particles": n, "success": s["success"], "collisions": s["collisions"],
                      "success_defaults": base["success"]["mean"], "collisions_defaults": base["unexpected_collisions"]["mean"]})
        print("corridor", controller, n, json.dumps(sizes[-1]), flush=True)
    return {"sizes": sizes, "keeps": all(z["success"] >= z["success_defaults"] - 0.1 for z in sizes)}


def corridor_lines(controller: str, got: dict, label: str) -> list[str]:
    """Markdown for :func:`corridor`'s result."""
    if got["keeps"] is None:
        return [f"## Fig. 8.2's corridor, {controller}, {label}", "", f"Not run: {got['note']}.", ""]
    return [f"## Fig. 8.2's corridor, {controller}, {label}", "",
            "| samples | success (defaults) | collisions (defaults) |", "|---|---|---|",
            *(f"| {z['particles']} | {z['success']:.0%} ({z['success_defaults']:.0%}) | {z['collisions']:.1f} "
              f"({z['collisions_defaults']:.1f}) |" for z in got["sizes"]), "",
            f"Every sample size's success within 10 points of the defaults': {'yes' if got['keeps'] else 'no'}.", ""]


def reporting(candidates: list[tuple[str, str]], scenes: tuple[tuple[str, str], ...], table: Table, seeds: int, work: Path,
              jobs: int, header: list[str], report: dict) -> list[str]:
    """The reporting scenes for each ``(controller, candidate setting)``: the defaults and the
    candidate on seeds ``0..seeds-1`` with the issue's acceptance, and where a row meets it the
    same rows on the held-out seeds ``seeds..2 seeds-1``. Fills ``report["scenes"]`` and
    ``report["confirm"]``; returns the Markdown."""
    lines: list[str] = []

    def verdicts(rows: list[dict]) -> str:
        return ", ".join(f"{r['controller']} with {r[KEY]} {'yes' if r['meets_acceptance'] else 'no'}"
                         for r in rows if r[KEY] != "defaults")

    for scene, robot in scenes:
        rows = [r for c, s in candidates for r in scene_rows(c, scene, robot, range(seeds), table, s, work, jobs)]
        if not rows:
            continue
        report.setdefault("scenes", {})[scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{seeds - 1})", "", *header, *(setting_line(r, KEY) for r in rows), "",
                  f"The issue's acceptance (a ratio of at most 0.5, the success no lower than the defaults'): {verdicts(rows)}.", ""]
        met = [(r["controller"], r[KEY]) for r in rows if r.get("meets_acceptance")]
        if met:
            held = range(seeds, 2 * seeds)
            rows = [r for c, s in met for r in scene_rows(c, scene, robot, held, table, s, work, jobs, tag=f"-seeds{held.start}")]
            report.setdefault("confirm", {})[scene] = rows
            lines += [f"### `{scene}`, held-out seeds {held.start}-{held.stop - 1}", "", *header,
                      *(setting_line(r, KEY) for r in rows), "", f"Confirmed: {verdicts(rows)}.", ""]
    return lines


#: the training scenes every candidate must help on, and the scenes the tables report
TRAINING = ("train-pegs", "train-array")
REPORTING = (("peg-array", "acm-r5"), ("random", "jaw-i"))


def one_candidate(controller: str, candidate: str, table: Table, seeds: range, reporting_seeds: int, work: Path, jobs: int,
                  fig_8_2: Path, tag: str = "") -> tuple[dict, list[str]]:
    """The one-candidate protocol of the later benches (``bench/pfc_balance.py``, ...): the defaults
    and ``candidate`` on both training scenes (ACM-R5, ``seeds``, ``tag`` in the run store's names),
    the rule :func:`helps` on both; if it passes, the reporting scenes (:func:`reporting`), the
    corridor (:func:`corridor`, the defaults beside where Fig. 8.2 has no rows), and the adoption
    rule: the corridor keeps its success, and on both reporting scenes the candidate collides no
    more seeing than the defaults and succeeds no less often. Returns the report and its Markdown."""
    header = setting_header(KEY)
    report: dict = {"train": {}, "helps": {}, "scenes": {}, "confirm": {}, "corridor": None}
    lines = [f"## Training scenes (ACM-R5, seeds {seeds.start}-{seeds.stop - 1})", ""]
    for scene in TRAINING:
        base, mine = (row(controller, scene, "acm-r5", seeds, name, table, work, jobs, tag) for name in ("defaults", candidate))
        report["train"][scene], report["helps"][scene] = [base, mine], helps(mine, base)
        lines += [f"### `{scene}`", "", *header, setting_line(base, KEY), setting_line(mine, KEY), ""]
    report["passes"] = passes = all(report["helps"].values())
    lines += ["Helps (step 2): " + ", ".join(f"{s} {'yes' if ok else 'no'}" for s, ok in report["helps"].items())
              + f"; so it {'passes' if passes else 'does not pass'}.", ""]
    if passes:
        lines += reporting([(controller, candidate)], REPORTING, table, reporting_seeds, work, jobs, header, report)
        report["corridor"] = got = corridor(controller, table, candidate, reporting_seeds, fig_8_2, work, jobs, beside=True)
        lines += corridor_lines(controller, got, candidate)
        report["adopted"] = ok = bool(got["keeps"]) and all(
            mine["collisions"] <= base["collisions"] and mine["success"] >= base["success"]
            for base, mine in (report["scenes"][scene] for scene, _ in REPORTING))
        lines += [f"Step 3's rule (the corridor kept, no more collisions and no less success on both reporting scenes): "
                  f"{'adopted' if ok else 'not adopted'}.", ""]
    return report, lines


def one_candidate_bench(controller: str, candidate: str, table: Table, stem: str, title: str, about: str,
                        seeds: range = range(40), tag: str = "") -> int:
    """The command line of a one-candidate bench (``bench/<stem>.py``; ``--jobs``, ``--seeds``,
    ``--work runs/<stem>``, ``--out``, ``--fig-8-2``): :func:`one_candidate` on training ``seeds``,
    and the report ``<stem>.md`` / ``.json`` headed by ``title`` and ``about`` (what the setting is)."""
    ap = protocol_parser(f"runs/{stem}", jobs=2, training_seeds=False)  # the training seeds are the protocol's
    ap.add_argument("--fig-8-2", default="docs/results/fig-8.2.json",
                    help="Fig. 8.2's figures at the defaults (a controller it has no rows for runs its defaults beside)")
    a = ap.parse_args()
    report, lines = one_candidate(controller, candidate, table, seeds, a.seeds, Path(a.work), a.jobs, Path(a.fig_8_2), tag=tag)
    write_report(Path(a.out), stem, report,
                 [f"# {title}", "", f"Generated by `python bench/{stem.replace('-', '_')}.py`; the protocol is in its docstring, "
                  f"fixed before its runs. {about}", "", *lines])
    return 0
