# One campaign as a Kubernetes indexed job: pod k runs shard k of `completions` into
# /results/shard=k. eha-mc reads k from JOB_COMPLETION_INDEX, which the indexed job sets; the
# count is not in the pod's environment, so it is passed as --shards and must equal
# `completions`. Merge afterwards with `eha-mc summary /results` (for instance as a second
# Job mounting the same volume).
#
#   kubectl apply -f examples/kubernetes/campaign-job.yaml
#
# The image holds the eha-mc binary and the campaign file; the volume must be shared by all
# pods (ReadWriteMany). --resume makes a retried pod continue from its finished chunks, and
# Kubernetes' SIGTERM stops eha-mc after its chunk in progress (within the grace period).
apiVersion: batch/v1
kind: Job
metadata:
  name: eha-mc-bench
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 60
      containers:
        - name: eha-mc
          image: registry.example.invalid/eha-mc:0.1.0
          command:
            - eha-mc
            - campaign
            - /campaigns/bench.toml
            - --out
            - /results
            - --shards
            - "8"          # = completions
            - --resume
          env:
            - name: RAYON_NUM_THREADS
              value: "2"
          resources:
            requests: { cpu: "2", memory: 512Mi }
            limits: { cpu: "2", memory: 1Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: eha-mc-results
