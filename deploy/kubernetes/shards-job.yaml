# One arsynth dataset as a Kubernetes Indexed Job: `completions` pods, each one shard.
#   kubectl apply -f deploy/kubernetes/dataset-volume.yaml   # once: the shared volume
#   kubectl apply -f deploy/kubernetes/shards-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/arsynth-shards
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
# Kubernetes sets JOB_COMPLETION_INDEX in each pod (0 .. completions-1); the shard count
# comes from ARSYNTH_SHARDS, which must equal `completions` (arsynth refuses an index at or
# past it). Every pod writes into the same dataset folder on a ReadWriteMany volume, each
# its own journal. An evicted or failed pod is retried (backoffLimitPerIndex) with the same
# index and resumes: finished sequences are checked against its journal and skipped.
# Eviction sends SIGTERM: arsynth finishes the frame in flight, records its journal and
# exits 143 within terminationGracePeriodSeconds. The mesh cache is on the shared volume beside
# the dataset (ARSYNTH_CACHE_DIR): what one pod derives from a mesh, the others read.
apiVersion: batch/v1
kind: Job
metadata:
  name: arsynth-shards
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 60
      containers:
        - name: arsynth
          # An image with arsynth on PATH and Mesa (lavapipe/llvmpipe) or a GPU driver.
          image: arsynth:latest
          args: ["generate", "--config", "/config/shoes.toml", "--out", "/data/shoes", "--quiet"]
          env:
            - name: ARSYNTH_SHARDS
              value: "16"
            - name: ARSYNTH_CACHE_DIR
              value: /data/arsynth-cache
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: dataset, mountPath: /data }
            - { name: config, mountPath: /config, readOnly: true }
      volumes:
        - name: dataset
          persistentVolumeClaim: { claimName: arsynth-dataset }
        - name: config
          configMap: { name: arsynth-config }
