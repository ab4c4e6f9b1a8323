# The retrain on every label, narrow and wide demand (a time-limited build on a 2-core machine without bfloat16
# kernels): the 32-unit, cross-entropy half of the default grid, 16 configurations. The old bundle's first
# network is one of them; 32 units keep inference at a quarter of the 256-unit cost and the bundle near 2 MB.
base:
  hidden: 32
  loss: ce
  epochs: 200
  patience: 10
  batch_size: 32
  max_minutes: 12
grid:
  lr: [1.0e-3, 1.0e-4]
  dropout: [0.0, 0.5]
  mask: [false, true]
  plateau: [false, true]
