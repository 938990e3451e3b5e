"""Closed-loop exploration (the paper, Sec. V-C): the depth network picks the grip, the tactile network
predicts, and the robot re-tries while the prediction is not confident."""
