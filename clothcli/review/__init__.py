"""Manual review of gripping iterations: the queue, verdicts, inspection, contact-sheet export.

In the paper a person marks the iterations whose GelSight images are not clear; only valid iterations
train the tactile networks, and the verdict is the depth network's success label. Every verdict goes to
the catalog as its own committed write, with history, so nothing decided is ever lost.
"""
