# Training data for a depth network (docs/training.md): randomised simulator worlds, strong
# analog-camera artifacts (applied to the worlds `--artifacts on|mixed` selects).
#
#   mononav record-training-data configs/training-data.yaml --out data/sim-train --seeds 0-199
#
# Only the vehicle section matters to record-training-data; world.family and world.seed are set
# per world by the command. Seeds 0-999 are training seeds; 1000 up are held out for evaluation.
seed: 0

vehicle:
  type: sim
  world:
    appearance:
      randomize: true            # textures, colours, lighting, hallway width/height, obstacles per seed
    random_obstacles: 0          # drawn per world when appearance.randomize and shapes are on
  camera:
    artifacts:
      noise_std: 4.0
      blobs_per_frame: 0.5
      overexposure_probability: 0.1
      line_glitch_probability: 0.05

# Not used by record-training-data; a run config needs them (and they make
# `mononav eval-depth configs/training-data.yaml --set seed=1000 ...` fly a randomised held-out world).
depth:
  type: oracle
map:
  type: tsdf
planner:
  type: horizon
