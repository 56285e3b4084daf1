# The merge of the dataset that shards-job.yaml wrote, once that Job is complete:
#   kubectl wait --for=condition=complete --timeout=24h job/arsynth-shards
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
# It checks that every unit is present exactly once and that all shards ran the same config
# and version, then writes manifest.json (and the merged COCO file for a composite run, or the
# exports a generate config asks for; the BOP export draws every object alone again, so with
# output.bop this Job needs the shards' GPU resources and their inputs mounted as they were).
# Missing units are listed with the shard index to re-run. Running it twice changes nothing.
apiVersion: batch/v1
kind: Job
metadata:
  name: arsynth-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: arsynth:latest
          args: ["merge", "/data/shoes"]
          env:
            # The shards' mesh cache (the BOP export reads the levels of detail they derived).
            - name: ARSYNTH_CACHE_DIR
              value: /data/arsynth-cache
          volumeMounts:
            - { name: dataset, mountPath: /data }
      volumes:
        - name: dataset
          persistentVolumeClaim: { claimName: arsynth-dataset }
