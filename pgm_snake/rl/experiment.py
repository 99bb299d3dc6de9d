"""Table 6.1's comparison: episodes to convergence of CCRL against MFRL (and DLDC) on the training
scene ``train-coach``, under the convergence protocol of :mod:`pgm_snake.rl.training`. The
protocol was fixed before any result was looked at:

- every 10 training episodes (coached and uncoached alike count), the uncoached deterministic
  policy runs on 10 fixed evaluation seeds; the run has converged at the first check that starts
  three checks in a row with at least 8 of 10 reaching the target; the budget is 300 episodes;
- A2C with SB3's defaults (learning rate 7e-4, 5 steps per update, gamma 0.99) and
  ``ent_coef = 0.01``, actor [64, 64], critic [64], ReLU; the coach has 100 particles and ``k``
  (default 1), and the episodes alternate between coached and uncoached;
- training seeds 0..N-1 (default 10) per method.

Per method it reports the median and quartiles of the episodes to convergence (over the
converged runs), the fraction converged within the budget, and the minutes per run, with the
thesis's figures beside them. Each run keeps its folder under ``runs``; a finished run of the
same protocol is read back rather than trained again, so an interrupted experiment resumes.
"""

from __future__ import annotations

import json
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np

from pgm_snake.files import write_text_atomic
from pgm_snake.processes import in_processes
from pgm_snake.rl.training import PER_LINK, UPDATES, TrainConfig, _complete, train
from robots.sim.env import MAX_AMPLITUDE, MIN_AMPLITUDE, START_AMPLITUDE

__all__ = ["SCENE", "BUDGET", "PROTOCOL", "UPDATES", "applicable", "convergence_experiment", "routing_experiment", "evaluate_policies", "routing_summary",
           "link_scaling_experiment", "link_episodes_experiment", "FIG_7_7_JOINTS", "TABLE_7_2"]

SCENE = "train-coach"
BUDGET = 300
THESIS = {"ccrl": "120-354 episodes (Tables 6.1, 7.1)", "mfrl": "1.2k-2.4k episodes (Tables 6.1, 7.1)",
          "dcrl": "136-238 episodes (Table 7.1)", "dldc": "11k-19k episodes (Tables 6.1, 7.1)"}


#: the protocol's own training settings (TrainConfig fields, ``update`` naming :data:`UPDATES`); the
#: experiments take others by these names, and a run with others is named and reported by them
PROTOCOL: dict[str, Any] = {"schedule": None, "credit": "agent", "observe_coach": False, "update": "sb3", "imitation": 0.0,
                            "imitate": "coached", "imitation_batch": None, "label_deadband": None, "reward": "route", "joints": None,
                            "training_scene": SCENE, "coach_settings": "plain", "keep_going": False,
                            "imitation_until": "end", "state_frame": "head"}


def applicable(method: str, settings: dict[str, Any]) -> dict[str, Any]:
    """The settings of :data:`PROTOCOL` that ``method`` trains with: ``settings`` where they apply
    to it (a coach's to CCRL and DCRL, the credit to CCRL, the reward to the per-link methods),
    the protocol's elsewhere. An unknown setting raises ``ValueError``.

    >>> applicable("mfrl", {"imitation": 1.0})["imitation"], applicable("ccrl", {"imitation": 1.0})["imitation"]
    (0.0, 1.0)
    """
    unknown = sorted(set(settings) - set(PROTOCOL))
    if unknown:
        raise ValueError(f"unknown training settings {unknown}; they are {', '.join(PROTOCOL)}")
    o = {**PROTOCOL, **settings}
    if o["update"] not in UPDATES:
        raise ValueError(f"update must be one of {', '.join(UPDATES)}, got {o['update']!r}")
    coached = method in ("ccrl", "dcrl")
    mine = {"schedule": coached, "credit": method == "ccrl", "observe_coach": coached, "update": True, "imitation": coached,
            "imitate": coached, "imitation_batch": coached, "label_deadband": coached, "reward": method in PER_LINK, "joints": True, "training_scene": True,
            "coach_settings": coached, "keep_going": True,
            "imitation_until": coached, "state_frame": method not in PER_LINK}
    return {k: (o[k] if mine[k] else PROTOCOL[k]) for k in PROTOCOL}


def _check(settings: dict[str, Any]) -> None:
    """Refuse unknown setting names and updates before any run (:func:`applicable`'s checks)."""
    applicable("mfrl", settings)


def _tags(settings: dict[str, Any]) -> str:
    """The run-folder and file-name suffix of settings other than the protocol's own.

    >>> _tags({"imitation": 2.0, "imitate": "all"}), _tags({}), _tags({"training_scene": "train-1", "coach_settings": "defaults"})
    ('-imitation2-dagger', '', '-train-1-coachdefaults')
    """
    o = {**PROTOCOL, **settings}
    return "".join(f"-{t}" for t in (o["schedule"], None if o["credit"] == "agent" else o["credit"],
                                     "observed" if o["observe_coach"] else None, None if o["update"] == "sb3" else o["update"],
                                     f"imitation{o['imitation']:g}" if o["imitation"] else None,
                                     "dagger" if o["imitate"] == "all" else None,
                                     None if o["imitation_batch"] is None else f"aggregate{o['imitation_batch']}",
                                     None if o["label_deadband"] is None else f"direction{o['label_deadband']:g}",
                                     None if o["reward"] == "route" else o["reward"],
                                     None if o["joints"] is None else f"joints{o['joints']}",
                                     None if o["training_scene"] == SCENE else o["training_scene"],
                                     None if o["coach_settings"] == "plain" else f"coach{o['coach_settings']}",
                                     "wholebudget" if o["keep_going"] else None,
                                     None if o["imitation_until"] == "end" else f"imitateuntil{o['imitation_until']}",
                                     None if o["state_frame"] == "head" else f"{o['state_frame']}frame") if t)


#: each state frame (robots.sim.env.STATE_FRAMES) in a report's heading; the protocol's "head" says nothing
STATE_FRAME_WORDS = {"head": "", "body": ", the whole-body agents' state (6.1) and obstacle reward measured from the whole body "
                                         "(the obstacle nearest any link)",
                     "body-obstacle": ", the whole-body agents' state (6.1) from the head with the obstacle nearest any link "
                                      "(its gap to that link, its bearing from the head), and the obstacle reward on that gap"}


def _describe(settings: dict[str, Any]) -> str:
    """The settings other than the protocol's, in words (for a report's heading)."""
    o = {**PROTOCOL, **settings}
    return (("" if o["schedule"] is None else f", schedule {o['schedule']!r}")
            + ("" if o["credit"] == "agent" else ", coached steps credited with the realised increment")
            + (", the coach's presence in the agent's state" if o["observe_coach"] else "")
            + ("" if o["update"] == "sb3" else f", the {o['update']!r} agent update {UPDATES[o['update']]}")
            + ("" if not o["imitation"] else f", the coached methods imitating their coach's realised actions with weight {o['imitation']:g}")
            + (", and the actions their coach would have taken in the uncoached episodes (DAgger)" if o["imitate"] == "all" else "")
            + ("" if o["imitation_batch"] is None else
               f", each imitation step on {o['imitation_batch']} steps drawn from every step labelled so far (DAgger's aggregated dataset)")
            + ("" if o["label_deadband"] is None else
               f", the coach's labels the direction of its change (keep within {o['label_deadband']:g} rad)")
            + ("" if o["reward"] == "route" else f", the per-link methods rewarded by {o['reward']!r}")
            + ("" if o["joints"] is None else f", the ACM-R5 with {o['joints']} joints ({o['joints'] + 1} links)")
            + ("" if o["training_scene"] == SCENE else f", trained and evaluated on {o['training_scene']}")
            + ("" if o["coach_settings"] == "plain" else
               f", the coach at the toolkit's interaction settings ({o['coach_settings']!r}: the reflected walk, the centroid "
               "anchor, the near set from the predicted links"
               + (", and the coach's controller's own: CenBC's obstacle factors scored along the horizon)"
                  if o["coach_settings"] == "controller" else ")"))
            + (f", every run trained the whole budget of {BUDGET} episodes (not stopped at convergence)" if o["keep_going"] else "")
            + ("" if o["imitation_until"] == "end" else ", the imitation term stopped once a run converged (A2C alone afterwards)")
            + STATE_FRAME_WORDS[o["state_frame"]])


def _arguments(settings: dict[str, Any]) -> str:
    """The settings other than the protocol's as keyword arguments (``", imitation=1.0"``)."""
    return "".join(f", {k}={v!r}" for k, v in settings.items() if v != PROTOCOL[k])


def _one(job: tuple) -> dict[str, Any]:
    method, seed, k, runs, settings = job
    o = applicable(method, settings)
    import torch

    torch.set_num_threads(1)
    config = TrainConfig(method=method, scene=o["training_scene"], coach_settings=o["coach_settings"],
                         episodes=BUDGET, seed=seed, modulation=k, schedule=o["schedule"],
                         credit=o["credit"], observe_coach=o["observe_coach"], imitation=o["imitation"], imitate=o["imitate"],
                         imitation_batch=o["imitation_batch"], label_deadband=o["label_deadband"],
                         reward=o["reward"], joints=o["joints"], stop_at_convergence=not o["keep_going"],
                         imitation_until=o["imitation_until"], state_frame=o["state_frame"], **UPDATES[o["update"]])
    folder = Path(runs) / f"{method}-k{k:g}{_tags(o)}-seed{seed}"
    if _complete(folder, config):  # a finished run of this protocol: read it back
        m = json.loads((folder / "metrics.json").read_text())
        evals = [int(line.split(",")[1]) for line in (folder / "evaluations.csv").read_text().splitlines()[1:]]
        return {"method": method, "seed": seed, "modulation": k, "converged_at": m["converged_at"], "episodes": m["episodes"],
                "minutes": m["minutes"], "evaluations": evals, "folder": str(folder)}
    try:
        r = train(config, folder)
    except Exception as err:  # a run that fails is reported, not lost in the pool
        return {"method": method, "seed": seed, "modulation": k, "error": f"{type(err).__name__}: {err}"}
    return {"method": method, "seed": seed, "modulation": k, "converged_at": r.converged_at, "episodes": r.episodes,
            "minutes": round(r.seconds / 60, 2), "evaluations": [e["successes"] for e in r.evaluations], "folder": str(folder)}


def _summary(rows: list[dict[str, Any]], method: str) -> dict[str, Any]:
    mine = [r for r in rows if r["method"] == method]
    conv = sorted(r["converged_at"] for r in mine if r["converged_at"] is not None)
    q = np.percentile(conv, [25, 50, 75]).tolist() if conv else [None] * 3
    return {"method": method, "runs": len(mine), "converged": len(conv), "q25": q[0], "median": q[1], "q75": q[2],
            "minutes_per_run": float(np.median([r["minutes"] for r in mine])) if mine else None}


def convergence_experiment(methods: tuple[str, ...] = ("mfrl", "ccrl"), seeds: int = 10, modulation: float = 1.0,
                           jobs: int = 2, runs: str | Path = "runs/coach-rl", out: str | Path = "docs/results",
                           echo: bool = True, **settings: Any) -> list[Path]:
    """Run (or read back) every run of the protocol and write ``coach-rl-convergence[-kK][TAGS].md``
    and ``.json`` into ``out``; returns their paths. ``settings`` (:data:`PROTOCOL`'s names) replace
    the protocol's, each for the methods it applies to (:func:`applicable`), and name the files
    (:func:`_tags`): ``schedule="always"`` coaches every episode; ``credit="realised"`` credits
    CCRL's coached steps with the coach's executed increment (``-realised``); ``observe_coach``
    gives the coached agents the coach's presence in their state (``-observed``); ``update`` picks
    the agent's update (:data:`UPDATES`; ``-stable``); ``imitation`` the coached methods' imitation
    weight (``-imitationW``), ``imitate="all"`` its DAgger labels (``-dagger``) and
    ``imitation_batch=N`` its minibatch from every label so far (``-aggregateN``); ``reward`` the
    per-link methods' reward (``-progress``); ``joints`` the snake's joints (``-jointsN``, Fig.
    7.7's sizes). A failed run raises ``RuntimeError`` naming it."""
    _check(settings)
    jobs_ = [(m, s, modulation, str(runs), applicable(m, settings)) for s in range(seeds) for m in methods]
    rows: list[dict[str, Any]] = []
    with closing(in_processes(_one, jobs_, jobs, serial_here=False)) as done:
        for _, r in done:
            rows.append(r)
            if echo:
                print(json.dumps(r), flush=True)
    rows.sort(key=lambda r: (r["method"], r["seed"]))
    failed = [r for r in rows if "error" in r]
    if failed:
        raise RuntimeError(f"{len(failed)} runs failed: " + "; ".join(f"{r['method']} seed {r['seed']}: {r['error']}" for r in failed))
    order = [m for m in ("ccrl", "mfrl", "dcrl", "dldc") if m in methods]
    sums = [_summary(rows, m) for m in order]
    fmt = lambda v: "-" if v is None else f"{v:.0f}"  # noqa: E731
    tags = _tags(settings)
    lines = [f"# Episodes to convergence on {settings.get('training_scene', SCENE)}: {', '.join(m.upper() for m in order)} (coach k = {modulation:g}"
             + _describe(settings) + ")", "",
             (f"Generated by `pgm-snake reproduce {'table-7.1' if any(m in ('dcrl', 'dldc') for m in methods) else 'table-6.1'}` "
              "(or `python bench/coach_rl.py`); the protocol is in"
              if not tags else
              f"Generated by `pgm_snake.rl.experiment.convergence_experiment(methods={tuple(methods)!r}, modulation={modulation:g}"
              f"{_arguments(settings)})` (or `python bench/coach_rl.py`); the protocol is in"),
             "`pgm_snake/rl/experiment.py` and `pgm_snake/rl/training.py`, fixed before the results were looked at.",
             f"{seeds} training seeds per method, a budget of {BUDGET} episodes.", "",
             "| method | converged | episodes to convergence: median [quartiles] | minutes per run | thesis |", "|---|---|---|---|---|"]
    for s in sums:
        lines.append(f"| {s['method'].upper()} | {s['converged']}/{s['runs']} | {fmt(s['median'])} [{fmt(s['q25'])}, {fmt(s['q75'])}] | "
                     f"{s['minutes_per_run']:.1f} | {THESIS[s['method']]} |")
    lines += ["", "Per run (successes of the uncoached policy out of 10 at each check):", "",
              "| method | seed | converged at | checks |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['seed']} | {r['converged_at'] or '-'} | {' '.join(map(str, r['evaluations']))} |")
    out = Path(out)
    per_link = any(m in ("dcrl", "dldc") for m in methods)
    name = ("coach-rl-convergence" + ("-links" if per_link else "") + ("" if modulation == 1.0 else f"-k{modulation:g}")
            + tags)
    md, js = out / f"{name}.md", out / f"{name}.json"
    write_text_atomic(md, "\n".join(lines) + "\n")
    write_text_atomic(js, json.dumps({"summary": sums, "runs": rows}, indent=1))
    return [md, js]


#: the thesis's Table 6.2 (routing time after training, collisions) and Table 7.2 (six links)
THESIS_ROUTING = {"ccrl": "23.1 s, 2 collisions (Table 6.2)", "mfrl": "52.4 s, 10 collisions (Table 6.2)",
                  "dldc": "53.0 s, 8 collisions (Table 6.2)", "dcrl": "not in Table 6.2 (Table 7.2 at 10 links: 25.7 s, 4)"}
#: Table 7.2: the same after training at 10 links
THESIS_ROUTING_7_2 = {"dcrl": "25.7 s, 4 collisions (Table 7.2, 10 links)", "ccrl": "24.1 s, 10 collisions (Table 7.2, 10 links)",
                      "mfrl": "64.0 s, 23 collisions (Table 7.2, 10 links)", "dldc": "64.7 s, 15 collisions (Table 7.2, 10 links)"}
#: Table 7.2's settings: the per-link methods beside CCRL and MFRL
TABLE_7_2 = (("dcrl", 1.0), ("dldc", 1.0), ("ccrl", 1.0), ("mfrl", 1.0))


def evaluate_policies(folders: list[Path], scene: str, eval_seeds: int, jobs: int = 1, seconds: float | None = None,
                      progress: bool = False, joints: int | None = None) -> list[dict[str, Any]]:
    """Each trained policy (a ``pgm-snake train`` run folder) run uncoached on ``scene`` for
    evaluation seeds ``0..eval_seeds-1`` (on the ACM-R5 with ``joints`` joints where given, as it
    was trained): one row per run with its success, time to the target (None when it did not
    reach it), collisions and the mean commanded amplitude (rad, ``pgm_snake.experiments.mean_amplitude``:
    how wide the policy keeps the wave)."""
    from pgm_snake.experiments import RunSpec, run_many

    # the walls unsensed, as in the environment the policies were trained in
    specs = [RunSpec("policy", scene, seed=e, seconds=seconds, settings={"policy": str(f)}, joints=joints, sense_walls=False)
             for f in folders for e in range(eval_seeds)]
    results = run_many(specs, jobs=jobs, progress=progress)
    return [{"policy": spec.settings["policy"], "eval_seed": spec.seed, "success": bool(m["success"]),
             "time_to_target": m["time_to_target"], "collisions": m["unexpected_collisions"],
             "mean_amplitude": m["mean_amplitude"]}
            for spec, m in zip(specs, results, strict=True)]


def routing_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, routing time (median and quartiles of the successful runs' time to the target)
    and mean collisions over all runs and over the successful ones; the mean commanded amplitude
    over the runs that record it.

    >>> routing_summary([{"success": True, "time_to_target": 10.0, "collisions": 2, "mean_amplitude": 0.2},
    ...                  {"success": False, "time_to_target": None, "collisions": 6, "mean_amplitude": 0.4}])["collisions_mean"]
    4.0
    """
    amplitudes = [x["mean_amplitude"] for x in rows if x.get("mean_amplitude") is not None]
    ok = [x for x in rows if x["success"]]
    t = [x["time_to_target"] for x in ok]
    return {"runs": len(rows), "success": len(ok) / len(rows) if rows else None,
            "routing_time_median": float(np.median(t)) if t else None,
            "routing_time_quartiles": np.percentile(t, [25, 75]).tolist() if t else None,
            "collisions_mean": float(np.mean([x["collisions"] for x in rows])) if rows else None,
            "collisions_mean_successful": float(np.mean([x["collisions"] for x in ok])) if ok else None,
            "amplitude_mean": float(np.mean(amplitudes)) if amplitudes else None}


def routing_experiment(methods: tuple[tuple[str, float], ...] = (("ccrl", 1.0), ("ccrl", 4.0), ("mfrl", 1.0)),
                       training_seeds: int = 10, eval_seeds: int = 4, scene: str = "peg-array", jobs: int = 2,
                       runs: str | Path = "runs/coach-rl", out: str | Path = "docs/results", echo: bool = True,
                       name: str = "table-6.2", **settings: Any) -> list[Path]:
    """Table 6.2: the policies trained by Table 6.1's protocol (one per training seed; trained first
    where ``runs`` lacks them), each run uncoached on ``scene`` for evaluation seeds
    ``0..eval_seeds-1``: success, routing time (time to the target) and collisions per method,
    over all trained policies and over the converged ones. Writes ``NAME.md`` and ``.json``
    (``name="table-7.2"``: :data:`TABLE_7_2`'s settings, the thesis's Table 7.2 beside them).
    ``settings`` (:data:`PROTOCOL`'s names, as in :func:`convergence_experiment`): the policies
    trained with them, each method with those that apply to it."""
    thesis = THESIS_ROUTING_7_2 if name.startswith("table-7.2") else THESIS_ROUTING
    _check(settings)
    todo = [(m, s, k, str(runs), applicable(m, settings)) for m, k in methods for s in range(training_seeds)]
    trained = [_one(job) for job in todo]  # reads back finished runs; trains the missing ones
    failed = [r for r in trained if "error" in r]
    if failed:
        raise RuntimeError(f"{len(failed)} training runs failed: " + "; ".join(f"{r['method']} seed {r['seed']}: {r['error']}"
                                                                                for r in failed))
    folders = [Path(r["folder"]) for r in trained]
    joints = settings.get("joints")
    evaluated = evaluate_policies(folders, scene, eval_seeds, jobs=jobs, progress=echo, joints=joints)
    rows = [{"method": r["method"], "modulation": r["modulation"], "training_seed": r["seed"],
             "converged": r["converged_at"] is not None, **e}
            for r, folder in zip(trained, folders, strict=True) for e in evaluated if e["policy"] == str(folder)]

    sums = []
    for m, k in methods:
        mine = [x for x in rows if x["method"] == m and x["modulation"] == k]
        sums.append({"method": m, "modulation": k, "all": routing_summary(mine),
                     "converged": routing_summary([x for x in mine if x["converged"]]),
                     "policies": training_seeds, "converged_policies": sum(1 for x in trained if x["method"] == m
                                                                           and x["modulation"] == k and x["converged_at"] is not None)})
    f = lambda v, d=1: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
    lines = [f"# Table {name.split('-')[1]}: routing time and collisions after training, on {scene}", "",
             (f"Generated by `pgm-snake reproduce {name}`." if not _tags(settings) else
              f"Generated by `pgm_snake.rl.experiment.routing_experiment({tuple(methods)!r}, name={name!r}"
              + _arguments(settings) + ")`: the policies trained with"
              + _describe(settings).lstrip(",") + ".")
             + f" The policies are those of Table {'7.1' if name.startswith('table-7.2') else '6.1'}'s protocol on the ACM-R5 "
               f"({joints or 8} joints, {(joints or 8) + 1} links)",
             f"(train-coach, {training_seeds} training seeds per setting, a budget of {BUDGET} episodes, each run's final",
             f"policy), each run without the coach on {scene} for evaluation seeds 0..{eval_seeds - 1}. Routing time is the",
             "time to the target of the runs that reach it (median [quartiles]); collisions are contact onsets with obstacles",
             "and walls, over all runs and over the successful ones; amplitude is the gait's amplitude the policy",
             f"commanded, averaged over the run (rad; the policies start at {START_AMPLITUDE:g} and may command "
             f"{MIN_AMPLITUDE:g}-{MAX_AMPLITUDE:g}).", "",
             "| method | k | policies (converged) | policies | runs | success | routing time (s) | collisions (all runs) | "
             "collisions (successful runs) | amplitude (rad) | thesis |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in sums:
        for which in ("all", "converged"):
            a = s[which]
            if not a["runs"]:
                continue
            q = a["routing_time_quartiles"]
            rt = "-" if q is None else f"{a['routing_time_median']:.1f} [{q[0]:.1f}, {q[1]:.1f}]"
            lines.append(f"| {s['method'].upper()} | {s['modulation']:g} | {s['converged_policies']}/{s['policies']} | {which} | "
                         f"{a['runs']} | {100 * a['success']:.0f} % | {rt} | {f(a['collisions_mean'])} | "
                         f"{f(a['collisions_mean_successful'])} | {f(a['amplitude_mean'], 2)} | {thesis[s['method']]} |")
    out = Path(out)
    md, js = out / f"{name}.md", out / f"{name}.json"
    write_text_atomic(md, "\n".join(lines) + "\n")
    write_text_atomic(js, json.dumps({"scene": scene, "summary": sums, "runs": rows}, indent=1))
    return [md, js]


def link_episodes_experiment(joints: tuple[int, int] = (5, 11), methods: tuple[str, ...] = ("dcrl",), seeds: int = 10,
                             jobs: int = 2, runs: str | Path = "runs/coach-rl", out: str | Path = "docs/results",
                             echo: bool = True, **settings: Any) -> list[Path]:
    """Fig. 7.7's episodes side: :func:`convergence_experiment` at each of ``joints`` (the snake's
    joints; links = joints + 1), then the ratio of the median episodes to convergence at the larger
    size to that at the smaller (the issue's goal for DCRL from 6 to 12 links: at most 2.5).
    Writes ``fig-7.7-episodes[TAGS].md`` and ``.json`` beside the two convergence reports."""
    small, large = joints
    sums: dict[int, dict[str, Any]] = {}
    for n in joints:
        md, js = convergence_experiment(methods, seeds, 1.0, jobs, runs, out, echo, **{**settings, "joints": n})
        sums[n] = {s["method"]: s for s in json.loads(Path(js).read_text())["summary"]}
    lines = [f"# Fig. 7.7: episodes to convergence at {small + 1} and {large + 1} links (train-coach)", "",
             f"Generated by `pgm_snake.rl.experiment.link_episodes_experiment(joints={tuple(joints)!r}, methods={tuple(methods)!r}"
             f"{_arguments(settings)})`; each size's runs are in the convergence reports beside this file.", "",
             "| method | links | converged | median [quartiles] |", "|---|---|---|---|"]
    ratios = {}
    for m in methods:
        for n in joints:
            s = sums[n][m]
            q = "-" if s["median"] is None else f"{s['median']:.0f} [{s['q25']:.0f}, {s['q75']:.0f}]"
            lines.append(f"| {m.upper()} | {n + 1} | {s['converged']}/{s['runs']} | {q} |")
        a, b = sums[small][m]["median"], sums[large][m]["median"]
        ratios[m] = None if a is None or b is None else b / a
    lines += ["", f"Ratio of the median at {large + 1} links to that at {small + 1} (the goal for DCRL: at most 2.5):", ""]
    lines += [f"- {m.upper()}: {'-' if r is None else f'{r:.2f}'}" for m, r in ratios.items()]
    out = Path(out)
    md, js = out / f"fig-7.7-episodes{_tags(settings)}.md", out / f"fig-7.7-episodes{_tags(settings)}.json"
    write_text_atomic(md, "\n".join(lines) + "\n")
    write_text_atomic(js, json.dumps({"joints": list(joints), "summary": {str(n): v for n, v in sums.items()}, "ratio": ratios},
                                     indent=1))
    return [md, js]


#: Fig. 7.7's range: the thesis trains DCRL and CCRL on snakes of 5 to 12 links
FIG_7_7_JOINTS = tuple(range(5, 13))


def _scaling_run(job: tuple) -> dict[str, Any]:
    method, joints, episodes, seed, runs = job
    import torch

    torch.set_num_threads(1)
    config = TrainConfig(method=method, scene=SCENE, episodes=episodes, seed=seed, joints=joints, eval_every=episodes + 1,
                         stop_at_convergence=False, checkpoint_every=episodes + 1)
    folder = Path(runs) / f"{method}-joints{joints}-seed{seed}"
    if _complete(folder, config):
        curve = [line.split(",") for line in (folder / "curve.csv").read_text().splitlines()]
    else:
        train(config, folder, resume=False)
        curve = [line.split(",") for line in (folder / "curve.csv").read_text().splitlines()]
    head, rows = curve[0], curve[1:]
    col = {k: head.index(k) for k in ("decisions", "seconds")}
    seconds = float(rows[-1][col["seconds"]])
    decisions = sum(int(r[col["decisions"]]) for r in rows)
    return {"method": method, "joints": joints, "links": joints + 1, "episodes": len(rows), "seconds": seconds,
            "seconds_per_episode": seconds / len(rows), "ms_per_decision": 1000 * seconds / max(decisions, 1)}


def link_scaling_experiment(methods: tuple[str, ...] = ("dcrl", "ccrl"), joints: tuple[int, ...] = FIG_7_7_JOINTS,
                            episodes: int = 20, seed: int = 0, jobs: int = 1, runs: str | Path = "runs/coach-rl-links",
                            out: str | Path = "docs/results") -> list[Path]:
    """Fig. 7.7's compute side: the training time per episode and per decision of each method on
    snakes of ``joints`` joints (``episodes`` training episodes each, no evaluations, on
    ``train-coach``), with the ratio of 12 to 6 joints. Writes ``fig-7.7.md``, ``.json`` and
    ``.png`` into ``out``. The episodes-to-convergence side of the figure needs convergent runs at
    every size (:func:`convergence_experiment`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    work = [(m, n, episodes, seed, str(runs)) for m in methods for n in joints]
    rows = [r for _, r in sorted(in_processes(_scaling_run, work, jobs, serial_here=False), key=lambda got: got[0])]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ratios = {}
    for m in methods:
        by = {r["joints"]: r for r in rows if r["method"] == m}
        if 6 in by and 12 in by:
            ratios[m] = {"seconds_per_episode": by[12]["seconds_per_episode"] / by[6]["seconds_per_episode"],
                         "ms_per_decision": by[12]["ms_per_decision"] / by[6]["ms_per_decision"]}
    lines = ["# Fig. 7.7: training time against the number of links (compute per episode)", "",
             f"Generated by `pgm-snake reproduce fig-7.7` (`pgm_snake/rl/experiment.py: link_scaling_experiment`): ACM-R5 "
             f"with 5-12 joints on `{SCENE}`, {episodes} training episodes per setting (training seed {seed}, no evaluations "
             f"in the timing), one core per run. The thesis gives the figure without numbers: DCRL's training time grows "
             f"linearly with the links, CCRL's faster beyond about 7.", "",
             "| method | joints (links) | episodes | seconds per episode | ms per decision |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method'].upper()} | {r['joints']} ({r['links']}) | {r['episodes']} | {r['seconds_per_episode']:.2f} | "
                     f"{r['ms_per_decision']:.1f} |")
    lines += ["", "Ratio of 12 to 6 joints (the issue's goal for DCRL: at most 2.5):", ""]
    lines += [f"- {m.upper()}: {v['seconds_per_episode']:.2f} per episode, {v['ms_per_decision']:.2f} per decision" for m, v in ratios.items()]
    md, js, png = out / "fig-7.7.md", out / "fig-7.7.json", out / "fig-7.7.png"
    write_text_atomic(md, "\n".join(lines) + "\n")
    write_text_atomic(js, json.dumps({"runs": rows, "ratio_12_to_6": ratios, "episodes": episodes, "seed": seed}, indent=1))
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for m in methods:
        pts = sorted((r["joints"], r["ms_per_decision"]) for r in rows if r["method"] == m)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=m.upper())
    ax.set_xlabel("joints (links - 1)")
    ax.set_ylabel("training compute per decision (ms)")
    ax.set_title(f"Fig. 7.7: {episodes} episodes per setting on {SCENE}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    from pgm_snake.files import write_figure_atomic

    write_figure_atomic(png, fig)
    return [md, js, png]
