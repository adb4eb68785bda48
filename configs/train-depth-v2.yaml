# Training config of compact-hallway-v2: compact-hallway-v1 (configs/train-depth.yaml) fine-tuned on
# 240 more world seeds, none of them v1's. Reproduce it on a 2-core machine (docs/training.md):
#
#   CAM='{"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5, "model": "pinhole"}'
#   mononav record-training-data configs/training-data.yaml --out runs/training-data-standard-480 --seeds 480-599 \
#       --frames-per-world 15 --view-camera "$CAM" --set vehicle.world.appearance.randomize=false \
#       --set vehicle.world.random_obstacles=2
#   mononav record-training-data configs/training-data.yaml --out runs/training-data-random-600 --seeds 600-719 \
#       --frames-per-world 15 --view-camera "$CAM"
#   mononav train-depth configs/train-depth-v2.yaml
#
# Seeds 480-599 have the suites' standard look with two random obstacles, 600-719 randomised looks
# with --artifacts mixed. The standard suite (0-9), the held-out suite (100-109) and every seed
# from 1000 up stay unseen, as for v1 (its seeds were 200-479). Relative paths resolve against this file.
data:
  recordings: [../runs/training-data-standard-480, ../runs/training-data-random-600]
  val_fraction: 0.05
  split_by: seed
  min_depth_m: 0.1
  max_depth_m: 12.0

model:
  input_camera: {width: 160, height: 120, fx: 131.25, fy: 131.25, cx: 79.5, cy: 59.5, model: pinhole}

train:
  init_from: ../plugins/depth/mononav_depth/models/compact-hallway-v1   # fine-tune the shipped v1
  epochs: 2                      # 3150 steps: ~45 min on 2 quiet cores
  batch_size: 16
  lr: 0.0005                     # a quarter of v1's peak: the start is a trained network
  seed: 1
  checkpoint_every_steps: 200

output:
  dir: ../runs/train-compact-v2
  name: compact-hallway-v2
