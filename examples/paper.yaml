# Table 1 of the paper: five settings x five seeds at the paper's budget (SPEC section 3):
# 128 px canvas, VGG16 receiver, 30k iterations of 64 games. Meant for a GPU cluster:
#   ray up cluster.yaml
#   ray attach cluster.yaml  # then, on the head:
#   python -m sketchsweep launch examples/paper.yaml --address auto --storage s3://BUCKET/sketchsweep
# Four trials share a GPU (gpu: 0.25). On a multi-node cluster storage must be shared
# (s3://, gs:// or NFS).
name: paper
storage: results
settings: [complete, max-step, sender-fixed, one-step, retrieve]
seeds: [0, 1, 2, 3, 4]
gammas: [0.85]
preset: paper
dataset: emoji40            # or a Sketchy / reference-layout / class-folder tree on every node
overrides: {}
resources: {cpu: 4, gpu: 0.25}
max_failures: 3             # spot nodes: retry from the last checkpoint
