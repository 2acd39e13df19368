"""Dataset tools, training and evaluation of face-emotion models (the paper's Sections 3.3 and 4)."""
