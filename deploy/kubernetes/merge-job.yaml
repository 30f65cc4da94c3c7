# The merge of the slices of one railsteer-slices Job: run.sh fills in
# RUNS_OF_SLICES with /runs/<that Job's uid>.
apiVersion: batch/v1
kind: Job
metadata:
  name: railsteer-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: railsteer:latest
          command: ["/opt/railsteer/merge.sh"]
          env:
            - name: RUNS
              value: RUNS_OF_SLICES
          volumeMounts:
            - name: runs
              mountPath: /runs
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: railsteer-runs
