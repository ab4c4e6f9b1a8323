# Kustomize base of the rescheduling service. Overlays set the namespace, the image and the replica range:
#
#   kustomize build deploy/k8s/base        # or: kubectl kustomize deploy/k8s/base
#
# Not listed on purpose: secret.template.yaml (a template; create the real Secret out of band, see
# docs/deploy.md). The migration Job is listed so GitOps tools run it as a pre-sync hook; with plain
# kubectl use deploy/k8s/rollout.sh, which applies and waits for it before the Deployment.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

labels:
  - pairs:
      app.kubernetes.io/part-of: resched
    includeSelectors: false

resources:
  - configmap.yaml
  - migrate-job.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml

images:
  - name: resched
    newName: resched
    newTag: 0.1.0
