"""The API version: in the OpenAPI info and every response body. A breaking change gets a new path prefix.

1.1 (from 1.0): ISO times carry their UTC offset and ``service_day`` defaults to the service day in the case's
time zone (``time_zone`` in answers and ``GET /network``); trip ids (``trip``) and per-platform compositions on
every scheduled service and in the decision; ``?view=decision``; gzip for answers of 1 KB or more; times rounded
to 1e-3 s; ``free_units``/``order`` only with ``?internals=true``; strict types (a number sent as a string or a
boolean for a number is a 422), invalid UTF-8 and JSON nested deeper than 8 are 422 ``invalid-request``;
``GET /problems/{slug}``; states that contradict the operating rules are 422 ``invalid-state``.
"""

API_VERSION = "1.1"
