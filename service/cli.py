"""The ``resched`` console script. Each concern registers its own subcommands (``register(subparsers)``)."""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that add subcommands; a missing optional one is skipped so the core CLI always works.
COMMAND_MODULES = (
    "service.mpc.cli",
    "service.learning.cli",
    "service.api.cli",
    "service.evaluation.cli",
)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="resched", description="Real-time train rescheduling (learning-based MPC).")
    sub = ap.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if not name.startswith(exc.name or "\0"):
                raise
            continue
        module.register(sub)
    return ap


# Packages of the extras that only offline commands use (pyproject.toml); `make run` does not install them.
EXTRA_OF = {"matplotlib": "offline", "tqdm": "offline", "ray": "ray", "casadi": "nlp", "psycopg": "postgres",
            "pytest": "dev", "hypothesis": "dev"}


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ModuleNotFoundError as exc:
        extra = EXTRA_OF.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"resched {args.command}: needs {exc.name!r} from the {extra!r} extra: "
              f"pip install -e '.[{extra}]' (make test installs every extra)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
