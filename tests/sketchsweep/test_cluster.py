"""cluster.yaml passes Ray's own cluster-launcher validation."""

from __future__ import annotations

from pathlib import Path

import yaml
from ray.autoscaler._private.util import prepare_config, validate_config

CLUSTER = Path(__file__).parents[2] / "cluster.yaml"


def test_cluster_yaml_is_valid_for_the_ray_launcher():
    raw = yaml.safe_load(CLUSTER.read_text())
    config = prepare_config(raw)  # merged with Ray's AWS defaults, as `ray up` does
    validate_config(config)
    head = config["available_node_types"][config["head_node_type"]]
    assert head["resources"] == {"CPU": 0}
    assert any("--num-cpus=0" in c for c in config["head_start_ray_commands"])
    workers = [
        t for n, t in config["available_node_types"].items() if n != config["head_node_type"]
    ]
    assert all(t["min_workers"] == 0 and t["resources"].get("GPU", 0) >= 1 for t in workers)
    import ray

    version = ray.__version__
    assert config["docker"]["worker_image"] == f"rayproject/ray:{version}-py311-gpu"
    assert config["file_mounts"] == {"~/sketchsweep": "."}
