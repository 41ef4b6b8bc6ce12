"""Readers of capture formats other than Acclaim (asf_amc.py): BVH, FBX."""
