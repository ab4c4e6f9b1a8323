"""Regenerate the decision-view example pair and print the answer sizes of the shipped example.

    PYTHONPATH=. python examples/generate.py            # writes examples/reschedule-decision-{request,answer}.json
    PYTHONPATH=. python examples/generate.py --models DIR   # another ensemble (an empty DIR: the fallback ladder)

The request is the Beijing plant state of ``examples/reschedule-request.json`` (itself made by
``python -m lab dispatch --dump examples/reschedule-request.json``) without forecast rates (the server's expected
profile is used), with a request id and a service day. The answer comes from the real app in-process: the
Beijing case, the bundled ensemble in models/ (or ``--models``), a throw-away SQLite file. Its schedule id, timings and
model version change from run to run; nothing in it is edited by hand.
"""

from __future__ import annotations

import gzip
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fastapi.testclient import TestClient  # noqa: E402

from lab.simulation.dispatch import _pretty  # noqa: E402
from service.api.app import create_app  # noqa: E402
from service.settings import load_settings  # noqa: E402


def main() -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=Path, default=HERE.parent / "models", help="ensemble directory")
    args = ap.parse_args()
    full_request = json.loads((HERE / "reschedule-request.json").read_text())
    request = {k: v for k, v in full_request.items() if k != "lines"}
    request |= {
        "request_id": "example-decision-1",
        "service_day": "2026-12-16",
        "lines": [{k: v for k, v in ln.items() if k != "rates"} for ln in full_request["lines"]],
    }
    with tempfile.TemporaryDirectory() as tmp:
        settings = load_settings(case="beijing", data_dir=Path(tmp) / "data", database_url=None, models_dir=args.models)
        with TestClient(create_app(settings)) as client:
            t = time.time()
            while client.get("/readyz").status_code != 200:
                if client.get("/models").json()["state"] == "failed" or time.time() - t > 600:
                    raise SystemExit(f"not ready: {client.get('/readyz').text}")
                time.sleep(0.2)
            r = client.post(
                "/reschedule", params={"view": "decision"}, json=request, headers={"accept-encoding": "identity"}
            )
            if r.status_code != 200 or r.json()["status"] != "ok":
                raise SystemExit(f"HTTP {r.status_code}: {r.text[:500]}")
            answer = r.json()
            full = client.get(f"/schedules/{answer['schedule_id']}", headers={"accept-encoding": "identity"})
            wire = client.get(f"/schedules/{answer['schedule_id']}", headers={"accept-encoding": "gzip"})
            wire_bytes = int(wire.headers["content-length"])
    (HERE / "reschedule-decision-request.json").write_text(_pretty(request))
    (HERE / "reschedule-decision-answer.json").write_text(_pretty(answer))
    print(
        f"decision view: {len(r.content)} bytes; full view: {len(full.content)} bytes, "
        f"{wire_bytes} bytes gzip-compressed on the wire ({len(gzip.compress(full.content, 9))} at level 9)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
