import json

import numpy as np

from filic.cli import main
from filic.data.collection import recorded_camera_supersample
from filic.data.lerobot import LeRobotDataset


def test_collect_small_dataset_and_resume(tmp_path, capsys):
    root = tmp_path / "ds"
    args = ["collect", "--episodes", "2", "--out", str(root), "--workers", "1", "--image-size", "32x48"]
    assert main(args) == 0
    ds = LeRobotDataset.open(root)
    assert ds.num_episodes == 2
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    assert record["single_shot_episodes"] == 1 and record["corrective_episodes"] == 1
    assert record["expert_success_rate"] == 1.0
    assert record["camera_supersample"] == 2
    ep = ds.episode(1)
    # action = the commanded target, not the measured pose
    assert not np.allclose(ep["action"], ep["observation.state"], atol=1e-4)
    assert ds.episode_meta(1)["corrective"] is True
    # resume: ask for one more; the first two stay as they were
    first = ds.episode(0)["observation.wrench"].copy()
    assert main([*args[:2], "3", *args[3:]]) == 0
    ds = LeRobotDataset.open(root)
    assert ds.num_episodes == 3
    np.testing.assert_array_equal(ds.episode(0)["observation.wrench"], first)
    assert main(["dataset", "check", str(root)]) == 0
    assert recorded_camera_supersample(root) == 2
    # a recording made with point-sampled cameras (before the setting) is not continued with other pictures
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    del record["camera_supersample"]
    (root / "meta" / "filic_collection.json").write_text(json.dumps(record))
    assert recorded_camera_supersample(root) == 1
    assert main([*args[:2], "4", *args[3:]]) == 2
    assert "camera supersample 1" in capsys.readouterr().err
    assert LeRobotDataset.open(root).num_episodes == 3
