"""Locomotion: the run model shared by hardware and twin, gait segmentation, per-cycle advance, energy and cost of transport."""
