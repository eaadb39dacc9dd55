"""Image-to-image preprocessing of IR (and colour) frames: CLEAR-IR, U-Net and the classical baselines."""
