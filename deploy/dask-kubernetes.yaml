# A DaskCluster for the dask-kubernetes operator (https://kubernetes.dask.org):
#   helm install --repo https://helm.dask.org --create-namespace -n dask-operator dask-kubernetes-operator
#   kubectl apply -f deploy/dask-kubernetes.yaml
#   crustflow process --store /data/stores/CRUISE01.zarr --scheduler tcp://crustflow-scheduler.survey:8786
# The image is this repository installed (any Python 3.11 image + `pip install .`); the stores must be on
# a volume every pod mounts at the same path (here the PersistentVolumeClaim `survey-stores`).
apiVersion: kubernetes.dask.org/v1
kind: DaskCluster
metadata:
  name: crustflow
  namespace: survey
spec:
  worker:
    replicas: 8
    spec:
      containers:
        - name: worker
          image: ghcr.io/example/crustflow:0.1.0
          imagePullPolicy: IfNotPresent
          args: [dask, worker, --name, $(DASK_WORKER_NAME), --nthreads, "1", --memory-limit, 4GiB,
                 --dashboard, --dashboard-address, "8788"]
          ports:
            - {name: http-dashboard, containerPort: 8788, protocol: TCP}
          resources:
            requests: {cpu: "1", memory: 4Gi}
            limits: {cpu: "1", memory: 4Gi}
          volumeMounts:
            - {name: stores, mountPath: /data/stores}
      volumes:
        - name: stores
          persistentVolumeClaim: {claimName: survey-stores}
  scheduler:
    spec:
      containers:
        - name: scheduler
          image: ghcr.io/example/crustflow:0.1.0
          imagePullPolicy: IfNotPresent
          args: [dask, scheduler]
          ports:
            - {name: tcp-comm, containerPort: 8786, protocol: TCP}
            - {name: http-dashboard, containerPort: 8787, protocol: TCP}
          readinessProbe:
            httpGet: {port: http-dashboard, path: /health}
            initialDelaySeconds: 5
            periodSeconds: 10
    service:
      type: ClusterIP
      selector:
        dask.org/cluster-name: crustflow
        dask.org/component: scheduler
      ports:
        - {name: tcp-comm, protocol: TCP, port: 8786, targetPort: tcp-comm}
        - {name: http-dashboard, protocol: TCP, port: 8787, targetPort: http-dashboard}
