"""The body model's machinery: model files, the forward pass (lbs), families, SMPL parameters on disk."""
