# NOT A SETTING FOR IDENTIFICATION (a paper comparison with slow filters; see below).
# The paper's extended test (Table 5, Figure 5): MNEKFs of 2 to 6 internal filters, their
# initial T2 spread evenly over [0.5, 6.5] T2N, against true T2 on a grid of 25 values
# over the same interval. Base scenario: paper/test1_slow.yaml (same plant, reference, noise
# and the slow filters under which the paper's comparisons show).
# NOT A SETTING FOR IDENTIFICATION: it reproduces a comparison of the paper; to identify a
# drive start from scenarios/identify.yaml.
#   cosim sweep scenarios/extended.yaml
name: extended
description: "MNEKF with n = 2..6 internal filters (Table 5) for 25 true T2 in [0.5, 6.5] T2N"
base: paper/test1_slow.yaml
axes:
  estimators[0].initial_T2:
    - [6.5 T2N, 0.5 T2N]
    - [6.5 T2N, 3.5 T2N, 0.5 T2N]
    - [6.5 T2N, 4.5 T2N, 2.5 T2N, 0.5 T2N]
    - [6.5 T2N, 5 T2N, 3.5 T2N, 2 T2N, 0.5 T2N]
    - [6.5 T2N, 5.3 T2N, 4.1 T2N, 2.9 T2N, 1.7 T2N, 0.5 T2N]
  plant.parameters.T2: {from: 0.5, to: 6.5, count: 25, unit: T2N}
report: figure5
