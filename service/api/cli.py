"""``resched serve``, ``resched dispatch`` and ``resched db upgrade``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from service.settings import SettingsError, load_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the rescheduling service (uvicorn, one worker)")
    p.add_argument("--host", help="interface (default RESCHED_HOST or 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default RESCHED_PORT or 8000)")
    p.add_argument("--log-level", default=None, choices=("debug", "info", "warning", "error"),
                   help="default RESCHED_LOG_LEVEL (info)")
    p.set_defaults(func=serve)

    d = sub.add_parser("dispatch", help="dispatch-system simulator: POST the plant state each step and apply answers")
    d.add_argument("--url", default="http://127.0.0.1:8000", help="base URL of the service")
    d.add_argument("--steps", type=int, default=30)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--speedup", type=float, default=0.0,
                   help="clock acceleration: wait interval/speedup between steps (0: no wait)")
    d.add_argument("--forecast", choices=("realised", "expected", "server"), default="realised",
                   help="rates sent: the plant's realisation, the expected profile, or none (the server's default)")
    d.add_argument("--api-key", default=None, help="API key (default RESCHED_API_KEY)")
    d.add_argument("--dump", type=Path, default=None,
                   help="write the first request body here and exit, without a server (case: --case or RESCHED_CASE)")
    d.add_argument("--case", default=None, help="case for --dump (default RESCHED_CASE)")
    d.set_defaults(func=dispatch)

    db = sub.add_parser("db", help="database maintenance")
    dbs = db.add_subparsers(dest="db_command", required=True)
    up = dbs.add_parser("upgrade", help="migrate the database (RESCHED_DATABASE_URL or the SQLite default) to head")
    up.add_argument("--revision", default="head")
    up.set_defaults(func=db_upgrade)
    pr = dbs.add_parser("prune", help="delete requests and their decisions older than an age (retention)")
    pr.add_argument("--older-than", required=True, help="age such as 30d, 12h, 2w")
    pr.set_defaults(func=db_prune)


def _settings(**overrides):
    try:
        return load_settings(**{k: v for k, v in overrides.items() if v is not None})
    except SettingsError as exc:
        print(f"resched: bad settings: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc


def serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.api.app import create_app
    from service.observability.logs import configure

    settings = _settings(host=args.host, port=args.port)
    configure(settings.log_format, args.log_level or settings.log_level)
    # OpenMP reads its thread count per thread: torch.set_num_threads in the loader thread does not reach the
    # request threads, and two threads on a busy 2-core host made one inference take seconds. The environment,
    # read when torch loads, reaches every thread.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(settings.torch_threads))
    app = create_app(settings)
    # log_config=None: uvicorn keeps the handler configured above instead of installing its own; its access log
    # is off because the service writes one line per request itself (service/api/request_log.py).
    uvicorn.run(app, host=settings.host, port=settings.port, workers=1, log_config=None, access_log=False,
                timeout_graceful_shutdown=int(settings.graceful_shutdown_s))
    return 0


def db_upgrade(args: argparse.Namespace) -> int:
    from service.storage.database import StorageError, make_engine
    from service.storage.migrate import upgrade

    settings = _settings()
    try:
        upgrade(make_engine(settings.url), args.revision)
    except StorageError as exc:
        print(f"resched: {exc}", file=sys.stderr)
        return 1
    print(f"database {make_engine(settings.url).url.render_as_string(hide_password=True)} at {args.revision}")
    return 0


def db_prune(args: argparse.Namespace) -> int:
    from service.storage.database import StorageError, make_engine, sessions
    from service.storage.migrate import upgrade
    from service.storage.repository import Repository
    from service.storage.retention import parse_age

    try:
        age = parse_age(args.older_than)
    except ValueError as exc:
        print(f"resched db prune: {exc}", file=sys.stderr)
        return 2
    settings = _settings()
    engine = make_engine(settings.url, settings.sqlite_synchronous)
    try:
        upgrade(engine)
        n = Repository(sessions(engine)).prune(age)
    except StorageError as exc:
        print(f"resched: {exc}", file=sys.stderr)
        return 1
    finally:
        engine.dispose()
    print(f"deleted {n} requests (and their decisions) older than {args.older_than}")
    return 0


def dispatch(args: argparse.Namespace) -> int:
    import httpx

    from service.api.codec import decision_from_body, state_to_body
    from service.mpc.episode import EpisodeSpec, applied_cost, max_steps, scenario
    from service.mpc.plant import Plant
    from service.network.loader import load_case

    s = _settings()
    if args.dump:
        net = load_case(args.case or s.case)
        spec = EpisodeSpec.draw(net, args.seed)
        realised, predicted = scenario(net, spec, "expected" if args.forecast == "expected" else "realised")
        state = Plant(net, realised, spec.s0, spec.depot).state(s.horizon, predicted)
        body = state_to_body(net, state, request_id=f"example-{net.name.lower()}-{state.s0}",
                             rates=args.forecast != "server")
        args.dump.parent.mkdir(parents=True, exist_ok=True)
        args.dump.write_text(_pretty(body))
        print(f"wrote {args.dump}: the {net.name} plant state at s0={state.s0}, N_p={s.horizon}")
        return 0
    key = args.api_key or (s.api_key.get_secret_value() if s.api_key else None)
    headers = {"X-API-Key": key} if key else {}
    client = httpx.Client(base_url=args.url, headers=headers, timeout=300)
    try:
        info = client.get("/network").raise_for_status().json()
    except httpx.HTTPError as exc:
        print(f"resched dispatch: cannot reach {args.url}/network: {exc}", file=sys.stderr)
        return 1
    net = load_case(info["name"].lower()) if info["name"].lower() in ("beijing", "tiny") else load_case()
    if net.digest != info["digest"]:
        print("resched dispatch: the server runs a different case file than this client", file=sys.stderr)
        return 1
    horizon = int(info["horizon"])
    spec = EpisodeSpec.draw(net, args.seed)
    realised, predicted = scenario(net, spec, "expected" if args.forecast == "expected" else "realised")
    plant = Plant(net, realised, spec.s0, spec.depot)
    steps = max_steps(net, spec.s0, horizon, args.steps)
    print(f"case {net.name}: s0={spec.s0}, depot={spec.depot}, seed={spec.seed}, N_p={horizon}, {steps} steps")
    print(f"{'step':>4} {'s0':>5} {'status':<10} {'source':<20} {'objective':>12} {'stage cost':>11} {'latency ms':>10}")
    failures, latencies = 0, []
    for step in range(steps):
        state = plant.state(horizon, predicted)
        body = state_to_body(net, state, request_id=f"dispatch-{spec.seed}-{state.s0}-{time.time_ns()}",
                             rates=args.forecast != "server")
        t = time.perf_counter()
        r = client.post("/reschedule", json=body)
        ms = (time.perf_counter() - t) * 1000
        latencies.append(ms)
        if r.status_code != 200:
            print(f"{step:>4} {state.s0:>5} HTTP {r.status_code}: {r.text[:200]}")
            return 1
        ans = r.json()
        if ans["status"] != "ok":
            failures += 1
            print(f"{step:>4} {state.s0:>5} {ans['status']:<10} {'-':<20} {'-':>12} {'-':>11} {ms:>10.1f}  {ans['reason']}")
            return 1
        applied = plant.apply(decision_from_body(net, ans))
        cost = applied_cost(net, plant, applied)
        print(f"{step:>4} {state.s0:>5} {ans['status']:<10} {ans['provenance']['source']:<20} "
              f"{ans['objective']:>12.2f} {cost:>11.2f} {ms:>10.1f}")
        if args.speedup > 0:
            time.sleep(net.timetable.interval / args.speedup)
    if latencies:
        lat = sorted(latencies)
        print(f"{len(lat)} steps, all feasible; latency p50 {lat[len(lat) // 2]:.1f} ms, max {lat[-1]:.1f} ms")
    return 0


def _pretty(body: dict) -> str:
    """JSON with one line per array row: readable and diffable without one number per line."""
    import re

    text = json.dumps(body, indent=2)
    return re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text) + "\n"
