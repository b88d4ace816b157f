# push-sweep.toml's robustness sweep as a Kubernetes Indexed Job: one pod per shard, each told
# its index by JOB_COMPLETION_INDEX. The image is scenarios/sweeps/Dockerfile's:
#   docker build -f scenarios/sweeps/Dockerfile -t tandem-scenarios .
#   kubectl apply -f scenarios/sweeps/examples/k8s-indexed-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: tandem-push-sweep
spec:
  completionMode: Indexed
  # One index per shard; SHARDS below must be the same number (pods are not told this one).
  completions: 8
  parallelism: 8
  # Retries count per shard (Kubernetes 1.29 or later), so one bad node does not end the rest.
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        # Lets the image's user (10001) write to a mounted claim.
        fsGroup: 10001
      containers:
        - name: sweep
          image: tandem-scenarios:latest
          imagePullPolicy: IfNotPresent
          command: ["sh", "-c"]
          args:
            - |
              set -eu
              export TANDEM_SHARD="${JOB_COMPLETION_INDEX}/${SHARDS}"
              # exec: the pod's SIGTERM (eviction, deletion) reaches the runner, which stops
              # its trials; the index retried into the same folder resumes the shard.
              exec tandem-scenarios sweep "${SWEEP:-scenarios/sweeps/push-sweep.toml}" \
                --trials "${TRIALS:-1000}" --seed "${SEED:-1}" --jobs "${JOBS:-1}" \
                --out "${OUT:-/out}/shard-${JOB_COMPLETION_INDEX}"
          env:
            - name: SHARDS
              value: "8"
            - name: TRIALS
              value: "1000"
            - name: SEED
              value: "1"
            - name: OUT
              value: /out
            # As many trials at once as the CPUs requested, not the node's (nproc would count those).
            - name: JOBS
              valueFrom:
                resourceFieldRef:
                  resource: requests.cpu
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        # An emptyDir ends with its pod, shards and all: for real runs use a ReadWriteMany
        # PersistentVolumeClaim (persistentVolumeClaim: {claimName: ...}) shared by every pod,
        # then merge from one more pod mounting it, once the Job is complete:
        #   kubectl wait --for=condition=complete job/tandem-push-sweep --timeout=4h
        #   tandem-scenarios sweep-merge /out/shard-*/ --out /out/merged   (in that pod)
        - name: out
          emptyDir: {}
