# The Monte Carlo study as a Kubernetes Indexed Job: one shard per completion index, written to
# a shared volume; then `needle merge /results/montecarlo-*.json --json montecarlo.json`.
#   kubectl apply -f docs/cluster/montecarlo-job.yaml
# Keep completions and SHARDS equal; the image must have `needle` on its PATH (docs/cluster.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: steer-montecarlo
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimit: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/steer:latest
          resources:
            requests:
              cpu: "4"
              memory: 1Gi
          env:
            - name: SHARDS
              value: "16"
            - name: TRAJECTORIES
              value: "200000"
            - name: SEED
              value: "1"
            - name: RESULTS
              value: /results
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              needle montecarlo --trajectories "$TRAJECTORIES" --seed "$SEED" \
                --shard "$JOB_COMPLETION_INDEX/$SHARDS" --threads 4 \
                --json "$RESULTS/montecarlo-$JOB_COMPLETION_INDEX.json"
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: steer-results
