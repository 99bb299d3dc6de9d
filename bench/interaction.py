"""Experiment (issue 12): how the interaction settings change what the obstacles do, on a
*training* scene (never on the scenes the tables report). For each setting of the prediction
horizon and the near set, every filter controller runs each seed with the obstacles seen and
hidden; the table gives the collisions seen / hidden (95 % bootstrap interval) and the success
seen. Writes ``docs/results/interaction-sweep.{md,json}``.

    python bench/interaction.py [--scene train-pegs] [--seeds 10] [--horizons 0.4,0.7,1.0] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.experiments import compare  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="train-pegs")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--horizons", default="0.4,0.7,1.0")
    ap.add_argument("--controllers", default="pfc,cenbc,decbc,disbc")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reflect", action="store_true", help="the particles kept inside the gait's range (ReflectedRandomWalk)")
    ap.add_argument("--near", default="current,predicted", help="near sets to try (default current,predicted)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "results"))
    args = ap.parse_args()
    controllers = args.controllers.split(",")
    rows = []
    tag = "-reflect" if args.reflect else ""
    for near in args.near.split(","):
        for h in (float(v) for v in args.horizons.split(",")):
            folder = Path("runs") / f"interaction-{args.scene}-{near}-h{h:g}{tag}"
            settings = {"near": near, "horizon": h, **({"reflect": True} if args.reflect else {})}
            _, summary = compare(controllers, args.scene, args.seeds, jobs=args.jobs, out=folder, progress=False,
                                 ablate=True, settings=settings)
            for r in summary:
                ratio = r["collisions_seen_over_hidden"]
                rows.append({"near": near, "horizon": h, "reflect": args.reflect, "controller": r["controller"], "ratio": ratio,
                             "collisions_seen": r["unexpected_collisions"]["mean"],
                             "collisions_hidden": r["obstacles_hidden"]["unexpected_collisions"]["mean"],
                             "success_seen": r["success"]["mean"], "success_hidden": r["obstacles_hidden"]["success"]["mean"]})
                print(f"near={near:<9} horizon={h:<4g} {r['controller']:<6} seen/hidden {ratio['ratio']:.2f} "
                      f"({ratio['low']:.2f}-{ratio['high']:.2f}) collisions {rows[-1]['collisions_seen']:.1f} / "
                      f"{rows[-1]['collisions_hidden']:.1f}, success {rows[-1]['success_seen']:.0%} / {rows[-1]['success_hidden']:.0%}",
                      flush=True)
    lines = [f"# Interaction settings on {args.scene} (a training scene), {args.seeds} seeds each"
             f"{', particles kept in the gait range (reflected walk)' if args.reflect else ''}\n",
             "Collisions seeing the obstacles over collisions with them hidden (the physics keeps them), 95 % bootstrap "
             "interval over the paired seeds; success seen / hidden. `python bench/interaction.py` wrote this.\n",
             "| near set | horizon (s) | controller | seen / hidden (95 % CI) | collisions seen | collisions hidden | success seen | success hidden |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        q = r["ratio"]
        lines.append(f"| {r['near']} | {r['horizon']:g} | {r['controller']} | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
                     f"{r['collisions_seen']:.1f} | {r['collisions_hidden']:.1f} | {r['success_seen']:.0%} | {r['success_hidden']:.0%} |")
    out = Path(args.out)
    write_text_atomic(out / f"interaction-sweep{tag}.md", "\n".join(lines) + "\n")
    write_text_atomic(out / f"interaction-sweep{tag}.json", json.dumps(rows, indent=1))
    print(f"wrote {out / f'interaction-sweep{tag}.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
