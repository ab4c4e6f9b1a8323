#!/bin/sh
# POST a state and read the answer gzip-compressed: --compressed sends Accept-Encoding: gzip and inflates the
# answer; -w prints how many bytes travelled. The service compresses every answer of 1 KB or more.
#
#   sh examples/curl-gzip.sh                                  # full view of the shipped Beijing state
#   VIEW=decision sh examples/curl-gzip.sh                    # only what to apply now (about 8 KB)
#   URL=http://host:8000 RESCHED_API_KEY=... BODY=state.json sh examples/curl-gzip.sh
set -eu
URL=${URL:-http://127.0.0.1:8000}
VIEW=${VIEW:-full}
BODY=${BODY:-examples/reschedule-decision-request.json}
OUT=${OUT:-/dev/stdout}
curl -sS --fail-with-body --compressed -X POST "$URL/reschedule?view=$VIEW" \
     -H 'content-type: application/json' ${RESCHED_API_KEY:+-H "X-API-Key: $RESCHED_API_KEY"} \
     --data-binary @"$BODY" -o "$OUT" \
     -w '%{stderr}%{http_code} %{size_download} bytes on the wire\n'
