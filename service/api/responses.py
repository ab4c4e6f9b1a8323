"""The JSON response class of the large bodies (the reschedule answer and stored schedules).

A Beijing answer is about 320 kB of floats and ISO times: the standard library encoder took 6-10 ms for it,
orjson about 1 ms. Floats keep full precision (shortest round-trip form), so a client reads the same values.
Unlike the standard renderer orjson writes NaN as ``null`` instead of failing; a served schedule holds none
(every number comes from a feasible LP solution or the validated state).
"""

from __future__ import annotations

from typing import Any

import orjson
from fastapi.responses import JSONResponse


class FastJSONResponse(JSONResponse):
    """``JSONResponse`` rendered by orjson (compact UTF-8, like the standard one)."""

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content)
