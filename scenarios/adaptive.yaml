# The adaptive drive of the paper's Section 6 (Figure 7, Table 7): the MNEKF's online T2, load
# speed, shaft torque and load torque retune and feed the speed controller every step.
#  - plant: fmus/TwoMassPlant.fmu, true T2 = 2 T2N, changed to 4 T2N at 3 s (a known change);
#  - controller: fmus/AdaptiveController.fmu (modelica/TwoMassDrive/AdaptiveStateController.mo),
#    sampled every 5 ms, its gains placed for the identified T2 bounded to [0.5, 6.5] T2N; it
#    measures the motor speed and takes the rest from the estimator, one step later;
#  - reference and load as in Figure 8: a speed step at the start, the load onset at 1 s, a
#    speed change at 1.5 s; after the T2 change further speed changes and a load step;
#  - estimator (Table 7): three filters started at 5, 3 and 1 T2N, gamma = 1e5, beta = 10,
#    P0 = 1; at the change NEKF1 and NEKF3 are reset to their initial values, NEKF2 runs on.
#    R and the discretisation are the identification defaults (the paper gives none), Q too
#    except for the random walk of 1/T2: 1e-6, ten times the default, because the paper's
#    scheme needs it: NEKF2, never reset, follows the change only through that walk (with the
#    default 1e-7 the fused T2 is not within 5 % for good by the end; docs, "The adaptive drive").
# `cosim adaptive` runs this with its variants (a single NEKF in the loop, the ideal and the
# fixed controller); see the documentation, "The adaptive drive".
name: adaptive
description: "Adaptive speed control with the MNEKF in the loop (paper Section 6, Figure 8)"
T2N: 0.203
step: 0.005
duration: 8.0
plant:
  fmu: ../fmus/TwoMassPlant.fmu
  parameters: {T2: 2 T2N}
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms}
  events:
    - {time: 3.0, set: {T2: 4 T2N}}
components:
  - name: controller
    fmu: ../fmus/AdaptiveController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: MNEKF.w2, ms: MNEKF.ms, mL: MNEKF.mL, T2Hat: MNEKF.T2}
    outputs: {me: me, T2_design: T2Design}
order: [plant, controller]
signals:
  speed_reference: {type: steps, steps: [[0.05, 0.5], [1.5, -0.5], [3.5, 0.5], [5.0, 0.0], [6.5, -0.5]]}
  load_torque: {type: steps, steps: [[1.0, 0.5], [4.2, 0.0], [4.6, 0.5], [7.2, 0.2]]}
noise:
  seed: 1
  std: {w1: 0.001}
estimators:
  - name: MNEKF
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [5 T2N, 3 T2N, 1 T2N]
    gamma: 1.0e5
    beta: 10
    resets: [{time: 3.0, filters: [1, 3]}]
    filter:
      P0: [1, 1, 1, 1, 1]
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-3, 1.0e-6]
outputs:
  formats: [csv]
  figures: true
