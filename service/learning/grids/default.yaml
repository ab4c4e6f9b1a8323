# The default sweep: 2^6 = 64 configurations; fields of service.learning.train.TrainConfig.
# [P2] varied five binary factors (here lr, hidden, dropout, mask, plateau) and a 4-way state variant to
# reach 64; we keep one reduced state and vary the loss instead (CE, and the paper's MSE on the softmax).
base:
  epochs: 200
  patience: 10
  batch_size: 32
  max_minutes: 60
grid:
  lr: [1.0e-3, 1.0e-4]
  hidden: [32, 256]
  dropout: [0.0, 0.5]
  mask: [false, true]
  plateau: [false, true]
  loss: [ce, mse]
