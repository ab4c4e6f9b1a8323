#!/usr/bin/env bash
# Roll out the service with plain kubectl: migrate first, then the Deployment.
#
#   deploy/k8s/rollout.sh NAMESPACE [KUSTOMIZATION_DIR]     (default dir: deploy/k8s/base)
#
# 1. the Secret `resched` must exist (see deploy/k8s/base/secret.template.yaml);
# 2. the previous migration Job is deleted (a Job's pod template is immutable, so a new image needs a new Job);
# 3. only the Job is applied (label selector) and awaited: a failed migration stops here, the running
#    Deployment keeps serving the old version;
# 4. everything is applied and the Deployment's roll-out awaited.
set -euo pipefail

ns=${1:?usage: rollout.sh NAMESPACE [KUSTOMIZATION_DIR]}
dir=${2:-"$(dirname "$0")/base"}
timeout_s=${ROLLOUT_TIMEOUT_S:-600}
k() { kubectl --namespace "$ns" "$@"; }

if ! k get secret resched >/dev/null 2>&1; then
    echo "rollout: Secret 'resched' not found in namespace $ns; create it first (secret.template.yaml)" >&2
    exit 1
fi

k delete job resched-migrate --ignore-not-found --wait=true
k apply -k "$dir" --selector app.kubernetes.io/component=migrate

# Wait for Complete or Failed (kubectl wait knows only one condition at a time).
deadline=$((SECONDS + timeout_s))
while :; do
    conditions=$(k get job resched-migrate -o jsonpath='{range .status.conditions[?(@.status=="True")]}{.type}{" "}{end}')
    case " $conditions " in
        *" Complete "*) echo "rollout: migration complete"; break ;;
        *" Failed "*) failed="failed" ;;
        *) failed=""; [ "$SECONDS" -lt "$deadline" ] || failed="did not finish in ${timeout_s} s" ;;
    esac
    if [ -n "$failed" ]; then
        echo "rollout: migration $failed; its log:" >&2
        k logs job/resched-migrate --tail=100 >&2 || true
        exit 1
    fi
    sleep 2
done

k apply -k "$dir"
k rollout status deployment/resched --timeout="${timeout_s}s"
