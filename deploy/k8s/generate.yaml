# yk6d generate as a Kubernetes Indexed Job: pod i of `completions` writes shard i/N (`--shard auto --shards N`,
# with N = completions; Kubernetes tells a pod its JOB_COMPLETION_INDEX but not the count), all into one
# ReadWriteMany volume. Image for image the same dataset as one run. Then `yk6d check-labels /data/OUT`.
#   kubectl apply -f deploy/k8s/generate.yaml     (edit image, claimName, count and completions first)
# A pod that fails is retried (backoffLimitPerIndex) and resumes its shard. Images per node-hour: docs/scale-out.md.
apiVersion: batch/v1
kind: Job
metadata:
  name: yk6d-generate
spec:
  completionMode: Indexed
  completions: 4               # N shards; keep equal to --shards below
  parallelism: 4               # pods at once
  backoffLimitPerIndex: 2      # retries per shard (Kubernetes >= 1.29; drop on older clusters and use backoffLimit)
  podFailurePolicy:            # exit 2 is bad input (a config, a flag): retrying cannot help
    rules:
      - action: FailIndex
        onExitCodes: {operator: In, values: [2]}
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: generate
          image: registry.example.com/yk6d:latest   # an image with yk6d installed (Debian 12 + the README's packages)
          command: ["yk6d", "generate", "--out", "/data/synt", "--count", "20000", "--seed", "0",
                    "--shard", "auto", "--shards", "4"]
          resources:
            requests: {cpu: "2", memory: 2Gi}       # lavapipe renders on the CPU; one shard uses every core it gets
            limits: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: yk6d-data                     # ReadWriteMany (NFS, CephFS, ...): every pod writes into it
