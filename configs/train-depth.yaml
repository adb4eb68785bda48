# Training config of compact-hallway-v1 (plugins/depth/mononav_depth/models/compact-hallway-v1, its
# MODEL_CARD.md has the figures): the start that configs/train-depth-v2.yaml fine-tunes into the shipped
# compact-hallway-v2. Reproduce it on a 2-core machine (docs/training.md):
#
#   CAM='{"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5, "model": "pinhole"}'
#   mononav record-training-data configs/training-data.yaml --out runs/training-data --seeds 200-359 \
#       --frames-per-world 15 --view-camera "$CAM" --workers 2
#   mononav record-training-data configs/training-data.yaml --out runs/training-data-standard --seeds 400-479 \
#       --frames-per-world 15 --view-camera "$CAM" --set vehicle.world.appearance.randomize=false \
#       --set vehicle.world.random_obstacles=2
#   mononav train-depth configs/train-depth.yaml
#
# Randomised worlds (seeds 200-359) and worlds with the suites' standard look (seeds 400-479):
# the standard suite (0-9), the held-out suite (100-109) and every seed from 1000 up are worlds
# this model never saw. Relative paths resolve against this file.
data:
  recordings: [../runs/training-data, ../runs/training-data-standard]
  val_fraction: 0.05             # 5 % of the world seeds (all their families) for validation
  split_by: seed
  min_depth_m: 0.1
  max_depth_m: 12.0

model:
  input_camera: {width: 160, height: 120, fx: 131.25, fy: 131.25, cx: 79.5, cy: 59.5, model: pinhole}  # the Kinect's view at 1/4 size

train:
  epochs: 2                      # 2992 steps: ~45 min on 2 quiet cores (0.8 s a step), ~2 h at load 8-10
  batch_size: 16
  lr: 0.002
  seed: 0
  checkpoint_every_steps: 200

output:
  dir: ../runs/train-compact
  name: compact-hallway-v1
