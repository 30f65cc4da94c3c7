# One slice of a railsteer job per index of an Indexed Job (Kubernetes 1.24
# or later). run.sh applies it, waits, then starts merge-job.yaml. Keep
# SHARDS equal to completions. Each Job writes under /runs/<its uid>, so a
# rerun never mixes with an earlier one's slices.
apiVersion: batch/v1
kind: Job
metadata:
  name: railsteer-slices
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slice
          image: railsteer:latest
          command: ["/opt/railsteer/run-shard.sh"]
          env:
            - name: SHARDS
              value: "8"
            - name: RAILSTEER_JOB
              value: campaign
            - name: JOB_UID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.labels['batch.kubernetes.io/controller-uid']
            - name: RUNS
              value: /runs/$(JOB_UID)
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: runs
              mountPath: /runs
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: railsteer-runs
