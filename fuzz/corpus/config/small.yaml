dataset: synthetic:poster
max_frames: 7
tracker:
  name: icp-p2l-projective
  icp:
    iterations: [3, 2, 1]
    max_distance: 0.05
backend:
  enabled: false
  loop_loss: huber
