"""Training: typed configs, imitation learning, pre-training, checkpoints that resume exactly, DDP."""
