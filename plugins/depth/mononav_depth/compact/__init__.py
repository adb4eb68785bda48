"""The compact depth network: a small encoder-decoder trained by ``mononav train-depth``.

``network``: the architecture; ``artifact``: the model folder (weights, card, hash);
``estimator``: the ``compact`` depth estimator; ``training``: data, losses and the trainer.
Importing this package imports nothing heavy; each module imports torch when it needs it.
"""
