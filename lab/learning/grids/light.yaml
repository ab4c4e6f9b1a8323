# Light-demand specialists (issue 30): trained on datasets/beijing-light and datasets/beijing-wide-early only, to
# test whether the networks' 3-20 % at light demand before 08:00 comes from the share of such labels in the whole
# training set. It does not: on 16 fresh light early states these four nets' best plan is 6.8 % above the optimum,
# the bundle's 6.4 %, and 12.1 % with --state full (training/light-8k, light-full-8k; results log, 2026-12-24
# 04:48). 4 configurations, a few minutes each.
base:
  loss: ce
  dropout: 0.0
  plateau: true
  epochs: 200
  patience: 10
  batch_size: 32
  max_minutes: 6
grid:
  hidden: [64, 128]
  lr: [1.0e-3]
  mask: [false, true]
