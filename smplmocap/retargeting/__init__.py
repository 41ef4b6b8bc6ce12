"""What the imitator uses: rest alignment, the shape fit, fingers, foot contacts and placement, the fidelity report."""
