"""The ``pgm-snake`` command line.

``pgm-snake verify`` prints the table of the thesis's Markov properties (and writes it as
Markdown with ``--markdown``); ``pgm-snake check MODEL CLAIM`` checks one claim on a thesis
model; ``pgm-snake models`` lists the models.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from models.errors import GraphError
from models.zoo import READINGS, THESIS_MODELS, decompositions, thesis_model, verify
from models.zoo.derivations import to_markdown, to_text
from pgm_snake.files import write_text_atomic

__all__ = ["main", "build_parser"]


def _times(text: str) -> range:
    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":"))
        else:
            a = b = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a slice such as 1:6 or 3, got {text!r}") from None
    if a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected 0 <= first <= last, got {text!r}")
    return range(a, b + 1)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pgm-snake", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("verify", help="check every Markov property the thesis's derivations use")
    p.add_argument("--model", action="append", choices=sorted(THESIS_MODELS), metavar="KEY",
                   help="only this thesis model (repeatable); see `pgm-snake models`")
    p.add_argument("--reading", choices=READINGS, action="append", help="only this reading (repeatable)")
    p.add_argument("--failing", action="store_true", help="print only the claims that fail")
    p.add_argument("--markdown", metavar="PATH", help="also write the table as Markdown to PATH")
    p.add_argument("--json", metavar="PATH", help="also write the rows as JSON to PATH")

    p = sub.add_parser("check", help="check one claim on a thesis model")
    p.add_argument("model", choices=sorted(THESIS_MODELS), metavar="MODEL", help="a thesis model key")
    p.add_argument("claim", help="e.g. 'p(X[t+1] | X[0:t]) = p(X[t+1] | X[t])'")
    p.add_argument("--reading", choices=READINGS, default="derivation")
    p.add_argument("--times", type=_times, default=range(1, 7), help="values of t, e.g. 1:6 (default)")

    sub.add_parser("models", help="list the thesis's models")
    return parser


def _cmd_verify(args: argparse.Namespace) -> int:
    rows = verify(keys=args.model, readings=tuple(args.reading or READINGS))
    shown = [r for r in rows if not r.holds] if args.failing else rows
    print(to_text(shown))
    if args.markdown:
        path = write_text_atomic(args.markdown, to_markdown(rows, decompositions() if not args.model else ()))
        print(f"wrote {path}")
    if args.json:
        payload = [
            {"equation": r.equation, "claim": r.claim, "model": r.model, "figure": r.figure,
             "reading": r.reading, "holds": r.holds, "fails_at": r.fails_at, "witness": r.witness}
            for r in rows
        ]
        print(f"wrote {write_text_atomic(args.json, json.dumps(payload, indent=1))}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    model = thesis_model(args.model, args.reading)
    result = model.check(args.claim, times=args.times)
    print(f"{model.name} ({args.reading} reading): {args.claim}")
    print(result)
    return 0 if result.holds else 1


def _cmd_models(args: argparse.Namespace) -> int:
    for key, spec in THESIS_MODELS.items():
        print(f"{key:<16} {spec.figure:<15} {spec.description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    commands = {"verify": _cmd_verify, "check": _cmd_check, "models": _cmd_models}
    try:
        return commands[args.command](args)
    except GraphError as err:
        print(f"pgm-snake {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
