# Ray cluster launcher config (AWS) for sketchsweep sweeps: a CPU head that schedules no trial
# and autoscaling GPU workers. Run from the repository root:
#   ray up cluster.yaml                      # the head; workers start as trials need them
#   ray attach cluster.yaml                  # a shell on the head, then:
#   cd ~/sketchsweep && python -m sketchsweep launch examples/paper.yaml \
#       --address auto --storage s3://YOUR-BUCKET/sketchsweep
#   ray down cluster.yaml
# storage must be shared by all nodes (s3:// here: the default ray-autoscaler-v1 instance
# profile may read and write S3). Pretrained senders are made once, in the driver on the head,
# and handed to the trials, so no cache has to be shared.
cluster_name: sketchsweep

max_workers: 8                # all worker nodes together
upscaling_speed: 1.0
idle_timeout_minutes: 10

docker:
  # rayproject/ray:<ray version>-py<python>-<cpu|gpu>: the same Ray and Python as the driver.
  head_image: rayproject/ray:2.60.1-py311-cpu
  worker_image: rayproject/ray:2.60.1-py311-gpu
  container_name: ray_container
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536

provider:
  type: aws
  region: us-west-2
  availability_zone: us-west-2a,us-west-2b
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

available_node_types:
  head:
    # No CPU for Ray on the head: trials go to workers; the driver (launch) runs here.
    resources: {"CPU": 0}
    node_config:
      InstanceType: m5.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 200
  gpu_worker:
    # One A10G and 16 vCPUs: four trials of examples/paper.yaml (cpu: 4, gpu: 0.25) per node.
    # For H100s use p5.48xlarge (8 GPUs, 192 vCPUs: 32 such trials) and resources to match.
    min_workers: 0
    max_workers: 8
    resources: {"CPU": 16, "GPU": 1}
    node_config:
      InstanceType: g5.4xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 200
      InstanceMarketOptions:
        MarketType: spot      # trials resume from their last checkpoint (max_failures)

head_node_type: head

file_mounts:
  ~/sketchsweep: .            # this repository, on every node

rsync_exclude:
  - results/
  - "**/__pycache__"
  - .git/

setup_commands:
  - pip install -q -e ~/sketchsweep

head_setup_commands:
  - pip install -q 'boto3>=1.4.8'

worker_setup_commands: []

head_start_ray_commands:
  - ray stop
  - >-
    ulimit -n 65536; ray start --head --port=6379 --num-cpus=0
    --object-manager-port=8076 --autoscaling-config=~/ray_bootstrap_config.yaml
    --dashboard-host=0.0.0.0

worker_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --address=$RAY_HEAD_IP:6379 --object-manager-port=8076
