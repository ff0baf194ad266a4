# A benchmark campaign as a Kubernetes Indexed Job, one slice per pod; docs/CAMPAIGNS.md.
# The image holds the release binaries in /opt/pgap/bin and the worlds in /opt/pgap/worlds;
# the slices write to a shared volume, merged afterwards with
#   sim-feeder bench merge /campaign/shard-* --out /campaign/all
# (for instance by a second Job mounting the same claim).
apiVersion: batch/v1
kind: Job
metadata:
  name: pgap-campaign
spec:
  completionMode: Indexed
  completions: 16          # N slices
  parallelism: 16
  backoffLimitPerIndex: 1  # a slice that fails is retried once, alone
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bench
          image: registry.example.com/pgap-bench:latest
          resources:
            requests: { cpu: "2", memory: 2Gi }
            limits: { cpu: "2", memory: 4Gi }
          env:
            - name: SLICES
              value: "16"  # keep equal to completions
            - name: BENCH_ARGS
              value: "--paper --seeds 0-9,40-99"
          command: ["/bin/sh", "-c"]
          # JOB_COMPLETION_INDEX counts from 0; shards count from 1.
          args:
            - >-
              K=$((JOB_COMPLETION_INDEX + 1));
              exec /opt/pgap/bin/sim-feeder bench --scenarios /opt/pgap/worlds/scenarios.csv
              $BENCH_ARGS --jobs 2 --shard $K/$SLICES --out /campaign/shard-$K
          volumeMounts:
            - { name: campaign, mountPath: /campaign }
            # iceoryx2 keeps its shared memory in /dev/shm, 64 MiB by default in a container.
            - { name: shm, mountPath: /dev/shm }
      volumes:
        - name: campaign
          persistentVolumeClaim: { claimName: pgap-campaign }
        - name: shm
          emptyDir: { medium: Memory, sizeLimit: 1Gi }
