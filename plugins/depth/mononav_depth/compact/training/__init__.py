"""``mononav train-depth``: supervised training of the compact depth network.

``config``: the training config (YAML, validated like a run config); ``data``: image/depth pairs
from recordings (and teacher labels); ``losses``: the losses of the field; ``trainer``: the loop
with resumable checkpoints, logs and the model folder it writes; ``report``: curves and card.
"""
