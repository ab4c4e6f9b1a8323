# Capacity on every label (issue 30: the 32-unit nets end training at a train loss of 0.56 and miss the
# networks-alone target): 32, 64 and 128 units side by side on the same data, without dropout, which lost in
# every wide-28k pair. 12 configurations; the 12-minute cap keeps the sweep near an hour on two workers.
base:
  loss: ce
  dropout: 0.0
  plateau: true
  epochs: 200
  patience: 10
  batch_size: 32
  max_minutes: 12
grid:
  hidden: [32, 64, 128]
  lr: [1.0e-3, 1.0e-4]
  mask: [false, true]
