# yk6d train data-parallel as a Kubernetes Indexed Job: pod i is rank i (RANK = JOB_COMPLETION_INDEX) of
# WORLD_SIZE = completions; the headless Service gives pod 0 the stable name MASTER_ADDR points at
# (yk6d-train-0.yk6d-train). The ranks sum gradients over Gloo; rank 0 writes the run into the volume.
#   kubectl apply -f deploy/k8s/train.yaml     (edit image, claimName, completions / WORLD_SIZE first)
# A rank that fails ends the others at their next collective (an error naming it); the Job then fails as a
# whole (backoffLimit 0): rerun it with `--resume /data/runs/train/NAME/weights/last.pt`. docs/scale-out.md.
apiVersion: v1
kind: Service
metadata:
  name: yk6d-train
spec:
  clusterIP: None              # headless: DNS names for the Job's pods
  selector:
    job-name: yk6d-train
  ports:
    - {name: rendezvous, port: 29500}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: yk6d-train
spec:
  completionMode: Indexed
  completions: 2               # ranks; keep equal to WORLD_SIZE below
  parallelism: 2               # all ranks at once (they wait for each other at the rendezvous)
  backoffLimit: 0
  template:
    spec:
      subdomain: yk6d-train    # = the Service's name: pod i is yk6d-train-i.yk6d-train
      restartPolicy: Never
      containers:
        - name: train
          image: registry.example.com/yk6d:latest   # an image with yk6d installed (Debian 12 + the README's packages)
          command: ["sh", "-c", "RANK=$JOB_COMPLETION_INDEX exec yk6d train --config configs/recipes/cpu-2h.yaml project=/data/runs/train threads=2"]
          env:
            - {name: WORLD_SIZE, value: "2"}
            - {name: MASTER_ADDR, value: yk6d-train-0.yk6d-train}
            - {name: MASTER_PORT, value: "29500"}
          ports:
            - {containerPort: 29500}
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "2", memory: 6Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: yk6d-data
