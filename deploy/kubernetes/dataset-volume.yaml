# The volume every shard writes into: ReadWriteMany, so pods on several nodes share it
# (NFS, CephFS, EFS, Filestore …; set storageClassName to one your cluster offers).
# Config for the shards: kubectl create configmap arsynth-config --from-file=shoes.toml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: arsynth-dataset
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 200Gi }
