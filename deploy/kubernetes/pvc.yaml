# The volume every slice and the merge share: ReadWriteMany, since the
# slices run on several nodes at once. Pick a storage class that offers it
# (NFS, CephFS, a cloud file store).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: railsteer-runs
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 5Gi
