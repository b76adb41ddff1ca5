# The adaptive drive of scenarios/adaptive.yaml with changes of the load nobody announces: the
# load's T2 falls from 4 to 1.5 T2N at 3 s and rises to 3.5 T2N at 9 s, and the estimator is not
# told (no resets); it detects the changes from its innovations (changes: detect) and corrects
# its members at them. After a decrease the paper's reset scheme fails (README, "What we found");
# this is the variant that has to work on a running machine.
#  - plant: fmus/TwoMassPlant.fmu, true T2 = 4 T2N, 1.5 T2N from 3 s, 3.5 T2N from 9 s;
#  - controller: fmus/AdaptiveController.fmu (modelica/TwoMassDrive/AdaptiveStateController.mo),
#    sampled every 5 ms, its gains placed for the identified T2 bounded to [0.5, 6.5] T2N; it
#    measures the motor speed and takes the rest from the estimator, one step later;
#  - reference and load as in Figure 8 and after it: speed changes every 1.5-2 s, load steps;
#  - estimator: three filters started at 5, 3 and 1 T2N, gamma = 1e5, beta = 10, P0 = 1 as in
#    Table 7, no resets, changes detected; Q, R and the discretisation the identification defaults.
# `cosim adaptive` runs this with its variants (a single NEKF in the loop, the ideal and the
# fixed controller); see the documentation, "The adaptive drive".
name: adaptive_unannounced
description: "Adaptive speed control with the MNEKF in the loop, changes of the load not announced"
T2N: 0.203
step: 0.005
duration: 14.0
plant:
  fmu: ../fmus/TwoMassPlant.fmu
  parameters: {T2: 4 T2N}
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms}
  events:
    - {time: 3.0, set: {T2: 1.5 T2N}}
    - {time: 9.0, set: {T2: 3.5 T2N}}
components:
  - name: controller
    fmu: ../fmus/AdaptiveController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: MNEKF.w2, ms: MNEKF.ms, mL: MNEKF.mL, T2Hat: MNEKF.T2}
    outputs: {me: me, T2_design: T2Design}
order: [plant, controller]
signals:
  speed_reference: {type: steps, steps: [[0.05, 0.5], [1.5, -0.5], [3.5, 0.5], [5.0, 0.0], [6.5, -0.5],
                                       [8.0, 0.5], [9.5, -0.5], [11.0, 0.5], [12.5, 0.0]]}
  load_torque: {type: steps, steps: [[1.0, 0.5], [4.2, 0.0], [4.6, 0.5], [7.2, 0.2], [10.2, 0.5]]}
noise:
  seed: 1
  std: {w1: 0.001}
estimators:
  - name: MNEKF
    type: MNEKF
    changes: detect
    initial_T2: [5 T2N, 3 T2N, 1 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      P0: [1, 1, 1, 1, 1]
outputs:
  formats: [csv]
  figures: true
